"""The simulated stand: plant and world, a twin of every device, the same drivers on top."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from drivers.conditioner import ConditionerDriver, ConditionerParams
from drivers.das16_330 import Das16Driver
from drivers.dda06 import Dda06Driver
from drivers.drive402 import Cia402Driver
from drivers.transports.serial_line import open_serial_line
from rig.backends.common import cia402, das16, dda06, peak_torque_nm
from rig.backends.plant_parameters import plant_parameters
from rig.backends.stand_io import (
    ConditionerAdapter,
    DriveAdapter,
    DriverStand,
    TerminalOperator,
    conditioner_slots,
)
from rig.config import CONTROLLER_OK_LINE, ConditionerDevice, StandConfig
from rig.faults import FaultSpec
from sim_backend import start_drive_twin
from sim_backend.plant import Plant
from sim_backend.twins.conditioner import ConditionerSlot, ConditionerTwin
from sim_backend.twins.das16_330 import Das16Twin
from sim_backend.twins.dda06 import Dda06Twin
from sim_backend.twins.inprocess_can import InProcessBus
from sim_backend.twins.isa_bus import IsaBus
from sim_backend.world import Line, World, WorldWiring

_CHANNEL_NUMBERS = itertools.count(1)
#: How long the conditioner drivers wait for a twin's reply (it answers in well under 1 ms).
CONDITIONER_TIMEOUT_S = 0.2


class SimOperator(TerminalOperator):
    """The operator on the simulated stand: the world's hands, the terminal's answers."""

    def __init__(self, world: World) -> None:
        self.world = world

    def fit_cylinder(self, name: str) -> None:
        self.world.fit_cylinder(name)

    def set_article(self, article: str) -> None:
        self.world.set_article(article)

    def set_motor_coupling(self, engaged: bool) -> None:
        self.world.set_motor_coupling(engaged)

    def set_side_load(self, load_n: float) -> None:
        self.world.set_side_load(load_n)


def world_wiring(stand: StandConfig) -> WorldWiring:
    """Which DAQ input sees which sensor, which 8255 bit is which relay or switch."""
    daq_name, device, _ = das16(stand)
    analog = {channel.input: channel.name for channel in stand.scan_channels(daq_name)}
    outputs = {
        name: Line(line.port, line.bit, line.width)
        for name, line in stand.digital.items()
        if line.direction == "out"
    }
    inputs = {
        name: Line(line.port, line.bit, line.width)
        for name, line in stand.digital.items()
        if line.direction == "in"
    }
    slots: dict[str, list[str]] = {}
    for name, conditioner in stand.devices.items():
        if isinstance(conditioner, ConditionerDevice):
            names = [""] * conditioner.channels
            for channel in stand.channels.values():
                if channel.conditioner == name and channel.conditioner_channel is not None:
                    names[channel.conditioner_channel] = channel.name
            slots[name] = names
    valve = stand.outputs["valve_command"]
    amps_per_volt = valve.scale * (1.0 / 1000.0 if valve.units == "mA" else 1.0)
    return WorldWiring(
        analog_inputs=analog,
        n_inputs=device.inputs,
        valve_channel=valve.channel,
        valve_amps_per_volt=amps_per_volt,
        outputs=outputs,
        inputs=inputs,
        conditioner_slots=slots,
        pressure_switch_pa=stand.hydraulics.pump.pressure_switch_pa,
        controller_watchdog_s=(
            stand.safety.controller_watchdog_timeout_s
            if CONTROLLER_OK_LINE in stand.digital
            else None
        ),
    )


def build_sim_stand(
    stand: StandConfig, *, seed: int, faults: Sequence[FaultSpec], realtime: bool
) -> DriverStand:
    """The simulated stand with every driver over its twin."""
    plant = Plant(plant_parameters(stand), seed=seed)
    world = World(plant, world_wiring(stand), realtime=realtime)
    isa = IsaBus()
    _, das_device, das_params = das16(stand)
    isa.attach(
        das_device.base_address,
        Das16Twin(
            world,
            clock_hz=das_device.clock_hz,
            mux=das_device.mux,
            ssh_gains=das_params.ssh_gains or None,
            droop_v_per_s=das_device.sample_hold_droop_v_per_s,
            fifo_depth=das_params.fifo_depth,
        ),
    )
    _, aio_device, aio_params = dda06(stand)
    isa.attach(
        aio_device.base_address, Dda06Twin(world, world, output_range_v=aio_device.output_range_v)
    )
    daq = Das16Driver(isa, das_params)
    daq.open()
    aio = Dda06Driver(isa, aio_params)
    aio.open()
    channel = f"rig-sim-{next(_CHANNEL_NUMBERS)}"
    master_bus, drive_bus = InProcessBus(channel), InProcessBus(channel)
    drive_name, drive_device, drive_params = cia402(stand)
    twin = start_drive_twin(
        drive_bus,
        drive_device.node_id,
        world.drive,
        eds_path=stand.eds_path(drive_name),
        advance_on_sync=False,
    )
    world.attach_drive_twin(twin)
    drive = DriveAdapter(
        Cia402Driver(master_bus, drive_params),
        stand.gear.ratio,
        stand.motor.rated_torque_nm,
        peak_torque_nm(stand),
    )
    conditioner_drivers, conditioner_twins = {}, []
    for name, device in stand.devices.items():
        if not isinstance(device, ConditionerDevice):
            continue
        slots = _slots(stand, name, device.channels)
        conditioner_twin = ConditionerTwin(slots, world.conditioner_hooks(name), model=device.model)
        path = conditioner_twin.start()
        world.attach_conditioner(name, conditioner_twin)
        conditioner_twins.append(conditioner_twin)
        line = open_serial_line(
            path, device.transport.sim.model_dump().get("baudrate", 9600), CONDITIONER_TIMEOUT_S
        )
        conditioner_drivers[name] = ConditionerDriver(
            line,
            ConditionerParams(slots=device.channels, timeout_s=CONDITIONER_TIMEOUT_S),
            name=name,
        )
    for fault in faults:
        world.schedule_fault(fault.time_s, fault.kind, fault.channel, fault.value)

    def shut_down() -> None:
        twin.stop()
        for conditioner_twin in conditioner_twins:
            conditioner_twin.stop()
        master_bus.shutdown()
        drive_bus.shutdown()

    return DriverStand(
        "sim",
        stand,
        daq,
        aio,
        drive,
        ConditionerAdapter(conditioner_drivers, conditioner_slots(stand), background=realtime),
        SimOperator(world),
        overrun_s=lambda: world.tick_overrun_s,
        pace=world.pace_realtime,
        closers=[shut_down],
        clock=lambda: world.time_s,
    )


def _slots(stand: StandConfig, conditioner: str, count: int) -> list[ConditionerSlot]:
    """Each slot's gain and excitation from the channels wired to it."""
    slots = [ConditionerSlot() for _ in range(count)]
    for channel in stand.channels.values():
        if channel.conditioner != conditioner or channel.conditioner_channel is None:
            continue
        calibration = channel.calibration
        gain = getattr(calibration, "gain", 1.0)
        excitation = getattr(calibration, "excitation_v", 10.0)
        slots[channel.conditioner_channel] = ConditionerSlot(gain=gain, excitation_v=excitation)
    return slots
