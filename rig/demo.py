"""`rig demo`: a shortened transient campaign, end to end on the simulated stand.

It shows the most of the program in a minute: preview checks, the safety
chain and pump start, a campaign of escalating loads gated level by level,
an operator gate answered for the script, recording to HDF5 and Rerun, the
experiment's own analysis, and a static plot from the log.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rig.cli.common import console, print_json
from rig.planning import RunRequest
from rig.review import plot_log
from rig.session import RunResult, run

#: The shortened campaign: two low levels, the startup transient, the design shock.
DEMO_OVERRIDES = (
    "levels=10 kip, 30 kip",
    "oscillation_cycles=3",
    "hold_time=0.5 s",
    "settle_time=0.5 s",
)


def run_demo(out_dir: str, as_json: bool = False, progress: Any = None) -> int:
    """Run the demo campaign, plot it, and print where everything is."""
    request = RunRequest("transient", overrides=DEMO_OVERRIDES, out_dir=out_dir, seed=1, yes=True)
    result = run(request, progress=progress)
    plot_path = Path(result.log).with_suffix(".png")
    plot_log(result.log, plot_path)
    if as_json:
        print_json({**result.as_json(), "plot": str(plot_path)})
    else:
        _print(result, plot_path)
    return result.exit_status()


def _print(result: RunResult, plot_path: Path) -> None:
    from rich.table import Table  # noqa: PLC0415 (rich's tables load only when printed)

    console.print(
        f"[bold]transient campaign (shortened)[/]: {result.status},"
        f" {result.sim_time_s:.1f} s simulated in {result.wall_time_s:.1f} s"
    )
    results = result.results
    console.print(f"verdict: {results.get('verdict')}")
    table = Table(box=None, header_style="bold")
    for column in ("level", "peak lbf", "of command", "back-drive in", "bearing min lbf"):
        table.add_column(column, justify="left" if column == "level" else "right")
    table.add_column("verdict")
    for level in results.get("levels", []):
        if not level.get("ran"):
            table.add_row(level["level"], "", "", "", "", "not run")
            continue
        ratio = level.get("peak_ratio")
        table.add_row(
            level["level"],
            f"{level['peak_rod_force_lbf']:,.0f}",
            f"{ratio:.0%}" if ratio is not None and math.isfinite(ratio) else "",
            f"{level['backdrive_in']:.3f}",
            f"{level['spherical_bearing_min_lbf']:,.0f}",
            level["verdict"],
        )
    console.print(table)
    unloaded = [
        level["level"] for level in results.get("levels", []) if level.get("bearing_unloaded")
    ]
    if unloaded:
        console.print(
            "the spherical bearing fell below its minimum load during "
            + ", ".join(unloaded)
            + " (tension half-cycles): the gates check the preload it is left with at rest"
        )
    console.print(f"log:       {result.log}")
    console.print(f"live view: {result.rrd}")
    console.print(f"plot:      {plot_path}")
    console.print(f"review:    rig review show {result.log}")
