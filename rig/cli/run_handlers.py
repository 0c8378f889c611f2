"""The `rig run` and `rig demo` handlers (the simulated stand loads only when they run)."""

from __future__ import annotations

import argparse
import math
import threading
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from rig import registry, terminal
from rig.cli.common import console, output, print_json
from rig.cli.preview_cmd import finding_text, request_from
from rig.demo import run_demo
from rig.planning import RunRequest
from rig.preview import Violation
from rig.session import RunResult
from rig.session import run as run_request


def run(args: argparse.Namespace) -> int:
    result = _run_with_progress(request_from(args))
    if args.json:
        print_json(result.as_json())
    else:
        _print_result(result)
    return result.exit_status()


def _run_with_progress(request: RunRequest) -> RunResult:
    """The run, its progress bar and its pre-run warnings on stderr, `--json` or not.

    stdout carries only the result; a script that reads the JSON still has the
    warnings before the stand moves, and an operator at a terminal the bar.
    """
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
        TimeElapsedColumn(),
    )
    progress = Progress(*columns, console=console, transient=True)
    task = progress.add_task(request.experiment, total=1.0)

    # The loop thread updates the bar, a prompt's thread stops it: one at a time.
    turn = threading.Lock()

    def step_aside() -> None:
        with turn:
            if progress.live.is_started:
                progress.stop()

    def update(t_s: float, total_s: float, step: str) -> None:
        with turn:
            if terminal.prompt_open():
                return  # the bar comes back once the operator has answered
            if not progress.live.is_started:
                progress.start()  # only once the run moves: a refused run prints its line alone
            progress.update(task, completed=t_s, total=max(total_s, t_s), description=step)

    def warn(warning: Violation) -> None:
        console.print(f"[bold yellow]warning[/] {escape(finding_text(asdict(warning)))}")

    unregister = terminal.on_prompt(step_aside)
    try:
        return run_request(request, progress=update, warn=warn)
    finally:
        unregister()
        step_aside()


def _print_result(result: RunResult) -> None:
    colour = "green" if result.status == "completed" else "red"
    output.print(
        f"[bold {colour}]{result.status}[/]: {result.experiment} ran {result.sim_time_s:.2f} s"
        f" simulated in {result.wall_time_s:.1f} s"
    )
    for event in result.events:
        if event.severity in ("trip", "error", "warning"):
            output.print(f"  {event.t_s:9.3f} s  {event.severity:7}  {event.kind}: {event.message}")
    output.print(f"  log: {result.log}")
    output.print(f"  live view: {result.rrd if Path(result.rrd).exists() else 'none'}")
    if not result.safe_confirmed:
        output.print(
            "[bold red]safe state not confirmed[/]: see the `safe` event; check the stand"
            " before anyone goes near the article"
        )
    if result.analysis_error:
        output.print(f"[red]analysis failed[/]: {result.analysis_error}")
    verdict = result.results.get("verdict")
    if verdict is not None:
        output.print(f"  verdict: {escape(str(verdict))}")
    for line in headline_lines(result):
        output.print(f"    {escape(line)}")


def headline_lines(result: RunResult) -> list[str]:
    """The experiment's key results, one `label: value unit` each; those not measured left out."""
    try:
        headline = registry.find(result.experiment).headline
    except Exception:  # an experiment that cannot be found again has no headline to give
        return []
    lines = []
    for label, key, unit, *scale in headline:
        value = _result_at(result.results, key)
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            continue
        if isinstance(value, float) and scale:
            value *= scale[0]
        shown = _number_text(value) if isinstance(value, float) else str(value)
        lines.append(f"{label}: {shown} {unit}".rstrip())
    return lines


def demo(args: argparse.Namespace) -> int:
    return run_demo(args.out, as_json=args.json)


def _number_text(value: float) -> str:
    """Four significant figures, a large number whole with thousands marked (28,798 lbf)."""
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.4g}"


def _result_at(results: Mapping[str, Any], key: str) -> Any:
    """The result a dotted key names (`stand_units.coulomb_torque_in_lbf`), or None."""
    value: Any = results
    for part in key.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return None
        value = value[part]
    return value
