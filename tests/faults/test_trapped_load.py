"""An interlock while the screw carries the load: the nulled valve locks the cylinder's oil.

The screw then holds whatever load was on it. A drive that switches off at
the end of its quick stop lets that load back-drive the screw, and the nut
rings on the trapped oil through zero into the other direction. The stand's
drive holds its quick stop (`quick_stop_end = "hold"`) and the safe-state
procedure lets the load off through the motor's torque before it switches
the drive off; its quick stop (2000 rev/s^2) stops a stroking nut before
the locked cylinder takes much more load (decision 0026).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.logdata import LogData
from rig.planning import RunRequest
from rig.session import RunResult, exit_status, run
from tests.stand_files import STAND, stand_with_line

#: In transient's second level: its 25 kip static hold, the motor holding the nut.
HOLD_FAULT_S = 6.6
#: In transverse's first stroke: the nut at 6 in/s under the 30 kip held load.
STROKE_FAULT_S = 6.5
HELD_LBF = 25_000.0
STROKING_LBF = 30_000.0


def _tripped(
    tmp_path: Path,
    experiment: str,
    fault: str,
    overrides: tuple[str, ...] = (),
    config: str = str(STAND),
) -> RunResult:
    """A run of `experiment` ended by `fault`, exit status 1."""
    request = RunRequest(
        experiment,
        overrides=overrides,
        config_path=config,
        out_dir=str(tmp_path / "runs"),
        faults=(fault,),
        yes=True,
    )
    result = run(request)
    assert exit_status(result.status) == 1
    return result


def _load_after(
    tmp_path: Path, experiment: str, fault_s: float, config: str, overrides: tuple[str, ...] = ()
) -> tuple[float, float, list[str]]:
    """(lowest, highest) rod load from a gate opening to the end, and the safing messages."""
    result = _tripped(tmp_path, experiment, f"gate-open@{fault_s}", overrides, config)
    with LogData(result.log) as log:
        _, rod_lbf = log.series("thrust_rod", fault_s, result.sim_time_s)
    safing = [event.message for event in result.events if event.kind == "safing"]
    return float(rod_lbf.min()), float(rod_lbf.max()), safing


def test_a_trip_during_a_held_load_lets_it_off_without_reversing_it(tmp_path: Path) -> None:
    low, high, safing = _load_after(tmp_path, "transient", HOLD_FAULT_S, str(STAND))
    assert high < 1.05 * HELD_LBF
    assert low > -0.05 * HELD_LBF, "the load falls to rest; it does not ring into tension"
    assert any("letting it off through the motor's torque" in message for message in safing)


def test_a_drive_that_lets_go_at_once_rings_the_trapped_load_into_tension(tmp_path: Path) -> None:
    """The same trip with the drive switched off at rest: what the held stop prevents."""
    config = str(stand_with_line(tmp_path, 'quick_stop_end = "hold"', 'quick_stop_end = "disable"'))
    low, _, safing = _load_after(tmp_path, "transient", HOLD_FAULT_S, config)
    assert low < -0.5 * HELD_LBF
    assert not any("letting it off" in message for message in safing)


@pytest.mark.parametrize(
    ("replaced", "highest_lbf"),
    [
        (None, 1.2 * STROKING_LBF),
        # the drive's own 250 rev/s^2: 48 ms and 0.14 in of nut travel into the locked oil
        ('quick_stop_deceleration = "2000 rev/s^2"', 1.7 * STROKING_LBF),
    ],
    ids=["shipped-quick-stop", "drive-default-quick-stop"],
)
def test_a_trip_while_stroking_stops_the_nut_before_the_locked_cylinder_overloads(
    tmp_path: Path, replaced: str | None, highest_lbf: float
) -> None:
    config = str(STAND) if replaced is None else str(stand_with_line(tmp_path, replaced, ""))
    low, high, _ = _load_after(tmp_path, "transverse", STROKE_FAULT_S, config, ("cycles=2",))
    if replaced is None:
        assert high < highest_lbf and low > -0.05 * STROKING_LBF
    else:
        assert high > highest_lbf, "the slow stop drives the nut into the locked oil"


def test_a_seized_screw_leaves_the_load_locked_and_the_safe_event_says_so(tmp_path: Path) -> None:
    """The motor never carried what the seized screw holds: letting off its torque frees none."""
    result = _tripped(tmp_path, "transverse", f"screw-jam@{STROKE_FAULT_S}", ("cycles=2",))
    [safe] = [event for event in result.events if event.kind == "safe"]
    assert safe.severity == "warning"
    assert "the screw holds it, not the motor (seized?), and the cylinder keeps it locked" in (
        safe.message
    )


@pytest.mark.parametrize("trip_s", [3.5, 4.0])
def test_a_sound_screw_ringing_after_its_let_off_is_not_taken_for_a_locked_load(
    tmp_path: Path, trip_s: float
) -> None:
    """friction driving against 12 kip: a 100 ms let-off leaves the nut ringing ±3 kip.

    Read once at the ramp's end that looked like a locked load; averaged over the
    settle after it, it is none.
    """
    overrides = ("axial_loads=12 kip, 14 kip", "speeds=2 in/s, 3 in/s, 4 in/s")
    result = _tripped(tmp_path, "friction", f"estop@{trip_s}", overrides)
    assert any("letting it off" in event.message for event in result.events)
    [safe] = [event for event in result.events if event.kind == "safe"]
    assert safe.severity == "info", safe.message
