"""The recorder writes the documented layout, keeps every sample, and says when it lags."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import rig.record.writer
from rig.record import (
    ChannelSpec,
    ClockedGroup,
    LogShortOfRoomError,
    LogWriter,
    LogWriterBehindError,
    RecorderError,
    RunRecorder,
    append_results,
)
from rig.record.layout import SUMMARY_BIN_SAMPLES
from rig.record.synthetic import (
    analog_block,
    pattern_block,
    stand_groups,
    synthetic_info,
    write_synthetic_run,
)
from rig.record.writer import PARTIAL_SUFFIX


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("record") / "run.h5"
    write_synthetic_run(path, 3.0, scan_rate_hz=5000.0, status="tripped")
    return path


def test_every_sample_is_stored_with_its_clock_and_units(synthetic_log: Path) -> None:
    with h5py.File(synthetic_log, "r") as f:
        assert f.attrs["format"] == "rig-log"
        assert f["status"][()] == b"tripped"
        values, raw = analog_block(0, 15000, 13)
        for index, name in enumerate(["thrust_rod", "pressure_cap", "motor_current"]):
            column = [0, 9, 12][index]
            np.testing.assert_array_equal(f[f"channels/{name}"][()], values[:, column])
            np.testing.assert_array_equal(f[f"raw/{name}"][()], raw[:, column])
        thrust = f["channels/thrust_rod"]
        assert thrust.attrs["units"] == "lbf"
        assert thrust.attrs["rate_hz"] == 5000.0
        assert thrust.attrs["t0_s"] == 0.0
        assert thrust.attrs["source"] == "das16:0"
        assert thrust.attrs["range"] == "100 kip"
        assert json.loads(thrust.attrs["calibration"])["kind"] == "linear"
        np.testing.assert_array_equal(f["control/feedback"][()], pattern_block(0, 3000, 11)[:, 1])
        assert f["channels/screw_speed"].shape == (3000,)


def test_tables_results_and_config_are_stored(synthetic_log: Path) -> None:
    with h5py.File(synthetic_log, "r") as f:
        steps = f["steps"][()]
        assert [row["outcome"] for row in steps] == [b"passed"] * 3
        assert steps["t_end_s"][-1] == pytest.approx(3.0)
        events = f["events"][()]
        assert events["kind"][-1] == b"limit" and events["severity"][-1] == b"trip"
        assert f["cycles/step_1_thrust_rod"]["peak"][()].tolist() == [1000, 1001, 1002, 1003, 1004]
        assert f["results"].attrs["verdict"] == "tripped"
        assert f["results/fit"].attrs["coulomb"] == 4.0
        assert json.loads(f["results_json"][()])["fit"] == {"coulomb": 4.0}
        assert b"roller-screw-tvc" in f["config/stand"][()]
        panels = json.loads(f["config/blueprint"][()])
        assert any("channels/thrust_rod" in panel["series"] for panel in panels)


def test_summary_bins_match_the_samples(synthetic_log: Path) -> None:
    with h5py.File(synthetic_log, "r") as f:
        samples = f["channels/side_load"][()].astype(np.float64)
        bins = f[f"summary/channels/side_load/bins_{SUMMARY_BIN_SAMPLES[0]}"][()]
        n = SUMMARY_BIN_SAMPLES[0]
        assert bins.shape == (len(samples) // n, 5)
        shaped = samples[: bins.shape[0] * n].reshape(-1, n)
        np.testing.assert_allclose(bins[:, 0], shaped.min(axis=1))
        np.testing.assert_allclose(bins[:, 1], shaped.max(axis=1))
        np.testing.assert_allclose(bins[:, 2], shaped.sum(axis=1))
        np.testing.assert_allclose(bins[:, 3], np.square(shaped).sum(axis=1))
        assert (bins[:, 4] == n).all()


@pytest.mark.skipif(shutil.which("h5dump") is None, reason="h5dump (hdf5-tools) not installed")
def test_h5dump_reads_the_log(synthetic_log: Path) -> None:
    for args in (["-H"], ["-d", "/channels/thrust_rod", "-c", "4"], ["-d", "/events"]):
        command = ["h5dump", *args, str(synthetic_log)]
        done = subprocess.run(command, capture_output=True, check=False)
        assert done.returncode == 0, done.stderr


def slow_writer(monkeypatch: pytest.MonkeyPatch, delay_s: float) -> None:
    """Make every block the writer appends take `delay_s` longer."""
    original = LogWriter.append_block

    def slow_append(self: LogWriter, group: str, values: np.ndarray, raw: object = None) -> None:
        time.sleep(delay_s)
        original(self, group, values, raw)  # type: ignore[arg-type]

    monkeypatch.setattr(LogWriter, "append_block", slow_append)


def test_a_slow_writer_is_reported_and_drops_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    slow_writer(monkeypatch, delay_s=0.2)
    group = ClockedGroup("fast", "channels", 10_000.0, [ChannelSpec("x", "V")])
    path = tmp_path / "slow.h5"
    recorder = RunRecorder(
        path,
        synthetic_info("slow"),
        [group],
        backlog_limit_bytes=40_000,
        stall_limit_bytes=100_000,
    )
    n_blocks, block = 1000, 100
    for index in range(n_blocks):
        recorder.append("fast", np.arange(index * block, (index + 1) * block, dtype=np.float32))
    recorder.close("completed")
    assert recorder.stats.backlog_episodes >= 1
    assert recorder.stats.stall_seconds > 0
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["channels/x"][()], np.arange(n_blocks * block))
        kinds = {kind.decode() for kind in f["events"]["kind"]}
        assert {"recorder-backlog", "recorder-stall"} <= kinds


def test_a_paced_run_s_recorder_never_holds_the_tick_and_says_once_that_the_writer_is_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A writer that hangs (a dying disk) must not freeze the tick, nor the safe state after it."""
    hung = threading.Event()
    original = LogWriter.append_block

    def hanging_append(self: LogWriter, group: str, values: np.ndarray, raw: object = None) -> None:
        hung.wait(timeout=30.0)
        original(self, group, values, raw)  # type: ignore[arg-type]

    monkeypatch.setattr(LogWriter, "append_block", hanging_append)
    group = ClockedGroup("fast", "channels", 10_000.0, [ChannelSpec("x", "V")])
    path = tmp_path / "paced.h5"
    recorder = RunRecorder(
        path,
        synthetic_info("paced"),
        [group],
        backlog_limit_bytes=4_000,
        stall_limit_bytes=8_000,
        wait_when_full=False,
    )
    block = 100
    told = []
    try:
        for index in range(200):
            try:
                recorder.append("fast", np.arange(index * block, (index + 1) * block, dtype=float))
            except LogWriterBehindError as exc:
                told.append((index, str(exc)))
        recorder.event(0.0, "info", "safe", "runner", "stand safe")
    finally:
        hung.set()
    recorder.close("aborted")
    assert len(told) == 1 and "behind" in told[0][1], "told once, and the hand-off went on"
    assert recorder.stats.stall_seconds == 0.0
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["channels/x"][()], np.arange(200 * block))
        assert b"stand safe" in f["events"]["message"][()].tolist()


def test_a_close_that_waits_for_the_writer_logs_the_catch_up_before_closing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The close waits for room like any hand-off; what that wait brings is logged first."""
    slow_writer(monkeypatch, delay_s=0.1)
    noted: list[str] = []
    original_note = RunRecorder._note

    def noting(self: RunRecorder, severity: str, kind: str, message: str) -> None:
        noted.append(kind)
        original_note(self, severity, kind, message)

    monkeypatch.setattr(RunRecorder, "_note", noting)
    group = ClockedGroup("fast", "channels", 10_000.0, [ChannelSpec("x", "V")])
    path = tmp_path / "closing.h5"
    stall_limit_bytes = 8_000
    recorder = RunRecorder(
        path,
        synthetic_info("closing"),
        [group],
        backlog_limit_bytes=4_000,
        stall_limit_bytes=stall_limit_bytes,
    )
    appended = 0
    while recorder.stats.queued_bytes <= stall_limit_bytes:
        recorder.append("fast", np.arange(appended, appended + 100, dtype=np.float32))
        appended += 100
    recorder.close("completed")
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["channels/x"][()], np.arange(appended))
        kinds = [kind.decode() for kind in f["events"]["kind"]]
        assert f["status"][()] == b"completed"
    # Every note the recorder made, the close's own included, reached the log.
    assert kinds == noted
    assert kinds[0] == "recorder-backlog" and "recorder-stall" in kinds


def test_an_exception_inside_with_closes_the_log_as_aborted(tmp_path: Path) -> None:
    path = tmp_path / "aborted.h5"
    with pytest.raises(RuntimeError), RunRecorder(path, synthetic_info("a"), stand_groups()):
        raise RuntimeError("experiment failed")
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"aborted"


def test_blocks_of_the_wrong_shape_are_refused(tmp_path: Path) -> None:
    with RunRecorder(tmp_path / "shape.h5", synthetic_info("s"), stand_groups()) as recorder:
        with pytest.raises(ValueError, match=r"\(n, 13\)"):
            recorder.append("analog", np.zeros((5, 3)), np.zeros((5, 3)))
        with pytest.raises(ValueError, match="raw codes"):
            recorder.append("analog", np.zeros((5, 13)))
        with pytest.raises(KeyError, match="no clocked group"):
            recorder.append("nope", np.zeros((5, 1)))


def test_a_failed_writer_is_raised_to_the_producer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(self: LogWriter, group: str, values: np.ndarray, raw: object = None) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(LogWriter, "append_block", broken)
    recorder = RunRecorder(tmp_path / "broken.h5", synthetic_info("b"), stand_groups())
    recorder.append("control", np.zeros((1, 11)))
    with pytest.raises(RecorderError, match="disk full"):
        recorder.close("completed")


def test_a_failed_writer_has_let_go_of_the_file_before_close_returns(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A program that exits while HDF5 is still closing the file hangs or crashes."""
    let_go = []

    def broken(self: LogWriter, group: str, values: np.ndarray, raw: object = None) -> None:
        raise OSError("disk full")

    def slow_abandon(self: LogWriter) -> None:
        time.sleep(0.3)
        original_abandon(self)
        let_go.append(True)

    original_abandon = LogWriter.abandon
    monkeypatch.setattr(LogWriter, "append_block", broken)
    monkeypatch.setattr(LogWriter, "abandon", slow_abandon)
    recorder = RunRecorder(tmp_path / "broken.h5", synthetic_info("b"), stand_groups())
    recorder.append("control", np.zeros((1, 11)))
    while not recorder.failed:
        time.sleep(0.01)
    with pytest.raises(RecorderError, match="disk full"):
        recorder.close("completed")
    assert let_go == [True]


def test_a_bug_in_the_writer_closes_the_log_aborted_with_the_reason_in_its_events(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Not an I/O failure: the file is sound, so it says why it stops and is closed whole."""
    original = LogWriter.append_block
    calls = []

    def second_block_breaks(
        self: LogWriter, group: str, values: np.ndarray, raw: object = None
    ) -> None:
        calls.append(group)
        if len(calls) == 2:
            raise ValueError("a bug in the writer")
        original(self, group, values, raw)  # type: ignore[arg-type]

    monkeypatch.setattr(LogWriter, "append_block", second_block_breaks)
    path = tmp_path / "bug.h5"
    recorder = RunRecorder(path, synthetic_info("b"), stand_groups())
    recorder.append("control", np.zeros((5, 11)))
    recorder.flush()
    recorder.append("control", np.ones((5, 11)))
    while not recorder.failed:
        time.sleep(0.01)
    with pytest.raises(RecorderError, match="a bug in the writer"):
        recorder.close("completed")
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"aborted"
        (message,) = [m.decode() for m in f["events"]["message"]]
        assert message.startswith("the log's writer failed (ValueError: a bug in the writer)")
        assert f["control"][next(iter(f["control"]))].shape == (5,)


def test_a_long_run_has_no_gaps(tmp_path: Path) -> None:
    """Ten simulated minutes at the stand's default scan rate: every sample, in order."""
    path = tmp_path / "long.h5"
    seconds = 600.0
    write_synthetic_run(path, seconds, scan_rate_hz=5000.0, tick_s=0.05, n_steps=20)
    n = int(seconds * 5000)
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"completed"
        for name, column in (("thrust_rod", 0), ("motor_current", 12)):
            stored = f[f"raw/{name}"]
            assert stored.shape == (n,)
            for start in range(0, n, 1_000_000):
                stop = min(n, start + 1_000_000)
                expected = analog_block(start, stop - start, 13)[1][:, column]
                np.testing.assert_array_equal(stored[start:stop], expected)
        assert f["control/setpoint"].shape == (int(seconds * 1000),)
        assert len(f["steps"]) == 20


def test_health_outputs_and_rich_results_are_readable(tmp_path: Path) -> None:
    path = tmp_path / "health.h5"
    wear = ClockedGroup("health", "health", 10.0, [ChannelSpec("friction_factor", "")])
    with RunRecorder(path, synthetic_info("h"), [wear]) as recorder:
        recorder.append("health", np.linspace(1.0, 1.2, 50))
        t_s, k_m = np.array([1.0, 2.0]), np.array([1.8, 1.7])
        recorder.health_points("k_m_estimate", t_s, k_m, units="N*m/A")
        recorder.results(
            {
                "verdict": "pass",
                "ok": True,
                "missing": None,
                "curve": np.arange(4.0),
                "labels": ["a", "b"],
                "nested": {"deep": {"value": 3}},
                "mixed": [1, "x"],
            }
        )
    with h5py.File(path, "r") as f:
        assert f["health/friction_factor"].attrs["rate_hz"] == 10.0
        assert f["health/friction_factor"].shape == (50,)
        assert f["health/k_m_estimate"]["value"].tolist() == [1.8, 1.7]
        assert f["health/k_m_estimate"].attrs["units"] == "N*m/A"
        results = f["results"]
        assert bool(results.attrs["ok"]) is True
        assert results.attrs["missing"] == "null"
        assert results["curve"][()].tolist() == [0.0, 1.0, 2.0, 3.0]
        assert [label.decode() for label in results["labels"][()]] == ["a", "b"]
        assert results["nested/deep"].attrs["value"] == 3
        assert json.loads(results.attrs["mixed"]) == [1, "x"]
        assert json.loads(f["results_json"][()])["curve"] == [0.0, 1.0, 2.0, 3.0]


def test_results_can_be_added_to_a_closed_log(tmp_path: Path) -> None:
    path = tmp_path / "closed.h5"
    write_synthetic_run(path, 0.5, status="tripped")
    results = {"friction": {"coulomb_in_lbf": 4.1}, "verdict": "fail", "health_events": []}
    append_results(path, results)
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"tripped"
        assert f["results/friction"].attrs["coulomb_in_lbf"] == 4.1
        assert f["results"].attrs["health_events"] == "[]"  # not an empty float dataset
        assert json.loads(f["results_json"][()])["verdict"] == "fail"
        assert "fit" not in f["results"]
    with pytest.raises(ValueError, match="not a rig log"):
        foreign = tmp_path / "foreign.h5"
        h5py.File(foreign, "w").close()
        append_results(foreign, {})


def test_results_that_fail_to_write_leave_the_log_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A disk that fills during the write: the earlier results stay, nothing half-written."""
    path = tmp_path / "closed.h5"
    write_synthetic_run(path, 0.5, status="completed")
    append_results(path, {"verdict": "pass", "fit": {"coulomb_in_lbf": 4.1}})
    write_tree = rig.record.writer._write_tree

    def disk_fills(group: h5py.Group, results: object) -> None:
        write_tree(group, {"partial": 1.0})
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rig.record.writer, "_write_tree", disk_fills)
    with pytest.raises(OSError, match="No space left"):
        append_results(path, {"verdict": "fail"})
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"completed"
        assert json.loads(f["results_json"][()])["verdict"] == "pass"
        assert f["results/fit"].attrs["coulomb_in_lbf"] == 4.1
        assert "partial" not in f["results"].attrs


def test_results_without_room_on_the_disk_are_refused_before_the_log_is_opened(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "closed.h5"
    write_synthetic_run(path, 0.5, status="completed")
    before = path.read_bytes()
    monkeypatch.setattr(rig.record.writer, "room_bytes", lambda folder, log=None: 100_000)
    with pytest.raises(OSError, match=r"0\.1 MB of room left for the log"):
        append_results(path, {"verdict": "pass"})
    assert path.read_bytes() == before


def test_reopening_the_file_mid_run_loses_nothing(tmp_path: Path) -> None:
    """With a zero reopen interval the writer closes and reopens the file after every batch."""
    path = tmp_path / "reopened.h5"
    groups = stand_groups(5000.0)
    with RunRecorder(path, synthetic_info("r"), groups, reopen_interval_s=0.0) as recorder:
        recorder.step_started(0, "hold", "hold", 0.0)
        for tick in range(200):
            recorder.append("analog", *analog_block(tick * 50, 50, 13))
            recorder.append("control", pattern_block(tick * 10, 10, 11))
            recorder.append("drive", pattern_block(tick * 10, 10, 4))
            if tick % 50 == 0:
                recorder.event(tick / 100, "info", "tick", "test", f"tick {tick}")
                recorder.cycles("c", np.array([tick]), np.array([0.0]), np.ones(1), -np.ones(1))
                recorder.flush()
        recorder.step_finished(0, 2.0, "passed")
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["raw/side_load"][()], analog_block(0, 10_000, 13)[1][:, 4])
        np.testing.assert_array_equal(f["control/error"][()], pattern_block(0, 2000, 11)[:, 2])
        assert len(f["events"]) == 4 and len(f["cycles/c"]) == 4
        assert f["steps"][0]["outcome"] == b"passed"
        assert f["summary/channels/side_load/bins_1024"].shape == (9, 5)


def test_a_log_takes_its_name_only_once_its_header_is_on_disk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "named.h5"
    partial = tmp_path / ("named.h5" + PARTIAL_SUFFIX)
    seen_while_creating: list[tuple[bool, bool]] = []
    original = LogWriter._write_header

    def watched(self: LogWriter, *args: object) -> None:
        seen_while_creating.append((path.exists(), partial.exists()))
        original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(LogWriter, "_write_header", watched)
    writer = LogWriter(path, synthetic_info("named"), stand_groups())
    writer.close("completed")
    assert seen_while_creating == [(False, True)]
    assert path.exists() and not partial.exists()
    with h5py.File(path, "r") as f:
        assert f["status"][()] == b"completed"


def test_a_log_that_fails_while_being_created_leaves_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(self: LogWriter, *args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(LogWriter, "_write_header", broken)
    with pytest.raises(OSError, match="disk full"):
        LogWriter(tmp_path / "broken.h5", synthetic_info("b"), stand_groups())
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("hard_links", [True, False])
def test_a_log_never_replaces_a_file_of_its_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, hard_links: bool
) -> None:
    if not hard_links:

        def no_links(source: object, target: object) -> None:
            raise PermissionError(1, "Operation not permitted")

        monkeypatch.setattr("rig.record.writer.os.link", no_links)
    fresh = tmp_path / "fresh.h5"
    LogWriter(fresh, synthetic_info("fresh"), stand_groups()).close("completed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fresh.h5"]

    taken = tmp_path / "taken.h5"
    taken.write_bytes(b"an earlier run")
    with pytest.raises(FileExistsError):
        LogWriter(taken, synthetic_info("taken"), stand_groups())
    assert taken.read_bytes() == b"an earlier run"

    raced = tmp_path / "raced.h5"
    original = LogWriter._write_header

    def another_run_takes_the_name(self: LogWriter, *args: object) -> None:
        original(self, *args)  # type: ignore[arg-type]
        raced.write_bytes(b"the other run")

    monkeypatch.setattr(LogWriter, "_write_header", another_run_takes_the_name)
    with pytest.raises(FileExistsError):
        LogWriter(raced, synthetic_info("raced"), stand_groups())
    assert raced.read_bytes() == b"the other run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fresh.h5", "raced.h5", "taken.h5"]


def test_a_writer_that_cannot_redirect_its_file_still_closes_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No descriptor left (EMFILE) must not leave HDF5 holding the file for the exit."""
    writer = LogWriter(tmp_path / "stuck.h5", synthetic_info("stuck"), stand_groups())

    def no_descriptors(self: object) -> None:
        raise OSError(24, "Too many open files")

    monkeypatch.setattr("rig.record.writer._OpenDescriptor.point_at_null_device", no_descriptors)
    writer.abandon()
    assert not writer._file.id.valid


#: A writer that runs out of file size mid-run (`ulimit -f`), then closes and exits.
_OUT_OF_ROOM = """
import resource, signal, sys
import numpy as np
from rig.record import RunRecorder
from rig.record.synthetic import stand_groups, synthetic_info
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, resource.RLIM_INFINITY))
groups = stand_groups(5000.0)
recorder = RunRecorder(sys.argv[1], synthetic_info("full"), groups, min_room_bytes=0,
                       flush_interval_s=float(sys.argv[2]), reopen_interval_s=float(sys.argv[3]))
failed = False
try:
    for _ in range(400):
        for group in groups:
            shape = (500, len(group.channels))
            raw = np.zeros(shape, np.uint16) if group.has_raw else None
            recorder.append(group.name, np.zeros(shape, np.float32), raw)
except Exception:
    failed = True
try:
    recorder.close("aborted")
except Exception:
    failed = True
print("failed" if failed else "fitted")
"""


@pytest.mark.parametrize(
    ("flush_interval_s", "reopen_interval_s"),
    [(0.001, 300.0), (0.05, 300.0), (0.01, 0.02), (0.2, 0.02)],
    ids=["flush-each-ms", "flush-each-50-ms", "reopen-each-20-ms", "reopen-between-flushes"],
)
def test_a_writer_whose_writes_fail_lets_go_of_the_file_and_the_program_exits(
    tmp_path: Path, flush_interval_s: float, reopen_interval_s: float
) -> None:
    """HDF5 used to hang or crash at exit on a file it could not flush (disk full)."""
    finished = subprocess.run(
        [
            sys.executable,
            "-c",
            _OUT_OF_ROOM,
            str(tmp_path / "full.h5"),
            str(flush_interval_s),
            str(reopen_interval_s),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert finished.stdout.strip() == "failed"


def test_a_log_short_of_room_says_so_once_and_still_closes_whole(tmp_path: Path) -> None:
    path = tmp_path / "short.h5"
    groups = stand_groups(5000.0)
    recorder = RunRecorder(
        path, synthetic_info("short"), groups, flush_interval_s=0.01, min_room_bytes=1 << 62
    )
    said: list[str] = []
    deadline = time.monotonic() + 30
    while not said and time.monotonic() < deadline:
        try:
            recorder.append("control", np.zeros((10, len(groups[2].channels))))
        except LogShortOfRoomError as exc:
            said.append(str(exc))
        time.sleep(0.005)
    assert said and "of room left" in said[0]
    recorder.append("control", np.zeros((10, len(groups[2].channels))))  # said once only
    recorder.close("aborted")
    with h5py.File(path, "r") as log:
        assert log["status"][()].decode() == "aborted"
