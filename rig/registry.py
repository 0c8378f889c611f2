"""Find experiments through the `rig.experiments` entry-point group.

`rig` never imports `experiments` directly: each experiment package declares
itself in its own pyproject, so a lab can add experiments without touching rig.
An experiment is imported only when it is asked for (or listed), so one lab
package that cannot be imported does not stop the others from running.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from rig.errors import RigInputError

ENTRY_POINT_GROUP = "rig.experiments"


@dataclass(frozen=True)
class Listed:
    """One installed experiment as `rig list` shows it; `error` if it cannot be imported."""

    name: str
    summary: str
    error: str | None = None


def _entries() -> dict[str, EntryPoint]:
    return {
        entry.name: entry
        for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name)
    }


def _load(entry: EntryPoint) -> Any:
    try:
        return entry.load()
    except Exception as exc:
        raise RigInputError(
            f"experiment {entry.name!r} ({entry.value}) cannot be loaded:"
            f" {type(exc).__name__}: {exc}"
        ) from exc


def listing() -> list[Listed]:
    """Every installed experiment, by name; those that cannot be imported say why."""
    listed = []
    for name, entry in _entries().items():
        try:
            experiment = _load(entry)
        except RigInputError as exc:
            listed.append(Listed(name, "", str(exc)))
        else:
            listed.append(Listed(name, str(getattr(experiment, "summary", ""))))
    return listed


def find(name: str) -> Any:
    """The experiment called `name`, or an input error listing the known ones."""
    entries = _entries()
    if name not in entries:
        known = ", ".join(entries) or "none installed"
        raise RigInputError(f"unknown experiment {name!r} (expected one of: {known})")
    return _load(entries[name])
