"""DAS16/330 driver against its register-file twin on the simulated ISA bus."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import das16_330
from drivers.das16_330 import (
    GAIN_CODE_RANGES_V,
    Das16Driver,
    Das16Params,
)
from drivers.errors import DeviceProtocolError, DeviceSilentError, FifoOverrunError
from drivers.sensors import AnalogScaling, bridge_scale
from sim_backend.twins.das16_330 import Das16Twin
from sim_backend.twins.isa_bus import IsaBus
from tests.twins.sources import FunctionSource, constant_source

BASE = 0x300


def make_card(
    source: FunctionSource, params: Das16Params | None = None, **twin_options: object
) -> tuple[Das16Driver, Das16Twin, IsaBus]:
    bus = IsaBus()
    twin = Das16Twin(source, **twin_options)  # type: ignore[arg-type]
    bus.attach(BASE, twin)
    driver = Das16Driver(bus, params or Das16Params())
    driver.open()
    return driver, twin, bus


def lsb(gain_code: int) -> float:
    low, high = GAIN_CODE_RANGES_V[gain_code]
    return (high - low) / 4096


@pytest.mark.parametrize("gain_code", sorted(GAIN_CODE_RANGES_V))
def test_known_voltages_read_back_within_one_step_of_every_range(gain_code: int) -> None:
    low, high = GAIN_CODE_RANGES_V[gain_code]
    volts = np.linspace(low + 0.01 * (high - low), high - 0.01 * (high - low), 16)
    driver, _, _ = make_card(constant_source(volts))
    driver.configure_scan(range(16), 1000.0, gain_code)
    driver.start()
    block = driver.read_block(20)
    assert block.volts.shape == (20, 16)
    assert np.all(np.abs(block.volts - volts) <= lsb(gain_code) / 2 + 1e-12)
    assert not block.saturated.any()


def test_a_known_force_reads_back_in_lbf_within_the_quantisation_step() -> None:
    scale = bridge_scale(2.0031e-3, 10.0, 499.2, 100_000.0)  # stand.toml thrust_rod, lbf
    force_lbf = 61_234.5
    driver, _, _ = make_card(constant_source([scale.to_volts(force_lbf)] + [0.0] * 15))
    driver.configure_scan([0], 5000.0, 8)
    driver.start()
    block = driver.read_block(10)
    force = AnalogScaling([scale]).to_units(block.volts)
    step_lbf = lsb(8) / scale.volts_per_unit
    assert np.all(np.abs(force - force_lbf) <= step_lbf / 2 + 1e-6)


def test_ssh16_gains_are_divided_out_and_clip_at_the_range() -> None:
    gains = (1, 10, 100, 200, 500, 1000) + (1,) * 10
    volts = [2.0, 0.5, 0.05, 0.02, 0.03, -0.02] + [0.0] * 10
    driver, _, _ = make_card(constant_source(volts), Das16Params(ssh_gains=gains), ssh_gains=gains)
    driver.configure_scan(range(6), 2000.0, 8)
    driver.start()
    block = driver.read_block(4)
    for column, gain in enumerate(gains[:4]):
        assert abs(block.volts[0, column] - volts[column]) <= lsb(8) / gain / 2 + 1e-12
    assert block.saturated.tolist() == [False, False, False, False, True, True]  # 15 V, -20 V
    assert block.codes[0, 4] == 4095 and block.codes[0, 5] == 0


def test_signals_beyond_the_range_clip_to_the_end_codes() -> None:
    driver, _, _ = make_card(constant_source([12.0, -12.0, 0.0] + [0.0] * 13))
    driver.configure_scan(range(3), 1000.0, 0)  # +/-5 V
    driver.start()
    block = driver.read_block(3)
    assert block.codes[:, 0].tolist() == [4095] * 3
    assert block.codes[:, 1].tolist() == [0] * 3
    assert block.codes[:, 2].tolist() == [2048] * 3
    assert block.saturated.tolist() == [True, True, False]


def test_sample_and_hold_freezes_every_input_at_the_start_of_the_scan() -> None:
    ramp = FunctionSource(lambda t: np.outer(t * 1000.0, np.ones(16)))  # 1 V/ms on every input
    driver, _, _ = make_card(ramp, ssh_gains=(1,) * 16)
    timing = driver.configure_scan(range(16), 500.0, 8)
    driver.start()
    block = driver.read_block(5)
    scan_times = (np.arange(5) * 16 + 1) / timing.conversion_rate_hz
    for column in range(16):
        assert np.allclose(block.volts[:, column], scan_times * 1000.0, atol=lsb(8))
    assert np.ptp(block.volts, axis=1).max() <= lsb(8)


def test_without_sample_and_hold_each_input_is_sampled_at_its_own_conversion() -> None:
    ramp = FunctionSource(lambda t: np.outer(t * 200.0, np.ones(16)))  # 0.2 V/ms
    driver, _, _ = make_card(ramp, ssh_gains=None)
    timing = driver.configure_scan(range(16), 100.0, 8)
    driver.start()
    block = driver.read_block(2)
    conversion_times = (np.arange(32) + 1) / timing.conversion_rate_hz
    assert np.allclose(block.volts.reshape(-1), conversion_times * 200.0, atol=lsb(8))


def test_droop_pulls_held_values_towards_zero_by_the_time_each_waits() -> None:
    droop_v_per_s = 2000.0  # exaggerated so the effect spans codes
    driver, _, _ = make_card(constant_source([5.0] * 16), droop_v_per_s=droop_v_per_s)
    timing = driver.configure_scan(range(16), 1000.0, 8)
    driver.start()
    held = driver.read_block(1).volts[0]
    expected = 5.0 - droop_v_per_s * np.arange(16) / timing.conversion_rate_hz
    assert np.allclose(held, expected, atol=lsb(8))


def test_long_blocks_are_drained_through_the_fifo_without_loss() -> None:
    counter = FunctionSource(lambda t: np.outer(np.sin(2 * np.pi * 50 * t), np.ones(16)) * 9)
    driver, twin, _ = make_card(counter, Das16Params(fifo_depth=64), fifo_depth=64)
    driver.configure_scan(range(13), 5000.0, 8)
    driver.start()
    first = driver.read_block(1000)
    second = driver.read_block(7)
    assert first.first_scan == 0 and second.first_scan == 1000
    assert first.volts.shape == (1000, 13)
    assert twin.time_s == pytest.approx(1007 * 13 / driver.timing.conversion_rate_hz, rel=1e-9)


def test_a_fifo_not_drained_in_time_overruns_and_the_driver_says_so() -> None:
    driver, _, bus = make_card(constant_source([1.0] * 16), fifo_depth=512)
    driver.configure_scan(range(16), 1000.0, 8)
    driver.start()
    driver.read_block(1)
    bus.wait_s(0.1)  # 100 scans = 1600 samples arrive with nobody reading
    with pytest.raises(FifoOverrunError, match=r"overrun"):
        driver.read_block(1)


def test_a_reader_that_falls_behind_keeps_the_fifo_empty_and_shows_its_backlog() -> None:
    # 16 inputs at 1 kHz fill the 512-sample FIFO in 32 ms; each read comes 20 ms after
    # the last and takes 1 ms of scans, so the backlog grows by 19 scans a read.
    driver, twin, bus = make_card(constant_source([1.0] * 16), fifo_depth=512)
    driver.configure_scan(range(16), 1000.0, 8)
    driver.start()
    driver.read_block(1)
    for read in range(1, 11):
        bus.wait_s(0.02)
        block = driver.read_block(1)
        assert block.first_scan == read, "no scan is lost or skipped"
        assert driver.backlog_scans == pytest.approx(19 * read, abs=1)
    assert twin.time_s == pytest.approx(0.201, abs=2e-3)


def test_channel_tags_out_of_sequence_are_reported() -> None:
    driver, _, bus = make_card(constant_source([1.0] * 16))
    driver.configure_scan(range(4), 1000.0, 8)
    driver.start()
    driver.read_block(1)
    bus.wait_s(2.5e-4)  # one conversion
    bus.inw(BASE)  # a stray read steals it
    with pytest.raises(DeviceProtocolError, match=r"out of sequence"):
        driver.read_block(2)


def test_a_pacer_that_never_runs_is_reported_silent() -> None:
    driver, _, bus = make_card(constant_source([0.0] * 16))
    driver.configure_scan(range(2), 1000.0, 8)
    bus.outb(BASE + 15, 0x70 | 0x0A)  # counter 1 reprogrammed to mode 5: no rate generator
    driver.start()
    with pytest.raises(DeviceSilentError, match=r"no conversions"):
        driver.read_block(1)


def test_the_mux_switch_must_match_the_configuration() -> None:
    bus = IsaBus()
    bus.attach(BASE, Das16Twin(constant_source([0.0] * 8), mux="differential"))
    with pytest.raises(DeviceProtocolError, match=r"8 differential"):
        Das16Driver(bus, Das16Params(mux="single-ended")).open()
    Das16Driver(bus, Das16Params(mux="differential")).open()


def test_no_card_at_the_base_address_is_reported() -> None:
    bus = IsaBus()
    bus.attach(0x320, Das16Twin(constant_source([0.0] * 16)))
    with pytest.raises(DeviceProtocolError, match=r"no CIO-DAS16/330 at 0x300"):
        Das16Driver(bus, Das16Params()).open()


def test_software_triggered_single_reads() -> None:
    volts = np.arange(16) * 0.5 - 4.0
    driver, _, _ = make_card(constant_source(volts))
    for number in (0, 7, 15):
        code, value = driver.read_input(number, 8)
        assert abs(value - volts[number]) <= lsb(8) / 2 + 1e-12
        assert code == round((volts[number] + 10) / lsb(8))


def test_single_reads_leave_the_scan_set_up() -> None:
    driver, _, _ = make_card(constant_source(np.full(16, 3.0)))
    driver.configure_scan(range(4), 1000.0, 8)
    driver.read_input(9, 0)
    driver.start()
    assert driver.read_block(2).volts.shape == (2, 4)


def test_only_the_asked_inputs_come_back_in_order() -> None:
    volts = np.arange(16, dtype=float) * 0.25
    driver, _, _ = make_card(constant_source(volts))
    driver.configure_scan([6, 2, 4], 1000.0, 8)
    driver.start()
    block = driver.read_block(2)
    assert block.inputs == (2, 4, 6)
    assert np.allclose(block.volts[0], volts[[2, 4, 6]], atol=lsb(8))


def test_an_undefined_gain_code_written_to_the_card_pegs_the_readings() -> None:
    driver, _, bus = make_card(constant_source(np.full(16, 1.0)))
    driver.configure_scan(range(2), 1000.0, 8)
    driver.start()
    bus.outb(BASE + 11, 12)
    assert driver.read_block(2).codes.max() == 0


def test_status_register_reports_switch_range_and_interrupt() -> None:
    driver, _, bus = make_card(constant_source(np.zeros(16)), fifo_depth=32)
    driver.configure_scan(range(16), 1000.0, 5)  # 0..5 V
    status = bus.inb(BASE + 8)
    assert status & 0x20 and status & 0x40 and not status & 0x10
    driver.start()
    bus.wait_s(0.002)
    assert bus.inb(BASE + 8) & 0x10  # half full
    bus.outb(BASE + 8, 0)
    assert not bus.inb(BASE + 8) & 0x10


def test_the_cards_four_digital_lines() -> None:
    driver, twin, _ = make_card(constant_source(np.zeros(16)), digital_inputs=0b1010)
    assert driver.read_digital_inputs() == 0b1010
    driver.write_digital_outputs(0b0110)
    assert twin.digital_outputs == 0b0110
    with pytest.raises(ValueError, match=r"^value: "):
        driver.write_digital_outputs(16)


def test_the_decode_kernel_is_ready_before_the_pacer_starts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """configure_scan calls it once, with the very types a paced read uses: no load on a read."""
    calls: list[tuple[object, ...]] = []
    decode = das16_330._decode_block

    def recording(*arguments: np.ndarray) -> bool:
        calls.append(tuple((a.dtype, a.ndim, a.flags.c_contiguous) for a in arguments))
        return bool(decode(*arguments))

    monkeypatch.setattr(das16_330, "_decode_block", recording)
    driver, _, _ = make_card(constant_source([0.5] * 16))
    driver.configure_scan([0, 1, 2], 5000.0, 8)
    assert len(calls) == 1, "the kernel ran in configure_scan, before start()"
    driver.start()
    driver.read_block(5)
    assert calls[1] == calls[0], "the read passes the types the kernel was readied for"
