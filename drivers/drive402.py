"""The stand's servo drive over CANopen (CiA 402), with the `canopen` library as master.

Start-up (`start`) runs over SDO: check the node answers and is a CiA 402
device, enter PRE-OPERATIONAL, set the communication cycle period (0x1006),
heartbeat (0x1017), the reaction to a lost master (0x6007, unless told to
keep the drive's own) and optionally the encoder resolution (0x608F) and
torque limit (0x6072), write this driver's PDO mapping, then go OPERATIONAL.

While its power stage may be on, from `enable()` to `disable()`, the drive
watches this controller's heartbeat (0x1016): the driver sends it from
`sync()`, four times per timeout, so a controller that stops cycling (a hung
loop, a dead process, a pulled cable) is a lost master to the drive, which
reacts by 0x6007 without waiting for anything from this side.

The cyclic PDOs:

| PDO | objects | bytes |
|---|---|---|
| TPDO1 | statusword 0x6041, position actual 0x6064, modes display 0x6061 | 2 + 4 + 1 |
| TPDO2 | velocity actual 0x606C, torque actual 0x6077, current actual 0x6078 | 4 + 2 + 2 |
| TPDO3 | armature voltage 0x2000 (mV), error code 0x603F | 4 + 2 |
| RPDO1 | controlword 0x6040, modes of operation 0x6060, target torque 0x6071 | 2 + 1 + 2 |
| RPDO2 | target position 0x607A, target velocity 0x60FF | 4 + 4 |

All synchronous (transmission type 1). One cycle is `sync()` (send SYNC, wait
for this cycle's three TPDOs, or raise `DeviceSilentError` after
`response_timeout_s`), then the caller computes, then `transmit()` (RPDO1 and
RPDO2, which the drive applies at the next SYNC). Position and velocity are
in encoder counts on the wire, torque and current in per mille of the rated
values 0x6076 / 0x6075; `DriveFeedback` carries both the wire values and SI
(motor shaft: rad, rad/s, N*m, A, V).

The power state machine is driven one transition per cycle towards the state
asked for with `request_state`, using the canopen library's CiA 402 tables
(`State402`). A drive in FAULT is never reset behind the caller's back:
`fault_reset()` asks for it explicitly.
"""

from __future__ import annotations

import collections
import contextlib
import math
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any

import can
import canopen
from canopen.emcy import EmcyError
from canopen.profiles.p402 import BaseNode402, State402
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from drivers.errors import DeviceProtocolError, DeviceSilentError, DriveFaultError, ParameterError
from drivers.heartbeat_time import heartbeat_time_problem
from drivers.transports.can_bus import attach_network

PROFILE_402 = 0x0192
TWO_PI = 2.0 * math.pi
#: The NMT state byte of the controller's heartbeat.
HEARTBEAT_OPERATIONAL = 0x05

#: This driver's PDO mapping: PDO number -> mapped objects, in order.
TPDO_OBJECTS: dict[int, tuple[int, ...]] = {
    1: (0x6041, 0x6064, 0x6061),
    2: (0x606C, 0x6077, 0x6078),
    3: (0x2000, 0x603F),
}
RPDO_OBJECTS: dict[int, tuple[int, ...]] = {1: (0x6040, 0x6060, 0x6071), 2: (0x607A, 0x60FF)}
_STRUCT_CODES = {0x02: "b", 0x03: "h", 0x04: "i", 0x05: "B", 0x06: "H", 0x07: "I"}
_CW_NEW_SET_POINT = 0x0010
_CW_CHANGE_IMMEDIATELY = 0x0020
_CW_RELATIVE = 0x0040
_CW_FAULT_RESET = 0x0080
_CW_HALT = 0x0100
_SW_TARGET_REACHED = 0x0400
_FAULT_STATES = ("FAULT", "FAULT REACTION ACTIVE")
#: States from which a quick stop is QUICK STOP ACTIVE (elsewhere it means switch-on disabled).
_QUICK_STOP_FROM = ("OPERATION ENABLED", "QUICK STOP ACTIVE")
_SW_SET_POINT_ACK = 0x1000


class OperatingMode(IntEnum):
    """Modes of operation (0x6060) the drive supports."""

    PROFILE_POSITION = 1
    CYCLIC_SYNCHRONOUS_POSITION = 8
    CYCLIC_SYNCHRONOUS_VELOCITY = 9
    CYCLIC_SYNCHRONOUS_TORQUE = 10


@dataclass(frozen=True)
class Cia402Params:
    """How to reach and set up the drive.

    `eds_path` is the drive's EDS; `cycle_period_s` the SYNC period the master
    keeps (written to 0x1006); `response_timeout_s` how long `sync()` waits for
    the TPDOs before reporting the drive silent; `heartbeat_period_s` the
    drive's heartbeat (0x1017, 0 = off); `abort_connection_option` what the
    drive does when it loses the master (0x6007: 0 nothing, 1 fault, 2
    disable voltage, 3 quick stop; None leaves the drive's own setting);
    `quick_stop_option` what it does once a quick stop has stopped the motor
    (0x605A: 2 switch off, 6 hold at rest in QUICK STOP ACTIVE; None leaves
    the drive's own);
    `controller_heartbeat_timeout_s` how long the drive may go without the
    heartbeat this controller sends as node `controller_node_id` before it
    reacts so (0x1016; 0 leaves the drive not watching, for a drive without
    the object).
    `encoder_increments_per_rev` (0x608F,
    counts per motor revolution), `max_torque_per_mille` (0x6072) and
    `quick_stop_deceleration_counts_s2` (0x6085) are written when given,
    otherwise the drive's values are used.
    """

    eds_path: str | Path
    node_id: int = 1
    cycle_period_s: float = 1e-3
    response_timeout_s: float = 0.02
    heartbeat_period_s: float = 0.1
    abort_connection_option: int | None = 3
    quick_stop_option: int | None = None
    controller_node_id: int = 127
    controller_heartbeat_timeout_s: float = 0.1
    sdo_timeout_s: float = 0.3
    encoder_increments_per_rev: int | None = None
    max_torque_per_mille: int | None = None
    quick_stop_deceleration_counts_s2: int | None = None


@dataclass(frozen=True, slots=True)
class EmcyRecord:
    """One emergency message from the drive."""

    code: int
    register: int
    description: str


@dataclass(frozen=True, slots=True)
class DriveFeedback:
    """What the drive reported in one cycle: wire values, and the same in SI (motor shaft)."""

    cycle: int
    statusword: int
    state: str
    mode: int
    position_counts: int
    velocity_counts_s: int
    torque_per_mille: int
    current_per_mille: int
    armature_mv: int
    error_code: int
    angle_rad: float
    speed_rad_s: float
    torque_nm: float
    current_a: float
    armature_voltage_v: float
    emcy: tuple[EmcyRecord, ...]

    @property
    def fault(self) -> bool:
        """The drive is in FAULT or reacting to one."""
        return self.state in ("FAULT", "FAULT REACTION ACTIVE")

    @property
    def target_reached(self) -> bool:
        """Statusword bit 10."""
        return bool(self.statusword & _SW_TARGET_REACHED)


class Cia402Driver:
    """Master of one CiA 402 drive on a python-can bus (the caller owns and shuts the bus)."""

    def __init__(self, bus: can.BusABC, params: Cia402Params, name: str = "drive") -> None:
        if not 1 <= params.node_id <= 127:
            raise ParameterError("node_id", f"a CANopen node ID is 1..127, got {params.node_id}")
        if not params.cycle_period_s > 0:
            raise ParameterError(
                "cycle_period_s", f"expected a positive period, got {params.cycle_period_s}"
            )
        if not Path(params.eds_path).is_file():
            raise ParameterError("eds_path", f"no EDS file at {params.eds_path}")
        if not 1 <= params.controller_node_id <= 127 or params.controller_node_id == params.node_id:
            raise ParameterError(
                "controller_node_id",
                f"expected a node ID in 1..127 other than the drive's {params.node_id},"
                f" got {params.controller_node_id}",
            )
        timeout_s = params.controller_heartbeat_timeout_s
        problem = heartbeat_time_problem(timeout_s, params.cycle_period_s)
        if problem is not None:
            raise ParameterError("controller_heartbeat_timeout_s", problem)
        self.bus = bus
        self.params = params
        self.name = name
        self.network = canopen.Network()
        self.node = BaseNode402(params.node_id, str(params.eds_path))
        self.node.sdo.RESPONSE_TIMEOUT = params.sdo_timeout_s
        self.network.add_node(self.node)
        self._detach: Callable[[], None] | None = None
        self._direct: dict[int, Callable[[can.Message], None]] = {}
        self._sync_message = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
        self._heartbeat_message = can.Message(
            arbitration_id=0x700 + params.controller_node_id,
            data=bytes([HEARTBEAT_OPERATIONAL]),
            is_extended_id=False,
        )
        self._heartbeat_every = max(1, round(timeout_s / 4 / params.cycle_period_s))
        self._cycles_to_heartbeat = 0
        self._watched = False
        self._rpdo_messages: tuple[can.Message, ...] = ()
        self._state_names: dict[int, str] = {}
        self._arrival = threading.Condition()
        self._layouts: dict[int, struct.Struct] = {}
        self._tpdo_bits: dict[int, int] = {}
        self._all_tpdos = 0
        self._fresh = 0
        #: TPDO frames of this cycle too short for their mapping, and the last one's description.
        self._misfits = 0
        self._last_misfit = ""
        self._waiting = False
        self._status = (0, 0, 0)
        self._motion = (0, 0, 0)
        self._electrical = (0, 0)
        self._rpdo_ids = (0, 0)
        self._rpdo1 = struct.Struct("<")
        self._rpdo2 = struct.Struct("<")
        self._cycle = 0
        self._new_emcy: collections.deque[EmcyRecord] = collections.deque()
        #: Every emergency message received since construction, oldest first.
        self.emergencies: list[EmcyRecord] = []
        self._target_state = "SWITCH ON DISABLED"
        self._reset_requested = False
        self._controlword = 0
        self._mode = OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY
        self._target_torque = 0
        self._target_position = 0
        self._target_velocity = 0
        self._halt = False
        self._set_point_pending = False
        self._controlword_had_set_point = False
        self._relative = False
        self._rated_torque_nm = 1.0
        self._rated_current_a = 1.0
        self._counts_per_rad = 1.0
        self.supported_modes = 0
        self.last: DriveFeedback | None = None

    # --- set-up -------------------------------------------------------------------

    def start(self) -> None:
        """Check the drive, configure it over SDO, map the PDOs and go OPERATIONAL."""
        self._attach()  # start() may be retried after a drive that did not answer
        self._watched = False
        try:
            device_type = self.node.sdo[0x1000].raw
        except SdoCommunicationError:
            raise DeviceSilentError(
                self.name, f"node {self.params.node_id} does not answer SDO"
            ) from None
        if device_type & 0xFFFF != PROFILE_402:
            raise DeviceProtocolError(
                self.name,
                f"node {self.params.node_id} is device type 0x{device_type:08X}, not CiA 402",
            )
        self.node.nmt.state = "PRE-OPERATIONAL"
        try:
            self._configure()
            self._map_pdos()
        except SdoCommunicationError as exc:
            raise DeviceSilentError(
                self.name, f"SDO set-up of node {self.params.node_id} failed: {exc}"
            ) from None
        except SdoAbortedError as exc:
            raise DeviceProtocolError(
                self.name, f"node {self.params.node_id} refused its set-up: {exc}"
            ) from None
        self.node.nmt.state = "OPERATIONAL"

    def close(self) -> None:
        """Stop listening (the drive keeps its state; the bus stays open)."""
        if self._detach is not None:
            self._detach()
            self._detach = None

    def _configure(self) -> None:
        sdo, params = self.node.sdo, self.params
        if params.controller_heartbeat_timeout_s:
            self._end_stale_watch()
        sdo[0x1006].raw = round(params.cycle_period_s * 1e6)
        sdo[0x1017].raw = round(params.heartbeat_period_s * 1000)
        if params.abort_connection_option is not None:
            sdo[0x6007].raw = params.abort_connection_option
        if params.quick_stop_option is not None:
            sdo[0x605A].raw = params.quick_stop_option
        if params.encoder_increments_per_rev is not None:
            sdo[0x608F][1].raw = params.encoder_increments_per_rev
            sdo[0x608F][2].raw = 1
        if params.max_torque_per_mille is not None:
            sdo[0x6072].raw = params.max_torque_per_mille
        if params.quick_stop_deceleration_counts_s2 is not None:
            sdo[0x6085].raw = params.quick_stop_deceleration_counts_s2
        self._rated_torque_nm = sdo[0x6076].raw / 1000.0
        self._rated_current_a = sdo[0x6075].raw / 1000.0
        self._counts_per_rad = sdo[0x608F][1].raw / sdo[0x608F][2].raw / TWO_PI
        self.supported_modes = sdo[0x6502].raw

    def _map_pdos(self) -> None:
        """Write the PDO mapping of TPDO_OBJECTS / RPDO_OBJECTS and build the codecs."""
        node = self.node
        node.tpdo.read()
        node.rpdo.read()
        for maps, wanted in ((node.tpdo, TPDO_OBJECTS), (node.rpdo, RPDO_OBJECTS)):
            for number in list(maps.map or {}):
                pdo = maps[number]
                pdo.clear()
                for index in wanted.get(number, ()):
                    pdo.add_variable(index)
                pdo.trans_type = 1
                pdo.enabled = number in wanted
            maps.save()
        for number in TPDO_OBJECTS:
            pdo = node.tpdo[number]
            self.network.unsubscribe(pdo.cob_id, pdo.on_message)
        layouts = {}
        for maps, wanted in ((node.tpdo, TPDO_OBJECTS), (node.rpdo, RPDO_OBJECTS)):
            for number, objects in wanted.items():
                codes = "".join(_struct_code(node.object_dictionary[index]) for index in objects)
                layouts[maps[number].cob_id] = struct.Struct("<" + codes)
        self._layouts = layouts
        handlers = (self._on_status, self._on_motion, self._on_electrical)
        self._tpdo_bits = {}
        for bit, (number, handler) in enumerate(zip(TPDO_OBJECTS, handlers, strict=True)):
            cob_id = node.tpdo[number].cob_id
            self._tpdo_bits[cob_id] = 1 << bit
            self._direct[cob_id] = handler
        self._all_tpdos = (1 << len(TPDO_OBJECTS)) - 1
        self._rpdo_ids = (node.rpdo[1].cob_id, node.rpdo[2].cob_id)
        self._rpdo1 = layouts[self._rpdo_ids[0]]
        self._rpdo2 = layouts[self._rpdo_ids[1]]
        self._rpdo_messages = tuple(
            can.Message(
                arbitration_id=cob_id, data=bytes(layouts[cob_id].size), is_extended_id=False
            )
            for cob_id in self._rpdo_ids
        )

    # --- the cycle --------------------------------------------------------------------

    def sync(self) -> DriveFeedback:
        """Send SYNC and return this cycle's TPDO data; `DeviceSilentError` if it does not come."""
        with self._arrival:
            self._fresh = 0
            self._misfits = 0  # a silence is explained only by this cycle's frames
        if self._watched:
            self._cycles_to_heartbeat -= 1
            if self._cycles_to_heartbeat <= 0:
                self._send_heartbeat()
        with self.network.send_lock:
            self.bus.send(self._sync_message)
        if self._fresh != self._all_tpdos:
            with self._arrival:
                self._waiting = True
                arrived = self._arrival.wait_for(
                    lambda: self._fresh == self._all_tpdos, timeout=self.params.response_timeout_s
                )
                self._waiting = False
            if not arrived:
                missing = [
                    number
                    for number, bit in zip(TPDO_OBJECTS, self._tpdo_bits.values(), strict=True)
                    if not self._fresh & bit
                ]
                misfits = (
                    f"; {self._misfits} TPDO frames did not fit their mapping, the last:"
                    f" {self._last_misfit} (the drive's PDO mapping is not the one set up)"
                    if self._misfits
                    else ""
                )
                raise DeviceSilentError(
                    self.name,
                    f"drive silent: no TPDO {', '.join(map(str, missing))}"
                    f" from node {self.params.node_id}"
                    f" within {self.params.response_timeout_s * 1e3:g} ms of SYNC{misfits}",
                )
        self._cycle += 1
        feedback = self._feedback()
        self.last = feedback
        return feedback

    def transmit(self) -> None:
        """Send RPDO1 and RPDO2 (controlword, mode, targets); applied at the next SYNC."""
        controlword = self._next_controlword()
        first, second = self._rpdo_messages
        self._rpdo1.pack_into(first.data, 0, controlword, self._mode, self._target_torque)
        self._rpdo2.pack_into(second.data, 0, self._target_position, self._target_velocity)
        with self.network.send_lock:
            self.bus.send(first)
            self.bus.send(second)

    def cycle(self) -> DriveFeedback:
        """`sync()` then `transmit()` with the targets already set."""
        feedback = self.sync()
        self.transmit()
        return feedback

    # --- commands -----------------------------------------------------------------------

    def set_mode(self, mode: OperatingMode) -> None:
        """Choose the mode of operation; position targets start from where the motor is."""
        mode = OperatingMode(mode)
        if self.supported_modes and not self.supported_modes & (1 << (mode - 1)):
            raise ParameterError("mode", f"the drive does not support {mode.name}")
        self._mode = mode
        if self.last is not None:
            self._target_position = self.last.position_counts

    def set_torque_nm(self, torque_nm: float) -> None:
        """Target torque for CST, motor shaft."""
        self._target_torque = _clamp(round(torque_nm * 1000.0 / self._rated_torque_nm), 0x7FFF)

    def set_velocity_rad_s(self, speed_rad_s: float) -> None:
        """Target velocity for CSV, motor shaft."""
        self._target_velocity = _clamp(round(speed_rad_s * self._counts_per_rad), 0x7FFFFFFF)

    def set_position_rad(self, angle_rad: float) -> None:
        """Target position for CSP, motor shaft."""
        self._target_position = _clamp(round(angle_rad * self._counts_per_rad), 0x7FFFFFFF)

    def move_to_rad(self, angle_rad: float, relative: bool = False) -> None:
        """A profile-position move (handshake on controlword bit 4 / statusword bit 12)."""
        self.set_position_rad(angle_rad)
        self._relative = relative
        self._set_point_pending = True

    def halt(self, halted: bool) -> None:
        """Controlword bit 8: decelerate and hold (profile and velocity modes)."""
        self._halt = halted

    def request_state(self, state: str) -> None:
        """Aim the power state machine at `state` (a `State402` name), one step per cycle."""
        if state not in State402.SW_MASK or state in (
            "NOT READY TO SWITCH ON",
            "FAULT",
            "FAULT REACTION ACTIVE",
        ):
            raise ParameterError("state", f"{state!r} cannot be commanded")
        self._target_state = state

    def quick_stop(self) -> None:
        """Quick stop: the drive ramps down at 0x6085, then disables or holds (0x605A)."""
        self._target_state = "QUICK STOP ACTIVE"

    def fault_reset(self) -> None:
        """Reset a fault (controlword bit 7 rising), leaving the drive SWITCH ON DISABLED."""
        self._reset_requested = True
        self._target_state = "SWITCH ON DISABLED"

    def run_until(
        self, condition: Callable[[DriveFeedback], bool], max_cycles: int
    ) -> DriveFeedback:
        """Cycle until `condition(feedback)` holds; `DeviceProtocolError` after `max_cycles`."""
        feedback = self.cycle()
        for _ in range(max_cycles):
            if condition(feedback):
                return feedback
            feedback = self.cycle()
        if condition(feedback):
            return feedback
        raise DeviceProtocolError(
            self.name, f"drive still {feedback.state} after {max_cycles} cycles"
        )

    def enable(self, max_cycles: int = 20) -> DriveFeedback:
        """Bring the drive to OPERATION ENABLED; `DriveFaultError` if it is in FAULT.

        First the drive is told to watch this controller's heartbeat (0x1016).
        """
        self._watch_controller(True)
        self.request_state("OPERATION ENABLED")
        feedback = self.run_until(lambda f: f.state in ("OPERATION ENABLED", "FAULT"), max_cycles)
        if feedback.state == "FAULT":
            raise DriveFaultError(
                self.name,
                f"drive in FAULT (error code 0x{feedback.error_code:04X}); fault_reset() first",
                feedback.error_code,
            )
        return feedback

    def disable(self, max_cycles: int = 20) -> DriveFeedback:
        """Bring the drive to SWITCH ON DISABLED (power stage off), then stop its heartbeat watch.

        A drive that does not take the end of the watch is left watching, and
        reacts to the missing heartbeat with its power stage already off (with
        the fault reaction, it then needs a fault reset before it enables).
        """
        self.request_state("SWITCH ON DISABLED")
        feedback = self.run_until(lambda f: f.state in ("SWITCH ON DISABLED", "FAULT"), max_cycles)
        with contextlib.suppress(SdoCommunicationError, SdoAbortedError):
            self._watch_controller(False)
        return feedback

    def disable_over_sdo(self) -> str:
        """Disable voltage by an SDO write of the controlword, for a drive without PDOs set up.

        A start-up that failed, or never ran, leaves no cyclic exchange; a
        drive that an earlier controller left enabled is still switched off
        this way. Returns the state the statusword then shows.
        """
        self._attach()
        self.node.sdo[0x6040].raw = 0
        return self._state_name(self.node.sdo[0x6041].raw)

    # --- internals -------------------------------------------------------------------------

    def _attach(self) -> None:
        """Put the canopen network on the bus, once: SDO needs it, before any PDO is set up."""
        if self._detach is None:
            self._detach = attach_network(self.network, self.bus, self._direct)
            self.node.emcy.add_callback(self._on_emcy)

    def _end_stale_watch(self) -> None:
        """End a heartbeat watch an earlier controller left set; refuse a drive without one."""
        refusal = (
            f"node {self.params.node_id} has no consumer heartbeat (0x1016) to watch the"
            ' controller by; a drive without it needs lost_master_timeout = "0 s"'
        )
        if 0x1016 not in self.node.object_dictionary:
            raise DeviceProtocolError(self.name, f"{refusal} (its EDS has none)")
        try:
            self.node.sdo[0x1016][1].raw = 0
        except SdoAbortedError as exc:
            raise DeviceProtocolError(self.name, f"{refusal} ({exc})") from None

    def _watch_controller(self, on: bool) -> None:
        """Start (with a first heartbeat) or end the drive's watch on this controller (0x1016)."""
        params = self.params
        if params.controller_heartbeat_timeout_s == 0:
            return
        self._watched = False
        setting = (params.controller_node_id << 16) | round(
            params.controller_heartbeat_timeout_s * 1000
        )
        self.node.sdo[0x1016][1].raw = setting if on else 0
        if on:
            self._send_heartbeat()
            self._watched = True

    def _send_heartbeat(self) -> None:
        with self.network.send_lock:
            self.bus.send(self._heartbeat_message)
        self._cycles_to_heartbeat = self._heartbeat_every

    def _next_controlword(self) -> int:
        """This cycle's controlword: one transition towards the requested state, plus mode bits."""
        current = self._state_name(self._status[0])
        target = self._target_state
        word = self._controlword
        if current in _FAULT_STATES:
            resetting = current == "FAULT" and self._reset_requested
            word = (0 if word & _CW_FAULT_RESET else _CW_FAULT_RESET) if resetting else 0
        else:
            self._reset_requested = False
            if target == "QUICK STOP ACTIVE" and current not in _QUICK_STOP_FROM:
                target = "SWITCH ON DISABLED"  # a quick stop that has ended, or one asked for idle
            if current != target:
                step = (
                    target
                    if (current, target) in State402.TRANSITIONTABLE
                    else State402.next_state_indirect(current)
                )
                word = State402.TRANSITIONTABLE.get((current, step), word)
        self._controlword = word
        if word & 0x0F == State402.CW_OPERATION_ENABLED:
            word |= self._mode_bits()
        return word

    def _mode_bits(self) -> int:
        bits = _CW_HALT if self._halt else 0
        if self._mode == OperatingMode.PROFILE_POSITION and self._set_point_pending:
            if self._status[0] & _SW_SET_POINT_ACK and self._controlword_had_set_point:
                self._set_point_pending = False
                self._controlword_had_set_point = False
            else:
                bits |= (
                    _CW_NEW_SET_POINT
                    | _CW_CHANGE_IMMEDIATELY
                    | (_CW_RELATIVE if self._relative else 0)
                )
                self._controlword_had_set_point = True
        return bits

    def _feedback(self) -> DriveFeedback:
        statusword, position, mode = self._status
        velocity, torque, current = self._motion
        armature_mv, error_code = self._electrical
        self.node.tpdo_values[0x6041] = statusword
        pending = self._new_emcy  # appended to by the receiving thread
        emcy = tuple(pending.popleft() for _ in range(len(pending))) if pending else ()
        counts_per_rad = self._counts_per_rad
        return DriveFeedback(
            self._cycle,
            statusword,
            self._state_name(statusword),
            mode,
            position,
            velocity,
            torque,
            current,
            armature_mv,
            error_code,
            position / counts_per_rad,
            velocity / counts_per_rad,
            torque * self._rated_torque_nm / 1000.0,
            current * self._rated_current_a / 1000.0,
            armature_mv / 1000.0,
            emcy,
        )

    def _arrived(self, cob_id: int) -> None:
        """Mark a TPDO of this cycle as in; wake `sync()` if it is waiting for the last one.

        `sync()` sets `_waiting` under the lock before it tests for the last TPDO, so a
        TPDO that comes later always finds it set and notifies.
        """
        self._fresh |= self._tpdo_bits[cob_id]
        if self._waiting and self._fresh == self._all_tpdos:
            with self._arrival:
                self._arrival.notify_all()

    def _on_status(self, msg: can.Message) -> None:
        values = self._unpacked(msg)
        if values is not None:
            self._status = values
            self._arrived(msg.arbitration_id)

    def _on_motion(self, msg: can.Message) -> None:
        values = self._unpacked(msg)
        if values is not None:
            self._motion = values
            self._arrived(msg.arbitration_id)

    def _on_electrical(self, msg: can.Message) -> None:
        values = self._unpacked(msg)
        if values is not None:
            self._electrical = values
            self._arrived(msg.arbitration_id)

    def _unpacked(self, msg: can.Message) -> tuple[Any, ...] | None:
        """A TPDO's values by its mapping; None, noted for the silence report, if it is short."""
        layout = self._layouts[msg.arbitration_id]
        if len(msg.data) < layout.size:
            self._misfits += 1
            self._last_misfit = (
                f"0x{msg.arbitration_id:03X} came with {len(msg.data)} bytes, its mapping"
                f" needs {layout.size}"
            )
            return None
        return layout.unpack_from(msg.data)

    def _state_name(self, statusword: int) -> str:
        """The CiA 402 state a statusword shows (State402's masks), memoised."""
        name = self._state_names.get(statusword)
        if name is None:
            name = next(
                (
                    state
                    for state, (mask, bits) in State402.SW_MASK.items()
                    if statusword & mask == bits
                ),
                "UNKNOWN",
            )
            self._state_names[statusword] = name
        return name

    def _on_emcy(self, entry: EmcyError) -> None:
        record = EmcyRecord(entry.code, entry.register, entry.get_desc())
        self.emergencies.append(record)
        self._new_emcy.append(record)


def _struct_code(entry: object) -> str:
    """The struct format letter of a mapped variable (integers up to 32 bits)."""
    data_type = getattr(entry, "data_type", None)
    if data_type not in _STRUCT_CODES:
        raise DeviceProtocolError("drive", f"cannot map {entry!r}: not an integer variable")
    return _STRUCT_CODES[data_type]


def _clamp(value: int, limit: int) -> int:
    return max(-limit - 1, min(limit, value))
