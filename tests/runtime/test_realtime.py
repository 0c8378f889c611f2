"""Real-time pacing: the simulated stand keeps the wall clock's pace; tick lateness is measured."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import pytest

from rig.backends import build_stand as sim_stand
from rig.backends.plant_parameters import plant_parameters
from rig.backends.sim import world_wiring
from rig.config import load_stand
from rig.planning import RunRequest
from rig.runner import Runner
from rig.sequence import Plan, hold
from rig.session import run
from rig.tick_lateness import BIN_S, TickLateness
from sim_backend.plant import Plant
from sim_backend.world import World
from tests.runtime.fake_stand import FakeStand
from tests.runtime.test_runner import options as runner_options

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"

SHORT_TRACKING = (
    "mean_force=10 kip",
    "amplitude=2 kip",
    "frequency=2 Hz",
    "cycles=2",
    "hold_time=0.2 s",
)


class SteppedClock:
    """A wall clock the test sets by hand."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_lateness_is_measured_from_the_closest_tick_and_summarised() -> None:
    clock = SteppedClock()
    lateness = TickLateness(clock=clock)
    late_by_s = [0.0] * 98 + [0.002, 0.004]
    for tick, late_s in enumerate(late_by_s):
        clock.now_s = 100.0 + tick * 1e-3 + late_s
        lateness.tick_done(5.0 + tick * 1e-3)
    summary = lateness.summary()
    assert summary is not None
    assert summary.ticks == 100
    assert summary.median_ms == pytest.approx(0.0, abs=BIN_S * 1e3)
    assert summary.p99_ms == pytest.approx(2.0, abs=BIN_S * 1e3)
    assert summary.max_ms == pytest.approx(4.0)


def test_a_first_tick_that_came_late_is_late_itself_and_hides_no_other() -> None:
    """The stand's clock ran 9 ms before the first tick; later ticks are on time but one."""
    clock = SteppedClock()
    lateness = TickLateness(clock=clock)
    late_by_s = [0.009] + [0.0] * 98 + [0.004]
    for tick, late_s in enumerate(late_by_s):
        clock.now_s = 100.0 + tick * 1e-3 + late_s
        lateness.tick_done(5.0 + tick * 1e-3)
    summary = lateness.summary()
    assert summary is not None
    assert summary.median_ms == pytest.approx(0.0, abs=BIN_S * 1e3)
    assert summary.max_ms == pytest.approx(9.0)
    assert summary.p99_ms == pytest.approx(4.0, abs=BIN_S * 1e3)


@pytest.mark.parametrize("first_late_s", [0.6, 2.5])
def test_a_first_tick_later_than_the_histogram_spans_still_leaves_the_rest_on_time(
    first_late_s: float,
) -> None:
    clock = SteppedClock()
    lateness = TickLateness(clock=clock)
    for tick in range(100):
        clock.now_s = 100.0 + tick * 1e-3 + (first_late_s if tick == 0 else 0.0)
        lateness.tick_done(5.0 + tick * 1e-3)
    summary = lateness.summary()
    assert summary is not None
    assert summary.median_ms == pytest.approx(0.0, abs=BIN_S * 1e3)
    assert summary.p99_ms == pytest.approx(0.0, abs=BIN_S * 1e3)
    assert summary.max_ms == pytest.approx(first_late_s * 1e3)


def test_a_loop_that_falls_behind_shows_growing_lateness() -> None:
    clock = SteppedClock()
    lateness = TickLateness(clock=clock)
    for tick in range(1000):
        clock.now_s = 100.0 + tick * 1.1e-3
        lateness.tick_done(tick * 1e-3)
    summary = lateness.summary()
    assert summary is not None
    assert summary.max_ms == pytest.approx(99.9, rel=1e-6)
    assert summary.median_ms == pytest.approx(50.0, abs=0.1)


def test_no_lateness_before_the_first_tick() -> None:
    assert TickLateness().summary() is None


def test_realtime_run_keeps_wall_clock_pace_and_reports_its_lateness(tmp_path: Path) -> None:
    request = RunRequest(
        "load_tracking", overrides=SHORT_TRACKING, out_dir=str(tmp_path), yes=True, realtime=True
    )
    result = run(request)
    assert result.status == "completed"
    assert result.wall_time_s >= result.sim_time_s
    lateness = result.as_json()["tick_lateness"]
    assert lateness["ticks"] == pytest.approx(result.sim_time_s * 1000, rel=0.02)
    assert 0.0 <= lateness["median_ms"] <= lateness["p99_ms"] <= lateness["max_ms"]
    with h5py.File(result.log, "r") as log:
        kinds = [kind.decode() for kind in log["events"]["kind"][:]]
    assert "timing" in kinds


@pytest.mark.parametrize(("stall_s", "warned"), [(0.02, True), (0.0, False)])
def test_a_rehearsed_gap_between_reads_longer_than_the_fifo_holds_is_warned_of(
    stall_s: float, warned: bool
) -> None:
    """The simulation falls behind where the card would overrun: the log says the card would.

    The tick's work between two reads stalls once for `stall_s`; the FIFO holds 5 ms.
    """
    fake = FakeStand(load_stand(STAND))
    fake.buffered_s = 0.005
    set_valve_current = fake.set_valve_current
    ticks = [0]

    def one_stall(current_a: float) -> None:
        ticks[0] += 1
        if ticks[0] == 100:
            time.sleep(stall_s)
        set_valve_current(current_a)

    fake.set_valve_current = one_stall  # type: ignore[method-assign]
    plan = Plan("test", (hold("rest", "large", "force", 0.0, 0.3),))
    outcome = Runner(fake, load_stand(STAND), plan, runner_options(paced=True)).execute()
    assert outcome.status == "completed"
    overrun = [e for e in outcome.events if e.kind == "timing" and e.severity == "warning"]
    assert bool(overrun) is warned
    if warned:
        assert "longer than the 5.0 ms of scans the DAQ's FIFO holds" in overrun[0].message


def test_the_stand_knows_how_much_scan_its_fifo_holds() -> None:
    """512 samples of 13 inputs at 5 kHz: 7.9 ms."""
    stand = load_stand(STAND)
    io = sim_stand(stand, "sim", seed=0, faults=(), realtime=False)
    try:
        assert io.buffered_s is None
        achieved_hz = io.configure_acquisition(5000.0, 5)
        assert io.buffered_s == pytest.approx(512 / (13 * achieved_hz))
        assert io.buffered_s == pytest.approx(7.88e-3, abs=0.01e-3)
    finally:
        io.close()


def test_as_fast_as_possible_run_has_no_lateness(tmp_path: Path) -> None:
    request = RunRequest("load_tracking", overrides=SHORT_TRACKING, out_dir=str(tmp_path), yes=True)
    result = run(request)
    assert result.status == "completed"
    assert result.as_json()["tick_lateness"] is None


class SleepingClock:
    """The world's wall clock and sleep, by hand: a sleep moves the clock on, nothing waits."""

    def __init__(self) -> None:
        self.now_s = 100.0
        self.slept_s = 0.0

    def perf_counter(self) -> float:
        return self.now_s

    def sleep(self, duration_s: float) -> None:
        self.now_s += duration_s
        self.slept_s += duration_s


def slept_for(world: World, clock: SleepingClock, sim_seconds: float) -> float:
    """Wall seconds the world sleeps to let `sim_seconds` pass in 1 ms steps that cost nothing."""
    before = clock.slept_s
    for _ in range(round(sim_seconds / 1e-3)):
        world.idle(1e-3)
    return clock.slept_s - before


@pytest.mark.parametrize("realtime", [True, False])
def test_pacing_for_an_operator_prompt_returns_to_the_runs_own_pace(
    realtime: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    clock = SleepingClock()
    monkeypatch.setattr("sim_backend.world.time", clock)
    stand = load_stand(STAND)
    world = World(Plant(plant_parameters(stand)), world_wiring(stand), realtime=realtime)
    world.pace_realtime(True)
    # the first step anchors the clocks; each later one waits out its millisecond
    assert slept_for(world, clock, 0.2) == pytest.approx(0.199, abs=1e-9)
    world.pace_realtime(False)
    after_prompt_s = slept_for(world, clock, 0.2)
    if realtime:
        assert after_prompt_s == pytest.approx(0.2, abs=1e-9), "a real-time run keeps its pace"
    else:
        assert after_prompt_s == 0.0, "as fast as possible again once the operator answered"
