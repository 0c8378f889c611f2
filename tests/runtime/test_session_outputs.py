"""A whole run whose outputs fail: the live view, the log, the results, the analysis.

None of them may keep the stand from its safe state, leave the log saying
"running", or end the command without its JSON report; an output folder
that cannot take a log, or a viewer that is not there, is refused before
anything is built.
"""

from __future__ import annotations

import json
import os
import pwd
import signal
import subprocess
import sys
from dataclasses import replace
from datetime import datetime, tzinfo
from functools import partial
from pathlib import Path
from typing import Any

import can
import h5py
import pyarrow.compute as pc
import pytest
from rerun.chunk import RrdReader

import rig.record.recorder
import rig.session
from experiments import load_tracking
from experiments.common import ExperimentDefinition
from rig import registry
from rig.backends import hardware
from rig.cli import main
from rig.cli.run_handlers import headline_lines
from rig.config import load_stand
from rig.errors import RigInputError
from rig.live.view import LiveView
from rig.planning import RunRequest
from rig.record import RunRecorder
from rig.record.writer import LogWriter
from rig.review import list_runs, show_log
from rig.session import RunResult, new_run_id, run

#: A 2.4 s load-tracking plan.
SHORT = (
    "cycles=2",
    "hold_time=0.1 s",
    "mean_force=5 kip",
    "amplitude=1 kip",
    "frequency=5 Hz",
)


def short_run(out_dir: Path, **request: object) -> RunResult:
    return run(
        RunRequest("load_tracking", overrides=SHORT, out_dir=str(out_dir), yes=True, **request)
    )  # type: ignore[arg-type]


def test_the_log_holds_every_event_of_the_run_and_review_lists_them_in_time_order(
    tmp_path: Path,
) -> None:
    """The pacer's scan-rate note comes before the log exists; a fault is scheduled at 0 s."""
    result = short_run(tmp_path, faults=("estop@100",))
    kinds = [event.kind for event in result.events]
    assert "acquisition" in kinds and "fault-scheduled" in kinds and "fault-not-fired" in kinds
    (scheduled,) = [event for event in result.events if event.kind == "fault-scheduled"]
    assert scheduled.t_s == 0.0 and "scheduled for 100 s" in scheduled.message
    (listed,) = list_runs(tmp_path)["runs"]
    assert listed["faults"] == ["estop@100"], "review list names the fault the run was given"
    with h5py.File(result.log, "r") as log:
        logged = [row["kind"].decode() for row in log["events"][()]]
        angle = json.loads(log["channels/screw_angle"].attrs["calibration"])
        torque = json.loads(log["channels/motor_torque"].attrs["calibration"])
        tick_t0_s = {
            log[path].attrs["t0_s"] for path in ("channels/screw_angle", "control/force_feedback")
        }
    assert sorted(logged) == sorted(kinds)
    assert angle == {"kind": "encoder", "counts_per_screw_rev": 2500 * 4 * 2.0}
    assert len(tick_t0_s) == 1, "the drive's cycle and the control row share their tick's stamp"
    assert torque == {"kind": "per_mille", "rated": pytest.approx(330.0)}
    shown = show_log(result.log)["events"]
    times = [event["t_s"] for event in shown]
    assert times == sorted(times) and max(times) <= result.sim_time_s
    # the live view shows every one of them too, those from before and after the loop
    texts = []
    for chunk in RrdReader(result.rrd).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "TextLog:text" in batch.schema.names:
            texts += pc.list_flatten(batch.column("TextLog:text")).to_pylist()
    missing = [
        event
        for event in result.events
        if f"[{event.kind}] {event.source}: {event.message}" not in texts
    ]
    assert missing == []


def test_a_run_name_left_by_a_log_being_created_is_not_taken_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class FrozenClock(datetime):
        @classmethod
        def now(cls, tz: tzinfo | None = None) -> FrozenClock:
            return cls(2026, 12, 12, 20, 0, 0, tzinfo=tz)

    monkeypatch.setattr(rig.session, "datetime", FrozenClock)
    first = new_run_id("friction", tmp_path)
    assert first == "20261212T200000Z-friction"
    (tmp_path / f"{first}.h5.partial").write_bytes(b"")
    assert new_run_id("friction", tmp_path) == f"{first}-2"


def test_a_live_view_that_fails_leaves_the_run_and_its_log_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(self: LiveView, block: object) -> None:
        raise RuntimeError("viewer went away")

    monkeypatch.setattr(LiveView, "_send_block", broken)
    result = short_run(tmp_path)
    assert result.status == "completed" and result.analysis_error is None
    (note,) = [event for event in result.events if event.kind == "live-view"]
    assert "viewer went away" in note.message
    with h5py.File(result.log, "r") as log:
        assert log["status"][()].decode() == "completed"
        kinds = [row["kind"].decode() for row in log["events"][()]]
        assert "live-view" in kinds


def test_a_log_that_fails_mid_run_ends_it_safe_and_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_fills(self: LogWriter, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    handed_over = {"blocks": 0}
    append = RunRecorder.append

    def append_then_wait_for_the_writer(self: RunRecorder, *args: object) -> None:
        handed_over["blocks"] += 1
        if handed_over["blocks"] == 20:  # mid-run, the writer's failure reaches the tick
            self.flush()
        append(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(LogWriter, "append_block", disk_fills)
    monkeypatch.setattr(RunRecorder, "append", append_then_wait_for_the_writer)
    result = short_run(tmp_path)
    assert result.status == "aborted"
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert "pump unloaded" in safe.message and "supply vented" in safe.message
    assert result.analysis_error is not None
    assert result.analysis_error.startswith("not analysed: the log is incomplete")
    assert "No space left on device" in result.analysis_error
    with h5py.File(result.log, "r") as log:  # the file opens, and does not claim an ending
        assert log["status"][()].decode() == "running"


def test_results_the_log_cannot_hold_are_replaced_by_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(ExperimentDefinition, "analyze", lambda *args: {"odd": {1, 2}})
    result = short_run(tmp_path)
    assert result.status == "completed"
    assert result.analysis_error is not None and "results not stored" in result.analysis_error
    assert result.results["analysis_error"] == result.analysis_error
    with h5py.File(result.log, "r") as log:
        assert "results not stored" in log["results_json"][()].decode()


def test_ctrl_c_during_the_analysis_ends_only_the_analysis(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(*args: object) -> dict[str, object]:
        raise KeyboardInterrupt

    monkeypatch.setattr(ExperimentDefinition, "analyze", interrupted)
    result = short_run(tmp_path)
    assert result.status == "completed"
    assert result.analysis_error == "interrupted (Ctrl-C)"
    with h5py.File(result.log, "r") as log:
        assert log["status"][()].decode() == "completed"


def test_a_sys_exit_in_the_analysis_is_an_analysis_error_not_a_clean_exit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def leaves(*args: object) -> dict[str, object]:
        raise SystemExit(0)

    monkeypatch.setattr(ExperimentDefinition, "analyze", leaves)
    result = short_run(tmp_path)
    assert result.status == "completed"
    assert result.analysis_error == "SystemExit: 0"
    assert result.exit_status() == 1


def test_ctrl_c_before_the_loop_starts_leaves_the_log_aborted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(rig.session, "_quiet_interpreter", interrupted)
    with pytest.raises(KeyboardInterrupt):
        short_run(tmp_path)
    (log_path,) = tmp_path.glob("*.h5")
    with h5py.File(log_path, "r") as log:
        assert log["status"][()].decode() == "aborted"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc")
def test_an_output_folder_that_takes_no_files_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RigInputError, match="--out /proc/self: cannot write logs there"):
        short_run(Path("/proc/self"))


def test_view_without_a_viewer_is_refused_before_anything_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("rig.viewer.viewer_executable", lambda: None)
    out = tmp_path / "runs"
    with pytest.raises(RigInputError, match="--view: the Rerun viewer is not installed"):
        short_run(out, view=True)
    assert not out.exists()


@pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="a Linux window needs X11 or Wayland"
)
def test_view_without_a_display_is_refused_before_anything_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("rig.viewer.viewer_executable", lambda: "/opt/rerun/bin/rerun")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "runs"
    with pytest.raises(RigInputError, match=r"--view: there is no display .*\(DISPLAY and WAYLAND"):
        short_run(out, view=True)
    assert not out.exists()


def test_devices_that_cannot_be_opened_are_refused_and_leave_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_port(*args: object, **kwargs: object) -> None:
        raise FileNotFoundError(2, "No such file or directory", "/dev/port")

    monkeypatch.setattr(rig.session, "build_stand", no_port)
    out = tmp_path / "runs"
    with pytest.raises(RigInputError, match="cannot open the stand's devices"):
        short_run(out)
    assert not out.exists()


@pytest.mark.parametrize(
    "failure",
    [
        OSError(97, "Address family not supported by protocol"),  # no SocketCAN at all
        can.CanInitializationError("no such device"),
    ],
    ids=["no-socketcan", "no-interface"],
)
def test_a_hardware_stand_that_cannot_be_opened_closes_what_it_opened(
    monkeypatch: pytest.MonkeyPatch, failure: Exception
) -> None:
    closed: list[str] = []

    class Port:
        """A port transport that only notes being closed (the cards' checks are skipped)."""

        def __init__(self, name: str) -> None:
            self.name = name

        def close(self) -> None:
            closed.append(self.name)

    ports = iter(["daq", "aio"])
    monkeypatch.setattr(hardware, "open_port_io", lambda kind, path: Port(next(ports)))
    monkeypatch.setattr(hardware.Das16Driver, "open", lambda self: None)
    monkeypatch.setattr(hardware.Dda06Driver, "open", lambda self: None)

    def no_interface(*args: object) -> None:
        raise failure

    monkeypatch.setattr(hardware, "open_can_bus", no_interface)
    stand = load_stand(Path(__file__).resolve().parents[2] / "configs" / "stand.toml")
    named = r"cannot open the stand's devices \(devices.drive: CAN bus socketcan can0: "
    with pytest.raises(RigInputError, match=named):
        hardware.build_hardware_stand(stand)
    assert closed == ["aio", "daq"]


@pytest.mark.parametrize(
    ("signum", "said"),
    [(signal.SIGTERM, "terminated (SIGTERM)"), (signal.SIGINT, "interrupted (Ctrl-C)")],
)
def test_a_signal_while_the_log_is_closed_lets_it_close_whole_and_skips_the_analysis(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signum: int, said: str
) -> None:
    close_outputs = rig.session._close_outputs

    def signalled_while_closing(*args: Any, **kwargs: Any) -> str | None:
        signal.raise_signal(signum)
        return close_outputs(*args, **kwargs)

    monkeypatch.setattr(rig.session, "_close_outputs", signalled_while_closing)
    result = short_run(tmp_path)
    assert result.status == "completed"
    assert result.analysis_error == f"not analysed: {said} as the log was being closed"
    assert result.exit_status() == 1
    with h5py.File(result.log, "r") as log:
        assert log["status"][()].decode() == "completed"
        kinds = {row["kind"].decode() for row in log["events"][()]}
    assert "safe" in kinds, "the run's last events reached the log"


def test_a_stand_that_cannot_be_built_is_refused_and_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def garbled_eds(*args: object, **kwargs: object) -> None:
        raise ValueError("could not convert string to float: 'ten'")

    monkeypatch.setattr(rig.session, "build_stand", garbled_eds)
    out = tmp_path / "new" / "runs"
    with pytest.raises(RigInputError, match=r"the sim stand cannot be built from it \(ValueError"):
        short_run(out)
    assert not (tmp_path / "new").exists(), "no folder the run made is left"


def test_a_run_that_cannot_be_set_up_is_refused_closes_the_stand_and_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    closed: list[bool] = []
    build_stand = rig.session.build_stand

    def noting_the_close(*args: Any, **kwargs: Any) -> Any:
        io = build_stand(*args, **kwargs)
        close = io.close

        def closing() -> None:
            closed.append(True)
            close()

        io.close = closing
        return io

    def wrong_dimension(*args: object, **kwargs: object) -> None:
        raise ValueError("Cannot convert from 'force_pound' to 'meter'")

    monkeypatch.setattr(rig.session, "build_stand", noting_the_close)
    monkeypatch.setattr(rig.session, "Runner", wrong_dimension)
    out = tmp_path / "runs"
    with pytest.raises(RigInputError, match=r"the run cannot be set up from it \(ValueError"):
        short_run(out)
    assert closed == [True]
    assert not out.exists()


def test_a_live_view_panel_naming_a_series_not_recorded_is_warned_about_and_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    misspelt = replace(load_tracking.EXPERIMENT, view=(("Typo", ("channels/thrust_rodd",)),))
    monkeypatch.setattr(registry, "find", lambda name: misspelt)
    warned: list[str] = []
    request = RunRequest("load_tracking", overrides=SHORT, out_dir=str(tmp_path), yes=True)
    result = run(request, warn=lambda warning: warned.append(warning.message))
    said = "the panel 'Typo' shows channels/thrust_rodd, which this run does not record"
    assert any(said in message for message in warned)
    assert any(said in event.message for event in result.events if event.kind == "preview")


def test_a_log_short_of_room_ends_the_run_under_control_and_closes_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk filling: the run ends while its log still fits (see the runner's test too)."""
    monkeypatch.setattr(rig.record.recorder, "room_bytes", lambda folder, log=None: 50 << 20)
    monkeypatch.setattr(rig.session, "RunRecorder", partial(RunRecorder, flush_interval_s=0.05))
    result = short_run(tmp_path)
    assert result.status == "aborted" and result.exit_status() == 1
    assert result.extra["cause"].startswith("the log cannot go on: the log has 52 MB of room")
    shown = show_log(result.log)
    assert shown["status"] == "aborted"
    assert any(event["kind"] == "safe" for event in shown["events"]), "the ending reached the log"


def test_a_run_is_refused_where_a_log_has_no_room(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rig.session, "room_bytes", lambda folder: 3 << 20)
    out = tmp_path / "runs"
    with pytest.raises(RigInputError, match=r"--out .*: 3 MB of room for the log .*least 134 MB"):
        short_run(out)
    assert not out.exists()


def test_the_operator_named_on_the_command_line_is_the_log_s(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("USER", "rigbox")
    arguments = ["run", "load_tracking", "--yes", "--json", "--out", str(tmp_path)]
    overrides = [part for value in SHORT for part in ("--set", value)]
    assert main([*arguments, *overrides, "--operator", "J. Smith"]) == 0
    log = json.loads(capsys.readouterr().out)["log"]
    with h5py.File(log, "r") as handle:
        assert handle.attrs["operator"] == "J. Smith"
    assert main([*arguments, *overrides, "--operator", "two\nlines"]) == 2
    assert "expected a name on one line" in capsys.readouterr().err


def test_the_article_and_the_note_go_into_the_log_and_its_review(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Weeks later, the log says which article was on the stand and what the operator noted."""
    arguments = ["run", "load_tracking", "--yes", "--json", "--out", str(tmp_path)]
    arguments += [part for value in SHORT for part in ("--set", value)]
    article, note = "RS-0042 [/] lot 7", "new grease; nut preload set to 40 lbf"
    assert main([*arguments, "--article", article, "--note", note]) == 0
    log = json.loads(capsys.readouterr().out)["log"]
    with h5py.File(log, "r") as handle:
        assert (handle.attrs["article_id"], handle.attrs["note"]) == (article, note)
    assert main(["review", "show", log]) == 0
    shown = capsys.readouterr().out
    assert f"article {article}" in shown and f"note: {note}" in shown
    assert main(["review", "list", str(tmp_path), "--json"]) == 0
    [listed] = json.loads(capsys.readouterr().out)["runs"]
    assert listed["article_id"] == article
    assert main(["review", "list", str(tmp_path)]) == 0  # brackets are text, not markup
    assert "RS-0042 [/] lot 7" in capsys.readouterr().out
    refused = tmp_path / "refused"
    assert main([*arguments[:-1], str(refused), "--article", "a\tb"]) == 2
    assert "expected the article's identity on one line" in capsys.readouterr().err
    assert not refused.exists()


def test_without_operator_the_log_names_the_login_even_with_no_user_variable(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Under cron or a service $USER is unset; the account that ran the test still is not."""
    for variable in ("LOGNAME", "USER", "LNAME", "USERNAME"):
        monkeypatch.delenv(variable, raising=False)
    arguments = ["run", "load_tracking", "--yes", "--json", "--out", str(tmp_path)]
    overrides = [part for value in SHORT for part in ("--set", value)]
    assert main([*arguments, *overrides]) == 0
    log = json.loads(capsys.readouterr().out)["log"]
    with h5py.File(log, "r") as handle:
        assert handle.attrs["operator"] == pwd.getpwuid(os.getuid()).pw_name
        assert handle.attrs["seed"] == 0  # a simulated run's noise seed, 0 unless --seed


def test_a_live_view_that_cannot_start_leaves_the_run_to_go_on_and_says_so_in_the_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The view is not essential: as one that fails during the run, it is only noted."""

    def cannot_start(*args: object, **kwargs: object) -> LiveView:
        raise RuntimeError("the Rerun recording stream could not be created")

    monkeypatch.setattr(rig.session, "LiveView", cannot_start)
    result = short_run(tmp_path)
    assert result.status == "completed" and result.exit_status() == 0
    with h5py.File(result.log, "r") as log:
        messages = [m.decode() for m in log["events"]["message"]]
    assert any(
        m.startswith("the live view could not start (RuntimeError: the Rerun") for m in messages
    )
    assert any(event.kind == "live-view" for event in result.events)


def test_a_drive_gone_silent_is_reported_in_the_program_s_words_only(tmp_path: Path) -> None:
    """The CANopen library's own log line for the SDO it gave up on does not reach stderr.

    In a process of its own: the test runner's log capture would hide the line.
    """
    arguments = [
        "run",
        "load_tracking",
        "--yes",
        "--out",
        str(tmp_path),
        "--fault",
        "can-silence@1",
    ]
    for override in SHORT:
        arguments += ["--set", override]
    finished = subprocess.run(
        [sys.executable, "-m", "rig", *arguments],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert finished.returncode == 1, finished.stderr
    assert "not confirmed: drive disabled" in finished.stdout
    assert "Transfer aborted" not in finished.stdout + finished.stderr


def test_a_warning_piped_to_a_file_stays_on_one_line(tmp_path: Path) -> None:
    """A log kept with `2> run.log` is read with grep: no message is cut at 80 columns."""
    arguments = ["run", "transient", "--yes", "--out", str(tmp_path), "--set", "levels=10 kip"]
    finished = subprocess.run(
        [sys.executable, "-m", "rig", *arguments, "--set", "include_shock=no"],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parents[2],
    )
    warned = [line for line in finished.stderr.splitlines() if "following it needs" in line]
    assert warned, finished.stderr
    assert all(line.endswith("expect the force to fall short of its command") for line in warned)


def test_rig_run_prints_the_experiment_s_key_results_under_its_verdict(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arguments = ["run", "load_tracking", "--yes", "--out", str(tmp_path)]
    for override in SHORT:
        arguments += ["--set", override]
    assert main(arguments) == 0
    lines = capsys.readouterr().out.splitlines()
    verdict = next(i for i, line in enumerate(lines) if line.startswith("  verdict:"))
    labels = [line.strip().split(":")[0] for line in lines[verdict + 1 :]]
    assert labels == ["peak error", "valley error", "phase lag", "amplitude ratio", "tracking rms"]
    assert lines[verdict + 3].strip().endswith(" deg")


def test_key_results_read_as_an_engineer_writes_them() -> None:
    """Thousands whole and marked, fractions shown as the headline's unit asks, no e-notation."""
    results = {
        "axial_load_lbf": 28707.3,
        "side_load_percent_of_axial": 3.4829,
        "wear_trend": {"nut_torque": {"growth": 0.0020163}},
        "cycles_completed": 5,
    }
    result = RunResult("run", "transverse", "completed", "run.h5", "run.rrd", 1.0, 1.0, [], results)
    shown = headline_lines(result)
    assert shown == [
        "cycles analysed: 5",
        "axial load: 28,707 lbf",
        "side load: 3.483 % of axial",
        "nut torque growth over the run: 0.2016 %",
    ]
