"""The HDF5 side of recording: one object owns the open log and appends to it.

`LogWriter` is single-threaded and knows nothing of queues; `RunRecorder`
drives it from its writer thread. Keeping the two apart lets tests and the
review benchmarks write logs synchronously with exactly the same layout.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import resource
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from rig.json_text import to_json
from rig.record import layout
from rig.record.spec import FINAL_STATUSES, ClockedGroup, RunInfo, default_panels, panels_to_json
from rig.record.summary import SummaryAccumulator

#: Added to a log's name while it is being created; a run killed then leaves
#: `<run>.h5.partial`, which review does not take for a log.
PARTIAL_SUFFIX = ".partial"


class _GroupDatasets:
    """The open datasets of one clocked group, and its running summaries."""

    def __init__(self, file: h5py.File, group: ClockedGroup) -> None:
        self.group = group
        chunk = layout.chunk_samples(group.rate_hz)
        self.values = [
            _create_series(file, layout.series_path(group.kind, channel.name), channel.dtype, chunk)
            for channel in group.channels
        ]
        self.raw = (
            [
                _create_series(file, layout.raw_path(channel.name), "uint16", chunk)
                for channel in group.channels
            ]
            if group.has_raw
            else []
        )
        self.summaries = [
            [
                file.create_dataset(
                    layout.summary_path(group.kind, channel.name, bin_samples),
                    shape=(0, len(layout.SUMMARY_COLUMNS)),
                    maxshape=(None, len(layout.SUMMARY_COLUMNS)),
                    chunks=(1024, len(layout.SUMMARY_COLUMNS)),
                    dtype="f8",
                )
                for bin_samples in layout.SUMMARY_BIN_SAMPLES
            ]
            for channel in group.channels
        ]
        for channel, dataset in zip(group.channels, self.values, strict=True):
            dataset.attrs.update(
                {
                    "units": channel.units,
                    "rate_hz": float(group.rate_hz),
                    "t0_s": float(group.t0_s),
                    "sensor": channel.sensor,
                    "calibration": channel.calibration,
                    "source": channel.source,
                    "range": channel.full_scale,
                    "clock": group.name,
                }
            )
        for channel, dataset in zip(group.channels, self.raw, strict=group.has_raw):
            dataset.attrs.update(
                {
                    "units": "code",
                    "rate_hz": float(group.rate_hz),
                    "t0_s": float(group.t0_s),
                    "channel": layout.series_path(group.kind, channel.name),
                }
            )
        for per_channel in self.summaries:
            for bin_samples, dataset in zip(layout.SUMMARY_BIN_SAMPLES, per_channel, strict=True):
                dataset.attrs["bin_samples"] = bin_samples
                dataset.attrs["columns"] = ",".join(layout.SUMMARY_COLUMNS)
        self.accumulator = SummaryAccumulator(len(group.channels))
        self.n_samples = 0
        self.summary_rows = [0] * len(layout.SUMMARY_BIN_SAMPLES)
        self._paths = (
            [dataset.name for dataset in self.values],
            [dataset.name for dataset in self.raw],
            [[dataset.name for dataset in levels] for levels in self.summaries],
        )

    def rebind(self, file: h5py.File) -> None:
        """Pick up the datasets again from a reopened file."""
        values, raw, summaries = self._paths
        self.values = [file[path] for path in values]
        self.raw = [file[path] for path in raw]
        self.summaries = [[file[path] for path in levels] for levels in summaries]

    def append(self, values: np.ndarray, raw: np.ndarray | None) -> None:
        """Append a block (n, k) of values, and its raw codes if the group has them."""
        start = self.n_samples
        for dataset, column in zip(self.values, np.ascontiguousarray(values.T), strict=True):
            _append_numeric(dataset, start, column)
        if self.raw:
            if raw is None:
                raise ValueError(f"group {self.group.name!r} needs raw codes with every block")
            for dataset, column in zip(self.raw, np.ascontiguousarray(raw.T), strict=True):
                _append_numeric(dataset, start, column)
        for level, bins in enumerate(self.accumulator.add(values)):
            if bins.shape[0]:
                for channel_index, per_channel in enumerate(self.summaries):
                    dataset = per_channel[level]
                    rows = np.ascontiguousarray(bins[:, channel_index, :])
                    _append_numeric(dataset, self.summary_rows[level], rows)
                self.summary_rows[level] += bins.shape[0]
        self.n_samples = start + values.shape[0]


def _create_series(file: h5py.File, path: str, dtype: str, chunk: int) -> h5py.Dataset:
    """An empty, resizable, chunked 1-D dataset. Uncompressed: see docs/decisions/0150."""
    return file.create_dataset(path, shape=(0,), maxshape=(None,), chunks=(chunk,), dtype=dtype)


def _append_numeric(dataset: h5py.Dataset, start: int, rows: np.ndarray) -> None:
    """Grow a numeric `dataset` to `start + len(rows)` rows and write `rows` at `start`.

    Through h5py's low-level calls: this runs some twenty times per block on
    the writer thread, and the high-level slicing costs several times the
    write itself while holding the interpreter lock the tick needs.
    `rows` must be C-contiguous; HDF5 converts its type to the dataset's.
    """
    if not rows.shape[0]:
        return
    dataset_id = dataset.id
    dataset_id.set_extent((start + rows.shape[0], *rows.shape[1:]))
    file_space = dataset_id.get_space()
    file_space.select_hyperslab((start,) + (0,) * (rows.ndim - 1), rows.shape)
    dataset_id.write(h5py.h5s.create_simple(rows.shape), file_space, rows)


def _append(dataset: h5py.Dataset, start: int, stop: int, rows: np.ndarray) -> None:
    """Grow a table along its first axis to `stop` rows and write `rows` at `start`."""
    dataset.resize(stop, axis=0)
    dataset[start:stop] = rows


class LogWriter:
    """An open rig log being written: create it, append to it, flush it, close it."""

    def __init__(self, path: str | Path, info: RunInfo, groups: Sequence[ClockedGroup]) -> None:
        names = [group.name for group in groups]
        if len(set(names)) != len(names):
            raise ValueError(f"clocked group names repeat: {names}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(errno.EEXIST, "a log of that name exists", str(self.path))
        # Built under a name of its own, named as the log only once its header
        # is on disk: a writer killed while creating it leaves no broken log.
        partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        # "w-": never over an existing file, so two runs cannot take one name
        self._file = h5py.File(partial, "w-", libver=layout.LIBVER_BOUNDS)
        try:
            self._descriptor = _OpenDescriptor.of(self._file)
            _write_metadata_only_at_flush(self._file)
            self._write_header(info, groups)
            self._groups = {group.name: _GroupDatasets(self._file, group) for group in groups}
            self._events = _create_table(self._file, layout.EVENTS_PATH, layout.EVENT_DTYPE)
            self._steps = _create_table(self._file, layout.STEPS_PATH, layout.STEP_DTYPE)
            self._file.create_group(layout.CYCLES_GROUP)
            self._file.flush()
            _name_without_replacing(partial, self.path)
        except BaseException:
            self._file.close()
            partial.unlink(missing_ok=True)
            raise
        self._step_rows: dict[int, int] = {}
        self._tables: dict[str, h5py.Dataset] = {}
        self.bytes_since_reopen = 0

    def _write_header(self, info: RunInfo, groups: Sequence[ClockedGroup]) -> None:
        """Root attributes, configuration text, view panels and the `running` status."""
        self._file.attrs.update(
            {
                "format": layout.FORMAT_NAME,
                "format_version": layout.FORMAT_VERSION,
                "run_id": info.run_id,
                "experiment": info.experiment,
                "backend": info.backend,
                "seed": -1 if info.seed is None else int(info.seed),
                "software_version": info.software_version,
                "stand": info.stand,
                "operator": info.operator,
                "article_id": info.article_id,
                "note": info.note,
                "started_utc": info.started_utc,
            }
        )
        text = h5py.string_dtype("utf-8")
        self._file.create_dataset(layout.CONFIG_STAND_PATH, data=info.stand_toml, dtype=text)
        self._file.create_dataset(layout.CONFIG_PARAMS_PATH, data=info.params_toml, dtype=text)
        panels = info.panels if info.panels is not None else default_panels(groups)
        self._file.create_dataset(
            layout.CONFIG_BLUEPRINT_PATH, data=panels_to_json(panels), dtype=text
        )
        self._file.create_dataset(
            layout.STATUS_PATH, data=layout.STATUS_RUNNING, dtype=layout.STATUS_DTYPE
        )
        for kind in layout.SERIES_GROUPS:
            self._file.require_group(kind)

    def append_block(self, group: str, values: np.ndarray, raw: np.ndarray | None = None) -> None:
        """Append one block of a clocked group; rows are scans, columns the group's channels."""
        self._groups[group].append(values, raw)
        self.bytes_since_reopen += values.nbytes + (0 if raw is None else raw.nbytes)

    def samples_written(self, group: str) -> int:
        """Samples per channel appended so far to `group`."""
        return self._groups[group].n_samples

    def add_events(self, rows: np.ndarray) -> None:
        """Append rows of dtype EVENT_DTYPE to `/events`."""
        _append(self._events, self._events.shape[0], self._events.shape[0] + len(rows), rows)

    def start_step(self, index: int, name: str, kind: str, t_start_s: float) -> None:
        """Add a step row with no end yet and outcome `running`."""
        row = np.array([(index, name, kind, t_start_s, np.nan, "running")], layout.STEP_DTYPE)
        position = self._steps.shape[0]
        _append(self._steps, position, position + 1, row)
        self._step_rows[index] = position

    def finish_step(self, index: int, t_end_s: float, outcome: str) -> None:
        """Fill in the end time and outcome of a started step."""
        if index not in self._step_rows:
            raise ValueError(f"step {index} finished but never started")
        position = self._step_rows[index]
        row = self._steps[position : position + 1].copy()
        row["t_end_s"] = t_end_s
        row["outcome"] = outcome
        self._steps[position : position + 1] = row

    def add_table_rows(
        self, path: str, dtype: np.dtype, rows: np.ndarray, attrs: Mapping[str, str]
    ) -> None:
        """Append rows to a table such as `/cycles/<name>`, creating it on first use."""
        table = self._tables.get(path)
        if table is None:
            if path in self._file:
                raise ValueError(f"{path} already exists in the log as another kind of data")
            table = _create_table(self._file, path, dtype)
            table.attrs.update(dict(attrs))
            self._tables[path] = table
        _append(table, table.shape[0], table.shape[0] + len(rows), rows)

    def write_results(self, results: Mapping[str, Any]) -> None:
        """Store the analysis results as groups/attrs/datasets and as JSON text."""
        _store_results(self._file, results, to_json(results))

    def flush(self) -> None:
        """Write everything so far to disk: after this a crash loses nothing before it."""
        self._file.flush()

    def reopen(self) -> None:
        """Close and reopen the file, which flushes it and frees HDF5's cached metadata.

        With evictions off, the metadata cache keeps every chunk-index node it
        has seen (about 30 MB per GB written); reopening every few minutes or
        every GB keeps memory flat over runs of any length.
        """
        table_paths = list(self._tables)
        # A flush that fails leaves the file open for `abandon`; one inside
        # `close` would leave HDF5 holding a file h5py has let go of.
        self._file.flush()
        self._file.close()
        self._file = h5py.File(self.path, "r+", libver=layout.LIBVER_BOUNDS)
        self._descriptor = _OpenDescriptor.of(self._file)
        _write_metadata_only_at_flush(self._file)
        for group in self._groups.values():
            group.rebind(self._file)
        self._events = self._file[layout.EVENTS_PATH]
        self._steps = self._file[layout.STEPS_PATH]
        self._tables = {path: self._file[path] for path in table_paths}
        self.bytes_since_reopen = 0

    def close(self, status: str) -> None:
        """Write the final `/status` last, then close the file."""
        if status not in FINAL_STATUSES:
            raise ValueError(f"final status must be one of {FINAL_STATUSES}, got {status!r}")
        self._file.flush()
        self._file[layout.STATUS_PATH][()] = status
        self._file.close()

    def abandon(self) -> None:
        """Let go of the file after the writer failed, leaving on disk what its last flush left.

        HDF5 cannot close a file whose cached metadata it fails to write (disk
        full, file too large, an I/O error): it keeps it open and tries again
        as the program exits, where it hangs or crashes. So the descriptor is
        first pointed at the null device and the close then succeeds. Nothing
        after the failure reaches the disk, which holds the log as of the last
        flush that completed (with `/status` still `running`: incomplete).
        """
        with contextlib.suppress(OSError):  # not redirected: the close below is still tried
            self._descriptor.point_at_null_device()
        try:
            self._file.close()
        except Exception:  # the file is already broken; closing is best effort
            return


@dataclass(frozen=True)
class _OpenDescriptor:
    """The operating-system descriptor HDF5 writes the log through, and the file it names.

    Taken when the file opens, because after a failed close h5py may no longer
    say which descriptor HDF5 still holds.
    """

    descriptor: int
    device: int
    inode: int

    @classmethod
    def of(cls, file: h5py.File) -> _OpenDescriptor:
        """The descriptor of `file` (opened by HDF5's default driver), with the null device.

        The null device is opened here, not after a failure: a failure may be
        that the process has no descriptor left to open.
        """
        _null_device()
        descriptor = int(file.id.get_vfd_handle())
        status = os.fstat(descriptor)
        return cls(descriptor, status.st_dev, status.st_ino)

    def point_at_null_device(self) -> None:
        """Send every later write to the null device, if the descriptor still names the log."""
        try:
            status = os.fstat(self.descriptor)
        except OSError:  # closed already: nothing of the log's is left to redirect
            return
        if (status.st_dev, status.st_ino) != (self.device, self.inode):
            return  # the number now belongs to another file, which is not ours to touch
        os.dup2(_null_device(), self.descriptor)


@functools.cache
def _null_device() -> int:
    """One descriptor on the null device, kept for the life of the process."""
    return os.open(os.devnull, os.O_WRONLY)


#: Room a log's results are given beyond their JSON text, several times over: HDF5's
#: objects for the tree, the JSON copy itself and the file's metadata.
RESULTS_ROOM_BYTES = 1 << 20


def room_bytes(folder: str | Path, log: str | Path | None = None) -> int:
    """Bytes a log in `folder` may still grow by: the disk's free space, and the file-size limit.

    The process's file-size limit (`ulimit -f`) caps one file as a full disk caps
    them all; `log` is the file already being written, whose size counts against it.
    """
    room = shutil.disk_usage(folder).free
    limit, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if limit != resource.RLIM_INFINITY:
        size = Path(log).stat().st_size if log is not None and Path(log).exists() else 0
        room = min(room, limit - size)
    return max(0, room)


def append_results(path: str | Path, results: Mapping[str, Any]) -> None:
    """Write (or replace) the analysis results of a closed log.

    The analysis of a run reads its finished log, so its results arrive after
    `close`; this reopens the file just long enough to add `/results` and
    `/results_json`. `/status` is left as the run ended. Results the JSON
    copy cannot hold, or a disk without room for them, are refused before
    the file is opened; a write that fails all the same lets go of the file
    without writing more, so the log stays as its close left it.
    """
    path = Path(path)
    text = to_json(results)
    needed = 4 * len(text.encode()) + RESULTS_ROOM_BYTES
    room = room_bytes(path.parent, path)
    if room < needed:
        raise OSError(
            errno.ENOSPC,
            f"{room / 1e6:.1f} MB of room left for the log, the results need about"
            f" {needed / 1e6:.1f} MB",
            str(path),
        )
    file = h5py.File(path, "r+", libver=layout.LIBVER_BOUNDS)
    try:
        descriptor = _OpenDescriptor.of(file)
    except BaseException:
        file.close()
        raise
    try:
        if file.attrs.get("format") != layout.FORMAT_NAME:
            raise ValueError(f"{path} is not a rig log")
        _store_results(file, results, text)
    except BaseException:
        # what HDF5 still holds of a failed write goes nowhere: the log keeps its close
        with contextlib.suppress(OSError):
            descriptor.point_at_null_device()
        with contextlib.suppress(Exception):
            file.close()
        raise
    file.close()


def _store_results(file: h5py.File, results: Mapping[str, Any], text: str) -> None:
    """Replace `/results` (groups/attrs/datasets) and its JSON copy `/results_json` (`text`)."""
    for path in (layout.RESULTS_PATH, layout.RESULTS_JSON_PATH):
        if path in file:
            del file[path]
    _write_tree(file.create_group(layout.RESULTS_PATH), results)
    file.create_dataset(layout.RESULTS_JSON_PATH, data=text, dtype=h5py.string_dtype("utf-8"))


def _name_without_replacing(source: Path, target: Path) -> None:
    """Rename `source` to `target`, refusing (FileExistsError) when `target` exists.

    A hard link is atomic and fails on an existing name; a file system without
    hard links gets a check and a rename instead.
    """
    try:
        os.link(source, target)
    except FileExistsError:
        raise
    except OSError:
        if target.exists():
            raise FileExistsError(errno.EEXIST, "a log of that name exists", str(target)) from None
        source.rename(target)
        return
    source.unlink()


def _write_metadata_only_at_flush(file: h5py.File) -> None:
    """Keep dirty HDF5 metadata in memory until an explicit flush.

    With evictions off, the metadata on disk changes only inside `flush`, so
    a writer killed between flushes leaves the file exactly as it was at the
    last flush (raw chunks written since then lie beyond what it indexes).
    """
    config = file.id.get_mdc_config()
    config.evictions_enabled = False
    config.incr_mode = 0
    config.decr_mode = 0
    config.flash_incr_mode = 0
    file.id.set_mdc_config(config)


def _create_table(file: h5py.File, path: str, dtype: np.dtype) -> h5py.Dataset:
    """An empty, resizable compound table."""
    return file.create_dataset(
        path, shape=(0,), maxshape=(None,), chunks=(layout.TABLE_CHUNK_ROWS,), dtype=dtype
    )


def _write_tree(group: h5py.Group, mapping: Mapping[str, Any]) -> None:
    """Nested dicts become groups, scalars attributes, sequences datasets."""
    for key, value in mapping.items():
        name = str(key)
        if isinstance(value, Mapping):
            _write_tree(group.create_group(name), value)
        elif value is None:
            group.attrs[name] = "null"
        elif isinstance(value, str | bool | int | float | np.generic):
            group.attrs[name] = value
        elif isinstance(value, list | tuple) and not value:
            group.attrs[name] = "[]"  # no element to say what it holds: not a float dataset
        else:
            array = np.asarray(value)
            if array.dtype.kind in "biuf":
                group.create_dataset(name, data=array)
            elif array.dtype.kind == "U" and _all_text(value):
                group.create_dataset(name, data=array.astype(object), dtype=h5py.string_dtype())
            else:
                group.attrs[name] = to_json(value)


def _all_text(value: Any) -> bool:
    """True for a string array, or a list or tuple holding only strings."""
    if isinstance(value, np.ndarray):
        return True
    return isinstance(value, list | tuple) and all(isinstance(item, str) for item in value)
