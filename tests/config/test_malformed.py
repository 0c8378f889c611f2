"""Every malformed or inconsistent stand config exits 2 with a message naming the key."""

from __future__ import annotations

import copy
import json
import shutil
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import tomli_w

from rig.cli import main

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
Mutation = Callable[[dict[str, Any]], None]


def _set(path: str, value: Any) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        table = data
        for key in parents:
            table = table[key]
        table[last] = value

    return mutate


def _delete(path: str) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        table = data
        for key in parents:
            table = table[key]
        del table[last]

    return mutate


def _rename(path: str, new_name: str) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        table = data
        for key in parents:
            table = table[key]
        table[new_name] = table.pop(last)

    return mutate


# (case id, mutation, text the message must contain)
CASES: list[tuple[str, Mutation, str]] = [
    ("unknown-top-level-key", _set("bogus", {"x": 1}), "bogus: unknown key"),
    ("unknown-nested-key", _set("cylinders.large.colour", "red"), "cylinders.large.colour"),
    ("missing-key", _delete("cylinders.large.bore"), "cylinders.large.bore: missing key"),
    ("missing-section", _delete("motor"), "motor: missing key"),
    (
        "misspelt-section",
        _rename("frame", "frmae"),
        "frmae: unknown key (a misspelt 'frame'? that key is missing)",
    ),
    (
        "misspelt-key",
        _rename("frame.transient_rating", "transient_ratng"),
        "frame.transient_ratng: unknown key (a misspelt 'transient_rating'?",
    ),
    (
        "relief-at-or-above-the-supply-limit",
        _set("hydraulics.pump.relief_pressure", "3000 psi"),
        "safety.limits.supply_pressure.high: 2700 psi is not above the pump's relief pressure",
    ),
    ("wrong-type-int", _set("acquisition.late_tick_threshold", "many"), "late_tick_threshold"),
    ("wrong-type-bool", _set("stand.allow_destructive", "perhaps"), "stand.allow_destructive"),
    ("force-given-pressure", _set("frame.transient_rating", "5 psi"), "frame.transient_rating"),
    ("flow-without-unit", _set("hydraulics.pump.flow", 26), "hydraulics.pump.flow"),
    ("unknown-unit", _set("screw.lead", "0.2 blorps"), "screw.lead"),
    ("zero-rating", _set("frame.transient_rating", "0 lbf"), "positive"),
    ("negative-rating", _set("hydraulics.pump.relief_pressure", "-2500 psi"), "relief_pressure"),
    ("negative-in-its-unit", _set("hydraulics.pump.relief_pressure", "-2500 psi"), "'-2500 psi'"),
    ("two-channels-one-input", _set("channels.thrust_bearing.input", 0), "thrust_bearing.input"),
    ("scan-rate-over-330k", _set("acquisition.scan_rate", "30 kHz"), "acquisition.scan_rate"),
    # 13 x 25.3 kHz is within 330 kS/s, but the 10 MHz pacer's fastest is 10 MHz / 32 / 13
    (
        "scan-rate-the-pacer-cannot-make",
        _set("acquisition.scan_rate", "25.3 kHz"),
        "acquisition.scan_rate: 25300 Hz is scanned as 25000 Hz (25 scans per 1 ms control tick),"
        " and 25000 Hz cannot be made",
    ),
    # checked at the rate the runner asks for: a whole number of scans per 1 ms tick
    (
        "scan-rate-rounded-to-whole-scans",
        _set("acquisition.scan_rate", "12501 Hz"),
        "acquisition.scan_rate: 12501 Hz is scanned as 13000 Hz",
    ),
    ("sensor-beyond-input-range", _set("devices.daq1.input_range", "±5 V"), "thrust_rod.range"),
    ("ssh-gain-overdrives-input", _set("channels.thrust_rod.ssh_gain", 10), "thrust_rod.range"),
    ("ssh-gain-not-offered", _set("channels.thrust_rod.ssh_gain", 3), "thrust_rod.ssh_gain"),
    ("channel-unit-unknown", _set("channels.side_load.units", "blorps"), "side_load.units"),
    ("channel-range-wrong-dim", _set("channels.thrust_rod.range", "100 psi"), "thrust_rod.range"),
    (
        "shunt-output-inconsistent",
        _set("channels.thrust_rod.calibration.expected_shunt_output", "5 V"),
        "thrust_rod.calibration.expected_shunt_output",
    ),
    ("input-beyond-mux", _set("devices.daq1.mux", "differential"), "pressure_supply.input"),
    ("unknown-device-kind", _set("devices.daq1.kind", "das08"), "devices.daq1"),
    ("wrong-transport", _set("devices.drive.transport.sim", {"kind": "pty"}), "drive.transport"),
    ("eds-missing", _set("devices.drive.eds", "eds/absent.eds"), "devices.drive.eds"),
    ("digital-bit-shared", _set("digital.beacon.bit", 0), "digital.beacon.bit"),
    ("safety-line-missing", _delete("digital.estop_chain"), "digital.estop_chain"),
    ("limit-unknown-channel", _set("safety.limits.rod_force.channel", "nope"), "rod_force.channel"),
    ("limit-wrong-dim", _set("safety.limits.rod_force.high", "105 psi"), "rod_force.high"),
    ("efficiency-above-one", _set("screw.efficiency_driving", 1.2), "screw.efficiency_driving"),
    ("efficiency-as-text", _set("screw.efficiency_driving", "0.85"), "plain number in (0, 1]"),
    ("bool-as-text", _set("stand.allow_destructive", "yes"), "stand.allow_destructive"),
    ("limit-reversed", _set("safety.limits.rod_force.low", "110 kip"), "must be below high"),
    # what the simulated stand cannot be built from is refused before any dry run
    (
        "measures-unknown",
        _set("channels.side_load.measures", "banana"),
        "channels.side_load.measures: the simulated plant does not compute 'banana'",
    ),
    (
        "measures-another-dimension",
        _set("channels.pressure_supply.measures", "rod_force"),
        "measures rod_force, a force, but its units 'psi' are a pressure",
    ),
    ("gain-negative", _set("control.large.force.kp", "-2e-3 mA/lbf"), "force.kp: is negative"),
    (
        "motion-compensation-beyond-its-range",
        _set("control.medium.force.motion_compensation", 1.5),
        "medium.force.motion_compensation: is 1.5: it is the share of the valve opening the"
        " nut's motion needs, and more than all of it",
    ),
    (
        "motion-compensation-below-zero",
        _set("control.medium.force.motion_compensation", -0.5),
        "motion_compensation: is -0.5: it is the share of the valve opening the nut's motion"
        " needs, and a negative one would close the valve against the motion",
    ),
    (
        "motion-compensation-on-a-displacement-loop",
        _set("control.medium.displacement.motion_compensation", 1.0),
        "control.medium.displacement.motion_compensation: only a force loop compensates",
    ),
    (
        "motion-compensation-not-a-number",
        _set("control.medium.force.motion_compensation", "full"),
        "control.medium.force.motion_compensation",
    ),
    (
        "load-cell-limit-below-zero",
        _set("safety.errors.load_cells.limit", "-3 kip"),
        "safety.errors.load_cells.limit: must be above zero: the detector trips",
    ),
    (
        "output-limit-beyond-the-valve",
        _set("control.large.force.output_limit", "150 mA"),
        "150 mA is more than the servo valve's rated 15 mA",
    ),
    (
        "limit-beyond-the-input",
        _set("safety.limits.supply_pressure.high", "9000 psi"),
        "9000 psi can never be crossed: pressure_supply reads -5000 to 5000 psi",
    ),
    (
        "limit-beyond-the-input-low",
        _set("safety.limits.rod_force.low", "-130 kip"),
        "safety.limits.rod_force.low: -130000 lbf can never be crossed",
    ),
    (
        "drive-channel-named-as-an-analog-one",
        _rename("drive_channels.screw_angle", "thrust_rod"),
        "drive_channels.thrust_rod: has the name of an analog channel",
    ),
    (
        "sample-hold-scan-above-input-0",
        _set("channels.thrust_rod.input", 13),
        "devices.daq1.sample_hold: the CIO-SSH16 holds its inputs until the card samples input 0",
    ),
    (
        "limit-with-no-bound",
        _delete("safety.limits.supply_pressure.high"),
        "safety.limits.supply_pressure: needs low, high or both",
    ),
    (
        "linear-scale-zero",
        _set("channels.axial_position.calibration.scale", "0 V/in"),
        "must not be zero",
    ),
    ("quantity-with-a-stray-number", _set("screw.lead", "0.2 in 3"), "one number and a unit"),
    ("quantity-nan", _set("frame.transient_rating", "nan lbf"), "finite"),
    ("rod-not-smaller-than-bore", _set("cylinders.small.rod", "3 in"), "cylinders.small.rod"),
    ("gain-wrong-dim", _set("control.large.force.kp", "4e-5 mA/in"), "control.large.force.kp"),
    (
        "gains-for-unknown-cylinder",
        lambda data: data["control"].__setitem__("huge", copy.deepcopy(data["control"]["large"])),
        "control.huge",
    ),
    ("static-below-transient", _set("frame.static_design_rating", "50 kip"), "static_design"),
    ("pacer-clock-not-offered", _set("devices.daq1.clock", "5 MHz"), "devices.daq1.clock"),
    ("base-address-collision", _set("devices.aio.base_address", 0x300), "aio.base_address"),
    (
        "conditioner-slot-missing",
        _set("channels.shaft_torque.conditioner_channel", 3),
        "shaft_torque.conditioner_channel",
    ),
    ("output-beyond-dac-range", _set("outputs.valve_command.range", "30 mA"), "valve_command"),
    ("quadrature-not-offered", _set("encoder.quadrature", 3), "encoder.quadrature"),
    ("cylinder-coding-shared", _set("cylinders.small.coding", 1), "cylinders"),
    ("input-range-not-offered", _set("devices.daq1.input_range", "±7 V"), "input_range"),
    ("node-id-out-of-range", _set("devices.drive.node_id", 200), "devices.drive.node_id"),
    (
        "controller-takes-the-drives-node-id",
        _set("devices.drive.controller_node_id", 1),
        "devices.drive.controller_node_id: the controller needs a node ID of its own",
    ),
    (
        "lost-master-timeout-under-two-cycles",
        _set("devices.drive.lost_master_timeout", "1 ms"),
        "devices.drive.lost_master_timeout: expected 0 s (not watched) or 2 ms (two CAN",
    ),
    (
        "lost-master-timeout-beyond-16-bits",
        _set("devices.drive.lost_master_timeout", "70 s"),
        "to 65535 ms, got 70000 ms",
    ),
    (
        "watchdog-line-as-input",
        _set("digital.controller_ok.direction", "in"),
        "digital.controller_ok: expected one output bit that pulses the relay, got direction 'in'",
    ),
    (
        "watchdog-line-two-bits-wide",
        _set("digital.controller_ok.width", 2),
        "got direction 'out', width 2",
    ),
    (
        "watchdog-drop-out-under-two-ticks",
        _set("safety.controller_watchdog_timeout", "1 ms"),
        "safety.controller_watchdog_timeout: expected at least two control ticks (2 ms)",
    ),
    (
        "quick-stop-beyond-the-motor",
        _set("devices.drive.quick_stop_deceleration", "6000 rev/s^2"),
        "devices.drive.quick_stop_deceleration: 6000 rev/s^2 is more than the motor's 750 N*m"
        " peak gives the rotor and the screw (4872.1 rev/s^2 of the motor shaft)",
    ),
    (
        "quick-stop-deceleration-not-an-acceleration",
        _set("devices.drive.quick_stop_deceleration", "2000 rpm"),
        "devices.drive.quick_stop_deceleration",
    ),
    (
        "quick-stop-deceleration-zero",
        _set("devices.drive.quick_stop_deceleration", "0 rev/s^2"),
        "devices.drive.quick_stop_deceleration",
    ),
    (
        "quick-stop-end-unknown",
        _set("devices.drive.quick_stop_end", "coast"),
        "devices.drive.quick_stop_end",
    ),
    (
        "lost-master-timeout-negative",
        _set("devices.drive.lost_master_timeout", "-5 ms"),
        "devices.drive.lost_master_timeout",
    ),
    (
        "error-limit-negative",
        _set("safety.errors.force.limit", "-10 kip"),
        "safety.errors.force.limit: must be above zero",
    ),
    (
        "error-limit-zero",
        _set("safety.errors.motor_position.limit", "0 rev"),
        "safety.errors.motor_position.limit: must be above zero",
    ),
    ("gear-ratio-huge", _set("gear.ratio", 1e300), "gear.ratio: expected a ratio of at most 1000"),
    ("encoder-ratio-huge", _set("encoder.gear_ratio", 1e300), "encoder.gear_ratio"),
    (
        "feedback-of-the-wrong-dimension",
        _set("feedback.displacement", "thrust_rod"),
        "feedback.displacement: names 'thrust_rod', which reads 'lbf'; the displacement"
        " feedback must read a length",
    ),
    (
        "estop-chain-as-an-output",
        _set("digital.estop_chain.direction", "out"),
        "digital.estop_chain.direction: expected 'in'",
    ),
    ("no-cylinder-code", _delete("digital.cylinder_code"), "digital.cylinder_code: missing"),
    ("coding-as-a-bool", _set("cylinders.large.coding", True), "cylinders.large.coding"),
    ("count-as-a-float", _set("stiff_arm.in_parallel", 2.0), "stiff_arm.in_parallel"),
    ("number-as-text", _set("stiff_arm.poisson_ratio", "0.3"), "stiff_arm.poisson_ratio"),
    (
        "units-a-number",
        _set("channels.thrust_rod.units", 5),
        "channels.thrust_rod.units: expected the channel's unit as text (e.g. 'lbf'), got 5",
    ),
    ("units-empty", _set("channels.thrust_rod.units", ""), "channels.thrust_rod.units"),
    (
        "stiff-arm-discs-that-snap-through",
        _set("stiff_arm.cone_height", "18 mm"),
        "stiff_arm.cone_height: is 1.5 times the thickness",
    ),
    (
        "an-output-on-an-input-port",
        _set("digital.spare", {"device": "aio", "port": "B", "bit": 5, "direction": "out"}),
        "digital.spare.direction: 'out' on port B, where digital.estop_chain is 'in'",
    ),
]


def _write(tmp_path: Path, data: dict[str, Any]) -> Path:
    path = tmp_path / "stand.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    (tmp_path / "eds").mkdir(exist_ok=True)
    eds = STAND.parent / "eds" / "rig_drive402.eds"
    (tmp_path / "eds" / "rig_drive402.eds").write_bytes(eds.read_bytes())
    return path


@pytest.fixture
def stand_data() -> dict[str, Any]:
    return tomllib.loads(STAND.read_text())


def test_there_are_at_least_25_distinct_cases() -> None:
    assert len({case_id for case_id, _, _ in CASES}) >= 25


def test_unmutated_copy_is_valid(tmp_path: Path, stand_data: dict[str, Any]) -> None:
    assert main(["check-config", str(_write(tmp_path, stand_data))]) == 0


@pytest.mark.parametrize(("case_id", "mutate", "expected"), CASES, ids=[c[0] for c in CASES])
def test_malformed_config_exits_2_naming_the_key(
    case_id: str,
    mutate: Mutation,
    expected: str,
    tmp_path: Path,
    stand_data: dict[str, Any],
    capsys: pytest.CaptureFixture[str],
) -> None:
    mutate(stand_data)
    path = _write(tmp_path, stand_data)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main(["check-config", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    message = captured.err.strip()
    assert message.count("\n") == 0, "one message, one line"
    assert str(path) in message
    assert expected in message
    assert sorted(p.name for p in tmp_path.rglob("*")) == before, "nothing written"


def test_preview_refuses_a_stand_the_simulation_cannot_be_built_from(
    tmp_path: Path, stand_data: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    """Preview and check-config refuse what `rig run` would, not only the run itself."""
    stand_data["channels"]["side_load"]["measures"] = "banana"
    path = _write(tmp_path, stand_data)
    assert main(["preview", "stiff_arm", "--config", str(path)]) == 2
    [message] = capsys.readouterr().err.splitlines()
    assert message.startswith(f"rig: error: {path}: channels.side_load.measures:")


def test_a_config_saved_with_a_byte_order_mark_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "stand.toml"
    shutil.copytree(STAND.parent / "eds", tmp_path / "eds")
    path.write_bytes(b"\xef\xbb\xbf" + STAND.read_bytes())
    assert main(["check-config", str(path)]) == 0, capsys.readouterr().err


def test_toml_syntax_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "stand.toml"
    path.write_text(STAND.read_text().replace("[screw]\n", "[screw\n", 1))
    assert main(["check-config", str(path)]) == 2
    assert "TOML syntax error" in capsys.readouterr().err


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(tmp_path / "absent.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_json_error_is_one_object(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(tmp_path / "absent.toml"), "--json"]) == 2
    out = capsys.readouterr().out
    assert json.loads(out)["ok"] is False


@pytest.mark.parametrize(
    ("eds_text", "named"),
    [
        ("garbage, not an EDS\n", "MissingSectionHeaderError"),
        ("", "cannot be read as an EDS"),
    ],
)
def test_a_drive_eds_the_canopen_library_cannot_read_is_refused(
    tmp_path: Path,
    stand_data: dict[str, Any],
    capsys: pytest.CaptureFixture[str],
    eds_text: str,
    named: str,
) -> None:
    path = _write(tmp_path, stand_data)
    (tmp_path / "eds" / "rig_drive402.eds").write_text(eds_text)
    assert main(["check-config", str(path)]) == 2
    [message] = capsys.readouterr().err.splitlines()
    assert "devices.drive.eds:" in message and named in message
