"""Helpers shared by the command modules: JSON output, the stderr console."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from typing import Any

from rich.console import Console

from rig.errors import NotBuiltError
from rig.json_text import to_json

#: Columns a table may take when stdout is a file or a pipe: room for every cell whole.
PIPED_WIDTH = 400
#: Progress, prompts and messages go to stderr, so stdout carries only a command's result.
#: Into a file or a pipe (a log kept with `2> run.log`) a message stays on one line.
console = Console(
    stderr=True,
    highlight=False,
    soft_wrap=not sys.stderr.isatty(),
    width=None if sys.stderr.isatty() else PIPED_WIDTH,
)
#: A command's result without `--json` (tables, verdicts, what was written): stdout, so
#: it can be redirected to a file or piped to grep as any command's output is. Into a
#: file or a pipe nothing is wrapped or cut to fit a terminal's 80 columns.
output = Console(
    highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else PIPED_WIDTH
)


def lazy(module: str, function: str) -> Callable[[argparse.Namespace], int]:
    """A handler that imports `module` only when its command runs.

    Every `rig` command pays for the imports of the command modules at start
    up; the heavy ones (the plant's numba kernels, rerun, scipy.signal) load
    only for the commands that use them.
    """

    def handler(args: argparse.Namespace) -> int:
        run: Callable[[argparse.Namespace], int] = getattr(
            importlib.import_module(module), function
        )
        return run(args)

    return handler


def print_json(payload: dict[str, Any]) -> None:
    """Print one strict JSON object on stdout and nothing else (a NaN is null)."""
    sys.stdout.write(to_json(payload, indent=2) + "\n")
    sys.stdout.flush()


def report_input_error(exc: Exception, *, as_json: bool) -> None:
    """Say what was wrong with the input: one line on stderr, and a JSON object if asked."""
    print(f"rig: error: {exc}", file=sys.stderr)
    if as_json:
        print_json({"ok": False, "error": str(exc)})


def not_built(command: str, issue: str) -> NotBuiltError:
    """The error a contract command gives until its implementation lands."""
    return NotBuiltError(
        f"`rig {command}` is not built yet (it arrives with {issue}); nothing was run"
    )
