"""Every trip fault, injected into the simulated stand, ends the run safe, logged, exit 1.

Each case runs a shortened transient campaign (the motor holds the nut in
position while the 8 in cylinder loads it) with one fault at a simulated
time inside a loaded step, and checks: the run ended tripped or aborted; an
event names the cause; the stand reached its safe state within the bound
documented for that fault (docs/operator-guide.md, "Faults"), counted in
simulated time from the fault to the "stand safe" event.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.planning import RunRequest
from rig.session import RunResult, exit_status, run

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
#: A short campaign: 10 and 30 kip levels, no startup transient shock gate.
CAMPAIGN = (
    "levels=10 kip, 30 kip",
    "include_shock=no",
    "oscillation_cycles=3",
    "hold_time=1 s",
    "settle_time=0.5 s",
)
#: Inside the 30 kip level's static hold (the plan's first ~2.2 s are set-up and L1).
FAULT_TIME_S = 6.4

# (fault spec, event kinds that may name the cause, bound from fault to safe, s)
TRIP_FAULTS = [
    ("sensor-open@{t}:thrust_rod", {"sensor", "limit"}, 0.5),
    ("sensor-stuck@{t}:thrust_rod", {"error", "limit"}, 2.0),
    ("valve-stuck@{t}:0.4", {"error", "limit", "sensor"}, 1.5),
    ("pressure-loss@{t}", {"pressure"}, 1.0),
    ("estop@{t}", {"estop"}, 0.5),
    ("gate-open@{t}", {"gate"}, 0.5),
    ("drive-fault@{t}", {"device"}, 0.5),
    ("can-silence@{t}", {"device"}, 0.5),
    ("conditioner-silence@{t}", {"device"}, 1.0),
    ("screw-jam@{t}", {"error", "limit"}, 1.5),
    ("tick-overrun@{t}:0.005", {"watchdog"}, 1.0),
    ("tick-overrun@{t}:0.02", {"device"}, 1.0),
]


def campaign_with(fault: str, out_dir: Path) -> RunResult:
    request = RunRequest(
        "transient", overrides=CAMPAIGN, out_dir=str(out_dir), seed=3, faults=(fault,), yes=True
    )
    return run(request)


def safe_after(result: RunResult, fault_time_s: float) -> float:
    safe = [event for event in result.events if event.kind == "safe"]
    assert safe, "the run must log that the stand is safe"
    return safe[-1].t_s - fault_time_s


@pytest.mark.parametrize(
    ("spec", "kinds", "bound_s"),
    TRIP_FAULTS,
    ids=[case[0].replace("@{t}", "") for case in TRIP_FAULTS],
)
def test_trip_fault_ends_safe_logged_and_exit_1(
    spec: str, kinds: set[str], bound_s: float, tmp_path: Path
) -> None:
    fault = spec.format(t=FAULT_TIME_S)
    result = campaign_with(fault, tmp_path)
    assert result.status in ("tripped", "aborted"), result.extra["cause"]
    assert exit_status(result.status) == 1
    causes = [e for e in result.events if e.t_s >= FAULT_TIME_S and e.severity in ("trip", "error")]
    assert causes, f"no trip logged after {fault}"
    assert causes[0].kind in kinds, (causes[0].kind, causes[0].message)
    assert 0 <= safe_after(result, FAULT_TIME_S) <= bound_s
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert "supply vented" in safe.message, safe.message
    if spec.startswith("can-silence"):
        # a drive that does not answer cannot be confirmed disabled; the rest still is
        assert safe.severity == "warning" and "not confirmed: drive disabled" in safe.message
    elif spec.startswith("screw-jam"):
        # the seized screw holds the load, not the motor: it stays locked in the cylinder
        assert safe.severity == "warning" and "the cylinder keeps it locked" in safe.message
    else:
        assert safe.severity == "info", safe.message
    if spec.startswith("drive-fault"):  # the drive's own emergency message is in the log
        emcy = [e for e in result.events if e.kind == "emcy"]
        assert [(e.severity, e.source) for e in emcy] == [("warning", "drive")]
        assert emcy[0].message.startswith("EMCY 0x2310")  # the world's drive fault: current
        assert emcy[0].t_s == pytest.approx(FAULT_TIME_S, abs=2e-3)
    with h5py.File(result.log, "r") as log:
        assert log["status"][()].decode() == result.status
        events = log["events"][()]
        assert any(row["severity"].decode() == "trip" for row in events)


def test_an_open_sensor_is_named_the_cause_not_the_overload_it_reads(tmp_path: Path) -> None:
    """The open bridge drives thrust_rod to its rail, past the rod-force limit, in one tick."""
    result = campaign_with(f"sensor-open@{FAULT_TIME_S}:thrust_rod", tmp_path)
    assert result.status == "tripped"
    assert result.extra["cause"].startswith("thrust_rod reads at the end of its input range")
    trips = [event for event in result.events if event.severity == "trip"]
    assert [(trip.kind, trip.source) for trip in trips] == [("sensor", "thrust_rod")]
    (crossed,) = [event for event in result.events if event.kind == "limit"]
    assert crossed.severity == "warning" and crossed.t_s == trips[0].t_s
    assert crossed.message.startswith("rod_force") and "not a measured load" in crossed.message
    # the log's clock is the fault's: the first sample at the rail is the first at or after
    # the fault, give or take the sample & hold's instant (the scan's first conversion)
    with h5py.File(result.log, "r") as log:
        codes = log["raw/thrust_rod"]
        scan_period_s = 1 / codes.attrs["rate_hz"]
        first_rail_s = int(np.flatnonzero(codes[()] == 4095)[0]) * scan_period_s
        recorded_scans = codes.shape[0]
    assert FAULT_TIME_S - scan_period_s / 4 <= first_rail_s < FAULT_TIME_S + scan_period_s
    # every scan read is in the log, the tripping block too: none is left out and none moves
    assert recorded_scans == round(result.sim_time_s / scan_period_s)


def test_a_rail_that_only_indicates_still_logs_the_trip_its_limit_makes(tmp_path: Path) -> None:
    """The cause is logged as the trip the run takes, whatever the sensor finding's own action."""
    text = STAND.read_text().replace(
        'saturation_action = "interlock"', 'saturation_action = "indicate"'
    )
    assert 'saturation_action = "indicate"' in text
    (tmp_path / "stand.toml").write_text(text)
    (tmp_path / "eds").symlink_to(STAND.parent / "eds")
    request = RunRequest(
        "transient",
        overrides=CAMPAIGN,
        config_path=str(tmp_path / "stand.toml"),
        out_dir=str(tmp_path / "out"),
        seed=3,
        faults=(f"sensor-open@{FAULT_TIME_S}:thrust_rod",),
        yes=True,
    )
    result = run(request)
    assert result.status == "tripped"
    assert result.extra["cause"].startswith("thrust_rod reads at the end of its input range")
    trips = [event for event in result.events if event.severity == "trip"]
    assert [(trip.kind, trip.source) for trip in trips] == [("sensor", "thrust_rod")]


def test_no_fault_completes(tmp_path: Path) -> None:
    request = RunRequest("transient", overrides=CAMPAIGN, out_dir=str(tmp_path), seed=3, yes=True)
    result = run(request)
    assert result.status == "completed", result.extra["cause"]
    assert not [e for e in result.events if e.severity == "trip"]


def test_a_faulted_drive_is_watched_through_its_fault_reaction_then_disabled(
    tmp_path: Path,
) -> None:
    """The drive stops its motor itself; the procedure waits for that, then confirms it off."""
    request = RunRequest(
        "load_tracking", out_dir=str(tmp_path), seed=3, faults=("drive-fault@2",), yes=True
    )
    result = run(request)
    assert result.status == "tripped"
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert safe.severity == "info" and "drive disabled" in safe.message, safe.message
    assert not [e for e in result.events if e.kind == "safing" and e.severity == "error"]


@pytest.mark.parametrize("spec", ["can-silence@3.5", "drive-fault@3.5"])
def test_a_drive_the_plan_leaves_disabled_is_still_watched(spec: str, tmp_path: Path) -> None:
    """The motor stays off with the stiff arm in the screw's place; losing the drive trips.

    The load does not depend on the drive, so it is unloaded under control.
    """
    request = RunRequest(
        "stiff_arm",
        overrides=("cycles=1",),
        out_dir=str(tmp_path),
        seed=3,
        faults=(spec,),
        yes=True,
    )
    result = run(request)
    assert result.status == "tripped" and exit_status(result.status) == 1
    (trip,) = [event for event in result.events if event.severity == "trip"]
    assert (trip.kind, trip.source) == ("device", "drive")
    assert trip.t_s == pytest.approx(3.5, abs=2e-3)
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert "(controlled unload," in safe.message and "supply vented" in safe.message, safe.message
    assert "not confirmed: controlled unload" not in safe.message
    assert 0 <= safe_after(result, 3.5) <= 1.0
