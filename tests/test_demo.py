"""`rig demo`, the main job of `make demo`: a real shortened campaign, its log, view and plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig.cli import common, main
from rig.review.logfile import open_log


def test_demo_runs_the_campaign_and_leaves_log_view_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["demo", "--out", str(tmp_path), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert status == 0
    assert report["status"] == "completed"
    assert report["experiment"] == "transient"
    for key in ("log", "rrd", "plot"):
        assert Path(report[key]).is_file(), key
    levels = [level["level"] for level in report["results"]["levels"]]
    assert levels == ["L1", "L2", "startup", "shock"]
    assert open_log(report["log"]).results()["verdict"] == report["results"]["verdict"]
    warned = {event["source"] for event in report["events"] if event["kind"] == "preview"}
    assert "design shock (100 kip)" in warned, "the preview's warning is carried by the run"
    logged = {row["source"] for row in open_log(report["log"]).events() if row["kind"] == "preview"}
    assert warned == logged


def test_demo_tells_the_operator_where_everything_is(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # a terminal wide enough for the results table on any machine (COLUMNS, a narrow pty)
    monkeypatch.setattr(common.console, "_width", 200)
    assert main(["demo", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().err
    for label in ("verdict:", "bearing min lbf", "log:", "live view:", "plot:", "review:"):
        assert label in printed
