"""`review show` and `review list`: what a log holds, from metadata, tables and summaries."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rig.errors import RigInputError
from rig.record import layout
from rig.review.logfile import RunLog, SeriesInfo, open_log, reading
from rig.review.stats import RangeStats, range_stats


def show_log(path: str | Path) -> dict[str, Any]:
    """Everything `rig review show --json` prints for one log (DESIGN §9 keys and more).

    `channels` is keyed by channel name (the `/channels` series); control and
    health series are under `control` and `health`. Each has whole-run
    statistics, the same `from_arming` (pre-flight left out: a shunt check
    reads far more than the run applied) and, under `per_step`, per step.
    """
    with open_log(path) as log, reading(path):
        steps = log.steps()
        end_s = log.duration_s
        armed_s = arming_time_s(steps)
        series_stats: dict[str, dict[str, Any]] = {kind: {} for kind in layout.SERIES_GROUPS}
        for info in log.series.values():
            series_stats[info.kind][info.name] = _series_summary(log, info, steps, end_s, armed_s)
        # In time order; events of one time keep the order they were logged in.
        events = sorted(log.events(), key=lambda event: event["t_s"])
        sources = log.cycle_sources()
        return {
            "run_id": log.run_id,
            "experiment": log.experiment,
            "status": log.display_status,
            "stored_status": log.status,
            "path": str(log.path),
            "metadata": log.attrs,
            "parameters": log.parameters(),
            "duration_s": end_s,
            "armed_s": armed_s,
            "trips": sum(1 for event in events if event["severity"] == "trip"),
            "steps": steps,
            "events": events,
            "channels": series_stats["channels"],
            "control": series_stats["control"],
            "health": series_stats["health"],
            "cycles": {
                name: {
                    "channel": sources.get(name, ("", ""))[0],
                    "units": sources.get(name, ("", ""))[1],
                    "cycles": len(table),
                    "peak_max": float(table["peak"].max()) if len(table) else None,
                    "valley_min": float(table["valley"].min()) if len(table) else None,
                }
                for name, table in log.cycle_tables().items()
                if table.dtype.names and "peak" in table.dtype.names
            },
            "results": log.results(),
        }


def arming_time_s(steps: list[dict[str, Any]]) -> float | None:
    """When the plan's first step began: the stand armed, pre-flight done; None if it never did.

    Pre-flight's steps (auto-zero, shunt calibration) have negative indices.
    """
    starts = [step["t_start_s"] for step in steps if step["index"] >= 0]
    return min(starts) if starts else None


def _series_summary(
    log: RunLog,
    info: SeriesInfo,
    steps: list[dict[str, Any]],
    end_s: float,
    armed_s: float | None,
) -> dict[str, Any]:
    """Units, rate, and statistics of one series: whole run, from arming on, per step."""
    whole: RangeStats = range_stats(log, info, 0, info.n_samples)
    from_arming = None
    if armed_s is not None:
        armed = range_stats(log, info, info.index_at(armed_s), info.n_samples)
        from_arming = {"t_start_s": armed_s, **armed.as_dict()}
    per_step = []
    for step in steps:
        t_end_s = step["t_end_s"] if step["t_end_s"] is not None else end_s
        stats = range_stats(log, info, info.index_at(step["t_start_s"]), info.index_at(t_end_s))
        per_step.append({"index": step["index"], "name": step["name"], **stats.as_dict()})
    return {
        "units": info.units,
        "rate_hz": info.rate_hz,
        "t0_s": info.t0_s,
        **whole.as_dict(),
        "from_arming": from_arming,
        "per_step": per_step,
    }


def list_runs(directory: str | Path = "runs") -> dict[str, Any]:
    """Every `.h5` log in `directory`, newest first; unreadable files are listed as such."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise RigInputError(
            f"{directory}: is a file; expected a folder of rig logs (`rig review show` for one)"
        )
    if not directory.is_dir():
        raise RigInputError(f"{directory}: no such directory (expected a folder of rig logs)")
    runs: list[dict[str, Any]] = []
    for path in sorted(directory.glob("*.h5")):
        try:
            with open_log(path) as log, reading(path):
                events, results = log.events(), log.results()
                runs.append(
                    {
                        "run_id": log.run_id,
                        "path": str(path),
                        "experiment": log.experiment,
                        "backend": str(log.attrs.get("backend", "")),
                        "status": log.display_status,
                        "started_utc": str(log.attrs.get("started_utc", "")),
                        "article_id": str(log.attrs.get("article_id", "")),
                        "duration_s": log.duration_s,
                        "trips": sum(1 for event in events if event["severity"] == "trip"),
                        "faults": injected_faults(events),
                        "verdict": results.get("verdict"),
                        "analysis_error": results.get("analysis_error"),
                    }
                )
        except RigInputError as exc:
            runs.append(
                {
                    "run_id": path.stem,
                    "path": str(path),
                    "experiment": "",
                    "backend": "",
                    "status": "unreadable",
                    "started_utc": "",
                    "article_id": "",
                    "duration_s": None,
                    "trips": None,
                    "faults": [],
                    "verdict": None,
                    "analysis_error": None,
                    "error": str(exc),
                }
            )
    runs.sort(key=lambda run: str(run["started_utc"]), reverse=True)
    return {"runs": runs}


def injected_faults(events: list[dict[str, Any]]) -> list[str]:
    """The faults a simulated run was given (`--fault`), from its `fault-scheduled` events.

    A rehearsed trip is then told apart from a real one in a list of runs.
    """
    return [
        layout.scheduled_fault(str(event["message"]))
        for event in events
        if event["kind"] == layout.FAULT_SCHEDULED_KIND
    ]
