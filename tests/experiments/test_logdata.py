"""What an analysis reads of its log: measured samples, not the ones read at a rail."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from experiments.logdata import LogData
from rig.record import ChannelSpec, ClockedGroup, RunRecorder
from rig.record.synthetic import synthetic_info, write_synthetic_run


def test_a_measured_series_leaves_out_the_samples_read_at_either_rail(tmp_path: Path) -> None:
    log = tmp_path / "run.h5"
    write_synthetic_run(log, 2.0, status="tripped")  # its codes sweep 0..4095 over and over
    with h5py.File(log, "r") as f:
        codes = f["raw/thrust_rod"][()]
        values = f["channels/thrust_rod"][()].astype(np.float64)
    railed = (codes == 0) | (codes == 4095)
    assert railed.sum() >= 4, "the synthetic log must hold rail codes for this test to mean much"
    with LogData(log) as data:
        t_s, kept = data.measured_series("thrust_rod")
        _, every = data.read_series("thrust_rod")
        _, windowed = data.measured_series("thrust_rod", 0.5, 1.5)
        _, control = data.measured_series("control/setpoint")
    assert kept.tolist() == values[~railed].tolist()
    assert len(every) == len(values)
    assert len(t_s) == len(kept) and len(windowed) < len(kept)
    assert len(control) > 0, "a series without raw codes is read as it is"


def test_raw_codes_cut_short_still_mark_the_rail_samples_they_cover(tmp_path: Path) -> None:
    log = tmp_path / "cut.h5"
    write_synthetic_run(log, 2.0, status="tripped")
    with h5py.File(log, "r+") as f:
        codes = f["raw/thrust_rod"][()]
        f["raw/thrust_rod"].resize((len(codes) - 1,))  # the last code never written
        values = f["channels/thrust_rod"][()].astype(np.float64)
    covered = np.isin(codes[:-1], (0, 4095))
    expected = np.concatenate([values[:-1][~covered], values[-1:]])
    with LogData(log) as data:
        _, kept = data.measured_series("thrust_rod")
    assert kept.tolist() == expected.tolist()


def held_log(path: Path) -> Path:
    """A 100 Hz series reading its own run time, held 1.0–1.5 s and 3.0–3.2 s."""
    group = ClockedGroup("control", "control", 100.0, [ChannelSpec("clock", "s", "float64")])
    with RunRecorder(path, synthetic_info("held"), [group]) as recorder:
        recorder.append("control", np.arange(500) / 100.0)
        for t_s, kind in ((1.0, "hold"), (1.5, "resume"), (3.0, "hold"), (3.2, "resume")):
            recorder.event(t_s, "info", kind, "operator", kind)
    return path


def test_the_plan_s_clock_stands_still_through_every_hold(tmp_path: Path) -> None:
    with LogData(held_log(tmp_path / "held.h5")) as data:
        assert data.held_spans() == [(1.0, 1.5), (3.0, 3.2)]
        assert data.plan_duration(0.5, 4.0) == pytest.approx(3.5 - 0.5 - 0.2)
        assert data.plan_end(0.5, 1.0) == pytest.approx(2.0)
        assert data.plan_end(0.5, 2.6) == pytest.approx(0.5 + 2.6 + 0.5 + 0.2)
        t_s, clock = data.plan_series("clock", 0.5, 0.0, 1.0)
        # a hold before the window's start moves nothing in it
        later_t_s, later = data.plan_series("clock", 2.0, 0.0, 0.5)
        # one the window starts in counts from its start
        inside_t_s, inside = data.plan_series("clock", 1.2, 0.0, 0.2)
    # the samples held are left out, and the plan's time runs on without them
    assert clock.tolist() == pytest.approx([*np.arange(50, 100) / 100, *np.arange(150, 200) / 100])
    assert t_s.tolist() == pytest.approx((np.arange(50, 150) / 100).tolist())
    assert later_t_s.tolist() == pytest.approx(later.tolist())
    assert later.tolist() == pytest.approx((np.arange(200, 250) / 100).tolist())
    assert inside.tolist() == pytest.approx((np.arange(150, 170) / 100).tolist())
    assert inside_t_s.tolist() == pytest.approx((np.arange(120, 140) / 100).tolist())
