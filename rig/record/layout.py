"""The on-disk layout of a rig log: names, table dtypes, chunking, format bounds.

docs/log-format.md describes the same layout for readers with only h5py; the
recorder and review both take their names from here so they cannot drift.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np

from rig.errors import RigInputError

FORMAT_NAME = "rig-log"
FORMAT_VERSION = 1


#: No series of a rig log is sampled faster: the DAS16/330's pacer tops out at 312.5 kS/s.
MAX_SERIES_RATE_HZ = 1e7


def series_clock(
    log: object, series: str, dataset: h5py.Dataset, t0_default: float | None = 0.0
) -> tuple[float, float]:
    """(rate_hz, t0_s) of a sample-clocked series: a positive rate and a finite start.

    A missing `t0_s` is `t0_default` (refused when None); anything else
    missing, non-numeric or out of range is refused as a damaged log.
    """
    numbers = []
    for name, default in (("rate_hz", None), ("t0_s", t0_default)):
        if name not in dataset.attrs and default is None:
            raise RigInputError(f"{log}: /{series} lacks the attribute {name!r}")
        value = dataset.attrs.get(name, default)
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not math.isfinite(number) or (
            name == "rate_hz" and not 0 < number <= MAX_SERIES_RATE_HZ
        ):
            raise RigInputError(f"{log}: /{series} has {name} {value!r}; the log is damaged")
        numbers.append(number)
    return numbers[0], numbers[1]


def readable_format_version(path: object, value: object) -> int:
    """A log's `format_version` attribute, refused unless a whole number this program reads."""
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    try:
        version = int(value)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise RigInputError(
            f"{path}: format_version {value!r} is not a whole number; the log is damaged"
        ) from None
    if not 0 <= version <= FORMAT_VERSION:
        raise RigInputError(
            f"{path}: log format_version {version} is not one this program reads"
            f" (0 to {FORMAT_VERSION})"
        )
    return version


#: Oldest and newest HDF5 object formats the writer may use. The low bound
#: "earliest" gives a version-0 superblock, which has no file-consistency
#: flags, so a log whose writer was killed still opens in plain h5py and in
#: HDF5 1.10 tools; the high bound keeps every object readable by 1.10.
LIBVER_BOUNDS = ("earliest", "v110")


def open_for_reading(path: str | Path) -> h5py.File:
    """Open a log read-only: finished, still being written, or left by a killed writer.

    `locking=False` lets review read a log its run is still writing.
    SWMR-read mode lifts HDF5's check of every address against the end of
    allocated space the superblock records: a writer killed in the middle
    of a flush can leave its newest chunks indexed beyond that end, which a
    plain open refuses to read ("addr overflow") though the chunks are on
    disk (docs/decisions/0151). A header HDF5 cannot decode (a file cut
    short inside its superblock) is an OSError like any other unreadable file.
    """
    try:
        return h5py.File(path, "r", locking=False, swmr=True)
    except RuntimeError as exc:
        raise OSError(f"HDF5 cannot decode its header: {exc}") from exc


STATUS_RUNNING = "running"
STATUS_PATH = "/status"
STATUS_DTYPE = h5py.string_dtype("utf-8", 16)

CONFIG_STAND_PATH = "/config/stand"
CONFIG_PARAMS_PATH = "/config/params"
CONFIG_BLUEPRINT_PATH = "/config/blueprint"
RESULTS_PATH = "/results"
RESULTS_JSON_PATH = "/results_json"
EVENTS_PATH = "/events"
STEPS_PATH = "/steps"
CYCLES_GROUP = "/cycles"
HEALTH_GROUP = "/health"
RAW_GROUP = "/raw"
SUMMARY_GROUP = "/summary"
SERIES_GROUPS = ("channels", "control", "health")
#: The end codes of `/raw` (the DAS16's 12-bit A/D): a sample there was read at a rail.
RAIL_CODES = (0, 4095)

#: Event kind of a fault a simulated run was given (`--fault`), logged before the run.
FAULT_SCHEDULED_KIND = "fault-scheduled"


def fault_scheduled_message(spec: str, time_s: float) -> str:
    """The `fault-scheduled` event's text for the fault `spec` (as `--fault` wrote it)."""
    return f"fault {spec} scheduled for {time_s:g} s"


def scheduled_fault(message: str) -> str:
    """The fault spec a `fault-scheduled` event's text names (its inverse)."""
    return message.removeprefix("fault ").rsplit(" scheduled for ", 1)[0]


#: Samples per summary bin at each pyramid level, finest first.
SUMMARY_BIN_SAMPLES = (1024, 65536)
#: Columns of each summary dataset, in order; NaN samples are left out of all five.
SUMMARY_COLUMNS = ("min", "max", "sum", "sum_sq", "count")

_TEXT = h5py.string_dtype("utf-8")

EVENT_DTYPE = np.dtype(
    [("t_s", "<f8"), ("severity", _TEXT), ("kind", _TEXT), ("source", _TEXT), ("message", _TEXT)]
)
STEP_DTYPE = np.dtype(
    [
        ("index", "<i4"),
        ("name", _TEXT),
        ("kind", _TEXT),
        ("t_start_s", "<f8"),
        ("t_end_s", "<f8"),
        ("outcome", _TEXT),
    ]
)
CYCLE_DTYPE = np.dtype([("cycle", "<i8"), ("t_s", "<f8"), ("peak", "<f8"), ("valley", "<f8")])
HEALTH_POINT_DTYPE = np.dtype([("t_s", "<f8"), ("value", "<f8")])

#: Rows per chunk of the small tables (events, steps, cycles, health points).
TABLE_CHUNK_ROWS = 256


def series_path(kind: str, name: str) -> str:
    """HDF5 path of a sample-clocked series, e.g. `/channels/thrust_rod`."""
    return f"/{kind}/{name}"


def raw_path(name: str) -> str:
    """HDF5 path of the raw ADC codes of an analog channel."""
    return f"{RAW_GROUP}/{name}"


def summary_path(kind: str, name: str, bin_samples: int) -> str:
    """HDF5 path of one pyramid level of a series' running summary."""
    return f"{SUMMARY_GROUP}/{kind}/{name}/bins_{bin_samples}"


def chunk_samples(rate_hz: float) -> int:
    """Samples per chunk of a series: about two seconds of data, a power of two in [1024, 65536].

    Chunks are written uncompressed and in place, so their size only trades
    index size against the cost of rewriting a partly filled chunk at a flush.
    """
    target = max(1024, min(65536, int(rate_hz * 2.0)))
    return 1 << (target.bit_length() - 1)
