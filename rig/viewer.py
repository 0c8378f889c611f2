"""Where the Rerun viewer is: a light module, so a command can check before it starts anything."""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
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


def viewer_problem() -> str | None:
    """Why `--view` could not show a viewer window here, or None when it can.

    On Linux and the BSDs a window needs an X11 or Wayland display; without
    one the spawned viewer dies at once and the run would stream to nothing.
    """
    if viewer_executable() is None:
        return "the Rerun viewer is not installed here (no `rerun` executable)"
    needs_display_server = os.name == "posix" and sys.platform != "darwin"
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if needs_display_server and not has_display:
        return (
            "there is no display to open the Rerun viewer on"
            " (DISPLAY and WAYLAND_DISPLAY are unset)"
        )
    return None
