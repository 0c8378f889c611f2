"""Waveforms give their values, extremes and rates in closed form."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from rig.errors import RigInputError
from rig.waveforms import (
    DecayingOscillation,
    Hold,
    Jump,
    Profile,
    Pulse,
    Ramp,
    Scaled,
    Sequence,
    Sine,
    SineSweep,
    Trapezoid,
    Window,
    at,
    jumps,
    load_profile,
    peak,
    split_profile_source,
)


def test_ramp_rate_and_end() -> None:
    ramp = Ramp.at_rate(0.0, 30_000.0, 10_000.0)
    assert ramp.duration_s == pytest.approx(3.0)
    assert at(ramp, 1.5) == pytest.approx(15_000.0)
    assert ramp.max_rate() == pytest.approx(10_000.0)
    assert at(ramp, 10.0) == pytest.approx(30_000.0)


def test_sine_peak_rate_and_cycles() -> None:
    sine = Sine(mean=30_000.0, amplitude=5_000.0, frequency_hz=1.0, cycles=10)
    assert sine.duration_s == pytest.approx(10.0)
    assert peak(sine) == pytest.approx(35_000.0)
    assert sine.max_rate() == pytest.approx(2 * math.pi * 5_000.0)
    assert at(sine, 0.25) == pytest.approx(35_000.0)


def test_sweep_rate_uses_top_frequency() -> None:
    sweep = SineSweep(0.0, 0.65, 0.5, 6.0, 20.0)
    assert sweep.max_rate() == pytest.approx(2 * math.pi * 6.0 * 0.65)
    t = np.linspace(0, 20, 200_001)
    measured = np.max(np.abs(np.diff(sweep.value(t)) / np.diff(t)))
    assert 0.97 * sweep.max_rate() < measured <= sweep.max_rate()


def test_decaying_oscillation_with_peak() -> None:
    shock = DecayingOscillation.with_peak(80_000.0, 6.0, 0.15, 1.0)
    low, high = shock.extremes()
    assert max(abs(low), high) == pytest.approx(80_000.0, rel=1e-6)
    t = np.linspace(0, 1, 400_001)
    values = shock.value(t)
    assert np.max(np.abs(values)) == pytest.approx(80_000.0, rel=1e-4)
    measured_rate = np.max(np.abs(np.diff(values) / np.diff(t)))
    assert measured_rate == pytest.approx(shock.max_rate(), rel=1e-3)
    assert abs(at(shock, 1.0)) < 0.01 * 80_000.0, "it has died away by the end"


def test_trapezoid_levels_and_edges() -> None:
    trapezoid = Trapezoid(low=-6.0, high=6.0, period_s=4.0, rise_s=0.5, cycles=3)
    assert trapezoid.duration_s == pytest.approx(12.0)
    assert at(trapezoid, 0.0) == pytest.approx(-6.0)
    assert at(trapezoid, 1.0) == pytest.approx(6.0)
    assert at(trapezoid, 3.0) == pytest.approx(-6.0)
    assert trapezoid.max_rate() == pytest.approx(24.0)
    with pytest.raises(RigInputError):
        Trapezoid(0, 1, period_s=1.0, rise_s=0.6, cycles=1)


def test_a_blended_ramp_speeds_up_and_slows_down_evenly() -> None:
    """0 to 1 in 1 s with 0.2 s blends: cruise 1/0.8 = 1.25 /s, 6.25 /s^2 at either end."""
    move = Ramp(0.0, 1.0, 1.0, blend_s=0.2)
    expected = {0.0: 0.0, 0.1: 0.03125, 0.2: 0.125, 0.5: 0.5, 0.8: 0.875, 0.9: 0.96875, 1.0: 1.0}
    for t_s, value in expected.items():
        assert at(move, t_s) == pytest.approx(value, abs=1e-12)
    t = np.linspace(0.0, 1.0, 100_001)
    values = move.value(t)
    assert [move.sample(float(x)) for x in t[::997]] == pytest.approx(values[::997], abs=1e-12)
    speed = np.diff(values) / np.diff(t)
    assert speed.max() == pytest.approx(move.max_rate(), rel=1e-4) and move.max_rate() == 1.25
    assert speed[0] == pytest.approx(0.0, abs=1e-3) and speed[-1] == pytest.approx(0.0, abs=1e-3)
    acceleration = np.diff(speed) / np.diff(t[1:])
    assert np.abs(acceleration).max() == pytest.approx(6.25, rel=1e-3), "no step in the speed"
    with pytest.raises(RigInputError, match="blends"):
        Ramp(0.0, 1.0, 1.0, blend_s=0.6)


def test_a_blended_trapezoid_is_blended_ramps_with_dwells() -> None:
    trapezoid = Trapezoid(-1.0, 1.0, period_s=3.0, rise_s=1.0, cycles=2, blend_s=0.2)
    out = Ramp(-1.0, 1.0, 1.0, blend_s=0.2)
    back = Ramp(1.0, -1.0, 1.0, blend_s=0.2)
    for t_s in np.linspace(0.0, 6.0, 241):
        phase = t_s % 3.0 if t_s < 6.0 else 3.0
        if phase <= 1.0:
            expected = out.sample(phase)
        elif phase < 1.5:
            expected = 1.0
        elif phase <= 2.5:
            expected = back.sample(phase - 1.5)
        else:
            expected = -1.0
        assert at(trapezoid, float(t_s)) == pytest.approx(expected, abs=1e-12)
    t = np.linspace(0.0, 6.0, 6001)
    assert trapezoid.value(t) == pytest.approx([trapezoid.sample(float(x)) for x in t], abs=1e-12)
    assert trapezoid.max_rate() == pytest.approx(2.0 / 0.8)
    with pytest.raises(RigInputError, match="blends"):
        Trapezoid(0.0, 1.0, period_s=3.0, rise_s=1.0, cycles=1, blend_s=0.7)


def test_sequence_joins_parts() -> None:
    plan = Sequence((Ramp(0, 10, 1.0), Hold(10, 2.0), Ramp(10, 0, 1.0)))
    assert plan.duration_s == pytest.approx(4.0)
    assert at(plan, 2.0) == pytest.approx(10.0)
    assert at(plan, 3.5) == pytest.approx(5.0)
    assert plan.extremes() == (0, 10)


def test_a_sequence_whose_parts_meet_has_no_jump() -> None:
    # the sine ends at 10 only to rounding (9.999999999999996)
    joined = Sequence((Ramp(0, 10, 1.0), Sine(10, 5, 2.0, 3), Hold(10, 1.0)))
    assert joined.jumps() == ()


def test_jumps_are_found_where_parts_do_not_meet_and_left_out_of_the_rate() -> None:
    inner = Sequence((Hold(0.0, 1.0), Hold(4.0, 1.0)))
    outer = Sequence((Ramp(0.0, 2.0, 2.0), inner))
    assert jumps(outer) == (Jump(2.0, 2.0, 0.0), Jump(3.0, 0.0, 4.0))
    assert outer.max_rate() == pytest.approx(1.0)
    assert jumps(Scaled(outer, -2.0)) == (Jump(2.0, -4.0, 0.0), Jump(3.0, 0.0, -8.0))
    assert jumps(Window(outer, 2.5, 1.0)) == (Jump(0.5, 0.0, 4.0),)
    assert jumps(Window(outer, 3.5, 0.5)) == ()
    assert jumps(Trapezoid(0.0, 1.0, 1.0, 0.1, 3)) == ()


def test_profile_from_csv(tmp_path: Path) -> None:
    path = tmp_path / "profile.csv"
    path.write_text("t_s,position_in\n0,0\n1,2\n3,-2\n")
    profile = load_profile(path, "position_in", scale=0.0254)
    assert profile.duration_s == pytest.approx(3.0)
    assert at(profile, 0.5) == pytest.approx(0.0254)
    assert profile.max_rate() == pytest.approx(2 * 0.0254)
    assert profile.resampled(10.0).times_s.size == 31


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x,y\n0,1\n", "t_s"),
        ("t_s,v\n0,1\n0,2\n", "increase"),
        ("t_s,v\n0,a\n", "line 2: a profile value is not a number"),
        ("t_s,v\n0,1\n1,2,3\n", "line 3 has 3 fields; expected 2, as in the header"),
        ("t_s,v\n0,1\n1\n", "line 3 has 1 field; expected 2"),
    ],
)
def test_bad_profile_is_input_error(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RigInputError, match=message):
        load_profile(path, "v")


def test_a_profile_csv_saved_with_a_byte_order_mark_keeps_its_t_s_header(tmp_path: Path) -> None:
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbft_s,v\r\n0,1\r\n1,3\r\n")
    assert load_profile(path, "v").values.tolist() == [1.0, 3.0]


def test_a_folder_named_as_a_profile_is_called_a_folder(tmp_path: Path) -> None:
    (tmp_path / "ascent.csv").mkdir()
    with pytest.raises(RigInputError, match=r"ascent.csv: is a folder \(expected a profile file"):
        load_profile(tmp_path / "ascent.csv", "v")


def write_series(path: Path, dataset: str, values: np.ndarray, units: str) -> None:
    with h5py.File(path, "w") as log:
        series = log.create_dataset(dataset, data=values)
        series.attrs.update({"rate_hz": 100.0, "t0_s": 0.5, "units": units})


def test_profile_from_an_hdf5_series_keeps_its_clock(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    write_series(path, "/channels/axial_position", np.array([0.0, 1.0, 2.0, 1.0]), "in")
    source, dataset = split_profile_source(f"{path}:/channels/axial_position")
    assert (source, dataset) == (path, "/channels/axial_position")
    profile = load_profile(source, dataset, scale=0.0254, units="in")
    assert profile.times_s[0] == pytest.approx(0.5) and profile.duration_s == pytest.approx(0.03)
    assert profile.max_rate() == pytest.approx(100 * 0.0254)
    assert split_profile_source("plain.csv") == (Path("plain.csv"), None)


@pytest.mark.parametrize(
    ("dataset", "units", "message"),
    [("/channels/nothing", "in", "no one-dimensional dataset"), ("/channels/x", "lbf", "'in'")],
)
def test_bad_hdf5_profile_is_input_error(
    tmp_path: Path, dataset: str, units: str, message: str
) -> None:
    path = tmp_path / "run.h5"
    write_series(path, "/channels/x", np.arange(5.0), "in")
    with pytest.raises(RigInputError, match=message):
        load_profile(path, dataset, units=units)


def test_a_csv_profile_that_is_not_text_is_input_error(tmp_path: Path) -> None:
    path = tmp_path / "binary.csv"
    path.write_bytes(b"t_s,v\n0,\xff\n")
    with pytest.raises(RigInputError, match="cannot be read as a CSV text file"):
        load_profile(path, "v")


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ({"data": np.array([b"a", b"b"])}, "holds |S1, expected numbers"),
        ({"attrs": {"rate_hz": "fast"}}, "its rate_hz attribute is 'fast', not a number"),
        ({"attrs": {"rate_hz": np.array([1.0, 2.0])}}, "its rate_hz attribute is"),
        ({"attrs": {"t0_s": np.inf}}, "its t0_s attribute is not finite"),
        ({"attrs": {"units": np.array([1, 2])}}, "its units attribute is not text"),
    ],
)
def test_an_hdf5_profile_of_the_wrong_kind_is_input_error(
    tmp_path: Path, damage: dict[str, Any], message: str
) -> None:
    path = tmp_path / "run.h5"
    with h5py.File(path, "w") as log:
        series = log.create_dataset("/p", data=damage.get("data", np.arange(5.0)))
        series.attrs.update({"rate_hz": 100.0, "t0_s": 0.0, "units": "in"})
        series.attrs.update(damage.get("attrs", {}))
    with pytest.raises(RigInputError, match=re.escape(message)):
        load_profile(path, "/p", units="in")


def test_pulse_peak_and_rate() -> None:
    pulse = Pulse(100_000.0, 0.04, 0.2)
    assert pulse.duration_s == pytest.approx(0.24)
    assert at(pulse, 0.02) == pytest.approx(100_000.0)
    assert at(pulse, 0.1) == 0.0
    assert pulse.max_rate() == pytest.approx(math.pi * 100_000.0 / 0.04)


def test_window_plays_a_stretch_of_its_source() -> None:
    window = Window(Ramp(0.0, 10.0, 10.0), start_s=2.0, duration_s=3.0)
    assert at(window, 0.0) == pytest.approx(2.0)
    assert at(window, 3.0) == pytest.approx(5.0)
    assert window.extremes() == pytest.approx((2.0, 5.0))


def test_a_window_s_rate_is_the_steepest_inside_it_not_its_source_s() -> None:
    """At rest, then a 20-per-second ramp: a window on the rest has no rate, one on both has it."""
    profile = Profile(np.array([0.0, 2.0, 2.5, 4.0]), np.array([1.0, 1.0, 11.0, 11.0]))
    assert Window(profile, 0.0, 1.5).max_rate() == 0.0
    assert Window(profile, 1.0, 2.0).max_rate() == pytest.approx(20.0)
    assert Window(profile, 0.0, 4.0).max_rate() == pytest.approx(20.0)
    # a one-point spike of a 5 kHz recording, seen through a unit change: 2 per 0.2 ms
    times = np.arange(0, 1.0, 2e-4)
    spiked = np.where(np.arange(times.size) == 2501, 1.0, 0.0)
    assert Window(Scaled(Profile(times, spiked), 2.0), 0.1, 0.8).max_rate() == pytest.approx(
        2.0 / 2e-4
    )
    # a jump is no rate: a window across one keeps the slopes either side of it
    stepped = Sequence((Ramp(0.0, 1.0, 1.0), Hold(5.0, 1.0)))
    assert Window(stepped, 0.5, 1.0).max_rate() == pytest.approx(1.0)
    # ... and one steep part just after a jump, shorter than the grid, is still seen
    kicked = Sequence((Hold(0.0, 1.0), Ramp(5.0, 10.0, 1e-4), Hold(10.0, 1.0)))
    assert Window(kicked, 0.5, 1.0).max_rate() == pytest.approx(5e4)
    # a trapezoid's corners are breakpoints too: its 0.1 ms edges are not flattened
    fast_edges = Trapezoid(0.0, 1.0, 0.01, 1e-4, 10)
    assert Window(fast_edges, 0.001, 0.05).max_rate() == pytest.approx(1e4)
    # a sine's slope 2π·cos(2πt), steepest at the window's start; sampled every 0.5 ms
    sine = Sine(0.0, 1.0, 1.0, 2.0)
    assert Window(sine, 0.2, 0.1).max_rate() == pytest.approx(
        2 * math.pi * math.cos(2 * math.pi * 0.2), rel=1e-2
    )


@pytest.mark.parametrize(
    "waveform",
    [
        Hold(3.0, 2.0),
        Ramp(-1.0, 4.0, 2.5),
        Sine(1.0, 2.0, 1.7, 3.5),
        Sine(0.0, 2.0, 3.0, 6.0, taper_cycles=1.0),
        SineSweep(0.0, 1.0, 0.5, 4.0, 3.0),
        DecayingOscillation(5.0, 6.0, 0.2, 1.0, 0.5),
        Pulse(10.0, 0.04, 0.3),
        Trapezoid(-2.0, 3.0, 1.2, 0.3, 3),
        Sequence((Ramp(0, 10, 1.0), Hold(10, 0.5), Sine(10, 2, 2.0, 2))),
        Window(Sequence((Ramp(0, 10, 1.0), Hold(10, 0.5))), 0.5, 0.8),
    ],
)
def test_scalar_sample_matches_vector_value(waveform) -> None:  # type: ignore[no-untyped-def]
    times = np.linspace(-0.1, waveform.duration_s + 0.1, 397)
    scalar = np.array([waveform.sample(float(t)) for t in times])
    assert scalar == pytest.approx(waveform.value(times), abs=1e-9)


def test_tapered_sine_starts_and_ends_at_rest() -> None:
    sine = Sine(0.0, 1.0, 2.0, 8, taper_cycles=1.0)
    t = np.linspace(0, sine.duration_s, 80_001)
    velocity = np.gradient(sine.value(t), t)
    assert abs(velocity[0]) < 0.01 * sine.max_rate()
    assert abs(velocity[-1]) < 0.01 * sine.max_rate()
    assert peak(sine) == pytest.approx(1.0)
    assert sine.max_rate() == pytest.approx(np.max(np.abs(velocity)), rel=1e-3)


@pytest.mark.parametrize(
    ("frequency_hz", "decay_time_s", "duration_s"),
    [(6.0, 0.15, 0.75), (0.1, 0.01, 0.05), (0.5, 0.01, 0.05), (40.0, 2.0, 0.013)],
)
def test_decaying_oscillation_peak_is_exact_whatever_its_time_scales(
    frequency_hz: float, decay_time_s: float, duration_s: float
) -> None:
    ringing = DecayingOscillation.with_peak(80_000.0, frequency_hz, decay_time_s, duration_s)
    fine = ringing.value(np.linspace(0.0, duration_s, 2_000_001))
    low, high = ringing.extremes()
    assert (low, high) == pytest.approx((fine.min(), fine.max()), rel=1e-6, abs=1e-6)
    assert max(abs(low), abs(high)) == pytest.approx(80_000.0, rel=1e-9)
    slope = np.abs(np.gradient(fine, duration_s / 2_000_000))
    assert ringing.max_rate() == pytest.approx(slope.max(), rel=1e-3)


def test_a_window_of_a_recorded_profile_sees_a_spike_between_its_grid_points() -> None:
    times = np.arange(0.0, 2.0, 1 / 5000)
    values = np.full(times.size, 10_000.0)
    values[5001] = 90_000.0  # one sample, at 1.0002 s
    window = Window(Profile(times, values), 0.5, 1.0)
    assert window.extremes() == (10_000.0, 90_000.0)


@pytest.mark.parametrize(
    "build",
    [
        lambda: Ramp(0.0, 1.0, math.nan),
        lambda: Ramp.at_rate(0.0, 1.0, math.nan),
        lambda: Sine(0.0, 1.0, math.nan, 3),
        lambda: SineSweep(0.0, 1.0, 1.0, math.nan, 2.0),
        lambda: DecayingOscillation(1.0, 5.0, math.nan, 1.0),
        lambda: Pulse(1.0, math.nan),
        lambda: Hold(math.inf, 1.0),
        lambda: Hold(0.0, -1.0),
        lambda: Window(Hold(0.0, 1.0), 0.0, -0.5),
    ],
)
def test_a_waveform_with_a_nan_or_negative_time_is_refused(build: Callable[[], object]) -> None:
    with pytest.raises(RigInputError):
        build()


@pytest.mark.parametrize(
    ("cycles", "taper"), [(10, 2), (2, 1), (3, 1.5), (1.6, 0.5), (2.25, 0.1), (1.789, 0.0063)]
)
def test_tapered_sine_extremes_and_rate_match_a_fine_grid(cycles: float, taper: float) -> None:
    sine = Sine(1.0, 2.0, 3.0, cycles, taper)
    t_s = np.linspace(0.0, sine.duration_s, 2_000_001)
    fine = sine.value(t_s)
    assert sine.extremes() == pytest.approx((fine.min(), fine.max()), abs=1e-9)
    assert sine.max_rate() == pytest.approx(np.abs(np.gradient(fine, t_s)).max(), rel=1e-3)


def test_a_sine_of_a_hundred_million_cycles_is_described_without_sampling_them_all() -> None:
    sine = Sine(0.0, 1.0, 5.0, 100_000_000, 2)
    assert sine.extremes() == (-1.0, 1.0)
    assert sine.max_rate() == pytest.approx(2 * math.pi * 5.0, rel=1e-3)
    no_plateau = Sine(0.0, 1.0, 5.0, 100_000_000, 50_000_000)
    assert no_plateau.extremes() == pytest.approx((-1.0, 1.0), abs=1e-6)
