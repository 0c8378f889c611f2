"""Experiments are found by entry point, and one that cannot be imported stops no other."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint, entry_points
from typing import Any

import numpy as np
import pytest

from experiments import load_tracking
from experiments.common import ExperimentDefinition, no_violations
from rig import registry
from rig.cli import main
from rig.errors import RigInputError
from rig.params import Parameter
from rig.preview import Violation

BROKEN = EntryPoint("broken", "lab.nothere:EXPERIMENT", registry.ENTRY_POINT_GROUP)


@pytest.fixture
def with_a_broken_lab(monkeypatch: pytest.MonkeyPatch) -> None:
    installed = list(entry_points(group=registry.ENTRY_POINT_GROUP))

    def entries(group: str) -> list[Any]:
        assert group == registry.ENTRY_POINT_GROUP
        return [*installed, BROKEN]

    monkeypatch.setattr(registry, "entry_points", entries)


@pytest.mark.usefixtures("with_a_broken_lab")
def test_a_lab_entry_point_that_cannot_be_imported_is_listed_with_its_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["list", "--json"]) == 0
    rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)["experiments"]}
    assert "No module named 'lab'" in rows["broken"]["error"]
    assert "error" not in rows["load_tracking"] and rows["load_tracking"]["summary"]


@pytest.mark.usefixtures("with_a_broken_lab")
def test_the_other_experiments_still_preview_and_the_broken_one_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["preview", "load_tracking", "--json"]) == 0
    capsys.readouterr()
    with pytest.raises(RigInputError, match=r"experiment 'broken' \(lab.nothere:EXPERIMENT\)"):
        registry.find("broken")
    assert main(["preview", "broken"]) == 2
    assert "cannot be loaded: ModuleNotFoundError" in capsys.readouterr().err


def _lab_experiment(monkeypatch: pytest.MonkeyPatch, **parts: Any) -> None:
    """A lab's experiment, as `rig preview lab` and `rig run lab` find it."""
    definition = ExperimentDefinition(
        name="lab",
        summary="a lab's own test",
        parameters=(Parameter("levels", "quantity_list", "10 kip,20 kip", "levels", unit="N"),),
        build_plan=parts.get("build_plan", load_tracking.EXPERIMENT.build_plan),
        analysis=load_tracking.EXPERIMENT.analysis,
        checks=parts.get("checks", no_violations),
    )
    monkeypatch.setattr(registry, "find", lambda name: definition)


def test_a_plan_that_cannot_be_built_is_refused_in_one_line_naming_where(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def build_plan(params: Any, stand: Any) -> Any:
        return params["amplitud"]

    _lab_experiment(monkeypatch, build_plan=build_plan)
    assert main(["preview", "lab", "--json"]) == 2
    shown = capsys.readouterr()
    [line] = shown.err.splitlines()
    assert "experiment 'lab' could not build its plan from these parameters: KeyError" in line
    assert "test_registry.py:" in line
    assert json.loads(shown.out)["ok"] is False


def test_a_plan_that_fails_inside_a_library_names_the_experiment_s_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def build_plan(params: Any, stand: Any) -> Any:
        return np.linspace(0.0, 1.0, -1)

    _lab_experiment(monkeypatch, build_plan=build_plan)
    assert main(["preview", "lab"]) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert "ValueError" in line and "test_registry.py:" in line and "function_base" not in line


def test_checks_that_return_something_else_than_violations_are_refused(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _lab_experiment(monkeypatch, checks=lambda params, stand: ["text"])
    assert main(["preview", "lab"]) == 2
    assert "its checks returned ['text'], expected a list of Violation" in capsys.readouterr().err


def test_a_parameter_set_the_checks_refuse_is_refused_before_a_plan_it_breaks(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def build_plan(params: Any, stand: Any) -> Any:
        return 1 / (len(params["levels"]) - 1)

    def checks(params: Any, stand: Any) -> list[Violation]:
        if len(params["levels"]) < 2:
            return [Violation("levels", "needs two levels or more")]
        return []

    _lab_experiment(monkeypatch, build_plan=build_plan, checks=checks)
    assert main(["preview", "lab", "--set", "levels=10 kip"]) == 2
    assert "parameter 'levels': needs two levels or more" in capsys.readouterr().err
