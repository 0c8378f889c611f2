"""The command line exists as the contract says, and unknown input exits 2."""

import json
import subprocess
import sys

import pytest

from rig.cli import main


def test_python_dash_m_rig_prints_version() -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "rig", "--version"], capture_output=True, text=True, check=False
    )
    assert completed.returncode == 0
    assert completed.stdout.startswith("rig ")


def test_unknown_command_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["no-such-command"]) == 2
    assert capsys.readouterr().err.startswith("rig: error: argument COMMAND: invalid choice")


def test_a_command_line_refused_by_the_parser_still_answers_in_json(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", "load_tracking", "--json", "--no-such-option"]) == 2
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["ok"] is False and "--no-such-option" in report["error"]
    assert len(captured.err.strip().splitlines()) == 1
