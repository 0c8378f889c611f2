"""Experiments are found by entry point, and one that cannot be imported stops no other."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint, entry_points
from typing import Any

import pytest

from rig import registry
from rig.cli import main
from rig.errors import RigInputError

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
