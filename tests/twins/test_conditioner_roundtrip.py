"""Conditioner driver against its twin on a pty: requests, errors, silence, garbage, shunt cal."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from drivers.conditioner import ConditionerDriver, ConditionerParams, frame
from drivers.das16_330 import Das16Driver, Das16Params
from drivers.errors import ConditionerCommandError, DeviceProtocolError, DeviceSilentError
from drivers.sensors import bridge_scale, shunt_output_v
from drivers.transports.serial_line import open_serial_line
from sim_backend.twins.conditioner import ConditionerSlot, ConditionerTwin
from sim_backend.twins.das16_330 import Das16Twin
from sim_backend.twins.isa_bus import IsaBus
from tests.twins.sources import FunctionSource

#: stand.toml thrust_rod and thrust_bearing: 350 ohm bridges, 59 kohm shunts, 10 V excitation.
SLOTS = (ConditionerSlot(499.2, 10.0), ConditionerSlot(500.3, 10.0))
EXPECTED_SHUNT_V = (7.382, 7.398)


class BridgeRack:
    """ConditionerHooks over two bridges: a shunt adds its step if the bridge is whole."""

    def __init__(self) -> None:
        self.whole = [True, True]
        self.shunt = [False, False]
        self.offset_v = [0.0213, -0.0107]
        self.load_v = [0.0, 0.0]

    def set_shunt(self, slot: int, engaged: bool) -> None:
        self.shunt[slot] = engaged

    def auto_zero(self, slot: int) -> float:
        removed, self.offset_v[slot] = self.offset_v[slot], 0.0
        return removed

    def bridge_ok(self, slot: int) -> bool:
        return self.whole[slot]

    def output_v(self, slot: int) -> float:
        if not self.whole[slot]:
            return 10.5  # an open arm drives the amplifier to its rail
        step = shunt_output_v(350.0, 59_000.0, SLOTS[slot].excitation_v, SLOTS[slot].gain)
        return self.load_v[slot] + self.offset_v[slot] + (step if self.shunt[slot] else 0.0)


@pytest.fixture
def rack() -> BridgeRack:
    return BridgeRack()


@pytest.fixture
def twin(rack: BridgeRack) -> Iterator[ConditionerTwin]:
    twin = ConditionerTwin(SLOTS, rack, model="Sensotec BE 123 / 2a bridge amplifier rack")
    twin.start()
    yield twin
    twin.stop()


@pytest.fixture
def driver(twin: ConditionerTwin) -> Iterator[ConditionerDriver]:
    """A patient driver: a loaded test machine must not look like a silent rack."""
    line = open_serial_line(twin.port_path, 9600, timeout_s=2.0)
    yield ConditionerDriver(line, ConditionerParams(slots=2, timeout_s=2.0, retries=1))
    line.close()


@pytest.fixture
def impatient(twin: ConditionerTwin) -> Iterator[ConditionerDriver]:
    """A driver that gives up quickly, for the silent-rack case."""
    line = open_serial_line(twin.port_path, 9600, timeout_s=0.1)
    yield ConditionerDriver(line, ConditionerParams(slots=2, timeout_s=0.1, retries=1))
    line.close()


def test_identify_and_read_settings(driver: ConditionerDriver) -> None:
    identity = driver.identify()
    assert identity.model == "Sensotec BE 123 / 2a bridge amplifier rack"
    assert identity.slots == 2 and identity.firmware == "1.0"
    assert driver.read_gain(0) == 499.2 and driver.read_gain(1) == 500.3
    assert driver.read_excitation_v(1) == 10.0


def test_shunt_zero_and_status(driver: ConditionerDriver, rack: BridgeRack) -> None:
    driver.set_shunt(1, True)
    assert rack.shunt == [False, True]
    assert driver.status(1).shunt_engaged
    assert driver.auto_zero(0) == pytest.approx(0.0213)
    status = driver.status(0)
    assert status.bridge_ok and not status.shunt_engaged
    assert status.zero_offset_v == pytest.approx(0.0213)
    driver.set_shunt(1, False)
    assert rack.shunt == [False, False]


def test_errors_are_answered_as_errors(driver: ConditionerDriver, rack: BridgeRack) -> None:
    rack.whole[1] = False
    with pytest.raises(ConditionerCommandError, match=r"E4 bridge open") as caught:
        driver.auto_zero(1)
    assert caught.value.code == "E4"
    assert not driver.status(1).bridge_ok


def test_the_twin_refuses_bad_requests(twin: ConditionerTwin) -> None:
    assert twin.answer(b"$GAIN 7*00").startswith(b"$ERR E1")  # wrong checksum
    assert twin.answer(b"GAIN 0").startswith(b"$ERR E5")
    assert twin.answer(frame("FLY").rstrip()).startswith(b"$ERR E2")
    assert twin.answer(frame("GAIN 9").rstrip()).startswith(b"$ERR E3")
    assert twin.answer(frame("SHUNT 0 MAYBE").rstrip()).startswith(b"$ERR E3")
    assert twin.answer(frame("GAIN 0").rstrip()) == frame("OK GAIN 0 499.2")


def test_a_silent_rack_is_an_error_the_caller_sees(
    impatient: ConditionerDriver, driver: ConditionerDriver, twin: ConditionerTwin
) -> None:
    twin.silent = True
    with pytest.raises(DeviceSilentError, match=r"no reply in 2 attempts"):
        impatient.read_gain(0)
    twin.silent = False
    assert driver.read_gain(0) == 499.2


def test_a_garbled_reply_is_an_error_the_caller_sees(
    driver: ConditionerDriver, twin: ConditionerTwin
) -> None:
    twin.garbled = True
    with pytest.raises(DeviceProtocolError, match=r"only damaged replies"):
        driver.identify()


def test_bad_slot_is_refused_before_anything_is_sent(driver: ConditionerDriver) -> None:
    with pytest.raises(ValueError, match=r"^slot: .*0..1, got 2"):
        driver.read_gain(2)


def daq_on_rack(rack: BridgeRack) -> Das16Driver:
    """A DAS16 twin whose inputs 0 and 1 are the rack's two conditioner outputs."""
    source = FunctionSource(
        lambda t: np.column_stack(
            [np.full(t.size, rack.output_v(0)), np.full(t.size, rack.output_v(1))]
            + [np.zeros(t.size)] * 14
        )
    )
    bus = IsaBus()
    bus.attach(0x300, Das16Twin(source))
    daq = Das16Driver(bus, Das16Params())
    daq.open()
    daq.configure_scan([0, 1], 5000.0, 8)
    return daq


def measure(daq: Das16Driver, column: int) -> float:
    daq.start()
    volts = float(daq.read_block(50).volts[:, column].mean())
    daq.stop()
    return volts


def test_shunt_calibration_passes_on_good_bridges(
    driver: ConditionerDriver, rack: BridgeRack
) -> None:
    daq = daq_on_rack(rack)
    for slot in (0, 1):
        result = driver.shunt_calibration(
            slot, f"slot{slot}", lambda slot=slot: measure(daq, slot), EXPECTED_SHUNT_V[slot]
        )
        assert result.passed, result
        assert result.error_fraction < 0.002
    assert rack.shunt == [False, False]


def test_shunt_calibration_fails_on_a_broken_bridge(
    driver: ConditionerDriver, rack: BridgeRack
) -> None:
    daq = daq_on_rack(rack)
    rack.whole[0] = False
    result = driver.shunt_calibration(0, "thrust_rod", lambda: measure(daq, 0), EXPECTED_SHUNT_V[0])
    assert not result.passed
    assert result.note == "conditioner reports the bridge open"
    assert abs(result.measured_change_v) < 0.01
    assert rack.shunt == [False, False]


def test_the_stand_numbers_agree_with_the_shunt_formula() -> None:
    for slot, expected in enumerate(EXPECTED_SHUNT_V):
        computed = shunt_output_v(350.0, 59_000.0, 10.0, SLOTS[slot].gain)
        assert computed == pytest.approx(expected, rel=1e-3)
    assert bridge_scale(2.0031e-3, 10.0, 499.2, 100_000).to_volts(100_000) == pytest.approx(
        10.0, rel=1e-3
    )


def test_two_threads_asking_at_once_each_get_their_own_reply(
    driver: ConditionerDriver, rack: BridgeRack
) -> None:
    """The background status poll and a shunt check share the line during a paced run."""
    failures: list[Exception] = []

    def ask(request: Callable[[], object]) -> None:
        try:
            for _ in range(40):
                request()
        except Exception as exc:
            failures.append(exc)

    threads = [
        threading.Thread(target=ask, args=(lambda: driver.status(0),)),
        threading.Thread(target=ask, args=(lambda: driver.set_shunt(1, not rack.shunt[1]),)),
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60.0)
    assert failures == []
    assert rack.shunt == [False, False], "forty switchings of the shunt, each one answered"
