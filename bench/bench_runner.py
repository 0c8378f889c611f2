"""The whole loop: as fast as possible, and paced by the wall clock.

Two tables:

1. As fast as possible (the default `rig run`): simulated seconds per wall
   second for the load-tracking plan (30 kip ramp, hold, 10 cycles of 1 Hz
   sine, unload) at four depths — the plant alone advancing the same
   simulated time tick by tick (the baseline: no run can beat it), the
   runner's loop over the device twins and drivers, the loop with the
   health monitor, and the full `rig run` (recording to HDF5, the Rerun
   view, the analysis of the log). Each depth runs in a fresh process (one
   warm-up, then the measured run), the depths in interleaved rounds,
   median of three rounds.
2. Paced (`rig run --realtime`): tick lateness at 1 kHz over 60 s of the
   same experiment while it records and the live view runs, each run a
   fresh `rig run` process as an operator starts it, median of three runs
   of each statistic; the baseline is a bare loop that only sleeps
   to its 1 ms deadlines, measured the same way in the same run (the floor
   the operating system's scheduler sets).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from bench.common import markdown_table
from rig.backends import build_stand
from rig.backends.plant_parameters import plant_parameters
from rig.planning import RunRequest, prepare
from rig.runner import Runner, RunOptions
from rig.session import health_monitor, run
from rig.tick_lateness import LatenessSummary, TickLateness
from sim_backend.plant import Plant
from sim_backend.ports import DriveCommand, DriveMode

REPEATS = 3
ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = "load_tracking"
#: 60 s of plan: 1.5 s ramp, 2 s hold, 55 one-second cycles, 1.5 s unload.
PACED_OVERRIDES = ("cycles=55",)
PACED_BASELINE_S = 60.0


#: Where the benchmark's runs write their logs; removed when `main` returns.
_OUT = tempfile.TemporaryDirectory(prefix="rig-bench-runner-")


def _request(overrides: tuple[str, ...] = (), realtime: bool = False) -> RunRequest:
    return RunRequest(
        EXPERIMENT, overrides=overrides, out_dir=_OUT.name, yes=True, realtime=realtime
    )


def _plant_alone(sim_s: float) -> float:
    """Wall seconds for the plant to advance `sim_s` in 1 ms ticks at the stand's scan rate."""
    prepared = prepare(_request())
    plant = Plant(plant_parameters(prepared.stand), seed=1)
    plant.set_pump(running=True, loaded=True)
    plant.command_drive(DriveCommand(DriveMode.POSITION, 0.0))
    plant.set_valve_current(0.0)
    scans_per_tick = round(prepared.scan_rate_hz / prepared.stand.acquisition.control_rate_hz)
    period_s = 1.0 / prepared.scan_rate_hz
    ticks = round(sim_s * prepared.stand.acquisition.control_rate_hz)
    start = time.perf_counter()
    for _ in range(ticks):
        plant.advance_sampled(scans_per_tick, period_s)
    return time.perf_counter() - start


def _loop(with_health: bool) -> tuple[float, float]:
    """(simulated s, wall s) of the runner alone: no recorder, no view, no analysis."""
    request = _request()
    prepared = prepare(request)
    stand = prepared.stand
    io = build_stand(stand, "sim", seed=request.seed, faults=(), realtime=False)
    try:
        options = RunOptions(
            backend="sim",
            scan_rate_hz=prepared.scan_rate_hz,
            control_rate_hz=stand.acquisition.control_rate_hz,
            can_cycle_rate_hz=stand.acquisition.can_cycle_rate_hz,
            late_tick_threshold=stand.acquisition.late_tick_threshold,
            yes=True,
        )
        runner = Runner(io, stand, prepared.plan, options)
        runner.configure_acquisition()
        runner.monitor = health_monitor(stand, runner.control_rate_hz) if with_health else None
        start = time.perf_counter()
        outcome = runner.execute()
        wall_s = time.perf_counter() - start
    finally:
        io.close()
    if outcome.status != "completed":
        raise RuntimeError(f"benchmark run ended {outcome.status}: {outcome.cause}")
    return outcome.sim_time_s, wall_s


def _full_run() -> tuple[float, float]:
    """(simulated s, wall s) of `rig run` in-process, stand built to results stored."""
    result = run(_request())
    if result.status != "completed":
        raise RuntimeError(f"benchmark run ended {result.status}")
    return result.sim_time_s, result.wall_time_s


def measure(depth: str) -> tuple[float, float]:
    """(simulated s, wall s) of one depth, after one warm-up run in this process."""
    if depth == "plant":
        sim_s, _ = _loop(with_health=False)
        _plant_alone(sim_s)
        return sim_s, _plant_alone(sim_s)
    work = {
        "loop": lambda: _loop(with_health=False),
        "health": lambda: _loop(with_health=True),
        "full": _full_run,
    }[depth]
    work()
    return work()


def in_fresh_process(depth: str, tree: Path = ROOT) -> tuple[float, float]:
    """`measure(depth)` in a new interpreter, so no run inherits another's threads or heap.

    `tree` is the source tree measured: this one, or another revision's.
    """
    code = (
        "import json, sys; from bench.bench_runner import measure;"
        " print(json.dumps(measure(sys.argv[1])))"
    )
    environment = {**os.environ, "PYTHONPATH": str(tree)}
    finished = subprocess.run(
        [sys.executable, "-c", code, depth],
        capture_output=True,
        text=True,
        cwd=tree,
        env=environment,
        check=False,
    )
    if finished.returncode != 0:
        raise RuntimeError(f"benchmark {depth} failed: {finished.stderr.strip()[-500:]}")
    sim_s, wall_s = json.loads(finished.stdout.strip().splitlines()[-1])
    return sim_s, wall_s


def _interleaved_medians(depths: Sequence[tuple[str, str]]) -> list[tuple[str, float, float]]:
    """Median (simulated s, wall s) of each depth over REPEATS rounds, each in a fresh process.

    Each round runs every depth once, so a machine that speeds up or slows
    down during the benchmark biases no depth against another.
    """
    runs: list[list[tuple[float, float]]] = [[] for _ in depths]
    for _ in range(REPEATS):
        for runs_of_depth, (_, depth) in zip(runs, depths, strict=True):
            runs_of_depth.append(in_fresh_process(depth))
    return [
        (
            name,
            statistics.median(sim for sim, _ in runs_of_depth),
            statistics.median(wall for _, wall in runs_of_depth),
        )
        for (name, _), runs_of_depth in zip(depths, runs, strict=True)
    ]


def _sleep_loop_lateness(duration_s: float) -> LatenessSummary:
    """A loop that does nothing but sleep to each 1 ms deadline."""
    lateness = TickLateness()
    start = time.perf_counter()
    for tick in range(1, round(duration_s * 1000) + 1):
        deadline = start + tick * 1e-3
        pause = deadline - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
        lateness.tick_done(tick * 1e-3)
    summary = lateness.summary()
    assert summary is not None
    return summary


def _paced_lateness() -> tuple[LatenessSummary, float, float]:
    """Tick lateness of one 60 s `rig run --realtime` in its own process, as an operator runs it.

    Returns the lateness and the run's (simulated, wall) seconds.
    """
    command = [sys.executable, "-m", "rig", "run", EXPERIMENT, "--realtime", "--yes", "--json"]
    for override in PACED_OVERRIDES:
        command += ["--set", override]
    command += ["--out", _OUT.name]
    finished = subprocess.run(command, capture_output=True, text=True, check=False)
    if finished.returncode != 0:
        raise RuntimeError(f"benchmark run failed: {finished.stderr.strip()[-500:]}")
    report = json.loads(finished.stdout)
    lateness = report["tick_lateness"]
    summary = LatenessSummary(
        lateness["ticks"], lateness["median_ms"], lateness["p99_ms"], lateness["max_ms"]
    )
    return summary, report["sim_time_s"], report["wall_time_s"]


def main() -> None:
    """Print both tables."""
    try:
        _tables()
    finally:
        _OUT.cleanup()


def _tables() -> None:
    rows = _interleaved_medians(
        [
            ("plant alone, 1 ms ticks (baseline)", "plant"),
            ("runner loop over twins and drivers", "loop"),
            ("loop + health monitor", "health"),
            ("full `rig run` (record, view, analysis)", "full"),
        ]
    )
    plan_s = rows[0][1]
    plant_wall_s = rows[0][2]
    print(
        markdown_table(
            ["depth", "simulated s", "wall s", "simulated s per wall s", "wall vs plant alone"],
            [
                (name, sim_s, wall_s, sim_s / wall_s, wall_s / (sim_s / plan_s * plant_wall_s))
                for name, sim_s, wall_s in rows
            ],
        )
    )
    baseline = _sleep_loop_lateness(PACED_BASELINE_S)
    paced = [_paced_lateness() for _ in range(REPEATS)]
    summaries = [summary for summary, _, _ in paced]
    print()
    print(
        markdown_table(
            ["loop", "ticks", "median ms", "p99 ms", "max ms", "wall s per simulated s"],
            [
                (
                    "sleep to 1 ms deadlines (baseline)",
                    baseline.ticks,
                    baseline.median_ms,
                    baseline.p99_ms,
                    baseline.max_ms,
                    1.0,
                ),
                (
                    f"`rig run --realtime`, median of {REPEATS}",
                    statistics.median(summary.ticks for summary in summaries),
                    statistics.median(summary.median_ms for summary in summaries),
                    statistics.median(summary.p99_ms for summary in summaries),
                    statistics.median(summary.max_ms for summary in summaries),
                    statistics.median(wall / sim for _, sim, wall in paced),
                ),
            ],
        )
    )
