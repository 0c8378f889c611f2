"""Twin of the stand's servo drive: a CANopen CiA 402 slave on any python-can bus.

Built on the `canopen` library's `LocalNode` with the drive's EDS (object
dictionary, SDO server, NMT slave with heartbeat, EMCY producer). On top of
that this module adds what a drive's firmware does:

- the CiA 402 power state machine, as tables (`COMMANDS` decodes the
  controlword, `TRANSITIONS` maps (state, command) to the next state);
- modes of operation CST (10), CSV (9), CSP (8) and profile position (1),
  turned into a `DriveCommand` for the `DriveActuator` behind the drive;
- PDOs as configured in the object dictionary (read back whenever a master
  changes the mapping): TPDOs sampled and sent at SYNC (every n-th SYNC for
  transmission type n, on change for 0, 254 and 255), RPDOs of a synchronous
  type latched until the next SYNC, asynchronous ones applied on arrival;
- faults: `inject_fault` enters FAULT REACTION ACTIVE, sends EMCY, stops
  the motor by the fault reaction option code (0x605E), ends in FAULT; a
  fault reset (controlword bit 7 rising) clears it and sends the EMCY
  "error reset";
- `silent`: the drive stops answering anything (the can-silence fault);
  `lose_link` is the drive noticing it has lost the master (no SYNC for
  `SYNC_LOSS_CYCLES` cycles) and reacting by its abort connection option
  code (0x6007): nothing, a fault, disable voltage, or a quick stop;
- a consumer heartbeat (0x1016 sub-index 1: producer node ID, time in ms):
  once the producer's first heartbeat has arrived, a SYNC that finds none
  for longer than the time sends EMCY 0x8130 and reacts by 0x6007 as for a
  lost SYNC. The twin times it by the SYNC clock, the only clock it has
  (without SYNCs no simulated time passes for it).

At each SYNC the twin, in this order: advances its actuator by the
communication cycle period 0x1006 (only when it keeps its own time, i.e.
no world paces the actuator), applies the RPDO data latched since the last
SYNC, samples the actuator, and sends its TPDOs.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import can
import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable
from canopen.sdo import SdoAbortedError

from sim_backend.ports import DriveActuator, DriveCommand, DriveLoopGains, DriveMode, DriveState

logger = logging.getLogger(__name__)

#: The drive's object dictionary, shared with the stand's master.
DEFAULT_EDS = Path(__file__).resolve().parents[2] / "configs" / "eds" / "rig_drive402.eds"
TWO_PI = 2.0 * math.pi
_NOTIFIER_POLL_S = 0.05
#: Speed below which a stopping motor counts as stopped, rad/s.
STANDSTILL_RAD_S = 0.05


class State(Enum):
    """CiA 402 power states, with the statusword bits (mask, value) that show each."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)


class Command(Enum):
    """Device control commands a controlword can carry."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on"
    ENABLE_OPERATION = "enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"


#: Controlword decoding, first match wins: (mask over bits 3-0, value, command).
COMMANDS: tuple[tuple[int, int, Command], ...] = (
    (0x0002, 0x0000, Command.DISABLE_VOLTAGE),
    (0x0006, 0x0002, Command.QUICK_STOP),
    (0x0007, 0x0006, Command.SHUTDOWN),
    (0x000F, 0x0007, Command.SWITCH_ON),
    (0x000F, 0x000F, Command.ENABLE_OPERATION),
)

#: (state, command) -> (next state, transition number of CiA 402).
TRANSITIONS: dict[tuple[State, Command], tuple[State, int]] = {
    (State.SWITCH_ON_DISABLED, Command.SHUTDOWN): (State.READY_TO_SWITCH_ON, 2),
    (State.READY_TO_SWITCH_ON, Command.SWITCH_ON): (State.SWITCHED_ON, 3),
    (State.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION): (State.SWITCHED_ON, 3),
    (State.SWITCHED_ON, Command.ENABLE_OPERATION): (State.OPERATION_ENABLED, 4),
    (State.OPERATION_ENABLED, Command.SWITCH_ON): (State.SWITCHED_ON, 5),
    (State.SWITCHED_ON, Command.SHUTDOWN): (State.READY_TO_SWITCH_ON, 6),
    (State.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): (State.SWITCH_ON_DISABLED, 7),
    (State.READY_TO_SWITCH_ON, Command.QUICK_STOP): (State.SWITCH_ON_DISABLED, 7),
    (State.OPERATION_ENABLED, Command.SHUTDOWN): (State.READY_TO_SWITCH_ON, 8),
    (State.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): (State.SWITCH_ON_DISABLED, 9),
    (State.SWITCHED_ON, Command.DISABLE_VOLTAGE): (State.SWITCH_ON_DISABLED, 10),
    (State.SWITCHED_ON, Command.QUICK_STOP): (State.SWITCH_ON_DISABLED, 10),
    (State.OPERATION_ENABLED, Command.QUICK_STOP): (State.QUICK_STOP_ACTIVE, 11),
    (State.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): (State.SWITCH_ON_DISABLED, 12),
    (State.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION): (State.OPERATION_ENABLED, 16),
}

#: Quick-stop option codes (0x605A) after which the drive stays in QUICK STOP ACTIVE.
QUICK_STOP_HOLDS = frozenset({5, 6, 7, 8})
#: States in which the power stage is on.
POWERED = frozenset({State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE})
#: Statusword bit 4 (voltage enabled) is set in these states.
VOLTAGE_ENABLED = frozenset(
    {
        State.READY_TO_SWITCH_ON,
        State.SWITCHED_ON,
        State.OPERATION_ENABLED,
        State.QUICK_STOP_ACTIVE,
        State.FAULT_REACTION_ACTIVE,
    }
)

MODE_PROFILE_POSITION = 1
MODE_CSP = 8
MODE_CSV = 9
MODE_CST = 10
SUPPORTED_MODES = frozenset({MODE_PROFILE_POSITION, MODE_CSP, MODE_CSV, MODE_CST})

_CW_NEW_SET_POINT = 0x0010
_CW_RELATIVE = 0x0040
_CW_FAULT_RESET = 0x0080
_CW_HALT = 0x0100
_SW_REMOTE = 0x0200
_SW_TARGET_REACHED = 0x0400
_SW_MODE_SPECIFIC = 0x1000
_SW_VOLTAGE_ENABLED = 0x0010

_STRUCT_CODES = {
    0x01: "B",
    0x02: "b",
    0x03: "h",
    0x04: "i",
    0x05: "B",
    0x06: "H",
    0x07: "I",
    0x08: "f",
}
_PDO_PARAMETERS = range(0x1400, 0x1C00)
_PDO_MAPPING = (range(0x1600, 0x1800), range(0x1A00, 0x1C00))
_PARAMETERS = frozenset(
    {
        0x1006,
        0x6007,
        0x605A,
        0x605E,
        0x6067,
        0x606D,
        0x6072,
        0x6075,
        0x6076,
        0x6081,
        0x6083,
        0x6084,
        0x6085,
        0x608F,
        0x2010,
    }
)
#: SYNC periods without a SYNC after which the drive reacts to the lost master (0x6007).
SYNC_LOSS_CYCLES = 3
#: EMCY code of a fault the lost master causes (0x6007 = 1): CiA 301 "communication".
LINK_LOSS_FAULT_CODE = 0x8100
#: EMCY code of a consumer heartbeat that timed out: CiA 301 "life guard or heartbeat error".
HEARTBEAT_LOSS_CODE = 0x8130
#: Error register bits of a communication error: generic (0x01) and communication (0x10).
_COMMUNICATION_ERROR_REGISTER = 0x11
_ABORT_NOT_MAPPABLE = 0x06040041
_ABORT_PDO_TOO_LONG = 0x06040042
_ABORT_VALUE_RANGE = 0x06090030


@dataclass(frozen=True)
class _Scales:
    """Unit conversions and limits from the drive's parameters, cached between SDO writes."""

    counts_per_rad: float
    rated_torque_nm: float
    rated_current_a: float
    torque_limit_nm: float
    cycle_period_s: float


@dataclass(frozen=True)
class _Pdo:
    """One configured PDO: its COB-ID, transmission type and how its bytes map to objects."""

    cob_id: int
    transmission_type: int
    layout: struct.Struct
    objects: tuple[int, ...]

    @property
    def synchronous(self) -> bool:
        return self.transmission_type <= 240


class _FrameGate(can.Listener):
    """Hands received frames to the network under the twin's lock, unless the drive is silent."""

    def __init__(self, twin: Cia402DriveTwin) -> None:
        self.twin = twin

    def on_message_received(self, msg: can.Message) -> None:
        twin = self.twin
        if msg.is_error_frame or msg.is_remote_frame or twin.silent:
            return
        with twin.lock:
            try:
                handler = twin.direct.get(msg.arbitration_id)
                if handler is not None:
                    handler(msg)
                else:
                    twin.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
            except Exception:
                logger.exception("drive twin failed on frame 0x%03X", msg.arbitration_id)

    def stop(self) -> None:
        """Nothing to release."""


class Cia402DriveTwin:
    """A CiA 402 drive node on `bus`, driving `actuator`.

    `advance_on_sync` makes the twin keep its own time: each SYNC advances the
    actuator by the communication cycle period (0x1006). A world that
    advances the actuator itself passes False.
    """

    def __init__(
        self,
        bus: can.BusABC,
        actuator: DriveActuator,
        *,
        node_id: int = 1,
        eds_path: str | Path = DEFAULT_EDS,
        advance_on_sync: bool = True,
    ) -> None:
        self.bus = bus
        self.actuator = actuator
        self.node_id = node_id
        self.advance_on_sync = advance_on_sync
        self.lock = threading.RLock()
        self.silent = False
        self.network = canopen.Network()
        self.node = canopen.LocalNode(node_id, canopen.import_od(str(eds_path), node_id))
        self.network.add_node(self.node)
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.transitions: list[int] = []
        self._values: dict[int, int] = {}
        self._parameters: dict[tuple[int, int], float] = {}
        self._gains: DriveLoopGains | None = None
        self._scales_cache: _Scales | None = None
        self._tpdos: list[_Pdo] = []
        self._rpdos: dict[int, _Pdo] = {}
        self._pdos_stale = True
        self._latched: dict[int, bytes] = {}
        self._last_sent: dict[int, bytes] = {}
        self._sync_count = 0
        self._previous_controlword = 0
        self._set_point_rad = 0.0
        self.direct: dict[int, Callable[[can.Message], None]] = {}
        self._tpdo_messages: dict[int, can.Message] = {}
        self._gate = _FrameGate(self)
        self._notifier: can.Notifier | None = None
        self._heartbeat_paused = False
        self._consumed_heartbeat: tuple[int, int] | None = None
        self._heartbeat_age_us: int | None = None
        self._reset_values()

    # --- life cycle --------------------------------------------------------------------

    def start(self) -> None:
        """Join the bus, boot (boot-up message), enter PRE-OPERATIONAL and SWITCH ON DISABLED."""
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network.bus = self.bus
        self.direct[self._sync_cob_id()] = self._on_sync
        self.network.subscribe(0, self._on_nmt)
        add_listener = getattr(self.bus, "add_listener", None)
        if add_listener is not None:
            add_listener(self._gate)
        else:
            self._notifier = can.Notifier(self.bus, [self._gate], timeout=_NOTIFIER_POLL_S)
        with self.lock:
            self._boot()

    def stop(self) -> None:
        """Leave the bus (the bus itself stays open for its owner)."""
        with self.lock:
            self.node.nmt.stop_heartbeat()
        remove_listener = getattr(self.bus, "remove_listener", None)
        if remove_listener is not None:
            remove_listener(self._gate)
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
            self._notifier = None

    def set_silent(self, silent: bool) -> None:
        """Stop (or resume) answering anything, heartbeat included."""
        with self.lock:
            self.silent = silent
            if silent:
                self.node.nmt.stop_heartbeat()
            else:
                self._start_heartbeat()

    def inject_fault(self, error_code: int = 0x5530) -> None:
        """A drive fault: FAULT REACTION ACTIVE now, EMCY with `error_code`, FAULT once stopped."""
        with self.lock:
            if self.state in (State.FAULT_REACTION_ACTIVE, State.FAULT):
                return
            register = 0x01 | {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}.get(error_code >> 12, 0)
            self._values[0x603F] = error_code
            self._values[0x1001] = register
            self._enter(State.FAULT_REACTION_ACTIVE, 13)
            if not self.silent:
                self.node.emcy.send(error_code, register)
            self._fault_reaction()
            self._command_actuator()

    def link_loss_detection_s(self) -> float:
        """How long after its last SYNC the drive notices it has lost the master."""
        with self.lock:
            return SYNC_LOSS_CYCLES * self._scales().cycle_period_s

    def lose_link(self) -> None:
        """React to the lost master by the abort connection option code (0x6007).

        0 does nothing; 1 is a fault (its reaction by 0x605E); 2 disables the
        voltage, so the motor coasts; 3 is a quick stop (0x6085's deceleration).
        A drive that was not OPERATIONAL or never had a SYNC has no master to lose.
        """
        with self.lock:
            if self.node.nmt.state != "OPERATIONAL" or self._sync_count == 0:
                return
            self._react_to_lost_master(LINK_LOSS_FAULT_CODE)

    def _react_to_lost_master(self, fault_code: int) -> None:
        """The abort connection option (0x6007); a fault raises `fault_code`."""
        with self.lock:
            option = self._parameter(0x6007)
            if option == 1:
                self.inject_fault(fault_code)
                return
            command = {2: Command.DISABLE_VOLTAGE, 3: Command.QUICK_STOP}.get(int(option))
            step = TRANSITIONS.get((self.state, command)) if command is not None else None
            if step is None:
                return
            self._enter(*step)
            if self.state is State.QUICK_STOP_ACTIVE and self._parameter(0x605A) == 0:
                self._enter(State.SWITCH_ON_DISABLED, 12)
            self._command_actuator()

    def run_unattended(self) -> None:
        """With no SYNC coming, take the transitions a drive takes by itself.

        A quick stop or fault reaction that has brought the motor to rest
        ends (SWITCH ON DISABLED or FAULT, by 0x605A) as it would at a SYNC.
        """
        with self.lock:
            if self.state not in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE):
                return
            before = self.state
            self._step_automatic(self.actuator.state())
            if self.state is not before:
                self._command_actuator()

    @property
    def nmt_state(self) -> str:
        """The NMT state name (INITIALISING, PRE-OPERATIONAL, OPERATIONAL, STOPPED)."""
        return self.node.nmt.state

    # --- frames ------------------------------------------------------------------------

    def _on_sync(self, msg: can.Message) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self._pdos_stale:
            self._read_pdo_configuration()
        if self.advance_on_sync:
            self.actuator.advance(self._scales().cycle_period_s)
        for cob_id, payload in self._latched.items():
            self._store_rpdo(self._rpdos[cob_id], payload)
        self._latched.clear()
        measured = self.actuator.state()
        self._on_controlword()
        if self._heartbeat_age_us is not None:
            self._age_heartbeat()
        self._step_automatic(measured)
        self._command_actuator()
        self._sample(measured)
        self._sync_count += 1
        for pdo in self._tpdos:
            self._send_tpdo(pdo)

    def _on_rpdo(self, msg: can.Message) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self._pdos_stale:
            self._read_pdo_configuration()
        pdo = self._rpdos.get(msg.arbitration_id)
        data = msg.data
        if pdo is None or len(data) < pdo.layout.size:
            return
        if pdo.synchronous:
            self._latched[msg.arbitration_id] = bytes(data)
        else:
            self._store_rpdo(pdo, bytes(data))
            self._on_controlword()
            self._command_actuator()

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """After the NMT slave took a command: resets reboot, OPERATIONAL reads the PDOs."""
        command, target = data[0], data[1]
        if target not in (0, self.node_id):
            return
        if command in (0x81, 0x82):
            self._consume_heartbeat(0)
            if command == 0x81:
                self.node.data_store.clear()
            else:
                for index in [index for index in self.node.data_store if index < 0x2000]:
                    del self.node.data_store[index]
            self._boot()
        elif command == 0x01:
            self._read_pdo_configuration()

    # --- object dictionary ----------------------------------------------------------------

    def _on_read(self, index: int, subindex: int, od: ODVariable) -> int | None:
        if subindex == 0 and index in self._values:
            return self._values[index]
        return None

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        if index == 0x1016 and subindex == 1:
            self._consume_heartbeat(_integer(od.decode_raw(data)))
            return
        if index in self._values and subindex == 0:
            self._values[index] = _integer(od.decode_raw(data))
            if index == 0x6060:
                self._take_mode()
            if index == 0x6040:
                self._on_controlword()
                self._command_actuator()
            return
        if index in _PDO_PARAMETERS:
            if any(index in mapping for mapping in _PDO_MAPPING):
                self._check_mapping_write(index, subindex, _integer(od.decode_raw(data)))
            self._pdos_stale = True
        if index in _PARAMETERS:
            self._forget_parameters()

    def _check_mapping_write(self, index: int, subindex: int, value: int) -> None:
        """Refuse (SDO abort) a mapping entry naming an unmappable object or overflowing 8 bytes."""
        if subindex == 0:
            bits = sum(self._raw(index, sub) & 0xFF for sub in range(1, value + 1))
            if bits > 64:
                raise SdoAbortedError(_ABORT_PDO_TOO_LONG)
            return
        if value == 0:
            return
        mapped, mapped_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        entry = self._od_variable(mapped, mapped_sub)
        if (
            entry is None
            or not entry.pdo_mappable
            or entry.data_type not in _STRUCT_CODES
            or bits != len(entry)
        ):
            raise SdoAbortedError(_ABORT_NOT_MAPPABLE)

    def _od_variable(self, index: int, subindex: int) -> ODVariable | None:
        dictionary = self.node.object_dictionary
        if index not in dictionary:
            return None
        entry = dictionary[index]
        if isinstance(entry, ODRecord | ODArray):
            return entry.get(subindex)
        return entry

    def _raw(self, index: int, subindex: int = 0) -> int:
        entry = self._od_variable(index, subindex)
        assert entry is not None
        return _integer(entry.decode_raw(self.node.get_data(index, subindex)))

    def _parameter(self, index: int, subindex: int = 0) -> float:
        key = (index, subindex)
        value = self._parameters.get(key)
        if value is None:
            entry = self._od_variable(index, subindex)
            assert entry is not None
            value = float(entry.decode_raw(self.node.get_data(index, subindex)))
            self._parameters[key] = value
        return value

    def _forget_parameters(self) -> None:
        self._parameters.clear()
        self._gains = None
        self._scales_cache = None

    def _scales(self) -> _Scales:
        scales = self._scales_cache
        if scales is None:
            rated_torque_nm = self._parameter(0x6076) / 1000.0
            period_us = self._parameter(0x1006)
            scales = _Scales(
                counts_per_rad=self._parameter(0x608F, 1) / self._parameter(0x608F, 2) / TWO_PI,
                rated_torque_nm=rated_torque_nm,
                rated_current_a=self._parameter(0x6075) / 1000.0,
                torque_limit_nm=self._parameter(0x6072) * rated_torque_nm / 1000.0,
                cycle_period_s=period_us * 1e-6 if period_us else 1e-3,
            )
            self._scales_cache = scales
        return scales

    def _reset_values(self) -> None:
        """Live values of every PDO-mappable variable, from the dictionary's defaults."""
        self._values = {}
        for index in self.node.object_dictionary:
            entry = self.node.object_dictionary[index]
            if isinstance(entry, ODVariable) and entry.pdo_mappable:
                self._values[index] = int(entry.default or 0)

    def _read_pdo_configuration(self) -> None:
        """Rebuild the PDO layouts from the communication and mapping parameters."""
        self._tpdos = [
            pdo for pdo in (self._pdo(0x1800 + n, 0x1A00 + n) for n in range(512)) if pdo
        ]
        receive = [pdo for pdo in (self._pdo(0x1400 + n, 0x1600 + n) for n in range(512)) if pdo]
        for cob_id in self._rpdos:
            self.direct.pop(cob_id, None)
        self._rpdos = {pdo.cob_id: pdo for pdo in receive}
        for cob_id in self._rpdos:
            self.direct[cob_id] = self._on_rpdo
        self._tpdo_messages = {
            pdo.cob_id: can.Message(
                arbitration_id=pdo.cob_id, data=bytes(pdo.layout.size), is_extended_id=False
            )
            for pdo in self._tpdos
        }
        self._latched.clear()
        self._last_sent.clear()
        self._pdos_stale = False

    def _pdo(self, communication: int, mapping: int) -> _Pdo | None:
        dictionary = self.node.object_dictionary
        if communication not in dictionary or mapping not in dictionary:
            return None
        cob_id = self._raw(communication, 1)
        if cob_id & 0x80000000:
            return None
        codes, objects = "<", []
        for sub in range(1, self._raw(mapping, 0) + 1):
            entry = self._raw(mapping, sub)
            variable = self._od_variable(entry >> 16, (entry >> 8) & 0xFF)
            if variable is None or variable.data_type not in _STRUCT_CODES:
                return None
            codes += _STRUCT_CODES[variable.data_type]
            objects.append(entry >> 16)
        if not objects:
            return None
        return _Pdo(
            cob_id & 0x7FF, self._raw(communication, 2), struct.Struct(codes), tuple(objects)
        )

    # --- state machine ---------------------------------------------------------------------

    def _boot(self) -> None:
        """Power-on or NMT reset: boot-up message, PRE-OPERATIONAL, SWITCH ON DISABLED."""
        self.node.nmt.stop_heartbeat()
        self._consume_heartbeat(0)
        self._reset_values()
        self._forget_parameters()
        self._pdos_stale = True
        self._previous_controlword = 0
        self.state = State.NOT_READY_TO_SWITCH_ON
        self._enter(State.SWITCH_ON_DISABLED, 1)
        self.node.nmt.send_command(0x81)
        self.node.nmt.send_command(0x80)
        if self.silent:
            self.node.nmt.stop_heartbeat()
        self._command_actuator()

    def _start_heartbeat(self) -> None:
        period_ms = self._raw(0x1017)
        if period_ms:
            self.node.nmt.start_heartbeat(period_ms)

    def _on_controlword(self) -> None:
        """A new controlword: fault reset on a rising bit 7, else the command table."""
        controlword = self._values[0x6040]
        rising = controlword & ~self._previous_controlword
        self._previous_controlword = controlword
        if self.state is State.FAULT:
            if rising & _CW_FAULT_RESET:
                self._values[0x603F] = 0
                self._values[0x1001] = 0
                self._enter(State.SWITCH_ON_DISABLED, 15)
                self.node.emcy.reset()
            return
        for _ in range(2):  # "switch on + enable operation" runs transitions 3 and 4 together
            command = next(
                (cmd for mask, value, cmd in COMMANDS if controlword & mask == value), None
            )
            step = TRANSITIONS.get((self.state, command)) if command is not None else None
            if step is None:
                break
            next_state, number = step
            if number == 16 and self._parameter(0x605A) not in QUICK_STOP_HOLDS:
                break
            self._enter(next_state, number)
            if next_state is State.QUICK_STOP_ACTIVE and self._parameter(0x605A) == 0:
                self._enter(State.SWITCH_ON_DISABLED, 12)
        if self.state is State.OPERATION_ENABLED and self._values[0x6061] == MODE_PROFILE_POSITION:
            self._profile_handshake(controlword, rising)

    def _profile_handshake(self, controlword: int, rising: int) -> None:
        """Profile position: latch a set-point on a rising bit 4 (acknowledged while it is high)."""
        if rising & _CW_NEW_SET_POINT:
            target = self._values[0x607A] / self._scales().counts_per_rad
            self._set_point_rad = (
                self._set_point_rad + target if controlword & _CW_RELATIVE else target
            )

    def _step_automatic(self, measured: DriveState) -> None:
        """Transitions that happen by themselves: a finished quick stop or fault reaction."""
        stopped = abs(measured.speed_rad_s) < STANDSTILL_RAD_S
        if (
            self.state is State.QUICK_STOP_ACTIVE
            and stopped
            and self._parameter(0x605A) not in QUICK_STOP_HOLDS
        ):
            self._enter(State.SWITCH_ON_DISABLED, 12)
        elif self.state is State.FAULT_REACTION_ACTIVE and stopped:
            self._enter(State.FAULT, 14)

    def _fault_reaction(self) -> None:
        if self._parameter(0x605E) == 0:
            self._enter(State.FAULT, 14)

    def _enter(self, state: State, transition: int) -> None:
        self.state = state
        self.transitions.append(transition)
        if state is State.OPERATION_ENABLED and transition == 4:
            self._set_point_rad = self.actuator.state().angle_rad
        self._values[0x6041] = self._statusword(None)

    # --- consumer heartbeat --------------------------------------------------------------

    def _consume_heartbeat(self, setting: int) -> None:
        """Watch the producer that 0x1016 sub-index 1 names (bits 16-22), for its time in ms."""
        if self._consumed_heartbeat is not None:
            self.direct.pop(0x700 + self._consumed_heartbeat[0], None)
        producer, time_ms = (setting >> 16) & 0x7F, setting & 0xFFFF
        self._heartbeat_age_us = None
        if producer == 0 or time_ms == 0:
            self._consumed_heartbeat = None
            return
        self._consumed_heartbeat = (producer, time_ms * 1000)
        self.direct[0x700 + producer] = self._on_master_heartbeat

    def _on_master_heartbeat(self, msg: can.Message) -> None:
        self._heartbeat_age_us = 0

    def _age_heartbeat(self) -> None:
        """One SYNC period (0x1006, µs) without the heartbeat; past its time, the master is lost."""
        assert self._heartbeat_age_us is not None and self._consumed_heartbeat is not None
        self._heartbeat_age_us += int(self._parameter(0x1006))
        if self._heartbeat_age_us <= self._consumed_heartbeat[1]:
            return
        self._heartbeat_age_us = None
        if self._parameter(0x6007) != 1:
            self._values[0x1001] |= _COMMUNICATION_ERROR_REGISTER
            self.node.emcy.send(HEARTBEAT_LOSS_CODE, self._values[0x1001])
        self._react_to_lost_master(HEARTBEAT_LOSS_CODE)

    # --- actuator ------------------------------------------------------------------------

    def _command_actuator(self) -> None:
        self.actuator.command(self._drive_command())

    def _drive_command(self) -> DriveCommand:
        state = self.state
        if state not in POWERED:
            return DriveCommand(DriveMode.DISABLED)
        scales = self._scales()
        limit_nm = scales.torque_limit_nm
        gains = self._loop_gains()
        counts_per_rad = scales.counts_per_rad
        if state is not State.OPERATION_ENABLED or self._values[0x6040] & _CW_HALT:
            deceleration = self._parameter(
                0x6085 if state is not State.OPERATION_ENABLED else 0x6084
            )
            return DriveCommand(
                DriveMode.QUICK_STOP,
                torque_limit_nm=limit_nm,
                quick_stop_deceleration_rad_s2=deceleration / counts_per_rad,
                gains=gains,
            )
        mode = self._values[0x6061]
        if mode == MODE_CST:
            target_nm = self._values[0x6071] * scales.rated_torque_nm / 1000.0
            return DriveCommand(DriveMode.TORQUE, target_nm, limit_nm, gains=gains)
        if mode == MODE_CSV:
            return DriveCommand(
                DriveMode.VELOCITY, self._values[0x60FF] / counts_per_rad, limit_nm, gains=gains
            )
        if mode == MODE_CSP:
            return DriveCommand(
                DriveMode.POSITION, self._values[0x607A] / counts_per_rad, limit_nm, gains=gains
            )
        if mode == MODE_PROFILE_POSITION:
            return DriveCommand(
                DriveMode.POSITION,
                self._set_point_rad,
                limit_nm,
                profile_velocity_rad_s=self._parameter(0x6081) / counts_per_rad,
                profile_acceleration_rad_s2=self._parameter(0x6083) / counts_per_rad,
                gains=gains,
            )
        return DriveCommand(DriveMode.TORQUE, 0.0, limit_nm, gains=gains)

    def _sample(self, measured: DriveState) -> None:
        """Actual values (0x6064, 0x606C, 0x6077, 0x6078, 0x2000) and statusword from `measured`."""
        values = self._values
        scales = self._scales()
        counts_per_rad = scales.counts_per_rad
        values[0x6064] = _wrap_int32(round(measured.angle_rad * counts_per_rad))
        values[0x606C] = max(
            -0x80000000, min(0x7FFFFFFF, round(measured.speed_rad_s * counts_per_rad))
        )
        values[0x6077] = max(
            -0x8000, min(0x7FFF, round(measured.torque_nm * 1000.0 / scales.rated_torque_nm))
        )
        values[0x6078] = max(
            -0x8000, min(0x7FFF, round(measured.current_a * 1000.0 / scales.rated_current_a))
        )
        values[0x2000] = max(
            -0x80000000, min(0x7FFFFFFF, round(measured.armature_voltage_v * 1000.0))
        )
        values[0x6041] = self._statusword(measured)

    def _statusword(self, measured: DriveState | None) -> int:
        _, bits = self.state.value
        word = bits | _SW_REMOTE
        if self.state in VOLTAGE_ENABLED:
            word |= _SW_VOLTAGE_ENABLED
        if self.state is State.OPERATION_ENABLED:
            mode = self._values[0x6061]
            if mode == MODE_PROFILE_POSITION:
                if self._values[0x6040] & _CW_NEW_SET_POINT:
                    word |= _SW_MODE_SPECIFIC
            else:
                word |= _SW_MODE_SPECIFIC
            if measured is not None and self._target_reached(mode, measured):
                word |= _SW_TARGET_REACHED
        return word

    def _target_reached(self, mode: int, measured: DriveState) -> bool:
        counts_per_rad = self._scales().counts_per_rad
        if mode in (MODE_PROFILE_POSITION, MODE_CSP):
            target = (
                self._set_point_rad
                if mode == MODE_PROFILE_POSITION
                else self._values[0x607A] / counts_per_rad
            )
            return abs(measured.angle_rad - target) * counts_per_rad <= self._parameter(0x6067)
        if mode == MODE_CSV:
            error_counts = abs(measured.speed_rad_s * counts_per_rad - self._values[0x60FF])
            return error_counts <= self._parameter(0x606D)
        return False

    # --- PDO payloads ---------------------------------------------------------------------

    def _store_rpdo(self, pdo: _Pdo, payload: bytes) -> None:
        for index, value in zip(pdo.objects, pdo.layout.unpack_from(payload), strict=True):
            self._values[index] = value
        if 0x6060 in pdo.objects:
            self._take_mode()

    def _take_mode(self) -> None:
        """Modes of operation (0x6060) shows in its display (0x6061) when the drive has the mode."""
        if self._values[0x6060] in SUPPORTED_MODES:
            self._values[0x6061] = self._values[0x6060]

    def _send_tpdo(self, pdo: _Pdo) -> None:
        kind = pdo.transmission_type
        if 1 <= kind <= 240 and self._sync_count % kind:
            return
        values = self._values
        message = self._tpdo_messages[pdo.cob_id]
        pdo.layout.pack_into(message.data, 0, *[values[index] for index in pdo.objects])
        if not 1 <= kind <= 240:
            payload = bytes(message.data)
            if self._last_sent.get(pdo.cob_id) == payload:
                return
            self._last_sent[pdo.cob_id] = payload
        self.bus.send(message)

    def _loop_gains(self) -> DriveLoopGains:
        gains = self._gains
        if gains is None:
            gains = DriveLoopGains(
                self._parameter(0x2010, 1), self._parameter(0x2010, 2), self._parameter(0x2010, 3)
            )
            self._gains = gains
        return gains

    # --- units -------------------------------------------------------------------------------

    def _sync_cob_id(self) -> int:
        return self._raw(0x1005) & 0x7FF


def _integer(value: object) -> int:
    """An object dictionary value that must be an integer (else the SDO transfer is refused)."""
    if not isinstance(value, int):
        raise SdoAbortedError(_ABORT_VALUE_RANGE)
    return value


def _wrap_int32(value: int) -> int:
    return (value + 0x80000000) % 0x100000000 - 0x80000000
