"""Offline review of rig logs: list, show, plot, replay, export, analyze.

Each function opens the log read-only, reads only what it needs (the summary
pyramid for statistics and envelopes) and raises `RigInputError` for a file
it cannot read as a rig log. Names load on first use, so `review show` does
not pay for importing matplotlib (plot) or rerun (replay).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rig.review.analyze import analyze_log
    from rig.review.export import export_csv
    from rig.review.logfile import INCOMPLETE, RunLog, SeriesInfo, open_log
    from rig.review.plot import plot_log
    from rig.review.replay import replay_log
    from rig.review.show import list_runs, show_log
    from rig.review.stats import RangeStats, envelope, range_stats

_HOMES = {
    "analyze_log": "rig.review.analyze",
    "INCOMPLETE": "rig.review.logfile",
    "RunLog": "rig.review.logfile",
    "SeriesInfo": "rig.review.logfile",
    "open_log": "rig.review.logfile",
    "RangeStats": "rig.review.stats",
    "envelope": "rig.review.stats",
    "range_stats": "rig.review.stats",
    "list_runs": "rig.review.show",
    "show_log": "rig.review.show",
    "export_csv": "rig.review.export",
    "plot_log": "rig.review.plot",
    "replay_log": "rig.review.replay",
}

__all__ = [
    "INCOMPLETE",
    "RangeStats",
    "RunLog",
    "SeriesInfo",
    "analyze_log",
    "envelope",
    "export_csv",
    "list_runs",
    "open_log",
    "plot_log",
    "range_stats",
    "replay_log",
    "show_log",
]


def __getattr__(name: str) -> Any:
    """Import the module that defines `name` the first time it is asked for."""
    if name not in _HOMES:
        raise AttributeError(f"module 'rig.review' has no attribute {name!r}")
    return getattr(importlib.import_module(_HOMES[name]), name)
