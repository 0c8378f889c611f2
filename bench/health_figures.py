"""The seed's health-monitoring case, redone: figures for docs/health.md and the numbers behind it.

Run ``python -m bench.health_figures [OUT_DIR]`` (default docs/figures). It writes

- health_single_current.png, health_single_speed.png: one nominal filter from
  start-up, actual, noisy and estimated (seed Figs. III.2, III.3);
- health_single_fault.png: the same filter when the field weakens (Fig. III.4);
- health_current.png, health_speed.png: actual, noisy and estimated armature
  current and speed (seed Figs. III.6, III.7);
- health_lowpass.png: the low-pass stages' magnitude response (Fig. III.9);
- health_current_filtered.png: the estimate after the state low-pass (Fig. III.10);
- health_km.png: actual, estimated and filtered k_m (Fig. III.11);
- health_km_estimators.png: the four estimators on the same data;
- health_multidim.png: the 5x5x5 bank on an armature-resistance fault;
- health_detection.png: detection latency and no-fault margin over many seeds;

and prints Markdown tables of the seed case per estimator, the fault-size
sweep, the false-alarm study and the multi-dimensional bank.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

from bench.common import markdown_table
from rig.health import DetectionConfig, HealthMonitor, HealthUpdate, MeasurementNoise
from rig.health.offline import km_alarm
from rig.health.scenarios import (
    FAULT_TIME_S,
    SEED_NOISE,
    SINGLE_FILTER_NOISE,
    Scenario,
    seed_bank,
    seed_case,
    startup_case,
)
from rig.health.settings import ESTIMATORS, BankConfig
from rig.health.single_filter import track
from rig.health.types import FloatArray

SEEDS = 20
NO_FAULT_SEEDS = 50
NO_FAULT_SECONDS = 10.0
SETTLE_TOLERANCE = 0.03
LABELS = {"seed": "seed rule", "mmae": "MMAE", "mle": "likelihood peak", "ekf": "EKF"}
MULTI_BANK = {
    "resistance_fractions": (0.5, 0.75, 1.0, 1.5, 2.0),
    "damping_values_nm_s_per_rad": (0.0, 0.5, 1.0, 2.0, 4.0),
}


def run(
    case: Scenario, bank: BankConfig | None = None, noise: MeasurementNoise = SEED_NOISE
) -> tuple[HealthMonitor, HealthUpdate]:
    """The default monitor over a whole scenario."""
    monitor = HealthMonitor(case.machine, bank or seed_bank(), case.dt_s, noise)
    z = case.measurements
    u = case.inputs
    return monitor, monitor.update(z[:, 0], z[:, 1], u[:, 0], u[:, 1])


@dataclass(frozen=True)
class Outcome:
    """One estimator on one faulted run."""

    final_fraction: float
    settle_s: float
    latency_s: float


def outcome(monitor: HealthMonitor, update: HealthUpdate, name: str, truth: float) -> Outcome:
    """Final value (mean of the last 0.5 s), settling and detection time after the fault."""
    km = update.series(f"km_{name}") / monitor.machine.km_nm_per_a
    t_s = update.t_s
    final = float(km[t_s > t_s[-1] - 0.5].mean())
    outside = np.flatnonzero(np.abs(km - truth) > SETTLE_TOLERANCE * truth)
    settle = float(t_s[outside[-1]] + monitor.dt_s - FAULT_TIME_S) if outside.size else 0.0
    if outside.size and outside[-1] == t_s.shape[0] - 1:
        settle = math.inf
    alarm = np.flatnonzero(km_alarm(monitor, km * monitor.machine.km_nm_per_a))
    latency = float(t_s[alarm[0]] - FAULT_TIME_S) if alarm.size else math.inf
    return Outcome(final, settle, latency)


def seed_case_table() -> tuple[str, dict[str, list[Outcome]]]:
    """Each estimator on the seed fault over SEEDS noise realizations."""
    outcomes: dict[str, list[Outcome]] = {name: [] for name in ESTIMATORS}
    for seed in range(SEEDS):
        monitor, update = run(seed_case(duration_s=2.0, seed=seed))
        for name in ESTIMATORS:
            outcomes[name].append(outcome(monitor, update, name, 0.70))
    rows = []
    for name in ESTIMATORS:
        final = np.array([o.final_fraction for o in outcomes[name]])
        settle = np.array([o.settle_s for o in outcomes[name]])
        latency = np.array([o.latency_s for o in outcomes[name]])
        rows.append(
            [
                LABELS[name],
                f"{final.mean():.4f}",
                f"{100 * (final.mean() / 0.70 - 1):+.2f} %",
                _span(settle),
                _span(latency),
            ]
        )
    header = [
        "estimator",
        "filtered k̂_m / k_m,0",
        "steady error",
        "settling (±3 %) s",
        "detection latency s",
    ]
    return markdown_table(header, rows), outcomes


def _span(values: FloatArray) -> str:
    """Median and range, or 'never' when any run did not get there."""
    if not np.all(np.isfinite(values)):
        finite = values[np.isfinite(values)]
        return f"never in {np.sum(~np.isfinite(values))}/{values.size}" + (
            f"; median of the rest {np.median(finite):.3f}" if finite.size else ""
        )
    return f"{np.median(values):.3f} ({values.min():.3f}–{values.max():.3f})"


def fault_size_table() -> str:
    """Other fault sizes: where the grid helps and where it does not."""
    rows = []
    for fraction in (0.9, 0.8, 0.5, 0.3):
        monitor, update = run(seed_case(duration_s=2.0, seed=1, fault_km_fraction=fraction))
        cells = []
        for name in ESTIMATORS:
            o = outcome(monitor, update, name, fraction)
            latency = f"{o.latency_s:.3f} s" if math.isfinite(o.latency_s) else "not flagged"
            cells.append(f"{o.final_fraction:.3f} / {latency}")
        rows.append([f"{fraction:.0%}", *cells])
    return markdown_table(["fault: k_m to", *(LABELS[n] for n in ESTIMATORS)], rows)


def cutoff_table() -> str:
    """The parameter low-pass cut-off against ripple (healthy) and speed (seed fault)."""
    rows = []
    healthy = [seed_case(fault_km_fraction=None, duration_s=5.0, seed=500 + s) for s in range(3)]
    faulted = [seed_case(duration_s=2.0, seed=600 + s) for s in range(5)]
    for cutoff in (1.0, 2.0, 5.0, 10.0, 20.0):
        bank = seed_bank(parameter_cutoff_hz=cutoff)
        ripple: dict[str, list[float]] = {name: [] for name in ("seed", "ekf")}
        for case in healthy:
            monitor, update = run(case, bank)
            armed = update.t_s >= 0.5
            for name, values in ripple.items():
                km = update.series(f"km_{name}")[armed] / monitor.machine.km_nm_per_a
                values.append(float(km.std()))
        results: dict[str, list[Outcome]] = {name: [] for name in ("seed", "ekf")}
        for case in faulted:
            monitor, update = run(case, bank)
            for name, found in results.items():
                found.append(outcome(monitor, update, name, 0.70))
        cells = []
        for name in ("seed", "ekf"):
            latency = np.median([o.latency_s for o in results[name]])
            settle = np.median([o.settle_s for o in results[name]])
            settle_text = f"{settle:.3f}" if math.isfinite(settle) else "never"
            cells += [f"{100 * np.mean(ripple[name]):.2f} %", f"{latency:.3f}", settle_text]
        rows.append([f"{cutoff:g} Hz", *cells])
    header = [
        "cut-off",
        "seed rule ripple σ",
        "seed rule latency s",
        "seed rule settling s",
        "EKF ripple σ",
        "EKF latency s",
        "EKF settling s",
    ]
    return markdown_table(header, rows)


def fine_grid_table() -> str:
    """MMAE and the seed rule with a bank whose grid holds the fault value."""
    rows = []
    for label, fractions in (
        ("5 filters, 20 % steps", (0.2, 0.4, 0.6, 0.8, 1.0)),
        ("17 filters, 5 % steps", tuple(np.round(np.arange(0.2, 1.0001, 0.05), 2))),
    ):
        monitor, update = run(seed_case(duration_s=2.0, seed=1), seed_bank(km_fractions=fractions))
        cells = [f"{outcome(monitor, update, name, 0.7).final_fraction:.4f}" for name in ESTIMATORS]
        rows.append([label, *cells])
    return markdown_table(["bank", *(LABELS[n] for n in ESTIMATORS)], rows)


def false_alarm_table() -> tuple[str, dict[str, FloatArray]]:
    """Alarms and the lowest filtered k̂ over NO_FAULT_SEEDS healthy runs, at 1x and 2x noise."""
    rows = []
    lowest: dict[str, FloatArray] = {}
    band = DetectionConfig().km_band_fraction
    for factor in (1.0, 2.0):
        noise = MeasurementNoise(SEED_NOISE.current_a * factor, SEED_NOISE.speed_rad_s * factor)
        alarms = {name: 0 for name in ESTIMATORS}
        minima: dict[str, list[float]] = {name: [] for name in ESTIMATORS}
        for seed in range(NO_FAULT_SEEDS):
            case = seed_case(
                fault_km_fraction=None, duration_s=NO_FAULT_SECONDS, seed=1000 + seed, noise=noise
            )
            monitor, update = run(case, noise=noise)
            for name in ESTIMATORS:
                km = update.series(f"km_{name}")
                alarms[name] += int(np.any(np.diff(km_alarm(monitor, km).astype(int)) == 1))
                armed = update.t_s >= monitor.detection.warmup_s
                minima[name].append(float(km[armed].min() / monitor.machine.km_nm_per_a))
        hours = NO_FAULT_SEEDS * NO_FAULT_SECONDS / 3600.0
        for name in ESTIMATORS:
            low = np.array(minima[name])
            if factor == 1.0:
                lowest[name] = low
            rows.append(
                [
                    f"{factor:g}x",
                    LABELS[name],
                    f"{alarms[name]} in {NO_FAULT_SEEDS * NO_FAULT_SECONDS:g} s",
                    f"{low.min():.4f}",
                    f"{(low.min() - band[0]) * 100:.1f} points",
                    f"≤ {3.0 / hours:.0f} per hour"
                    if alarms[name] == 0
                    else f"{alarms[name] / hours:.0f} per hour",
                ]
            )
    header = [
        "noise",
        "estimator",
        "false alarms",
        "lowest k̂_m / k_m,0",
        "margin to band",
        "rate (95 %)",
    ]
    return markdown_table(header, rows), lowest


def multidim_table() -> str:
    """The 5x5x5 bank on four cases, k_m, R_a and b at the end (mean of the last 0.5 s)."""
    cases = {
        "k_m to 70 %, constant load": {},
        "k_m to 70 %, load ±30 % at 2 Hz": {"load_variation_fraction": 0.3},
        "R_a to 150 %, load ±30 %": {
            "fault_km_fraction": None,
            "fault_resistance_fraction": 1.5,
            "load_variation_fraction": 0.3,
        },
        "b to 2 N·m·s/rad, load ±30 %": {
            "fault_km_fraction": None,
            "fault_damping_nm_s_per_rad": 2.0,
            "load_variation_fraction": 0.3,
        },
    }
    rows = []
    for label, changes in cases.items():
        case = seed_case(duration_s=3.0, seed=2, **changes)  # type: ignore[arg-type]
        _, update = run(case, seed_bank(**MULTI_BANK))
        tail = update.t_s > update.t_s[-1] - 0.5
        truth = case.true_parameters[-1]
        rows.append(
            [
                label,
                f"{truth[0]:.3g} / {truth[1]:.3g} / {truth[2]:.3g}",
                *(
                    "{:.3g} / {:.3g} / {:.3g}".format(
                        *(
                            update.series(f"{p}_{name}")[tail].mean()
                            for p in ("km", "resistance", "damping")
                        )
                    )
                    for name in ("seed", "mmae", "mle")
                ),
                f"{update.series('km_ekf')[tail].mean():.3g}",
            ]
        )
    header = ["case", "true k_m / R_a / b", "seed rule", "MMAE", "likelihood peak", "EKF k_m"]
    return markdown_table(header, rows)


def single_filter_figures(out: Path) -> None:
    """Figures III.2–III.4: one nominal filter, no process noise, from start-up and at the fault."""
    noise = SINGLE_FILTER_NOISE
    start_variance = (noise.current_a**2, noise.speed_rad_s**2)
    startup = startup_case(duration_s=0.5)
    estimate = track(
        startup.machine,
        startup.measurements,
        startup.inputs,
        startup.dt_s,
        noise,
        (0.0, 0.0),
        start_variance,
    ).estimates
    for column, name, unit, filename in (
        (0, "Armature current", "A", "health_single_current.png"),
        (1, "Rotor speed", "rad/s", "health_single_speed.png"),
    ):
        _, ax = plt.subplots(figsize=(8, 4))
        ax.plot(startup.t_s, startup.measurements[:, column], color="0.75", lw=0.6, label="noisy")
        ax.plot(startup.t_s, startup.true_state[:, column], "k", lw=1.5, label="actual")
        ax.plot(startup.t_s, estimate[:, column], "C3--", lw=1.0, label="estimated (one filter)")
        _finish(
            ax,
            f"{name} from start-up, one Kalman filter",
            f"{name.lower()} ({unit})",
            out / filename,
        )
    fault = seed_case(duration_s=1.0, noise=noise, seed=0)
    start = fault.true_state[0]
    estimate = track(
        fault.machine,
        fault.measurements,
        fault.inputs,
        fault.dt_s,
        noise,
        (float(start[0]), float(start[1])),
        start_variance,
    ).estimates
    _, ax = plt.subplots(figsize=(8, 4))
    ax.plot(fault.t_s, fault.measurements[:, 0], color="0.75", lw=0.6, label="noisy")
    ax.plot(fault.t_s, fault.true_state[:, 0], "k", lw=1.5, label="actual")
    ax.plot(fault.t_s, estimate[:, 0], "C3", lw=1.2, label="estimated (nominal filter)")
    _finish(
        ax,
        f"Armature current: field to 70 % at {FAULT_TIME_S:g} s, one filter",
        "armature current (A)",
        out / "health_single_fault.png",
    )


def seed_figures(out: Path) -> None:
    """Figures III.6, III.7, III.9, III.10, III.11 and the estimator comparison."""
    case = seed_case(duration_s=1.0, seed=0)
    monitor, update = run(case)
    t = case.t_s
    km0 = case.machine.km_nm_per_a
    for column, name, unit, filename in (
        (0, "Armature current", "A", "health_current.png"),
        (1, "Rotor speed", "rad/s", "health_speed.png"),
    ):
        estimate = update.series("current_estimate_raw" if column == 0 else "speed_estimate_raw")
        _, ax = plt.subplots(figsize=(8, 4))
        ax.plot(t, case.measurements[:, column], color="0.75", lw=0.6, label="noisy (measured)")
        ax.plot(t, case.true_state[:, column], "k", lw=1.5, label="actual")
        ax.plot(t, estimate, "C3", lw=0.8, label="estimated (seed rule blend)")
        _finish(
            ax, f"{name}: k_m drops to 70 % at 0.25 s", f"{name.lower()} ({unit})", out / filename
        )

    _, ax = plt.subplots(figsize=(8, 4))
    rate = 1.0 / case.dt_s
    for cutoff, label in (
        (monitor.bank_config.parameter_cutoff_hz, "parameter"),
        (monitor.state_cutoff_hz, "state"),
    ):
        sos = scipy.signal.butter(2, cutoff, fs=rate, output="sos")
        freq, response = scipy.signal.sosfreqz(sos, worN=4096, fs=rate)
        ax.semilogx(
            freq[1:],
            20 * np.log10(np.abs(response[1:])),
            label=f"{label} low-pass, {cutoff:.3g} Hz",
        )
    ax.axvline(rate / 2, color="0.5", ls=":", label="Nyquist (fastest chatter)")
    ax.set_ylim(-80, 5)
    _finish(
        ax,
        "Low-pass stages: 2nd-order Butterworth at 1 kHz",
        "magnitude (dB)",
        out / "health_lowpass.png",
        xlabel="frequency (Hz)",
    )

    _, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, case.true_state[:, 0], "k", lw=1.5, label="actual")
    ax.plot(t, update.series("current_estimate"), "C3", lw=1.0, label="estimated, low-passed")
    _finish(
        ax,
        "Armature current after the state low-pass",
        "armature current (A)",
        out / "health_current_filtered.png",
    )

    _, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, update.series("km_seed_raw") / km0, color="0.6", lw=0.5, label="estimated (III.30)")
    ax.plot(t, update.series("km_seed") / km0, "C3", lw=1.5, label="filtered")
    ax.plot(t, case.true_km / km0, "k--", lw=1.2, label="actual")
    ax.set_ylim(0.15, 1.05)
    _finish(ax, "Torque / back-emf constant, seed rule", "k_m / nominal", out / "health_km.png")

    long_case = seed_case(duration_s=2.0, seed=0)
    _, long_update = run(long_case)
    _, ax = plt.subplots(figsize=(8, 4))
    for index, name in enumerate(ESTIMATORS):
        ax.plot(
            long_case.t_s,
            long_update.series(f"km_{name}") / km0,
            f"C{index}",
            lw=1.2,
            label=LABELS[name],
        )
    ax.plot(long_case.t_s, long_case.true_km / km0, "k--", lw=1.0, label="actual")
    ax.axhspan(0.70 * 0.97, 0.70 * 1.03, color="0.9", label="±3 % of 70 %")
    ax.axhline(
        DetectionConfig().km_band_fraction[0], color="C3", ls=":", lw=1.0, label="alarm threshold"
    )
    ax.set_ylim(0.55, 1.05)
    _finish(
        ax,
        "Filtered k̂_m by each estimator, same data",
        "k_m / nominal",
        out / "health_km_estimators.png",
    )


def multidim_figure(out: Path) -> None:
    """The 5x5x5 bank tracking an armature-resistance fault."""
    case = seed_case(
        duration_s=3.0,
        seed=2,
        fault_km_fraction=None,
        fault_resistance_fraction=1.5,
        load_variation_fraction=0.3,
    )
    _, update = run(case, seed_bank(**MULTI_BANK))
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    scales = (case.machine.km_nm_per_a, case.machine.armature_resistance_ohm, 1.0)
    titles = ("k_m / nominal", "R_a / nominal", "b (N·m·s/rad)")
    for axis, parameter, scale, title, truth in zip(
        axes, ("km", "resistance", "damping"), scales, titles, case.true_parameters.T, strict=True
    ):
        for index, name in enumerate(("seed", "mmae", "mle")):
            axis.plot(
                case.t_s,
                update.series(f"{parameter}_{name}") / scale,
                f"C{index}",
                label=LABELS[name],
            )
        axis.plot(case.t_s, truth / scale, "k--", label="actual")
        axis.set_ylabel(title)
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    axes[0].set_title("5×5×5 bank: R_a rises 50 % at 0.25 s under a ±30 % load swing")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out / "health_multidim.png", dpi=110)
    plt.close(fig)


def detection_figure(
    out: Path, outcomes: dict[str, list[Outcome]], lowest: dict[str, FloatArray]
) -> None:
    """Latency of the verdict over seeds, and how far healthy runs stay from the threshold."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for index, name in enumerate(ESTIMATORS):
        latency = np.array([o.latency_s for o in outcomes[name]]) * 1e3
        left.plot(
            np.sort(latency),
            np.linspace(0, 1, latency.size),
            f"C{index}",
            marker=".",
            label=LABELS[name],
        )
        right.hist(lowest[name], bins=20, color=f"C{index}", alpha=0.6, label=LABELS[name])
    left.set_xlabel("detection latency after the fault (ms)")
    left.set_ylabel("fraction of runs")
    left.set_title(f"Seed fault, {SEEDS} noise seeds")
    right.axvline(DetectionConfig().km_band_fraction[0], color="C3", ls=":", label="threshold")
    right.set_xlabel("lowest filtered k̂_m / nominal in a healthy 10 s run")
    right.set_title(f"No fault, {NO_FAULT_SEEDS} runs of {NO_FAULT_SECONDS:g} s")
    for axis in (left, right):
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "health_detection.png", dpi=110)
    plt.close(fig)


def _finish(ax: plt.Axes, title: str, ylabel: str, path: Path, xlabel: str = "time (s)") -> None:
    """Label, grid, legend and save one single-axis figure."""
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=110)
    plt.close(ax.figure)


def main(argv: list[str]) -> int:
    """Write the figures and print the tables."""
    out = Path(argv[0]) if argv else Path("docs/figures")
    out.mkdir(parents=True, exist_ok=True)
    single_filter_figures(out)
    seed_figures(out)
    multidim_figure(out)
    table, outcomes = seed_case_table()
    print(f"### Seed case, {SEEDS} noise seeds\n\n{table}\n")
    print(f"### Other fault sizes (seed 1): final k̂_m / latency\n\n{fault_size_table()}\n")
    print(f"### Grid resolution (seed 1): final k̂_m / nominal\n\n{fine_grid_table()}\n")
    print(f"### Parameter low-pass cut-off\n\n{cutoff_table()}\n")
    alarms, lowest = false_alarm_table()
    print(f"### False alarms\n\n{alarms}\n")
    print("### 5x5x5 bank: k_m (N·m/A) / R_a (ohm) / b (N·m·s/rad) at the end\n")
    print(f"{multidim_table()}\n")
    detection_figure(out, outcomes, lowest)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
