"""`rig review list|show|plot|replay|export`: look at recorded runs without changing them.

`rig.review` is imported inside each handler: it pulls in matplotlib and
rerun, which every other `rig` command would otherwise pay for at start-up.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.table import Table

from rig.cli.common import output, print_json
from rig.errors import RigInputError
from rig.json_text import to_json
from rig.review.output import output_path
from rig.units import QuantityError, parse_quantity
from rig.viewer import viewer_problem


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `review` command group."""
    review = subparsers.add_parser("review", help="look at recorded runs")
    actions = review.add_subparsers(dest="review_command", required=True, metavar="ACTION")

    listing = actions.add_parser("list", help="a table of the runs in a folder")
    listing.add_argument(
        "directory", nargs="?", default="runs", metavar="DIR", help="folder of logs (./runs)"
    )
    listing.add_argument("--json", action="store_true", help="print one JSON object")
    listing.set_defaults(handler=_list)

    show = actions.add_parser("show", help="metadata, steps, events, channel summary, results")
    show.add_argument("log", metavar="LOG", help="a run's .h5 log")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(handler=_show)

    plot = actions.add_parser("plot", help="a static figure of a log")
    plot.add_argument("log", metavar="LOG", help="a run's .h5 log")
    _add_selection(plot)
    plot.add_argument(
        "-o", "--output", required=True, metavar="OUT.png", help="the figure to write"
    )
    plot.add_argument("--json", action="store_true", help="print what was drawn as JSON")
    plot.set_defaults(handler=_plot)

    replay = actions.add_parser("replay", help="a log back into Rerun with its blueprint")
    replay.add_argument("log", metavar="LOG", help="a run's .h5 log")
    replay.add_argument(
        "-o",
        "--output",
        metavar="OUT.rrd",
        help="write a recording instead of (or as well as) viewing",
    )
    replay.add_argument("--view", action="store_true", help="spawn the Rerun viewer")
    replay.add_argument("--json", action="store_true", help="print the result as JSON")
    replay.set_defaults(handler=_replay)

    analyze = actions.add_parser(
        "analyze",
        help="run the experiment's analysis again on a log, with its recorded parameters",
    )
    analyze.add_argument("log", metavar="LOG", help="a run's .h5 log (left as it is)")
    analyze.add_argument(
        "-o", "--output", metavar="OUT.json", help="also write the results to this JSON file"
    )
    analyze.add_argument("--json", action="store_true", help="print the result as JSON")
    analyze.set_defaults(handler=_analyze)

    export = actions.add_parser("export", help="channels and a time window as CSV")
    export.add_argument("log", metavar="LOG", help="a run's .h5 log")
    export.add_argument("--format", default="csv", choices=["csv"], help="file format (csv)")
    _add_selection(export)
    export.add_argument(
        "-o", "--output", required=True, metavar="OUT.csv", help="the file to write"
    )
    export.add_argument("--json", action="store_true", help="print the result as JSON")
    export.set_defaults(handler=_export)


def _add_selection(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--channels", metavar="A,B", help="channel names or log paths (raw/<name>: the raw codes)"
    )
    parser.add_argument("--from", dest="t_from", metavar="T0", help="window start (s, or '2 min')")
    parser.add_argument("--to", dest="t_to", metavar="T1", help="window end (s, or '90 s')")


def _channels(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise RigInputError(f"--channels {text!r} names no channel (expected A,B,...)")
    return names


def _time_s(option: str, text: str | None) -> float | None:
    """A time option: a plain number of seconds or quantity text such as "2 min"."""
    if text is None:
        return None
    try:
        seconds = float(text)
    except ValueError:
        try:
            seconds = parse_quantity(text, "s")
        except QuantityError as exc:
            raise RigInputError(f"{option} {text!r}: {exc}") from exc
    if not (math.isfinite(seconds) and seconds >= 0):
        raise RigInputError(f"{option} {text!r}: expected a run time of 0 s or more")
    return seconds


def _list(args: argparse.Namespace) -> int:
    from rig.review import list_runs  # noqa: PLC0415 (see module docstring)

    listing = list_runs(args.directory)
    if args.json:
        print_json(listing)
        return 0
    runs = listing["runs"]
    if not runs:
        output.print(f"no runs in {escape(args.directory)} (no .h5 logs there)")
        return 0
    # the article column only when some run names its article
    columns = RUN_COLUMNS + (("article",) if any(run["article_id"] for run in runs) else ())
    # the faults column only when some run rehearsed one: a real trip is told apart from it
    columns += ("faults",) if any(run["faults"] for run in runs) else ()
    table = _runs_table(args.directory, listing, columns)
    named_by_id = all(run["run_id"].endswith(f"-{run['experiment']}") for run in runs)
    natural_width = output.measure(table, options=output.options.update_width(10_000)).maximum
    if natural_width > output.width and named_by_id:
        # the run id (what `review show` is given) stays whole; it already says both
        table = _runs_table(args.directory, listing, columns[:1] + columns[3:])
        table.caption = "each run id is its start (UTC) and its experiment"
    output.print(table)
    for run in runs:
        if run["status"] == "unreadable":
            output.print(f"unreadable: {run['error']}", markup=False, soft_wrap=True)
    return 0


#: The columns of `review list`.
RUN_COLUMNS = ("run", "started (UTC)", "experiment", "backend", "duration", "status", "trips")


def _runs_table(directory: str, listing: dict[str, Any], columns: tuple[str, ...]) -> Table:
    table = Table(title=f"runs in {directory}")
    for column in columns:
        table.add_column(column, no_wrap=column == "run")
    for run in listing["runs"]:
        duration = "" if run["duration_s"] is None else f"{run['duration_s']:.1f} s"
        named = Path(run["path"]).stem
        run_id = run["run_id"]
        cells = {
            # a copy or a renamed file is told apart from the run it holds by its name
            "run": escape(run_id if named == run_id else f"{run_id}\n({named}.h5)"),
            "started (UTC)": escape(run["started_utc"][:19].replace("T", " ")),
            "experiment": escape(run["experiment"]),
            "backend": escape(run["backend"]),
            "duration": duration,
            "status": _status_markup(run["status"])
            + (", [yellow]analysis failed[/yellow]" if run.get("analysis_error") else ""),
            "trips": "" if run["trips"] is None else str(run["trips"]),
            "article": escape(run["article_id"]),  # the operator's text, not markup
            "faults": escape(", ".join(run["faults"])),
        }
        table.add_row(*(cells[column] for column in columns))
    return table


def _status_markup(status: str) -> str:
    colour = {"completed": "green", "tripped": "red", "aborted": "red"}.get(status, "yellow")
    return f"[{colour}]{status}[/{colour}]"


def _show(args: argparse.Namespace) -> int:
    from rig.review import show_log  # noqa: PLC0415 (see module docstring)

    shown = show_log(args.log)
    if args.json:
        print_json(shown)
        return 0
    _print_show(shown)
    return 0


def _parameter_text(value: Any) -> str:
    """A parameter as it was given: `10 kip`, a list as `[10 kip, 25 kip]`."""
    if isinstance(value, list):
        return "[" + ", ".join(map(str, value)) + "]"
    return str(value)


def _print_show(shown: dict[str, Any]) -> None:
    meta = shown["metadata"]
    output.print(
        f"[bold]{shown['run_id']}[/bold]  {shown['experiment']}  backend {meta.get('backend')}"
        f"  seed {meta.get('seed')}  started {meta.get('started_utc')}"
        f"  duration {shown['duration_s']:.2f} s  status {_status_markup(shown['status'])}"
    )
    who = [
        f"{label} {meta[key]}"
        for label, key in (("operator", "operator"), ("article", "article_id"))
        if meta.get(key)
    ]
    if who:
        output.print("  ".join(who), markup=False)
    if meta.get("note"):
        output.print(f"note: {meta['note']}", markup=False, soft_wrap=True)
    if shown["parameters"]:
        given = ", ".join(
            f"{name} = {_parameter_text(value)}" for name, value in shown["parameters"].items()
        )
        output.print(f"parameters: {given}", markup=False, soft_wrap=True)
    steps = Table(title="steps")
    for column in ("#", "name", "kind", "start [s]", "end [s]", "outcome"):
        steps.add_column(column)
    for step in shown["steps"]:
        end = "" if step["t_end_s"] is None else f"{step['t_end_s']:.3f}"
        steps.add_row(
            str(step["index"]),
            step["name"],
            step["kind"],
            f"{step['t_start_s']:.3f}",
            end,
            step["outcome"],
        )
    output.print(steps)
    events = Table(title="events")
    for column in ("t [s]", "severity", "kind", "source", "message"):
        events.add_column(column)
    for event in shown["events"]:
        events.add_row(
            f"{event['t_s']:.3f}",
            event["severity"],
            event["kind"],
            event["source"],
            event["message"],
        )
    output.print(events)
    armed_s = shown["armed_s"]
    for kind in ("channels", "control", "health"):
        if not shown[kind]:
            continue
        # pre-flight left out: a shunt check reads far more load than the run applied
        if armed_s is None:
            title = f"{kind}, whole run (never armed)"
        else:
            title = f"{kind} from arming at {armed_s:.3f} s (pre-flight left out; all in --json)"
        table = Table(title=title)
        columns = ("name", "units", "rate [Hz]", "samples", "NaN", "min", "max", "mean", "rms")
        for column in columns:
            table.add_column(column, justify="left" if column == "name" else "right", no_wrap=True)
        for name, series in shown[kind].items():
            stats = series["from_arming"] or series
            table.add_row(
                name,
                series["units"],
                f"{series['rate_hz']:g}",
                str(stats["samples"]),
                str(stats["nan_samples"] or ""),  # samples not measured (a drive not read)
                *(_number(stats[key]) for key in ("min", "max", "mean", "rms")),
            )
        output.print(table)
    if shown["cycles"]:
        cycles = Table(title="cycles")
        for column in ("step", "channel", "units", "cycles", "highest peak", "lowest valley"):
            numeric = column in ("cycles", "highest peak", "lowest valley")
            cycles.add_column(column, justify="right" if numeric else "left")
        for name, summary in shown["cycles"].items():
            cycles.add_row(
                escape(name),
                escape(summary["channel"]),
                escape(summary["units"]),
                str(summary["cycles"]),
                _number(summary["peak_max"]),
                _number(summary["valley_min"]),
            )
        output.print(cycles)
    _print_per_step(shown)
    if shown["results"]:
        output.print("results:")
        output.print(to_json(shown["results"], indent=2), markup=False)


def _print_per_step(shown: dict[str, Any]) -> None:
    """One table per step: the statistics of every channel within that step."""
    for position, step in enumerate(shown["steps"]):
        table = Table(title=f"step {step['index']} {step['name']} ({step['outcome']})")
        for column in ("channel", "units", "samples", "min", "max", "mean", "rms"):
            table.add_column(column, justify="left" if column == "channel" else "right")
        for name, stats in shown["channels"].items():
            in_step = stats["per_step"][position]
            table.add_row(
                name,
                stats["units"],
                str(in_step["samples"]),
                *(_number(in_step[key]) for key in ("min", "max", "mean", "rms")),
            )
        output.print(table)


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:.5g}"


def _plot(args: argparse.Namespace) -> int:
    from rig.review import plot_log  # noqa: PLC0415 (see module docstring)

    drawn = plot_log(
        args.log,
        output_path(args.output, ".png", args.log, only_suffix=False),  # any format it draws
        channels=_channels(args.channels),
        t_from_s=_time_s("--from", args.t_from),
        t_to_s=_time_s("--to", args.t_to),
    )
    if args.json:
        print_json(drawn)
    else:
        output.print(f"wrote {drawn['path']}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from rig.review import replay_log  # noqa: PLC0415 (see module docstring)

    if args.output is None and not args.view:
        raise RigInputError("review replay needs -o OUT.rrd or --view")
    viewer_missing = viewer_problem() if args.view else None
    if viewer_missing is not None:
        raise RigInputError(
            f"--view: {viewer_missing}; use -o OUT.rrd and open the file where a viewer is"
        )
    out = None if args.output is None else output_path(args.output, ".rrd", args.log)
    replayed = replay_log(args.log, out, view=args.view)
    if args.json:
        print_json(replayed)
    elif out is not None:
        output.print(f"wrote {out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from rig.review import export_csv  # noqa: PLC0415 (see module docstring)

    exported = export_csv(
        args.log,
        output_path(args.output, ".csv", args.log),
        channels=_channels(args.channels),
        t_from_s=_time_s("--from", args.t_from),
        t_to_s=_time_s("--to", args.t_to),
    )
    if args.json:
        print_json(exported)
    else:
        output.print(f"wrote {exported['rows']} rows to {exported['path']}")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from rig.review import analyze_log  # noqa: PLC0415 (see module docstring)

    out = None if args.output is None else output_path(args.output, ".json", args.log)
    analysed = analyze_log(args.log, out)
    if args.json:
        print_json(analysed)
    else:
        output.print(f"{analysed['run_id']}: {analysed['experiment']} analysed again")
        output.print(to_json(analysed["results"], indent=2), markup=False)
        differs = analysed["differs_from_recorded"]
        output.print(
            "differs from the recorded results in: " + ", ".join(differs)
            if differs
            else "the same as the recorded results"
        )
        if out is not None:
            output.print(f"wrote {out}")
    return 1 if analysed["analysis_error"] else 0
