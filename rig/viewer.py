"""Where the Rerun viewer is: a light module, so a command can check before it starts anything."""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path


def viewer_executable() -> str | None:
    """The Rerun viewer to start: the one the rerun-sdk wheel ships, else `rerun` on PATH.

    The wheel's own viewer is found without PATH, so a `rig` started from
    outside its environment still finds it.
    """
    spec = importlib.util.find_spec("rerun_cli")
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    for folder in folders:
        bundled = Path(folder) / ("rerun.exe" if os.name == "nt" else "rerun")
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return str(bundled)
    return shutil.which("rerun")
