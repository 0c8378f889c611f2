"""Device faults the simulated world injects, at their simulated times."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.backends.plant_parameters import plant_parameters
from rig.backends.sim import world_wiring
from rig.config import load_stand
from sim_backend.plant import Plant
from sim_backend.world import World

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"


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
        world.acquire(1, 5e-4)
    (silenced, silenced_at), (noticed, noticed_at), *after = twin.calls
    assert silenced == "silent True" and noticed == "link lost"
    # from then on the drive finishes its reaction by itself, scan by scan
    assert [call for call, _ in after] == ["on its own"] * round((0.02 - 0.0130) / 5e-4)
    # each is applied as the 0.5 ms scan that reaches its time (0.0105 s, 0.0135 s) begins
    assert silenced_at == pytest.approx(0.0100, abs=1e-9)
    assert noticed_at == pytest.approx(0.0130, abs=1e-9)
