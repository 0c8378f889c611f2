"""CiA 402 driver against the drive twin, on the in-process bus (and once on `virtual`)."""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import canopen
import pytest

from drivers.drive402 import Cia402Driver, Cia402Params, OperatingMode
from drivers.errors import DeviceProtocolError, DeviceSilentError, DriveFaultError, ParameterError
from sim_backend import Cia402DriveTwin, start_drive_twin
from sim_backend.ports import DriveMode
from sim_backend.twins.cia402_drive import DEFAULT_EDS, State
from sim_backend.twins.inprocess_can import InProcessBus
from tests.eds import eds_without_consumer_heartbeat
from tests.twins.motor_double import MotorDouble

_channels = itertools.count()
COUNTS_PER_RAD = 20_000 / (2 * math.pi)


class Stand:
    """A driver, a twin and the motor behind it, on one in-process channel."""

    def __init__(
        self, interface: str = "inprocess", response_timeout_s: float = 2.0, **params: Any
    ) -> None:
        channel = f"drive-test-{next(_channels)}"
        self.channel = channel
        if interface == "inprocess":
            self.master_bus: can.BusABC = InProcessBus(channel)
            self.drive_bus: can.BusABC = InProcessBus(channel)
        else:
            self.master_bus = can.Bus(interface="virtual", channel=channel)
            self.drive_bus = can.Bus(interface="virtual", channel=channel)
        self.motor = MotorDouble()
        self.twin: Cia402DriveTwin = start_drive_twin(self.drive_bus, actuator=self.motor)
        self.driver = Cia402Driver(
            self.master_bus,
            Cia402Params(
                eds_path=DEFAULT_EDS,
                response_timeout_s=response_timeout_s,
                sdo_timeout_s=2.0,
                **params,
            ),
        )
        self.driver.start()

    def close(self) -> None:
        self.driver.close()
        self.twin.stop()
        self.master_bus.shutdown()
        self.drive_bus.shutdown()


@pytest.fixture
def stand() -> Iterator[Stand]:
    stand = Stand()
    yield stand
    stand.close()


def test_start_up_maps_the_pdos_and_goes_operational(stand: Stand) -> None:
    assert stand.twin.nmt_state == "OPERATIONAL"
    assert stand.twin.node.sdo[0x1A02][1].raw == 0x20000020
    feedback = stand.driver.cycle()
    assert feedback.state == "SWITCH ON DISABLED"
    assert stand.twin.state is State.SWITCH_ON_DISABLED


def test_enable_walks_the_state_machine_and_disable_walks_back(stand: Stand) -> None:
    assert stand.driver.enable().state == "OPERATION ENABLED"
    assert stand.twin.transitions == [1, 2, 3, 4]
    assert stand.driver.disable().state == "SWITCH ON DISABLED"
    assert stand.twin.transitions[-1] == 9
    assert stand.motor.commands[-1].mode is DriveMode.DISABLED


def test_velocity_mode_reaches_the_target(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    driver.enable()
    driver.set_velocity_rad_s(80.0)
    feedback = driver.run_until(lambda f: f.target_reached and f.cycle > 50, 2000)
    assert feedback.speed_rad_s == pytest.approx(80.0, abs=200 / COUNTS_PER_RAD)  # velocity window
    assert feedback.velocity_counts_s == pytest.approx(80.0 * COUNTS_PER_RAD, abs=200)
    assert feedback.mode == OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY
    assert feedback.armature_voltage_v == pytest.approx(80.0 * 1.8, rel=1e-3)


def test_torque_mode_commands_the_motor_in_newton_metres(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_TORQUE)
    driver.enable()
    rated_nm = stand.twin.node.sdo[0x6076].raw / 1000.0
    driver.set_torque_nm(0.05 * rated_nm)
    feedback = driver.run_until(lambda f: f.torque_per_mille == 50, 5)
    assert feedback.torque_nm == pytest.approx(0.05 * rated_nm)
    assert stand.motor.commands[-1].mode is DriveMode.TORQUE
    assert stand.motor.commands[-1].target == pytest.approx(0.05 * rated_nm)
    rated_a = stand.twin.node.sdo[0x6075].raw / 1000.0
    assert feedback.current_a == pytest.approx(0.05 * rated_nm / 1.8, abs=rated_a / 1000)


def test_cyclic_position_follows_the_set_point(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_POSITION)
    driver.enable()
    driver.set_position_rad(3.0)
    start = driver.cycle().cycle
    feedback = driver.run_until(
        lambda f: f.cycle > start + 1 and f.target_reached and abs(f.speed_rad_s) < 0.5, 3000
    )
    assert feedback.angle_rad == pytest.approx(3.0, abs=20 / COUNTS_PER_RAD)


def test_profile_position_move_with_the_set_point_handshake(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.PROFILE_POSITION)
    driver.enable()
    driver.move_to_rad(2.0)
    acknowledged = driver.run_until(lambda f: bool(f.statusword & 0x1000), 5)
    assert not acknowledged.target_reached
    done = driver.run_until(lambda f: f.target_reached and not f.statusword & 0x1000, 3000)
    assert done.angle_rad == pytest.approx(2.0, abs=20 / COUNTS_PER_RAD)
    assert stand.motor.commands[-1].profile_velocity_rad_s == pytest.approx(
        100_000 / COUNTS_PER_RAD
    )


def test_quick_stop_ramps_down_then_disables(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    driver.enable()
    driver.set_velocity_rad_s(50.0)
    driver.run_until(lambda f: f.speed_rad_s > 49.0, 2000)
    driver.quick_stop()
    stopping = driver.run_until(lambda f: f.state == "QUICK STOP ACTIVE", 3)
    assert stopping.speed_rad_s > 10.0
    assert stand.motor.commands[-1].mode is DriveMode.QUICK_STOP
    stopped = driver.run_until(lambda f: f.state == "SWITCH ON DISABLED", 2000)
    assert abs(stopped.speed_rad_s) < 0.1
    assert 11 in stand.twin.transitions and stand.twin.transitions[-1] == 12
    for _ in range(10):  # and the drive stays off: nothing switches it back on
        assert driver.cycle().state == "SWITCH ON DISABLED"


def test_a_held_quick_stop_ramps_at_its_set_deceleration_holds_and_resumes_in_torque() -> None:
    """0x6085 and 0x605A = 6 written at start-up: ramp at the rate asked, hold, then carry on."""
    deceleration_rad_s2 = 500.0
    stand = Stand(
        quick_stop_deceleration_counts_s2=round(deceleration_rad_s2 * COUNTS_PER_RAD),
        quick_stop_option=6,
    )
    try:
        assert stand.twin.node.sdo[0x605A].raw == 6
        assert stand.twin.node.sdo[0x6085].raw == round(deceleration_rad_s2 * COUNTS_PER_RAD)
        driver = stand.driver
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        driver.set_velocity_rad_s(50.0)
        driver.run_until(lambda f: f.speed_rad_s > 49.9, 2000)
        driver.quick_stop()
        driver.run_until(lambda f: f.state == "QUICK STOP ACTIVE", 3)
        ramp = stand.motor.commands[-1]
        assert ramp.mode is DriveMode.QUICK_STOP
        assert ramp.quick_stop_deceleration_rad_s2 == pytest.approx(deceleration_rad_s2, rel=1e-6)
        driver.run_until(lambda f: abs(f.speed_rad_s) < 0.5, 2000)
        for _ in range(50):  # held at rest, the power stage on: option code 6
            held = driver.cycle()
            assert held.state == "QUICK STOP ACTIVE"
        assert abs(held.speed_rad_s) < 0.5
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_TORQUE)
        driver.set_torque_nm(2.0)
        driver.request_state("OPERATION ENABLED")
        resumed = driver.run_until(lambda f: f.state == "OPERATION ENABLED", 3)
        assert stand.twin.transitions[-1] == 16
        assert resumed.mode == OperatingMode.CYCLIC_SYNCHRONOUS_TORQUE
        assert stand.motor.commands[-1].mode is DriveMode.TORQUE
        assert driver.disable().state == "SWITCH ON DISABLED"
    finally:
        stand.close()


def test_a_drive_fault_sends_emcy_stops_the_motor_and_needs_a_reset(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    driver.enable()
    driver.set_velocity_rad_s(30.0)
    driver.run_until(lambda f: f.speed_rad_s > 29.0, 2000)
    stand.twin.inject_fault(0x2310)
    driver.fault_reset()  # asked for while the motor is still stopping: waits for FAULT
    reacting = driver.cycle()
    assert reacting.state == "FAULT REACTION ACTIVE" and reacting.fault
    assert [(record.code, record.description) for record in reacting.emcy] == [(0x2310, "Current")]
    assert reacting.error_code == 0x2310
    faulted = driver.run_until(lambda f: f.state == "FAULT", 2000)
    assert abs(faulted.speed_rad_s) < 0.1
    reset = driver.run_until(lambda f: f.state == "SWITCH ON DISABLED", 5)
    assert reset.error_code == 0
    assert [record.code for record in reset.emcy] == [0]  # EMCY "error reset"
    assert driver.enable().state == "OPERATION ENABLED"
    stand.twin.inject_fault(0x2310)
    driver.run_until(lambda f: f.state == "FAULT", 2000)
    with pytest.raises(DriveFaultError, match=r"0x2310") as caught:
        driver.enable()  # never resets a fault by itself
    assert caught.value.error_code == 0x2310
    assert stand.twin.state.name == "FAULT"


def test_a_silent_drive_is_reported_by_the_cycle() -> None:
    stand = Stand(response_timeout_s=0.05)
    try:
        stand.driver.cycle()
        stand.twin.set_silent(True)
        with pytest.raises(DeviceSilentError, match=r"drive silent: no TPDO 1, 2, 3 from node 1"):
            stand.driver.sync()
        stand.twin.set_silent(False)
        assert stand.driver.sync().state == "SWITCH ON DISABLED"
    finally:
        stand.close()


def test_a_tpdo_that_does_not_fit_its_mapping_is_named_in_the_silence() -> None:
    """A drive whose PDO mapping is not the one set up: the report says so, not "check cables"."""
    stand = Stand(response_timeout_s=0.05)
    try:
        stand.driver.cycle()
        status_id = next(iter(stand.driver._layouts))
        layout = stand.driver._layouts[status_id]
        stand.driver._layouts[status_id] = struct.Struct(layout.format + "i")  # 4 bytes more
        with pytest.raises(DeviceSilentError, match=r"no TPDO 1 from node 1") as silent:
            stand.driver.sync()
        message = str(silent.value)
        assert f"0x{status_id:03X} came with {layout.size} bytes" in message
        assert f"its mapping needs {layout.size + 4}" in message
        stand.driver._layouts[status_id] = layout  # the mapping right again
        stand.driver.sync()
        stand.twin.set_silent(True)
        with pytest.raises(DeviceSilentError) as later:
            stand.driver.sync()
        assert "did not fit" not in str(later.value), "an old misfit explains no later silence"
    finally:
        stand.close()


def test_a_drive_that_is_not_there_is_reported_at_start_up() -> None:
    bus = InProcessBus(f"empty-{next(_channels)}")
    driver = Cia402Driver(bus, Cia402Params(eds_path=DEFAULT_EDS, sdo_timeout_s=0.02))
    with pytest.raises(DeviceSilentError, match=r"does not answer SDO"):
        driver.start()
    driver.close()
    bus.shutdown()


def test_a_state_that_never_comes_is_reported(stand: Stand) -> None:
    stand.twin.set_silent(False)
    stand.driver.request_state("OPERATION ENABLED")
    stand.twin.inject_fault(0x5530)
    with pytest.raises(DeviceProtocolError, match=r"still FAULT"):
        stand.driver.run_until(lambda f: f.state == "OPERATION ENABLED", 5)


def test_the_twin_refuses_a_mapping_it_cannot_send(stand: Stand) -> None:
    sdo = stand.driver.node.sdo
    with pytest.raises(canopen.SdoAbortedError) as caught:
        sdo[0x1A00][4].raw = 0x60810020  # profile velocity is not PDO-mappable
    assert caught.value.code == 0x06040041


def test_the_actuator_advances_by_the_cycle_period_per_sync(stand: Stand) -> None:
    start = stand.motor.time_s
    for _ in range(10):
        stand.driver.cycle()
    assert stand.motor.time_s - start == pytest.approx(10 * 1e-3)


def test_nmt_reset_reboots_the_drive(stand: Stand) -> None:
    stand.driver.enable()
    stand.driver.node.nmt.send_command(0x81)
    assert stand.twin.nmt_state == "PRE-OPERATIONAL"
    assert stand.twin.state is State.SWITCH_ON_DISABLED


def test_the_same_cycle_over_the_virtual_interface() -> None:
    stand = Stand("virtual")
    try:
        stand.driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        assert stand.driver.enable().state == "OPERATION ENABLED"
        stand.driver.set_velocity_rad_s(10.0)
        stand.driver.run_until(lambda f: abs(f.speed_rad_s - 10.0) < 0.1, 1000)
        assert stand.driver.node.nmt.wait_for_heartbeat(timeout=2.0) == "OPERATIONAL"
    finally:
        stand.close()


def test_halt_ramps_down_and_holds_without_leaving_operation_enabled(stand: Stand) -> None:
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    driver.enable()
    driver.set_velocity_rad_s(40.0)
    driver.run_until(lambda f: f.speed_rad_s > 39.0, 2000)
    driver.halt(True)
    halted = driver.run_until(lambda f: abs(f.speed_rad_s) < 0.05, 2000)
    assert halted.state == "OPERATION ENABLED"
    assert stand.motor.commands[-1].mode is DriveMode.QUICK_STOP
    driver.halt(False)
    assert driver.run_until(lambda f: f.speed_rad_s > 39.0, 2000).state == "OPERATION ENABLED"


#: What a drive that has lost its master does, by abort connection option code (0x6007):
#: the state it enters, the motor command, and the state once the motor is at rest.
LINK_LOSS_REACTIONS = [
    (0, State.OPERATION_ENABLED, DriveMode.VELOCITY, State.OPERATION_ENABLED),
    # by its fault reaction, 0x605E = 2 (ramp down)
    (1, State.FAULT_REACTION_ACTIVE, DriveMode.QUICK_STOP, State.FAULT),
    (2, State.SWITCH_ON_DISABLED, DriveMode.DISABLED, State.SWITCH_ON_DISABLED),
    # 0x605A = 2: ramp down, then switch on disabled
    (3, State.QUICK_STOP_ACTIVE, DriveMode.QUICK_STOP, State.SWITCH_ON_DISABLED),
]


@pytest.mark.parametrize(("option", "state", "motor_mode", "at_rest"), LINK_LOSS_REACTIONS)
def test_a_drive_that_loses_its_master_reacts_by_its_abort_connection_option(
    option: int, state: State, motor_mode: DriveMode, at_rest: State
) -> None:
    stand = Stand()
    try:
        stand.driver.close()
        stand.driver = Cia402Driver(
            stand.master_bus,
            Cia402Params(eds_path=DEFAULT_EDS, sdo_timeout_s=2.0, abort_connection_option=option),
        )
        stand.driver.start()
        dictionary = stand.twin.node.sdo
        assert dictionary[0x6007].raw == option  # type: ignore[union-attr]  # set up by the driver
        driver = stand.driver
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        driver.set_velocity_rad_s(30.0)
        driver.run_until(lambda f: f.speed_rad_s > 29.0, 2000)
        stand.twin.set_silent(True)
        assert stand.twin.link_loss_detection_s() == pytest.approx(3e-3)  # three 1 ms SYNCs
        stand.twin.lose_link()
        assert stand.twin.state is state
        assert stand.motor.commands[-1].mode is motor_mode
        for _ in range(2000):  # no master any more: the motor and the drive are on their own
            stand.motor.advance(1e-3)
            stand.twin.run_unattended()
        assert (abs(stand.motor.speed_rad_s) < 0.1) == (option in {1, 3})
        assert stand.twin.state is at_rest
        if option == 1:  # CiA 301: communication, and the error register's communication bit
            assert dictionary[0x603F].raw == 0x8100  # type: ignore[union-attr]
            assert dictionary[0x1001].raw == 0x11  # type: ignore[union-attr]
    finally:
        stand.close()


def test_a_drive_that_never_had_a_sync_has_no_master_to_lose(stand: Stand) -> None:
    stand.twin.set_silent(True)
    stand.twin.lose_link()  # option 3 (the driver's default), but no SYNC has come yet
    assert stand.twin.state is State.SWITCH_ON_DISABLED


class _Frames(can.Listener):
    """The arbitration IDs of every frame on the channel."""

    def __init__(self) -> None:
        self.ids: list[int] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.ids.append(msg.arbitration_id)


def test_the_drive_watches_the_controllers_heartbeat_while_its_power_stage_may_be_on() -> None:
    stand = Stand()
    sniffer = InProcessBus(stand.channel)
    frames = _Frames()
    sniffer.add_listener(frames)
    try:
        consumer = stand.twin.node.sdo[0x1016][1]  # type: ignore[index]
        driver = stand.driver
        assert consumer.raw == 0  # started, not enabled: nothing to watch for yet
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        assert consumer.raw == (127 << 16) | 100  # controller node 127, 100 ms
        frames.ids.clear()
        for _ in range(500):  # five timeouts' worth of cycles
            driver.cycle()
        assert frames.ids.count(0x77F) == 20  # one heartbeat every 25 cycles: 4 per timeout
        assert stand.twin.state is State.OPERATION_ENABLED
        driver.disable()
        assert consumer.raw == 0
        frames.ids.clear()
        for _ in range(300):
            feedback = driver.cycle()
            assert not feedback.emcy
        assert 0x77F not in frames.ids
        assert stand.twin.state is State.SWITCH_ON_DISABLED
    finally:
        sniffer.shutdown()
        stand.close()


@pytest.mark.parametrize(
    ("option", "state"), [(1, State.FAULT_REACTION_ACTIVE), (3, State.QUICK_STOP_ACTIVE)]
)
def test_a_drive_whose_controller_heartbeat_stops_reacts_by_its_abort_connection_option(
    option: int, state: State
) -> None:
    stand = Stand(abort_connection_option=option, controller_heartbeat_timeout_s=0)
    heartbeat = can.Message(arbitration_id=0x77E, data=b"\x05", is_extended_id=False)
    try:
        driver = stand.driver
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        driver.set_velocity_rad_s(30.0)
        driver.run_until(lambda f: f.speed_rad_s > 29.0, 2000)
        driver.node.sdo[0x1016][1].raw = (0x7E << 16) | 10  # node 0x7E, 10 ms: ten 1 ms SYNCs
        for _ in range(50):
            driver.cycle()  # no heartbeat yet: the watch has not begun
        stand.master_bus.send(can.Message(arbitration_id=0x77D, data=b"\x05"))  # not watched
        assert stand.twin.state is State.OPERATION_ENABLED
        stand.master_bus.send(heartbeat)
        for _ in range(10):
            assert driver.cycle().state == "OPERATION ENABLED"
        late = driver.cycle()  # the eleventh SYNC finds the heartbeat 11 ms old
        assert stand.twin.state is state  # the motor is being stopped
        assert stand.motor.commands[-1].mode is DriveMode.QUICK_STOP
        assert [record.code for record in late.emcy] == [0x8130]
        dictionary = stand.twin.node.sdo
        assert dictionary[0x1001].raw == 0x11  # type: ignore[union-attr]  # communication
        if option == 1:
            assert dictionary[0x603F].raw == 0x8130  # type: ignore[union-attr]
    finally:
        stand.close()


def test_enable_after_disable_watches_again_and_start_clears_a_stale_watch(stand: Stand) -> None:
    consumer = stand.twin.node.sdo[0x1016][1]  # type: ignore[index]
    driver = stand.driver
    driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    driver.enable()
    driver.disable()
    driver.enable()
    assert consumer.raw == (127 << 16) | 100
    for _ in range(300):  # three timeouts: the heartbeat goes out again
        driver.cycle()
    assert stand.twin.state is State.OPERATION_ENABLED
    driver.close()  # a controller that leaves without disabling (a crash, say)
    restarted = Cia402Driver(
        stand.master_bus, Cia402Params(eds_path=DEFAULT_EDS, sdo_timeout_s=2.0)
    )
    restarted.start()
    assert consumer.raw == 0  # the next controller's start-up ends the old watch
    stand.driver = restarted


@pytest.mark.parametrize("side", ["driver's EDS", "drive"])
def test_a_drive_without_a_consumer_heartbeat_is_refused_at_start_up(
    side: str, tmp_path: Path
) -> None:
    eds = eds_without_consumer_heartbeat(tmp_path)
    master_bus, drive_bus = InProcessBus("no-1016"), InProcessBus("no-1016")
    twin = start_drive_twin(
        drive_bus, actuator=MotorDouble(), eds_path=eds if side == "drive" else DEFAULT_EDS
    )
    driver_eds = eds if side != "drive" else DEFAULT_EDS
    driver = Cia402Driver(master_bus, Cia402Params(eds_path=driver_eds, sdo_timeout_s=2.0))
    unwatched = Cia402Driver(
        master_bus,
        Cia402Params(eds_path=driver_eds, sdo_timeout_s=2.0, controller_heartbeat_timeout_s=0),
    )
    try:
        with pytest.raises(DeviceProtocolError, match=r"0x1016.*lost_master_timeout = \"0 s\""):
            driver.start()
        driver.close()
        unwatched.start()  # with the watch off, the same drive starts
        unwatched.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        assert unwatched.enable().state == "OPERATION ENABLED"
    finally:
        unwatched.close()
        twin.stop()
        master_bus.shutdown()
        drive_bus.shutdown()


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"controller_node_id": 1}, "controller_node_id"),  # the drive's own
        ({"controller_node_id": 128}, "controller_node_id"),
        ({"controller_heartbeat_timeout_s": 1.4e-3}, "controller_heartbeat_timeout_s"),  # 1 ms
        ({"controller_heartbeat_timeout_s": 70.0}, "controller_heartbeat_timeout_s"),
    ],
)
def test_a_heartbeat_the_drive_cannot_watch_is_refused(params: dict[str, Any], field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        Cia402Driver(InProcessBus("unused"), Cia402Params(eds_path=DEFAULT_EDS, **params))


def test_a_drive_left_enabled_is_switched_off_over_sdo_when_start_up_fails(
    stand: Stand, tmp_path: Path
) -> None:
    stand.driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    stand.driver.enable()
    stand.driver.close()  # the controller dies with the drive enabled
    assert stand.twin.state is State.OPERATION_ENABLED
    successor = Cia402Driver(
        stand.master_bus,
        Cia402Params(eds_path=eds_without_consumer_heartbeat(tmp_path), sdo_timeout_s=2.0),
    )
    stand.driver = successor
    with pytest.raises(DeviceProtocolError, match="0x1016"):
        successor.start()
    assert successor.disable_over_sdo() == "SWITCH ON DISABLED"
    assert stand.twin.state is State.SWITCH_ON_DISABLED
    assert stand.motor.commands[-1].mode is DriveMode.DISABLED


def test_a_drive_left_enabled_is_switched_off_over_sdo_by_a_driver_never_started(
    stand: Stand,
) -> None:
    """An early abort (the operator declines before start-up) still switches the drive off."""
    stand.driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
    stand.driver.enable()
    stand.driver.close()
    successor = Cia402Driver(stand.master_bus, Cia402Params(eds_path=DEFAULT_EDS))
    stand.driver = successor
    assert successor.disable_over_sdo() == "SWITCH ON DISABLED"
    assert stand.twin.state is State.SWITCH_ON_DISABLED
