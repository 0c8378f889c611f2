"""The experiment docs/experiments/writing.md builds previews, runs and analyses as it says."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

from rig import registry
from rig.cli import main

PAGE = Path(__file__).resolve().parents[2] / "docs" / "experiments" / "writing.md"
#: The screw (1e6 lbf/in) and the frame (2e6 lbf/in) in series, as the nut's sensor sees them.
SERIES_STIFFNESS_LBF_PER_IN = 1 / (1 / 1e6 + 1 / 2e6)
#: One code of the nut's position channel: ±18 in on 12 bits (±9 V of the ±10 V range).
POSITION_CODE_IN = 20.0 / 4096 / 0.5


@pytest.fixture
def documented(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """The page's module, imported from its first Python block and found as `rig` finds one."""
    [code] = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    path = tmp_path / "stepped_stiffness.py"
    path.write_text(code)
    spec = importlib.util.spec_from_file_location("stepped_stiffness", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "stepped_stiffness", module)
    spec.loader.exec_module(module)
    find = registry.find
    monkeypatch.setattr(
        registry,
        "find",
        lambda name: module.EXPERIMENT if name == "stepped_stiffness" else find(name),
    )
    return module


def test_its_preview_warns_of_the_torque_60_kip_takes(
    documented: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["preview", "stepped_stiffness", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    held = [w for w in report["warnings"] if w["step"] == "level 3"]
    assert len(held) == 1 and "60 kip takes 539 N*m" in held[0]["message"]
    for levels, refusal in (
        ("35 kip,10 kip", "must rise from one level to the next"),
        ("40 kip,80 kip", "stall detector trips at 712 N*m"),
    ):
        assert main(["preview", "stepped_stiffness", "--set", f"levels={levels}", "--json"]) == 2
        assert refusal in json.loads(capsys.readouterr().out)["violations"][0]["message"]


def test_its_run_fits_the_screw_and_frame_in_series(
    documented: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arguments = ["run", "stepped_stiffness", "--yes", "--json", "--out", str(tmp_path)]
    assert main(arguments) == 0
    results = json.loads(capsys.readouterr().out)["results"]
    assert results["verdict"] == "fitted"
    assert results["level_force_lbf"] == pytest.approx([10e3, 35e3, 60e3], rel=0.01)
    # The nut moves 50 kip / 667 klbf/in = 0.075 in: a position code is 13 % of that, and the
    # sensor's noise (0.0005 in) is too small to dither it away.
    travel_in = 50e3 / SERIES_STIFFNESS_LBF_PER_IN
    assert results["stiffness_lbf_per_in"] == pytest.approx(
        SERIES_STIFFNESS_LBF_PER_IN, rel=POSITION_CODE_IN / travel_in
    )
