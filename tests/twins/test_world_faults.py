"""Device faults the simulated world injects, at their simulated times."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rig.backends.plant_parameters import plant_parameters
from rig.backends.sim import world_wiring
from rig.config import load_stand
from sim_backend.plant import Plant
from sim_backend.world import World

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
PSI_PA = 6894.757293168


class DriveTwinDouble:
    """Records what the world does to the drive twin, with the simulated time of each call."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.calls: list[tuple[str, float]] = []

    def inject_fault(self, code: int) -> None:
        self.calls.append((f"fault 0x{code:04X}", self.world.time_s))

    def set_silent(self, silent: bool) -> None:
        self.calls.append((f"silent {silent}", self.world.time_s))

    def link_loss_detection_s(self) -> float:
        return 0.003

    def lose_link(self) -> None:
        self.calls.append(("link lost", self.world.time_s))

    def run_unattended(self) -> None:
        self.calls.append(("on its own", self.world.time_s))


def test_a_silenced_drive_notices_its_lost_master_after_its_detection_time() -> None:
    stand = load_stand(STAND)
    world = World(Plant(plant_parameters(stand)), world_wiring(stand))
    twin = DriveTwinDouble(world)
    world.attach_drive_twin(twin)
    world.schedule_fault(0.0105, "can-silence", None, None)
    while world.time_s < 0.02:
        world.acquire(1, 5e-4, 5e-4)
    (silenced, silenced_at), (noticed, noticed_at), *after = twin.calls
    assert silenced == "silent True" and noticed == "link lost"
    # from then on the drive finishes its reaction by itself, scan by scan
    assert [call for call, _ in after] == ["on its own"] * round((0.02 - 0.0130) / 5e-4)
    # each is applied as the 0.5 ms scan that reaches its time (0.0105 s, 0.0135 s) begins
    assert silenced_at == pytest.approx(0.0100, abs=1e-9)
    assert noticed_at == pytest.approx(0.0130, abs=1e-9)


def _pressurised_world(stand_watchdog_s: float | None) -> World:
    """A world with the pump loaded for 1 s, the controller pulsing its line every 12 ms."""
    stand = load_stand(STAND)
    wiring = replace(world_wiring(stand), controller_watchdog_s=stand_watchdog_s)
    world = World(Plant(plant_parameters(stand), seed=5), wiring)
    port_a = 0b011  # pump_run (bit 0) and unload_valve (bit 1), controller_ok (bit 3) low
    for tick in range(1000):
        if tick % 12 == 0:
            port_a ^= 0b1000
        world.set_output_bits("A", port_a)
        world.acquire(1, 1e-3, 1e-3)
    return world


@pytest.mark.parametrize("first_s", [1e-3, 0.4e-3], ids=["drop-on-a-scan", "drop-between-scans"])
def test_the_watchdog_relay_drops_the_pump_out_when_the_controller_stops_pulsing(
    first_s: float,
) -> None:
    watched, unwatched = _pressurised_world(0.05), _pressurised_world(None)
    assert watched.relay_closed and watched.plant.supply_pressure_pa > 2000 * PSI_PA
    last_pulse_s = 0.996  # tick 996 was the last multiple of 12; the controller then hangs
    drop_s = last_pulse_s + 0.05
    supply = list(world_wiring(load_stand(STAND)).analog_inputs.values()).index("pressure_supply")
    # 0.3 s in one block, as after an overrun
    hung = watched.acquire(300, 1e-3, first_s)[:, supply]
    running_on = unwatched.acquire(300, 1e-3, first_s)[:, supply]
    assert not watched.relay_closed
    scans_s = 1.0 + first_s + np.arange(300) * 1e-3
    first_apart = int(np.flatnonzero(hung != running_on)[0])
    # the first scan after the drop is the first to see it, wherever the drop falls
    assert scans_s[first_apart] == pytest.approx(scans_s[scans_s > drop_s + 1e-9][0], abs=1e-9)
    assert watched.plant.supply_pressure_pa < 500 * PSI_PA  # vented to tank by the released valve
    assert unwatched.plant.supply_pressure_pa > 2000 * PSI_PA


def test_the_watchdog_relay_stays_open_until_the_first_pulse() -> None:
    stand = load_stand(STAND)
    world = World(Plant(plant_parameters(stand)), world_wiring(stand))
    world.set_output_bits("A", 0b011)  # pump on and loaded, but no pulse yet
    world.idle(0.5)
    assert not world.relay_closed and world.plant.supply_pressure_pa < 100 * PSI_PA
    world.set_output_bits("A", 0b1011)
    world.idle(0.04)  # inside the drop-out time: the pump runs
    assert world.relay_closed and world.plant.supply_pressure_pa > 1000 * PSI_PA
    world.idle(0.5)  # one pulse only: the relay drops out 50 ms after it
    assert not world.relay_closed
