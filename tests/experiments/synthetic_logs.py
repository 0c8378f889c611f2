"""Rig logs with known answers: the runtime's clocked groups filled with synthetic signals.

A test lays its plan's steps end to end (`lay_out`), says what each series does
as a function of run time (a `Signals` mapping) and `write_log` records that
through the real `RunRecorder`, the way the runtime does:

- "analog" (kind channels): every DAS16 input of configs/stand.toml, with its
  noise, turned into 12-bit codes (±10 V, nearest code) and back into the
  calibrated values, so `/raw` and `/channels` agree as on the stand;
- "drive" (kind channels): the drive's CANopen values at the CAN cycle rate;
- "control" (kind control): `rig.runner.CONTROL_COLUMNS` at the control rate;
- "health" (kind health), when the test names its columns.

The analog clock runs at the plan's scan rate, capped at `MAX_SCAN_RATE_HZ` so
the logs stay small; analyses read every rate from the log.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from experiments.common import ExperimentDefinition
from rig.backends.stand_io import channel_info
from rig.config import AnalogChannel, StandConfig, load_stand
from rig.params import ParameterSet, resolve
from rig.record import ChannelSpec, ClockedGroup, Panel, RunInfo, RunRecorder
from rig.runner import CONTROL_COLUMNS, Event
from rig.sequence import Plan, StepKind
from rig.session import analog_group

STAND_PATH = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
#: Highest analog scan rate a test log is written at.
MAX_SCAN_RATE_HZ = 2000.0
#: The DAS16/330's input range and code count (gain code 8, ±10 V).
ADC_LOW_V, ADC_HIGH_V, ADC_CODES = -10.0, 10.0, 4096
#: Run time of the first plan step: the runtime zeroes, shunt-checks and arms before it.
FIRST_STEP_S = 0.5
#: Time a step without motion (set-device, gate, check) takes in the log.
INSTANT_STEP_S = 0.001

#: A series as a function of run time: values at the sample times `t_s`.
Signal = Callable[[np.ndarray], np.ndarray]
#: Signals by series name; "control/motor_current" picks one of two same-named series.
Signals = Mapping[str, Signal]


@dataclass(frozen=True)
class StepSpan:
    """One row of the log's step table."""

    index: int
    name: str
    kind: str
    t_start_s: float
    t_end_s: float
    outcome: str

    @property
    def duration_s(self) -> float:
        """Length of the step."""
        return self.t_end_s - self.t_start_s


def stand() -> StandConfig:
    """The stand the experiments run on: configs/stand.toml."""
    return load_stand(STAND_PATH)


def parameters(experiment: ExperimentDefinition, overrides: Sequence[str] = ()) -> ParameterSet:
    """The experiment's defaults with `--set`-style overrides, as the CLI resolves them."""
    return resolve(experiment.parameters, None, overrides)


def lay_out(plan: Plan, outcomes: Mapping[str, str] | None = None) -> list[StepSpan]:
    """The plan's steps end to end in plan order, each lasting its planned duration.

    Preflight steps get the runtime's negative indexes before `FIRST_STEP_S`.
    A step's outcome is what the runtime writes for it (completed, passed,
    confirmed) unless `outcomes` names another.
    """
    spans = []
    t_s = 0.05
    for number, step in enumerate(plan.preflight):
        spans.append(StepSpan(-1 - number, step.name, step.kind.value, t_s, t_s + 0.1, "completed"))
        t_s += 0.1
    t_s = FIRST_STEP_S
    default_outcome = {StepKind.CHECK: "passed", StepKind.GATE: "confirmed"}
    for index, step in enumerate(plan.steps):
        duration = step.planned_duration_s or INSTANT_STEP_S
        outcome = default_outcome.get(step.kind, "completed")
        spans.append(StepSpan(index, step.name, step.kind.value, t_s, t_s + duration, outcome))
        t_s += duration
    if outcomes:
        unknown = set(outcomes) - {span.name for span in spans}
        if unknown:
            raise KeyError(f"no steps {sorted(unknown)} in the plan")
        spans = [replace(span, outcome=outcomes.get(span.name, span.outcome)) for span in spans]
    return spans


def until(spans: Sequence[StepSpan], last_step: str) -> list[StepSpan]:
    """The spans up to and including `last_step`: a run that ended there."""
    names = [span.name for span in spans]
    return list(spans[: names.index(last_step) + 1])


def span_of(spans: Sequence[StepSpan], name: str) -> StepSpan:
    """The span of the step called `name`."""
    return next(span for span in spans if span.name == name)


def piecewise(
    pieces: Sequence[tuple[StepSpan, Callable[[np.ndarray], np.ndarray]]],
    between: float = 0.0,
) -> Signal:
    """A signal that is `shape(t - t_start)` within each step and `between` elsewhere."""

    def signal(t_s: np.ndarray) -> np.ndarray:
        values = np.full(t_s.shape, between, dtype=np.float64)
        for span, shape in pieces:
            inside = (t_s >= span.t_start_s) & (t_s < span.t_end_s)
            values[inside] = shape(t_s[inside] - span.t_start_s)
        return values

    return signal


def hydraulic_command(plan: Plan, spans: Sequence[StepSpan], scale: float) -> Signal:
    """The plan's load-axis waveforms step by step, times `scale`, each held after its step.

    Before the first hydraulic step the command is zero; the runtime holds a
    step's last setpoint until the next step takes over.
    """

    def signal(t_s: np.ndarray) -> np.ndarray:
        values = np.zeros(t_s.shape, dtype=np.float64)
        for span in spans:
            command = plan.steps[span.index].hydraulic if span.index >= 0 else None
            if command is None:
                continue
            after = t_s >= span.t_start_s
            values[after] = command.waveform.value(t_s[after] - span.t_start_s) * scale
        return values

    return signal


def constant(value: float) -> Signal:
    """A signal that never changes."""
    return lambda t_s: np.full(t_s.shape, value, dtype=np.float64)


def _analog_group(stand_config: StandConfig, scan_rate_hz: float) -> ClockedGroup:
    infos = [
        channel_info(channel)
        for device in stand_config.devices
        for channel in stand_config.scan_channels(device)
    ]
    return analog_group(infos, scan_rate_hz)


def _groups(
    stand_config: StandConfig, scan_rate_hz: float, health_columns: Sequence[tuple[str, str]]
) -> list[ClockedGroup]:
    """The groups `rig.session` declares for a run, health only when asked for."""
    acquisition = stand_config.acquisition
    control_rate_hz = acquisition.control_rate_hz
    drive_rate_hz = control_rate_hz / max(1, round(control_rate_hz / acquisition.can_cycle_rate_hz))
    drive = [
        ChannelSpec(name, channel.units, sensor="motor drive", source=f"drive:{channel.object}")
        for name, channel in stand_config.drive_channels.items()
    ]
    control = [ChannelSpec(name, units, dtype="float64") for name, units in CONTROL_COLUMNS]
    # stamped at the tick's newest scan, as the runtime stamps them
    tick_t0_s = 1.0 / control_rate_hz - 1.0 / scan_rate_hz
    groups = [
        _analog_group(stand_config, scan_rate_hz),
        ClockedGroup("drive", "channels", drive_rate_hz, drive, t0_s=tick_t0_s),
        ClockedGroup("control", "control", control_rate_hz, control, t0_s=tick_t0_s),
    ]
    if health_columns:
        health = [ChannelSpec(name, units) for name, units in health_columns]
        groups.append(ClockedGroup("health", "health", control_rate_hz, health, t0_s=tick_t0_s))
    return groups


def _digitise(
    values: np.ndarray, channel: AnalogChannel, noise: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy values through the conditioner and the 12-bit converter: (values, codes)."""
    offset_v = channel.calibration.offset_v
    volts = (values + noise * rng.standard_normal(values.shape)) * channel.volts_per_unit
    volts_per_code = (ADC_HIGH_V - ADC_LOW_V) / ADC_CODES
    position = np.clip((volts + offset_v - ADC_LOW_V) / volts_per_code, 0.0, ADC_CODES - 0.5)
    codes = np.floor(position + 0.5).astype(np.uint16)
    read_volts = codes * volts_per_code + ADC_LOW_V
    return ((read_volts - offset_v) / channel.volts_per_unit).astype(np.float32), codes


def _series(group: ClockedGroup, t_s: np.ndarray, signals: Signals) -> np.ndarray:
    """Values of every series of a group at `t_s`; a series no signal names reads zero."""
    columns = []
    for channel in group.channels:
        signal = signals.get(f"{group.kind}/{channel.name}", signals.get(channel.name))
        columns.append(np.zeros(t_s.shape) if signal is None else signal(t_s))
    return np.column_stack(columns)


def write_log(
    path: Path,
    experiment: ExperimentDefinition,
    params: ParameterSet,
    plan: Plan,
    spans: Sequence[StepSpan],
    signals: Signals,
    *,
    events: Sequence[Event] = (),
    status: str = "completed",
    noise: Mapping[str, float] | None = None,
    health_columns: Sequence[tuple[str, str]] = (),
    end_s: float | None = None,
    seed: int = 1,
) -> Path:
    """Record a synthetic run of `plan` to `path` and return the path.

    The run lasts until the last span ends plus a moment of safing, or
    `end_s`. `noise` replaces the stand config's noise (channel units, one
    standard deviation) of the analog channels it names.
    """
    stand_config = stand()
    scan_rate_hz = min(plan.scan_rate_hz or stand_config.acquisition.scan_rate_hz, MAX_SCAN_RATE_HZ)
    groups = _groups(stand_config, scan_rate_hz, health_columns)
    duration_s = end_s if end_s is not None else max(span.t_end_s for span in spans) + 0.2
    rng = np.random.default_rng(seed)
    analog_channels = {
        channel.name: channel
        for device in stand_config.devices
        for channel in stand_config.scan_channels(device)
    }
    noise_by_channel = {name: channel.noise for name, channel in analog_channels.items()}
    noise_by_channel.update(noise or {})
    info = RunInfo(
        run_id=path.stem,
        experiment=experiment.name,
        backend="synthetic",
        seed=seed,
        software_version="test",
        stand=stand_config.stand.name,
        operator="test",
        stand_toml=stand_config.text,
        params_toml=params.to_toml(),
        panels=[Panel(title, list(series)) for title, series in experiment.panels()] or None,
    )
    with RunRecorder(path, info, groups) as recorder:
        for span in spans:
            recorder.step_started(span.index, span.name, span.kind, span.t_start_s)
            recorder.step_finished(span.index, span.t_end_s, span.outcome)
        for event in events:
            recorder.event(event.t_s, event.severity, event.kind, event.source, event.message)
        for group in groups:
            t_s = group.t0_s + np.arange(math.ceil(duration_s * group.rate_hz)) / group.rate_hz
            values = _series(group, t_s, signals)
            if group.has_raw:
                columns = [
                    _digitise(values[:, i], analog_channels[c.name], noise_by_channel[c.name], rng)
                    for i, c in enumerate(group.channels)
                ]
                recorder.append(
                    group.name,
                    np.column_stack([column[0] for column in columns]),
                    np.column_stack([column[1] for column in columns]),
                )
            else:
                recorder.append(group.name, values)
        recorder.close(status)
    return path
