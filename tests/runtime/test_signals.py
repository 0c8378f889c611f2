"""Ctrl-C and SIGTERM on a real `rig run` subprocess: the stand ends safe, the log says why."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from rig.record.layout import EVENTS_PATH, open_for_reading

TIMEOUT_S = 240


def start_run(out_dir: Path, cycles: int, stdin_text: str | None = None) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "rig", "run", "transverse", "--set", f"cycles={cycles}"]
    command += ["--out", str(out_dir), "--yes", "--json"]
    process = subprocess.Popen(
        command,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    if stdin_text is not None and process.stdin is not None:
        process.stdin.write(stdin_text)
        process.stdin.flush()
    return process


def logged_events(log: Path) -> list[tuple[str, str]]:
    """(kind, message) of the events a running log has flushed so far; none while unreadable."""
    try:
        with open_for_reading(log) as handle:
            rows = handle[EVENTS_PATH][()]
    except (OSError, KeyError):  # between its creation and its first flush
        return []
    return [(row["kind"].decode(), row["message"].decode()) for row in rows]


def wait_for_event(
    process: subprocess.Popen[str], out_dir: Path, kind: str, message_start: str = ""
) -> Path:
    """Until the run's log holds an event of `kind` (its message starting so); the log."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        for log in out_dir.glob("*.h5"):
            events = logged_events(log)
            if any(k == kind and m.startswith(message_start) for k, m in events):
                return log
        assert process.poll() is None, process.communicate()
        time.sleep(0.1)
    raise AssertionError(f"the run never logged a {kind} event")


def wait_until_running(process: subprocess.Popen[str], out_dir: Path) -> Path:
    """Until the stand is armed and the plan running: a Ctrl-C before that ends the run."""
    return wait_for_event(process, out_dir, "state", "armed")


def finish(process: subprocess.Popen[str]) -> tuple[int, dict]:
    out, err = process.communicate(timeout=TIMEOUT_S)
    return process.returncode, json.loads(out) if out.strip() else {"stderr": err}


def logged_status(log: Path) -> str:
    with h5py.File(log, "r") as handle:
        return handle["status"][()].decode()


@pytest.mark.parametrize(
    ("signum", "cause"),
    [
        (signal.SIGTERM, "terminated (SIGTERM)"),
        (signal.SIGHUP, "terminated (SIGHUP: the terminal closed)"),
    ],
)
def test_sigterm_or_the_terminal_closing_makes_the_stand_safe_and_exits_1(
    tmp_path: Path, signum: int, cause: str
) -> None:
    process = start_run(tmp_path, cycles=40)
    log = wait_until_running(process, tmp_path)
    process.send_signal(signum)
    status, report = finish(process)
    assert status == 1
    assert report["status"] == "aborted"
    assert report["cause"] == cause
    assert report["safe_confirmed"] is True
    assert any(event["kind"] == "safe" for event in report["events"])
    assert logged_status(log) == "aborted"


def test_ctrl_c_twice_aborts(tmp_path: Path) -> None:
    process = start_run(tmp_path, cycles=40)
    log = wait_until_running(process, tmp_path)
    process.send_signal(signal.SIGINT)
    wait_for_event(process, tmp_path, "hold")
    process.send_signal(signal.SIGINT)
    status, report = finish(process)
    assert status == 1
    assert report["status"] == "aborted"
    assert any(event["kind"] == "hold" for event in report["events"])
    assert logged_status(log) == "aborted"


def test_ctrl_c_once_holds_and_asks_no_means_abort(tmp_path: Path) -> None:
    process = start_run(tmp_path, cycles=40, stdin_text="n\n")
    log = wait_until_running(process, tmp_path)
    process.send_signal(signal.SIGINT)
    status, report = finish(process)
    assert status == 1
    assert report["status"] == "aborted"
    assert any(
        "Ctrl-C" in event["message"] for event in report["events"] if event["kind"] == "hold"
    )
    assert logged_status(log) == "aborted"


def test_ctrl_c_once_then_yes_resumes_to_the_end(tmp_path: Path) -> None:
    process = start_run(tmp_path, cycles=6, stdin_text="y\n")
    log = wait_until_running(process, tmp_path)
    process.send_signal(signal.SIGINT)
    status, report = finish(process)
    assert status == 0, report.get("cause")
    assert report["status"] == "completed"
    assert any(event["kind"] == "resume" for event in report["events"])
    assert logged_status(log) == "completed"
