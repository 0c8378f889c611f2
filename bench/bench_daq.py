"""Device I/O throughput: DAS16/330 blocks from its twin, a control tick's I/O, a CAN cycle.

The DAS16 figures are the driver reading paced blocks through the simulated
ISA bus from the register-file twin (pacer, sample & hold, quantisation, FIFO
and channel-tag checks all included), with an analog source that costs
nothing, so they show what the device layer itself costs. The baseline is the
same quantise-and-decode arithmetic done in one numpy pass, and the target is
ten times the card's 330 kS/s. The CAN figure is one SYNC -> 3 TPDO -> 2 RPDO
cycle between the CiA 402 driver and the drive twin.
"""

from __future__ import annotations

import itertools

import can
import numpy as np

from bench.common import markdown_table, median_seconds
from drivers.das16_330 import Das16Driver, Das16Params
from drivers.dda06 import Dda06Driver, Dda06Params
from drivers.drive402 import Cia402Driver, Cia402Params, OperatingMode
from sim_backend import start_drive_twin
from sim_backend.ports import DriveCommand, DriveState
from sim_backend.twins.cia402_drive import DEFAULT_EDS
from sim_backend.twins.das16_330 import Das16Twin
from sim_backend.twins.dda06 import Dda06Twin
from sim_backend.twins.inprocess_can import InProcessBus
from sim_backend.twins.isa_bus import IsaBus

CARD_RATE_S_PER_S = 330_000.0
TARGET_S_PER_S = 10 * CARD_RATE_S_PER_S
FASTEST_SCAN_16_HZ = 312_500.0 / 16  # 10 MHz / (2 x 16), the fastest pacer within the rating
_channels = itertools.count()


class FreeSource:
    """An AnalogSource that returns slices of one precomputed array."""

    n_inputs = 16

    def __init__(self) -> None:
        rng = np.random.default_rng(0)
        self._volts = rng.uniform(-9.5, 9.5, size=(200_000, 16))

    def acquire(self, n_scans: int, scan_period_s: float, first_s: float) -> np.ndarray:
        return self._volts[:n_scans]

    def idle(self, duration_s: float) -> None:
        pass


class NullSink:
    def set_output_volts(self, channel: int, volts: float) -> None:
        pass


class QuietLines:
    def set_output_bits(self, port: str, value: int) -> None:
        pass

    def read_input_bits(self, port: str) -> int:
        return 0x07


class StillMotor:
    """A DriveActuator that costs nothing."""

    def __init__(self) -> None:
        self._state = DriveState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def command(self, command: DriveCommand) -> None:
        pass

    def state(self) -> DriveState:
        return self._state

    def advance(self, duration_s: float) -> None:
        pass


def _card(inputs: int, scan_rate_hz: float) -> Das16Driver:
    bus = IsaBus()
    bus.attach(0x300, Das16Twin(FreeSource(), droop_v_per_s=0.01))
    card = Das16Driver(bus, Das16Params())
    card.open()
    card.configure_scan(range(inputs), scan_rate_hz, 8)
    card.start()
    return card


def _numpy_baseline(samples: int) -> float:
    """Median time of the bare arithmetic: quantise volts to tagged words and decode them."""
    volts = FreeSource()._volts[: max(1, samples // 16)]

    def work() -> None:
        codes = np.clip(np.rint((volts + 10.0) * 204.8), 0, 4095).astype(np.uint16)
        words = (codes << 4) | np.arange(16, dtype=np.uint16)
        _ = (words >> 4) * (20.0 / 4096) - 10.0

    return median_seconds(work, repeats=7)


def daq_rows() -> list[list[object]]:
    """Block reads at the fastest pacer for 16 inputs, several block sizes."""
    rows: list[list[object]] = []
    for scans in (5, 50, 500, 5000):
        card = _card(16, FASTEST_SCAN_16_HZ)
        repeats = max(3, 20_000 // scans)

        def work(card: Das16Driver = card, scans: int = scans, repeats: int = repeats) -> None:
            for _ in range(repeats):
                card.read_block(scans)

        seconds = median_seconds(work, repeats=5) / repeats
        samples = scans * 16
        rate = samples / seconds
        baseline = _numpy_baseline(samples)
        rows.append(
            [
                f"{scans} x 16",
                seconds * 1e6,
                rate / 1e6,
                rate / TARGET_S_PER_S,
                baseline * 1e6,
                seconds / baseline,
            ]
        )
    return rows


def tick_row() -> list[object]:
    """One 1 kHz control tick's board I/O: 5 scans of 13 inputs, a D/A write, a DIO read."""
    card = _card(13, 5000.0)
    bus = card.port
    assert isinstance(bus, IsaBus)
    bus.attach(0x340, Dda06Twin(NullSink(), QuietLines()))
    board = Dda06Driver(bus, Dda06Params())
    board.open()
    repeats = 2000

    def work() -> None:
        for index in range(repeats):
            card.read_block(5)
            board.write_volts({0: (index % 100) * 0.05})
            board.read_port("B")

    seconds = median_seconds(work, repeats=5) / repeats
    return ["tick: 5 x 13 scans + D/A + DIO", seconds * 1e6, 1e-3 / seconds]


def can_rows() -> list[list[object]]:
    """One drive cycle over the in-process bus and over python-can's virtual interface."""
    rows: list[list[object]] = []
    for name in ("inprocess", "virtual"):
        channel = f"bench-daq-{next(_channels)}"
        if name == "inprocess":
            master_bus: can.BusABC = InProcessBus(channel)
            drive_bus: can.BusABC = InProcessBus(channel)
        else:
            master_bus = can.Bus(interface="virtual", channel=channel)
            drive_bus = can.Bus(interface="virtual", channel=channel)
        twin = start_drive_twin(drive_bus, actuator=StillMotor())
        driver = Cia402Driver(
            master_bus, Cia402Params(eds_path=DEFAULT_EDS, response_timeout_s=1.0)
        )
        driver.start()
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        driver.set_velocity_rad_s(10.0)
        repeats = 1000 if name == "inprocess" else 200

        def work(driver: Cia402Driver = driver, repeats: int = repeats) -> None:
            for _ in range(repeats):
                driver.cycle()

        seconds = median_seconds(work, repeats=5) / repeats
        rows.append([f"CAN cycle, {name} bus", seconds * 1e6, 1e-3 / seconds])
        driver.close()
        twin.stop()
        master_bus.shutdown()
        drive_bus.shutdown()
    return rows


def main() -> None:
    """Print the DAS16 block table and the per-tick / per-cycle table."""
    print(
        markdown_table(
            [
                "block (scans x inputs)",
                "us/block",
                "MS/s",
                "x (10 x 330 kS/s)",
                "numpy baseline us",
                "x baseline",
            ],
            daq_rows(),
        )
    )
    print()
    print(
        markdown_table(
            ["per tick / cycle", "us", "x real time at 1 kHz"], [tick_row(), *can_rows()]
        )
    )


if __name__ == "__main__":
    main()
