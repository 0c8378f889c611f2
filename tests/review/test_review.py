"""Review reads logs read-only, summarises them from the pyramid, and refuses what is not a log."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from rig.cli import main
from rig.record import ChannelSpec, ClockedGroup, LogWriter, RunRecorder, append_results
from rig.record.synthetic import synthetic_info, write_synthetic_run
from rig.review import export_csv, open_log, range_stats
from rig.review.plot import PLOT_POINTS
from rig.review.stats import envelope


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("runs")
    write_synthetic_run(directory / "good.h5", 4.0, status="completed", run_id="good")
    write_synthetic_run(directory / "trip.h5", 2.0, status="tripped", run_id="trip")
    return directory


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = main(argv)
    return status, capsys.readouterr().out


def test_list_json_has_the_contract_keys(runs_dir: Path, capsys: pytest.CaptureFixture) -> None:
    (runs_dir / "not-a-log.h5").write_bytes(b"hello")
    status, out = _run_cli(["review", "list", str(runs_dir), "--json"], capsys)
    assert status == 0
    runs = {run["run_id"]: run for run in json.loads(out)["runs"]}
    for key in ("run_id", "path", "experiment", "status", "started_utc", "duration_s"):
        assert key in runs["good"]
    assert runs["good"]["status"] == "completed" and runs["good"]["duration_s"] == 4.0
    assert runs["trip"]["status"] == "tripped" and runs["trip"]["trips"] == 1
    assert runs["not-a-log"]["status"] == "unreadable"
    (runs_dir / "not-a-log.h5").unlink()


def test_show_json_has_the_contract_keys_and_true_statistics(
    runs_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    log = runs_dir / "good.h5"
    before = _digest(log)
    status, out = _run_cli(["review", "show", str(log), "--json"], capsys)
    assert status == 0
    shown = json.loads(out)
    for key in ("run_id", "experiment", "status", "steps", "events", "channels", "results"):
        assert key in shown
    thrust = shown["channels"]["thrust_rod"]
    with h5py.File(log, "r") as f:
        samples = f["channels/thrust_rod"][()].astype(np.float64)
    assert thrust["samples"] == len(samples) == 20000
    assert thrust["min"] == samples.min() and thrust["max"] == samples.max()
    assert thrust["mean"] == pytest.approx(samples.mean())
    assert thrust["rms"] == pytest.approx(np.sqrt(np.mean(samples**2)))
    step_1 = thrust["per_step"][1]
    in_step = samples[int(1.33 * 5000) : int(2.66 * 5000)]
    assert step_1["samples"] == len(in_step)
    assert step_1["mean"] == pytest.approx(in_step.mean())
    assert shown["results"]["fit"] == {"coulomb": 4.0}
    assert "setpoint" in shown["control"]
    assert _digest(log) == before


def test_range_statistics_agree_with_the_samples_for_any_range(runs_dir: Path) -> None:
    with open_log(runs_dir / "good.h5") as log:
        info = log.series["channels/side_load"]
        samples = info.dataset[()].astype(np.float64)
        rng = np.random.default_rng(3)
        for _ in range(25):
            start, stop = sorted(rng.integers(0, info.n_samples, 2))
            stats = range_stats(log, info, int(start), int(stop) + 1).as_dict()
            chunk = samples[start : stop + 1]
            assert stats["samples"] == len(chunk)
            assert stats["min"] == chunk.min() and stats["max"] == chunk.max()
            assert stats["mean"] == pytest.approx(chunk.mean())


def test_plot_writes_a_png(runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "plot.png"
    argv = ["review", "plot", str(runs_dir / "trip.h5"), "--channels", "thrust_rod,side_load"]
    argv += ["--from", "0.5", "--to", "1.5 s", "-o", str(out), "--json"]
    status, stdout = _run_cli(argv, capsys)
    assert status == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    drawn = json.loads(stdout)
    assert [panel["title"] for panel in drawn["panels"]] == ["[lbf]"], "what was chosen, only"
    assert drawn["from_s"] == 0.5 and drawn["to_s"] == 1.5
    argv = ["review", "plot", str(runs_dir / "trip.h5"), "-o", str(out), "--json"]
    status, stdout = _run_cli(argv, capsys)
    assert json.loads(stdout)["panels"][0]["title"] == "Command vs feedback"


def test_a_plot_of_chosen_series_pairs_a_command_with_its_feedback_and_draws_each_once(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    chosen = "thrust_rod,setpoint,feedback,thrust_rod"
    argv = ["review", "plot", str(runs_dir / "trip.h5"), "--channels", chosen]
    status, stdout = _run_cli([*argv, "-o", str(tmp_path / "p.png"), "--json"], capsys)
    assert status == 0
    panels = [(panel["title"], panel["series"]) for panel in json.loads(stdout)["panels"]]
    assert panels == [
        ("Command vs feedback", ["control/setpoint", "control/feedback"]),
        ("[lbf]", ["channels/thrust_rod"]),
    ]


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures `review plot` saves, kept for a look at what they draw."""
    from matplotlib.figure import Figure  # noqa: PLC0415 (review loads it only to plot)

    figures: list[Any] = []
    savefig = Figure.savefig

    def keep(figure: Figure, *args: Any, **kwargs: Any) -> None:
        figures.append(figure)
        savefig(figure, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figures


def test_a_plotted_envelope_is_its_band_with_no_midline_to_misread(
    runs_dir: Path, tmp_path: Path, drawn: list[Any]
) -> None:
    """A midline of min/max columns beats against the cycles into steps that are not there."""
    from rig.review import plot_log  # noqa: PLC0415

    plot_log(runs_dir / "good.h5", tmp_path / "band.png", ["thrust_rod"])
    (figure,) = drawn
    traces = [np.asarray(line.get_ydata()) for line in figure.axes[0].get_lines()]
    lines = [trace for trace in traces if trace.size > 2]  # not the steps' vertical marks
    with open_log(runs_dir / "good.h5") as log:
        info = log.resolve(["thrust_rod"])[0]
        _, low, high = envelope(log, info, 0, info.n_samples, PLOT_POINTS)
    assert len(lines) == 2 and not np.array_equal(low, high), "a band, drawn by its edges"
    assert {tuple(np.asarray(line).tolist()) for line in lines} == {
        tuple(high.tolist()),
        tuple(low.tolist()),
    }


def test_the_run_title_keeps_its_place_above_the_first_panel_however_many_panels(
    runs_dir: Path, tmp_path: Path, drawn: list[Any]
) -> None:
    from rig.review import plot_log  # noqa: PLC0415

    plot_log(runs_dir / "good.h5", tmp_path / "one.png", ["thrust_rod"])
    plot_log(runs_dir / "good.h5", tmp_path / "all.png")
    assert len(drawn[1].axes) > len(drawn[0].axes)
    for figure in drawn:
        height_in = figure.get_figheight()
        assert (1 - figure._suptitle.get_position()[1]) * height_in == pytest.approx(0.2)


def test_a_series_whose_name_two_groups_share_is_labelled_by_its_path(
    runs_dir: Path, tmp_path: Path, drawn: list[Any]
) -> None:
    from rig.review import plot_log  # noqa: PLC0415

    plot_log(runs_dir / "good.h5", tmp_path / "two.png", ["control/motor_current", "thrust_rod"])
    labels = [text.get_text() for ax in drawn[0].axes for text in ax.get_legend().get_texts()]
    assert "control/motor_current [A]" in labels and "thrust_rod [lbf]" in labels


def test_a_recorded_panel_that_mixes_units_is_plotted_one_unit_per_axis(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The recorded "Torque" panel holds in*lbf and N*m: each gets its own axis."""
    out = str(tmp_path / "plot.png")
    assert main(["review", "plot", str(runs_dir / "good.h5"), "-o", out, "--json"]) == 0
    titles = {
        panel["title"]: panel["series"] for panel in json.loads(capsys.readouterr().out)["panels"]
    }
    assert titles["Torque [in*lbf]"] == ["channels/shaft_torque"]
    assert titles["Torque [N*m]"] == ["channels/motor_torque"]
    assert "Torque" not in titles


def test_export_writes_units_in_the_header(runs_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    export_csv(runs_dir / "good.h5", out, ["thrust_rod", "control/setpoint"], 1.0, 1.1)
    with open(out, newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["t_s", "channels/thrust_rod [lbf]", "control/setpoint [lbf]"]
    assert len(rows) == 1 + 500
    assert float(rows[1][0]) == pytest.approx(1.0)
    with h5py.File(runs_dir / "good.h5", "r") as f:
        assert float(rows[1][1]) == f["channels/thrust_rod"][5000]
        assert float(rows[1][2]) == pytest.approx(f["control/setpoint"][1000])


def test_export_gives_the_raw_codes_by_their_path_only(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`raw/<name>` exports the ADC codes; the bare name still means the calibrated series."""
    out = tmp_path / "raw.csv"
    export_csv(runs_dir / "good.h5", out, ["raw/thrust_rod", "thrust_rod"], 1.0, 1.01)
    with open(out, newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["t_s", "raw/thrust_rod [code]", "channels/thrust_rod [lbf]"]
    with h5py.File(runs_dir / "good.h5", "r") as f:
        codes = f["raw/thrust_rod"][5000:5050]
        calibrated = f["channels/thrust_rod"][5000:5050]
    assert [int(row[1]) for row in rows[1:]] == codes.tolist()
    assert [np.float32(row[2]) for row in rows[1:]] == calibrated.tolist()
    log, none = str(runs_dir / "good.h5"), str(tmp_path / "none.csv")
    status = main(["review", "export", log, "--format", "csv", "--channels", "raw/x", "-o", none])
    assert status == 2
    assert "raw/<name> for the raw codes" in capsys.readouterr().err
    assert not (tmp_path / "none.csv").exists()


def test_damaged_raw_codes_stop_only_what_asks_for_them(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "raw-damaged.h5"
    shutil.copy(runs_dir / "good.h5", log)
    with h5py.File(log, "r+") as f:
        del f["raw/thrust_rod"].attrs["rate_hz"]
    assert main(["review", "show", str(log)]) == 0
    capsys.readouterr()
    out = str(tmp_path / "x.csv")
    assert (
        main(
            ["review", "export", str(log), "--format", "csv", "--channels", "thrust_rod", "-o", out]
        )
        == 0
    )
    capsys.readouterr()
    argv = ["review", "export", str(log), "--format", "csv", "--channels", "raw/thrust_rod"]
    assert main([*argv, "-o", out]) == 2
    assert "/raw/thrust_rod has no rate_hz attribute" in capsys.readouterr().err


def test_export_reads_back_as_the_stored_values_exactly(tmp_path: Path) -> None:
    """float32 and float64 series round-trip through the CSV text; times stay distinct."""
    rate_hz = 25_000.0
    group = ClockedGroup(
        "fast",
        "control",
        rate_hz,
        [ChannelSpec("single", "lbf"), ChannelSpec("double", "lbf", dtype="float64")],
    )
    log = tmp_path / "exact.h5"
    n = 1000
    values = np.random.default_rng(7).normal(size=(n, 2)) * 1e4 / 3
    start = 10 * 3600 * int(rate_hz)  # ten hours in: the time column must still resolve 40 us
    writer = LogWriter(log, synthetic_info("exact"), [replace(group, t0_s=start / rate_hz)])
    writer.append_block("fast", values)
    writer.close("completed")
    out = tmp_path / "exact.csv"
    export_csv(log, out, ["single", "double"])
    with open(out, newline="") as stream:
        rows = list(csv.reader(stream))[1:]
    stored_single = values[:, 0].astype(np.float32)
    assert [np.float32(row[1]) for row in rows] == stored_single.tolist()
    assert [float(row[2]) for row in rows] == values[:, 1].tolist()
    times = [float(row[0]) for row in rows]
    assert len(set(times)) == n
    assert times[1] - times[0] == pytest.approx(1 / rate_hz, abs=1e-9)


def test_a_plot_window_with_none_of_the_drawn_samples_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The control clock starts half a millisecond in; a window before it draws nothing."""
    analog = ClockedGroup("analog", "channels", 2000.0, [ChannelSpec("thrust_rod", "lbf")])
    control = ClockedGroup(
        "control", "control", 1000.0, [ChannelSpec("force_feedback", "lbf")], t0_s=0.0005
    )
    log = tmp_path / "clocks.h5"
    writer = LogWriter(log, synthetic_info("clocks"), [analog, control])
    writer.append_block("analog", np.zeros((2000, 1)))
    writer.append_block("control", np.zeros((1000, 1)))
    writer.close("completed")
    argv = ["review", "plot", str(log), "--channels", "control/force_feedback"]
    argv += ["--from", "0", "--to", "0.0004", "-o", str(tmp_path / "x.png"), "--json"]
    status, out = _run_cli(argv, capsys)
    assert status == 2
    assert "no samples in that window (the samples run from 0.0005 s" in json.loads(out)["error"]
    assert not (tmp_path / "x.png").exists()


def test_a_window_from_the_last_sample_exports_that_sample(runs_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "last.csv"
    exported = export_csv(runs_dir / "good.h5", out, ["thrust_rod"], 3.9998, None)
    assert exported["rows"] == 1
    with open(out, newline="") as stream:
        rows = list(csv.reader(stream))
    assert float(rows[1][0]) == pytest.approx(3.9998)


@pytest.mark.parametrize(
    ("argv_tail", "message"),
    [
        (["show", "{missing}"], "no such log file"),
        (["show", "{text}"], "not an HDF5 file"),
        (["show", "{foreign}"], "not a rig log"),
        (["show", "{truncated}"], "truncated or corrupt"),
        (["show", "{stub}"], "truncated or corrupt"),  # cut inside the superblock
        (["export", "{stub}", "--format", "csv", "-o", "{tmp}/x.csv"], "truncated or corrupt"),
        (["list", "{missing}"], "no such directory"),
        (["plot", "{good}", "--channels", "nope", "-o", "{tmp}/x.png"], "no channel 'nope'"),
        (["plot", "{good}", "--from", "2", "--to", "1", "-o", "{tmp}/x.png"], "empty time window"),
        (["export", "{good}", "--format", "csv", "--from", "ten", "-o", "{tmp}/x.csv"], "--from"),
        (["export", "{good}", "--format", "csv", "-o", "{good}"], "never writes HDF5"),
        (["replay", "{good}"], "-o OUT.rrd or --view"),
        (
            ["export", "{good}", "--format", "csv", "--from", "100", "-o", "{tmp}/x.csv"],
            "no samples in that window",
        ),
        (["plot", "{good}", "--from", "nan", "-o", "{tmp}/x.png"], "0 s or more"),
        (
            ["export", "{good}", "--format", "csv", "--from", "3.99985", "-o", "{tmp}/x.csv"],
            "no samples in that window (the samples run from 0 s to 3.9998 s)",
        ),
        (["plot", "{good}", "--from", "3.99985", "-o", "{tmp}/x.png"], "no samples in that"),
        (["plot", "{good}", "-o", "{tmp}/x.csv"], "a plot is written as one of"),
        (["export", "{good}", "--format", "csv", "-o", "{tmp}"], "is a folder"),
        (["export", "{good}", "--format", "csv", "-o", ""], "expected a file name"),
        (["export", "{good}", "--format", "csv", "-o", "/dev/null"], "not a regular file"),
        (["plot", "{good}", "--channels", "motor_current", "-o", "{tmp}/x.png"], "ambiguous"),
        (["export", "{good}", "--format", "csv", "-o", "{tmp}/x.png"], "writes a .csv file"),
        (["replay", "{good}", "-o", "{tmp}/x.txt"], "writes a .rrd file"),
        (["list", "{good}"], "is a file; expected a folder"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(
    runs_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    argv_tail: list[str],
    message: str,
) -> None:
    (tmp_path / "text.h5").write_text("not hdf5")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = 1
    data = (runs_dir / "good.h5").read_bytes()
    (tmp_path / "truncated.h5").write_bytes(data[: len(data) // 3])
    (tmp_path / "stub.h5").write_bytes(data[:12])  # the signature and little else
    names = {
        "missing": str(tmp_path / "missing.h5"),
        "text": str(tmp_path / "text.h5"),
        "foreign": str(tmp_path / "foreign.h5"),
        "truncated": str(tmp_path / "truncated.h5"),
        "stub": str(tmp_path / "stub.h5"),
        "good": str(runs_dir / "good.h5"),
        "tmp": str(tmp_path),
    }
    names["missing"] = str(tmp_path / "missing-dir") if argv_tail[0] == "list" else names["missing"]
    argv = ["review", *(part.format(**names) for part in argv_tail), "--json"]
    status, out = _run_cli(argv, capsys)
    assert status == 2
    assert message in json.loads(out)["error"]


def _limit_file_size() -> None:
    """In the child: files may grow to 20 KiB, then writes fail with EFBIG (File too large)."""
    import resource  # noqa: PLC0415 (POSIX only, imported in the child)

    resource.setrlimit(resource.RLIMIT_FSIZE, (20 << 10, resource.RLIM_INFINITY))


@pytest.mark.skipif(sys.platform == "win32", reason="a file-size limit is POSIX")
@pytest.mark.parametrize(
    ("command", "name"),
    [
        (["export", "--format", "csv"], "out.csv"),
        (["plot"], "out.png"),
        (["replay"], "out.rrd"),
    ],
)
def test_an_output_that_cannot_be_written_is_named_and_the_earlier_file_kept(
    runs_dir: Path, tmp_path: Path, command: list[str], name: str
) -> None:
    """A full disk is the output's fault, not the log's; what the name held before survives."""
    out = tmp_path / name
    out.write_bytes(b"the earlier output")
    argv = [sys.executable, "-m", "rig", "review", command[0], str(runs_dir / "good.h5")]
    finished = subprocess.run(
        [*argv, *command[1:], "-o", str(out)],
        capture_output=True,
        text=True,
        preexec_fn=_limit_file_size,
        check=False,
    )
    assert finished.returncode == 2, finished.stderr
    last_line = finished.stderr.strip().splitlines()[-1]
    assert last_line.startswith(f"rig: error: -o {out}: ")
    assert "File too large" in last_line or "did not complete" in last_line
    assert "cannot read the log" not in finished.stderr
    assert out.read_bytes() == b"the earlier output"
    assert [path.name for path in tmp_path.iterdir()] == [name], "no partial file left"


@pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="a Linux window needs X11 or Wayland"
)
def test_replay_to_a_viewer_without_a_display_is_refused(
    runs_dir: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("rig.viewer.viewer_executable", lambda: "/opt/rerun/bin/rerun")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    status, out = _run_cli(
        ["review", "replay", str(runs_dir / "good.h5"), "--view", "--json"], capsys
    )
    assert status == 2
    error = json.loads(out)["error"]
    assert "there is no display" in error and "use -o OUT.rrd" in error


def test_a_log_cut_inside_its_superblock_is_one_unreadable_file_not_a_crash(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """12 bytes: HDF5's signature and no header; every reader refuses it, `list` goes on."""
    shutil.copy(runs_dir / "good.h5", tmp_path / "good.h5")
    stub = tmp_path / "stub.h5"
    stub.write_bytes((runs_dir / "good.h5").read_bytes()[:12])
    status, out = _run_cli(["review", "list", str(tmp_path), "--json"], capsys)
    assert status == 0
    statuses = {Path(run["path"]).name: run["status"] for run in json.loads(out)["runs"]}
    assert statuses == {"good.h5": "completed", "stub.h5": "unreadable"}
    status, out = _run_cli(["health", "estimate", str(stub), "--json"], capsys)
    assert status == 2
    assert "cannot decode its header" in json.loads(out)["error"]


@pytest.mark.parametrize("damaged", ["channels/thrust_rod", "events"])
def test_a_log_with_a_damaged_object_header_is_refused_and_listed_as_unreadable(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, damaged: str
) -> None:
    log = tmp_path / "damaged.h5"
    shutil.copy(runs_dir / "good.h5", log)
    with h5py.File(log, "r") as f:
        header_address = h5py.h5o.get_info(f.id, damaged.encode()).addr
    with open(log, "r+b") as stream:
        stream.seek(header_address)
        stream.write(bytes(64))
    for argv_tail in (
        ["show", str(log)],
        ["plot", str(log), "-o", str(tmp_path / "x.png")],
        ["replay", str(log), "-o", str(tmp_path / "x.rrd")],
    ):
        status, out = _run_cli(["review", *argv_tail, "--json"], capsys)
        assert status == 2, argv_tail
        assert "cannot read the log" in json.loads(out)["error"]
    shutil.copy(runs_dir / "good.h5", tmp_path / "good.h5")
    status, out = _run_cli(["review", "list", str(tmp_path), "--json"], capsys)
    assert status == 0
    statuses = {Path(run["path"]).name: run["status"] for run in json.loads(out)["runs"]}
    assert statuses == {"damaged.h5": "unreadable", "good.h5": "completed"}
    shutil.copy(runs_dir / "good.h5", tmp_path / "copy.h5")
    assert main(["review", "list", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert f"unreadable: {log}: cannot read the log" in printed  # the reason, not only the word
    assert "(copy.h5)" in printed  # a copy is told from the run it holds by its file name
    assert sorted(path.name for path in tmp_path.iterdir()) == ["copy.h5", "damaged.h5", "good.h5"]


def _status_123(f: h5py.File) -> None:
    del f["status"]
    f["status"] = 123


def _events_plain(f: h5py.File) -> None:
    del f["events"]
    f["events"] = np.zeros(3)


def _no_clock(f: h5py.File) -> None:
    del f["channels/thrust_rod"].attrs["rate_hz"]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_status_123, "/status reads 123, expected one of running, completed"),
        (_events_plain, "/events is not the table a rig log holds (no t_s, severity"),
        (_no_clock, "/channels/thrust_rod has no rate_hz attribute"),
    ],
    ids=["status", "events", "clock"],
)
def test_a_log_with_a_damaged_structure_is_refused(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, damage: Any, message: str
) -> None:
    log = tmp_path / "damaged.h5"
    shutil.copy(runs_dir / "good.h5", log)
    with h5py.File(log, "r+") as f:
        damage(f)
    for command in ("show", "plot"):
        argv = ["review", command, str(log), "--json"]
        if command == "plot":
            argv[3:3] = ["-o", str(tmp_path / "x.png")]
        status, out = _run_cli(argv, capsys)
        assert status == 2
        error = json.loads(out)["error"]
        assert message in error and "damaged" in error
    assert sorted(path.name for path in tmp_path.iterdir()) == ["damaged.h5"]


def test_a_log_still_being_written_shows_as_incomplete(tmp_path: Path) -> None:
    """Review in another process while the writer still has the file open."""
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("setpoint", "lbf")])
    recorder = RunRecorder(tmp_path / "open.h5", synthetic_info("open"), [group])
    recorder.step_started(0, "hold", "hold", 0.0)
    recorder.append("control", np.ones(2500, dtype=np.float32))
    recorder.flush()
    try:
        for action in ("show", "list"):
            target = tmp_path / "open.h5" if action == "show" else tmp_path
            done = subprocess.run(
                [sys.executable, "-m", "rig", "review", action, str(target), "--json"],
                capture_output=True,
                text=True,
                check=False,
            )
            assert done.returncode == 0, done.stderr
            shown = json.loads(done.stdout)
            if action == "show":
                assert shown["status"] == "incomplete"
                assert shown["steps"][0]["t_end_s"] is None
            else:
                assert shown["runs"][0]["status"] == "incomplete"
    finally:
        recorder.close("completed")


def test_the_human_readable_tables_are_the_commands_output(
    runs_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    """On stdout, so `rig review show LOG > report.txt` and `| grep` work."""
    assert main(["review", "show", str(runs_dir / "trip.h5")]) == 0
    shown = capsys.readouterr()
    assert shown.err == ""
    assert "step 1 step_1 (passed)" in shown.out and "tripped" in shown.out
    results = shown.out[shown.out.index("results:") + len("results:") :]
    assert json.loads(results)["fit"] == {"coulomb": 4.0}
    assert main(["review", "list", str(runs_dir)]) == 0
    listed = capsys.readouterr()
    assert listed.err == "" and "tripped" in listed.out


def test_output_into_a_pipe_is_neither_wrapped_nor_cut(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    log = tmp_path / "a-run-id-longer-than-any-terminal-column-would-show-whole.h5"
    shutil.copy(runs_dir / "good.h5", log)
    note = "a long analysis note " * 12
    append_results(log, {"note": note})
    assert main(["review", "show", str(log)]) == 0
    shown = capsys.readouterr().out
    assert json.loads(shown[shown.index("results:") + len("results:") :]) == {"note": note}
    assert main(["review", "list", str(tmp_path)]) == 0
    assert "completed" in capsys.readouterr().out


def test_an_80_column_terminal_shows_each_run_id_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The id is what `review show` is given; the columns it repeats give way instead."""
    from rich.console import Console  # noqa: PLC0415 (only this test renders to a terminal)

    from rig.cli import review_cmd  # noqa: PLC0415

    run_id = "20261212T213651Z-synthetic"
    write_synthetic_run(tmp_path / f"{run_id}.h5", 0.5, run_id=run_id)
    terminal = Console(file=io.StringIO(), width=80)
    monkeypatch.setattr(review_cmd, "output", terminal)
    assert main(["review", "list", str(tmp_path)]) == 0
    shown = terminal.file.getvalue()
    assert run_id in shown and "completed" in shown
    assert "┃ experiment" not in shown and "start (UTC) and its experiment" in shown
    wide = Console(file=io.StringIO(), width=200)
    monkeypatch.setattr(review_cmd, "output", wide)
    assert main(["review", "list", str(tmp_path)]) == 0
    assert "┃ experiment" in wide.file.getvalue()


def test_a_run_whose_analysis_failed_is_listed_as_such(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    failed = tmp_path / "failed.h5"
    shutil.copy(runs_dir / "good.h5", failed)
    append_results(failed, {"analysis_error": "ZeroDivisionError: no cycles"})
    status, out = _run_cli(["review", "list", str(tmp_path), "--json"], capsys)
    assert status == 0
    [listed] = json.loads(out)["runs"]
    assert listed["status"] == "completed"
    assert listed["analysis_error"] == "ZeroDivisionError: no cycles"
    assert main(["review", "list", str(tmp_path)]) == 0
    assert "completed, analysis failed" in capsys.readouterr().out


def test_nan_samples_are_counted_and_left_out_of_the_statistics(tmp_path: Path) -> None:
    """The runtime writes NaN for the command of the loop that is not closed."""
    path = tmp_path / "nan.h5"
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("force_command", "lbf")])
    values = np.arange(200_000, dtype=np.float32)
    values[:70_000] = np.nan
    values[150_000:150_500] = np.nan
    with RunRecorder(path, synthetic_info("nan"), [group]) as recorder:
        recorder.step_started(0, "idle", "hold", 0.0)
        recorder.step_finished(0, 60.0, "passed")
        recorder.append("control", values)
    numbers = values[~np.isnan(values)].astype(np.float64)
    with open_log(path) as log:
        info = log.series["control/force_command"]
        whole = range_stats(log, info, 0, info.n_samples).as_dict()
        idle = range_stats(log, info, 0, 60_000).as_dict()
    assert whole["samples"] == 200_000 and whole["nan_samples"] == 70_500
    assert whole["min"] == numbers.min() and whole["max"] == numbers.max()
    assert whole["mean"] == pytest.approx(numbers.mean())
    assert whole["rms"] == pytest.approx(np.sqrt(np.mean(numbers**2)))
    assert idle == {
        "samples": 60_000,
        "nan_samples": 60_000,
        "min": None,
        "max": None,
        "mean": None,
        "rms": None,
    }


def _shunted_run(path: Path) -> np.ndarray:
    """A log whose pre-flight shunt check reads 74 kip before a plan that never passes 3 kip."""
    group = ClockedGroup("channels", "channels", 1000.0, [ChannelSpec("thrust_rod", "lbf")])
    values = np.full(3_000, 1_000.0, dtype=np.float32)
    values[200:400] = 74_000.0  # the shunt switched in
    values[1_500:2_500] = 3_000.0
    with RunRecorder(path, synthetic_info("shunted"), [group]) as recorder:
        recorder.step_started(-2, "shunt calibration", "set-device", 0.1)
        recorder.step_finished(-2, 0.5, "completed")
        recorder.step_started(0, "hold", "hold", 1.0)
        recorder.step_finished(0, 2.9, "completed")
        recorder.append("channels", values)
        recorder.close("completed")
    return values


def test_show_leaves_pre_flight_out_of_the_statistics_from_arming(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "shunted.h5"
    values = _shunted_run(path).astype(np.float64)
    status, out = _run_cli(["review", "show", str(path), "--json"], capsys)
    assert status == 0
    shown = json.loads(out)
    assert shown["armed_s"] == 1.0
    thrust = shown["channels"]["thrust_rod"]
    assert thrust["max"] == 74_000.0  # the whole run keeps the shunt's reading
    armed = thrust["from_arming"]
    assert armed["t_start_s"] == 1.0 and armed["samples"] == 2_000
    assert armed["min"] == 1_000.0 and armed["max"] == 3_000.0
    assert armed["mean"] == pytest.approx(values[1_000:].mean())
    assert main(["review", "show", str(path)]) == 0
    text = capsys.readouterr().out
    assert "channels from arming at 1.000 s (pre-flight left out" in text
    row = next(line for line in text.splitlines() if line.startswith("│ thrust_rod"))
    assert [cell.strip() for cell in row.split("│")[4:8]] == ["2000", "", "1000", "3000"]


def test_show_of_a_run_that_never_armed_gives_the_whole_run(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "unarmed.h5"
    group = ClockedGroup("channels", "channels", 1000.0, [ChannelSpec("thrust_rod", "lbf")])
    with RunRecorder(path, synthetic_info("unarmed"), [group]) as recorder:
        recorder.step_started(-1, "auto-zero", "set-device", 0.0)
        recorder.step_finished(-1, 0.2, "failed")
        recorder.append("channels", np.arange(500, dtype=np.float32))
        recorder.close("aborted")
    status, out = _run_cli(["review", "show", str(path), "--json"], capsys)
    shown = json.loads(out)
    assert status == 0 and shown["armed_s"] is None
    assert shown["channels"]["thrust_rod"]["from_arming"] is None
    assert main(["review", "show", str(path)]) == 0
    text = capsys.readouterr().out
    assert "channels, whole run (never armed)" in text
    row = next(line for line in text.splitlines() if line.startswith("│ thrust_rod"))
    assert [cell.strip() for cell in row.split("│")[6:8]] == ["0", "499"]


def test_the_text_report_counts_nan_samples_and_sums_up_the_cycles(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "nan.h5"
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("force_command", "lbf")])
    values = np.arange(2_000, dtype=np.float32)
    values[:700] = np.nan
    with RunRecorder(path, synthetic_info("nan"), [group]) as recorder:
        recorder.append("control", values)
    assert main(["review", "show", str(path)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if "force_command" in line)
    assert row.split("│")[5].strip() == "700"  # name, units, rate, samples, then NaN
    assert main(["review", "show", str(runs_dir / "trip.h5")]) == 0
    shown = capsys.readouterr().out
    assert "cycles" in shown and "highest peak" in shown
    assert "channels from arming at 0.000 s" in shown  # no pre-flight in a synthetic run
    cycle_row = next(line for line in shown.splitlines() if "step_1_thrust_rod" in line)
    assert "channels/thrust_rod" in cycle_row and "lbf" in cycle_row  # what the peaks are of
    assert "parameters: duration = 1 s" in shown  # as the run was given them


@pytest.mark.parametrize(
    ("stored", "damaged"),
    [
        (42, "is not TOML text"),
        ('cycles = 3\n[params]\nspeed = "1 in/s"\n', "expected parameters at top level or in"),
        ("[params\n", "TOML syntax error"),
    ],
)
def test_show_refuses_recorded_parameters_it_cannot_read_as_a_damaged_log(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, stored: Any, damaged: str
) -> None:
    log = tmp_path / "params.h5"
    shutil.copy(runs_dir / "good.h5", log)
    with h5py.File(log, "r+") as f:
        del f["config/params"]
        f["config/params"] = stored
    status, out = _run_cli(["review", "show", str(log), "--json"], capsys)
    assert status == 2
    error = json.loads(out)["error"]
    assert damaged in error and error.endswith("the log is damaged")


def test_show_gives_a_recorded_parameter_of_no_json_type_as_its_text(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    log = tmp_path / "params.h5"
    shutil.copy(runs_dir / "good.h5", log)
    with h5py.File(log, "r+") as f:
        del f["config/params"]
        f["config/params"] = "[params]\nstarted = 2026-12-13T03:00:00\ncycles = [1, 2]\n"
    status, out = _run_cli(["review", "show", str(log), "--json"], capsys)
    assert status == 0
    assert json.loads(out)["parameters"] == {"started": "2026-12-13 03:00:00", "cycles": [1, 2]}


def test_show_json_gives_the_parameters_and_what_each_cycle_table_is_of(
    runs_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    status, out = _run_cli(["review", "show", str(runs_dir / "trip.h5"), "--json"], capsys)
    shown = json.loads(out)
    assert status == 0 and shown["parameters"] == {"duration": "1 s"}
    cycles = shown["cycles"]["step_1_thrust_rod"]
    assert (cycles["channel"], cycles["units"], cycles["cycles"]) == (
        "channels/thrust_rod",
        "lbf",
        5,
    )


def test_a_summary_level_with_more_bins_than_its_samples_fill_is_not_used(tmp_path: Path) -> None:
    """The statistics then come from the samples, and still agree with them."""
    path = tmp_path / "pyramid.h5"
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("force_command", "lbf")])
    values = np.arange(6586, dtype=np.float32)
    with RunRecorder(path, synthetic_info("pyramid"), [group]) as recorder:
        recorder.append("control", values)
    with h5py.File(path, "r+") as log:
        level = "summary/control/force_command/bins_1024"
        rows = log[level][()]
        del log[level]
        log.create_dataset(level, data=np.zeros((50, rows.shape[1]), dtype=rows.dtype))
    with open_log(path) as log:
        info = log.series["control/force_command"]
        whole = range_stats(log, info, 0, info.n_samples).as_dict()
    assert whole["max"] == 6585.0 and whole["mean"] == pytest.approx(3292.5)


@pytest.mark.parametrize("command", ["export", "plot", "replay"])
@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_an_output_that_is_a_link_to_the_log_is_refused_and_the_log_kept(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, command: str, link: str
) -> None:
    log = tmp_path / "victim.h5"
    log.write_bytes((runs_dir / "good.h5").read_bytes())
    before = _digest(log)
    suffix = {"export": ".csv", "plot": ".png", "replay": ".rrd"}[command]
    out = tmp_path / f"link{suffix}"
    if link == "symlink":
        out.symlink_to(log)
    else:
        os.link(log, out)
    argv = ["review", command, str(log), "-o", str(out), "--json"]
    if command == "export":
        argv[3:3] = ["--format", "csv"]
    status, reply = _run_cli(argv, capsys)
    assert status == 2 and "is the log" in json.loads(reply)["error"]
    assert _digest(log) == before


def test_a_failed_export_leaves_no_partial_file_and_keeps_the_old_one(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "keep.csv"
    out.write_text("the previous export\n")

    def disk_full(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("rig.review.export.np.savetxt", disk_full)
    argv = ["review", "export", str(runs_dir / "good.h5"), "--format", "csv", "-o", str(out)]
    status, _ = _run_cli([*argv, "--json"], capsys)
    assert status == 2
    assert out.read_text() == "the previous export\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["keep.csv"]


def _first_channel(log: h5py.File) -> h5py.Dataset:
    return next(iter(log["channels"].values()))


def _table_with(log: h5py.File, path: str, field: str, value: Any) -> None:
    """Rewrite the first row of a table with `field` set to `value`."""
    rows = log[path][()]
    rows[0][field] = value
    log[path][0] = rows[0]


def _text_column_as_numbers(log: h5py.File, path: str, field: str) -> None:
    rows = log[path][()]
    dtype = [(name, "<i8" if name == field else rows.dtype[name]) for name in rows.dtype.names]
    replaced = np.zeros(rows.shape, dtype=dtype)
    for name in rows.dtype.names:
        if name != field:
            replaced[name] = rows[name]
    del log[path]
    log.create_dataset(path, data=replaced, maxshape=(None,))


def _replace(log: h5py.File, path: str, data: Any) -> None:
    del log[path]
    log.create_dataset(path, data=data)


ALL_COMMANDS = ("show", "plot", "export", "health")
#: Damage, and the commands that read what it damages.
DAMAGE = {
    "format-version-text": (
        lambda log: log.attrs.__setitem__("format_version", "one"),
        ALL_COMMANDS,
    ),
    "format-version-newer": (
        lambda log: log.attrs.__setitem__("format_version", 99),
        ALL_COMMANDS,
    ),
    # the health monitor reads the motor series only, not the first channel
    "rate-zero": (
        lambda log: _first_channel(log).attrs.__setitem__("rate_hz", 0.0),
        ALL_COMMANDS[:3],
    ),
    "rate-past-any-pacer": (
        lambda log: _first_channel(log).attrs.__setitem__("rate_hz", 1e308),
        ALL_COMMANDS[:3],
    ),
    "t0-nan": (
        lambda log: _first_channel(log).attrs.__setitem__("t0_s", float("nan")),
        ALL_COMMANDS[:3],
    ),
    "units-not-text": (
        lambda log: _first_channel(log).attrs.__setitem__("units", np.array([1, 2])),
        ALL_COMMANDS[:3],
    ),
    "event-time-nan": (lambda log: _table_with(log, "events", "t_s", np.nan), ALL_COMMANDS),
    "step-start-nan": (lambda log: _table_with(log, "steps", "t_start_s", np.nan), ALL_COMMANDS),
    "step-names-as-numbers": (
        lambda log: _text_column_as_numbers(log, "steps", "name"),
        ALL_COMMANDS,
    ),
    "results-json-a-number": (lambda log: _replace(log, "results_json", 5), ("show",)),
    "blueprint-not-panels": (
        lambda log: _replace(log, "config/blueprint", '{"a": 1}'),
        ("plot",),
    ),
}


@pytest.mark.parametrize(
    ("damage", "command"),
    [(damage, command) for damage in sorted(DAMAGE) for command in DAMAGE[damage][1]],
)
def test_a_damaged_log_exits_2_naming_the_damage(
    runs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, damage: str, command: str
) -> None:
    log = tmp_path / "damaged.h5"
    log.write_bytes((runs_dir / "good.h5").read_bytes())
    with h5py.File(log, "r+") as file:
        DAMAGE[damage][0](file)
    argv = {
        "show": ["review", "show", str(log)],
        "plot": ["review", "plot", str(log), "-o", str(tmp_path / "x.png")],
        "export": ["review", "export", str(log), "--format", "csv", "-o", str(tmp_path / "x.csv")],
        "health": ["health", "estimate", str(log)],
    }[command]
    status = main(argv)
    message = capsys.readouterr().err.strip()
    assert status == 2
    assert "damaged" in message or "format_version" in message, message
    assert sorted(path.name for path in tmp_path.iterdir()) == ["damaged.h5"]


def test_a_rehearsed_fault_is_listed_beside_its_run_and_a_folder_without_runs_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A trip rehearsed with `--fault` must not pass for a real one in a list of runs."""
    assert main(["review", "list", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == f"no runs in {tmp_path} (no .h5 logs there)"
    group = ClockedGroup("control", "control", 100.0, [ChannelSpec("setpoint", "lbf")])
    with RunRecorder(tmp_path / "rehearsal.h5", synthetic_info("rehearsal"), [group]) as log:
        log.append("control", np.zeros(100))
        log.event(0.0, "info", "fault-scheduled", "sim", "fault estop@0.5 scheduled for 0.5 s")
        log.event(0.5, "trip", "interlock", "estop", "e-stop chain open")
    assert main(["review", "list", str(tmp_path), "--json"]) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    assert run["faults"] == ["estop@0.5"] and run["trips"] == 1
    assert main(["review", "list", str(tmp_path)]) == 0
    listed = capsys.readouterr().out
    assert "faults" in listed and "estop@0.5" in listed


def test_export_writes_csv_without_being_told_the_format(runs_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    argv = ["review", "export", str(runs_dir / "good.h5"), "--channels", "thrust_rod"]
    assert main([*argv, "--to", "0.01", "-o", str(out)]) == 0
    assert out.read_text().splitlines()[0] == "t_s,channels/thrust_rod [lbf]"
