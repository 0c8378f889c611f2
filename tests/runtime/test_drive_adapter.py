"""The drive as the runner sees it: a disable that finds a way, a bus error that is the drive's."""

from __future__ import annotations

from typing import Any

import can
import pytest

from rig.backends.stand_io import DriveAdapter
from rig.stand import DeviceFaultError, DeviceSilentError


class CyclicDisableFails:
    """A CiA 402 driver whose cyclic exchange has broken; its SDO path still answers."""

    def __init__(self, state_after_sdo: str) -> None:
        self.state_after_sdo = state_after_sdo
        self.sdo_disables = 0

    def start(self) -> None:
        pass

    def disable(self) -> Any:
        raise RuntimeError("PDO mapping lost")

    def disable_over_sdo(self) -> str:
        self.sdo_disables += 1
        return self.state_after_sdo

    def set_velocity_rad_s(self, value: float) -> None:
        pass

    def transmit(self) -> None:
        raise can.CanOperationError("Transmit buffer full")


def adapter(driver: CyclicDisableFails) -> DriveAdapter:
    started = DriveAdapter(driver, 1.0, 330.0, 750.0)  # type: ignore[arg-type]
    started.start()
    return started


def test_a_cyclic_disable_that_fails_switches_the_drive_off_over_sdo() -> None:
    driver = CyclicDisableFails("SWITCH ON DISABLED")
    adapter(driver).disable()
    assert driver.sdo_disables == 1


def test_a_drive_still_on_after_both_paths_is_a_fault_naming_why() -> None:
    driver = CyclicDisableFails("OPERATION ENABLED")
    with pytest.raises(DeviceFaultError, match=r"still OPERATION ENABLED after a disable over SDO"):
        adapter(driver).disable()


def test_a_frame_the_bus_refuses_is_the_drive_gone_silent() -> None:
    with pytest.raises(DeviceSilentError, match="CAN: Transmit buffer full"):
        adapter(CyclicDisableFails("SWITCH ON DISABLED")).send(0.0)
