"""Resolve a run request into a checked plan, before any device is touched.

`rig preview` and `rig run` share this, so `rig run` refuses exactly what
the preview refuses for the same backend: violations of the stand's ratings,
faults asked of the hardware, destructive steps the stand forbids on the
hardware; `rig run` also refuses gates nobody can answer.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rig import registry
from rig.config import StandConfig, load_stand
from rig.errors import RigInputError
from rig.faults import FaultSpec, parse_faults
from rig.params import ParameterSet, resolve
from rig.preview import PlanCheck, Violation, check_plan
from rig.sequence import Plan, StepKind


@dataclass(frozen=True)
class RunRequest:
    """What the operator asked for on the command line."""

    experiment: str
    params_file: str | None = None
    overrides: Sequence[str] = ()
    backend: str = "sim"
    config_path: str = "configs/stand.toml"
    out_dir: str = "runs"
    seed: int = 0
    faults: Sequence[str] = ()
    realtime: bool = False
    view: bool = False
    yes: bool = False


@dataclass
class Prepared:
    """A request resolved into everything a run needs, checked, nothing touched yet."""

    experiment: Any
    params: ParameterSet
    stand: StandConfig
    plan: Plan
    check: PlanCheck
    faults: list[FaultSpec]
    scan_rate_hz: float


def prepare(request: RunRequest) -> Prepared:
    """Resolve and check a request; refuses (RigInputError) what may not run."""
    experiment = registry.find(request.experiment)
    stand = load_stand(request.config_path)
    params = resolve(experiment.parameters, request.params_file, request.overrides)
    plan = experiment.plan(params, stand)
    scan_rate_hz = plan.scan_rate_hz or stand.acquisition.scan_rate_hz
    check = check_plan(plan, stand, scan_rate_hz)
    for violation in experiment.validate(params, stand):
        check.violations.append(violation)
    faults = parse_faults(request.faults, stand)
    if faults and request.backend != "sim":
        raise RigInputError("--fault injects faults into the simulated stand only (--backend sim)")
    check.warnings += [
        Violation(
            "fault",
            f"{fault.text()} is due at {fault.time_s:g} s, but the plan's steps last"
            f" {plan.duration_s:.3g} s (after a pre-flight and pump start of a second or two):"
            " it may never fire (the log then says fault-not-fired)",
        )
        for fault in faults
        if fault.time_s > plan.duration_s
    ]
    if request.backend == "hardware" and not stand.stand.allow_destructive:
        check.violations += [
            Violation(
                "stand.allow_destructive",
                f"a destructive step on the hardware needs stand.allow_destructive = true"
                f" in {stand.source}",
                step.name,
            )
            for step in plan.steps
            if step.destructive
        ]
    return Prepared(experiment, params, stand, plan, check, faults, scan_rate_hz)


def refuse_if_unsafe(prepared: Prepared, request: RunRequest) -> None:
    """Refuse what preview refuses, and gates nobody could answer."""
    if prepared.check.violations:
        raise RigInputError(refusal_text(prepared.check.violations))
    has_gates = any(step.kind is StepKind.GATE for step in prepared.plan.steps)
    if has_gates and not request.yes and not sys.stdin.isatty():
        raise RigInputError(
            "the plan has operator gates and no terminal to answer them: give --yes to answer them"
        )


def refusal_text(violations: Sequence[Violation]) -> str:
    """The one-line refusal of a plan: its first violation, and how many more there are."""
    first = violations[0]
    where = f" (step {first.step})" if first.step else ""
    more = f"; and {len(violations) - 1} more (see rig preview)" if len(violations) > 1 else ""
    return f"parameter {first.parameter!r}{where}: {first.message}{more}"
