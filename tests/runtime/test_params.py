"""Experiment parameters carry units from file and command line."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.errors import RigInputError
from rig.params import Parameter, resolve

PARAMETERS = [
    Parameter("peak_force", "quantity", "80 kip", "peak of the shock", unit="N", minimum=0),
    Parameter("frequency", "quantity", "6 Hz", "ringing frequency", unit="Hz"),
    Parameter("levels", "quantity_list", ["10 kip", "40 kip"], "campaign levels", unit="N"),
    Parameter("cycles", "integer", 100, "cycles", minimum=1),
    Parameter("profile", "choice", "standard", "motion profile", choices=("standard", "file")),
]
LBF_N = 4.4482216152605


def test_defaults_convert_to_si() -> None:
    params = resolve(PARAMETERS)
    assert params["peak_force"] == pytest.approx(80_000 * LBF_N)
    assert params["levels"] == pytest.approx([10_000 * LBF_N, 40_000 * LBF_N])
    assert params["cycles"] == 100


def test_set_overrides_and_file(tmp_path: Path) -> None:
    path = tmp_path / "params.toml"
    path.write_text('[params]\nfrequency = "5 Hz"\ncycles = 20\n')
    params = resolve(PARAMETERS, path, ["peak_force=90 kip", "levels=5 kip, 20 kip", "cycles=30"])
    assert params["frequency"] == pytest.approx(5.0)
    assert params["peak_force"] == pytest.approx(90_000 * LBF_N)
    assert params["levels"] == pytest.approx([5_000 * LBF_N, 20_000 * LBF_N])
    assert params["cycles"] == 30
    assert 'peak_force = "90 kip"' in params.to_toml()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("peak_force=90 psi", "peak_force"),
        ("peak_force=90", "expected a quantity with its unit, as in '80 kip'; got 90"),
        ("levels=10, 40", "'10' has no unit"),
        ("profile=false", "expected one of standard, file; got false"),
        ("bogus=1", "unknown parameter 'bogus'"),
        ("cycles=0", "below the minimum"),
        ("cycles=many", "whole number"),
        ("profile=wild", "expected one of"),
        ("noequals", "KEY=VALUE"),
        ("peak_force=nan kip", "not a finite quantity"),
        ("peak_force=inf kip", "not a finite quantity"),
        ("frequency=2 Hz 3", "not one number and a unit"),
        ("frequency=2 Hz, 5", "not one number and a unit"),
        ("peak_force=30 kip=3", "not one number and a unit"),
        ("levels=10 kip, nan kip", "not a finite quantity"),
        ("frequency=2 Hz + Hz", "not one number and a unit"),
        ("frequency=2 Hz^nan", "not one number and a unit"),
        # the bound in the unit the parameter is written in, not in newtons
        ("peak_force=-4448.2216 N", "-1 kip is below the minimum 0 kip"),
        ("levels=10 kip,,40 kip", "an empty item in the list"),
    ],
)
def test_bad_override_names_the_parameter(override: str, message: str) -> None:
    with pytest.raises(RigInputError, match=message):
        resolve(PARAMETERS, None, [override])


def test_a_list_that_may_be_empty_is_empty_by_default_and_from_the_command_line() -> None:
    extra = Parameter(
        "extra", "quantity_list", [], "further frequencies", unit="Hz", empty_allowed=True
    )
    assert resolve([extra])["extra"] == []
    assert resolve([extra], None, ["extra="])["extra"] == []
    assert resolve([extra], None, ["extra=2 Hz, 12 Hz"])["extra"] == [2.0, 12.0]
    with pytest.raises(RigInputError, match=r"as in '1 Hz'; got 3"):
        resolve([extra], None, ["extra=[3]"])
    with pytest.raises(RigInputError, match="expected a non-empty list"):
        resolve(PARAMETERS, None, ["levels="])


def test_a_parameter_set_twice_on_the_command_line_is_refused(tmp_path: Path) -> None:
    """`--set cycles=2 --set cycles=7` is a typo or a clash, not "the last one wins"."""
    with pytest.raises(RigInputError, match=r"--set cycles given twice \('2', then '7'\)"):
        resolve(PARAMETERS, None, ["cycles=2", "frequency=5 Hz", "cycles=7"])
    path = tmp_path / "params.toml"
    path.write_text("[params]\ncycles = 20\n")
    assert resolve(PARAMETERS, path, ["cycles=30"])["cycles"] == 30, "the file, then --set"


def test_a_params_file_saved_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    path = tmp_path / "params.toml"
    path.write_bytes(b"\xef\xbb\xbf[params]\ncycles = 20\n")
    assert resolve(PARAMETERS, path)["cycles"] == 20


def test_bad_params_file(tmp_path: Path) -> None:
    path = tmp_path / "params.toml"
    path.write_text("frequency = [")
    with pytest.raises(RigInputError, match="TOML syntax"):
        resolve(PARAMETERS, path)
    with pytest.raises(RigInputError, match="no such parameter file"):
        resolve(PARAMETERS, tmp_path / "absent.toml")
