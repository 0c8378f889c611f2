"""A writer killed with SIGKILL at any moment leaves a readable log of all but the last second.

`kill_during` takes any command line that writes a log: the synthetic
writer, whose samples are known, and `rig run`. Any HDF5 reader opens the
killed log; its samples are read as the program reads them, in SWMR-read
mode, which also reads the chunks a kill during a flush indexed beyond the
end of allocation the superblock records (docs/decisions/0151).
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.record.layout import open_for_reading
from rig.record.synthetic import analog_block
from rig.review import show_log

FLUSH_INTERVAL_S = 0.5
#: Allowance for a loaded CI machine between a tick's hand-off and the writer taking it.
SCHEDULING_SLACK_S = 0.5


@dataclass
class KilledRun:
    """What was seen of a run killed mid-way: the last run time it reported, if it reports."""

    log: Path
    last_reported_t_s: float | None


class EndedEarlyError(RuntimeError):
    """The command exited before it was killed; the message carries its stderr."""


def kill_during(
    command: list[str], log: Path, kill_after_s: float, *, reports_progress: bool = True
) -> KilledRun:
    """Run `command`, SIGKILL it `kill_after_s` after it started writing, say what it reported.

    A command that reports progress prints `tick t_s` lines on stdout as it
    hands over each tick, and the clock starts at its first line; for one
    that does not (such as `rig run`), the clock starts when a log appears:
    `log` itself, or the first `*.h5` in it when `log` is a folder.
    """
    stderr_path = log.parent / f"{log.name}.stderr" if log.suffix else log / "stderr.txt"
    stderr_path.parent.mkdir(parents=True, exist_ok=True)
    with open(stderr_path, "w") as stderr:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=stderr, text=True)
    assert process.stdout is not None
    reported: list[float] = []
    started = threading.Event()

    def read_progress() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            if reports_progress:
                reported.append(float(line.split()[1]))
                started.set()

    def log_file() -> Path | None:
        if log.suffix:
            return log if log.exists() else None
        return next(iter(sorted(log.glob("*.h5"))), None)

    reader = threading.Thread(target=read_progress, daemon=True)
    reader.start()
    deadline = time.monotonic() + 60
    while not (started.is_set() if reports_progress else log_file() is not None):
        if process.poll() is not None:
            raise EndedEarlyError(stderr_path.read_text())
        assert time.monotonic() < deadline, "the writer never started"
        time.sleep(0.01)
    time.sleep(kill_after_s)
    process.send_signal(signal.SIGKILL)
    process.wait()
    reader.join(timeout=10)
    if process.returncode != -signal.SIGKILL:
        raise EndedEarlyError(stderr_path.read_text())
    found = log_file()
    assert found is not None
    return KilledRun(found, reported[-1] if reported else None)


def synthetic_command(log: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "rig.record.synthetic",
        str(log),
        "--seconds",
        "30",
        "--realtime",
        "--progress",
        "--flush-interval-s",
        str(FLUSH_INTERVAL_S),
    ]


_moments = random.Random(20260514)
#: Late enough that the samples the log must hold (all but the last second) are many.
KILL_MOMENTS_S = sorted(round(_moments.uniform(1.5, 3.0), 3) for _ in range(3))


@pytest.mark.parametrize("kill_after_s", KILL_MOMENTS_S)
def test_a_killed_writer_leaves_a_readable_log(tmp_path: Path, kill_after_s: float) -> None:
    log = tmp_path / "killed.h5"
    killed = kill_during(synthetic_command(log), log, kill_after_s)

    # read as review reads it: a plain open refuses a kill mid-flush now and then (0151)
    with open_for_reading(log) as f:
        assert f["status"][()] == b"running"
        raw = f["raw/thrust_rod"][()]
        values = f["channels/thrust_rod"][()]
        setpoint = f["control/setpoint"][()]
    assert killed.last_reported_t_s is not None
    must_hold_s = killed.last_reported_t_s - FLUSH_INTERVAL_S - SCHEDULING_SLACK_S
    seen = f"raw {len(raw)}, values {len(values)}, setpoint {len(setpoint)} samples"
    assert len(raw) >= must_hold_s * 5000, f"{seen}; reported t = {killed.last_reported_t_s} s"
    assert len(values) >= must_hold_s * 5000, seen
    assert len(setpoint) >= must_hold_s * 1000, seen
    np.testing.assert_array_equal(raw, analog_block(0, len(raw), 13)[1][:, 0])
    np.testing.assert_array_equal(values, analog_block(0, len(values), 13)[0][:, 0])

    shown = show_log(log)
    assert shown["status"] == "incomplete"
    assert shown["channels"]["thrust_rod"]["samples"] == len(values)

    if shutil.which("h5dump") is None:
        pytest.skip("h5dump (hdf5-tools 1.10) not installed: the h5py checks passed")
    for args in (["-H"], ["-d", "/raw/thrust_rod", "-c", "8"], ["-d", "/status"]):
        done = subprocess.run(
            ["h5dump", *args, str(log)], capture_output=True, env={**os.environ}, check=False
        )
        assert done.returncode == 0, done.stderr


def test_a_killed_rig_run_leaves_a_readable_log(tmp_path: Path) -> None:
    """The same check against the real runtime."""
    runs = tmp_path / "runs"
    command = [sys.executable, "-m", "rig", "run", "friction", "--realtime", "--yes"]
    command += ["--seed", "1", "--out", str(runs)]
    killed = kill_during(command, runs, 1.5, reports_progress=False)
    with h5py.File(killed.log, "r") as f:
        assert f.attrs["format"] == "rig-log"
        assert f["status"][()] == b"running"
    assert show_log(killed.log)["status"] == "incomplete"
    if shutil.which("h5dump") is not None:
        done = subprocess.run(["h5dump", "-H", str(killed.log)], capture_output=True, check=False)
        assert done.returncode == 0, done.stderr
