"""The `rig` command line.

Each command group lives in its own module with a `register(subparsers)`
function; this module assembles them and maps outcomes to exit statuses:
0 completed, 1 ended by a trip or abort with the stand safe, 2 bad input.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from typing import NoReturn

from rig import __version__
from rig.cli import config_cmd, health_cmd, preview_cmd, review_cmd, run_cmd, sim_cmd
from rig.cli.common import report_input_error
from rig.errors import RigInputError

EXIT_OK = 0
EXIT_TRIPPED = 1
EXIT_BAD_INPUT = 2


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose refusals are input errors: one line naming the problem, exit 2."""

    def error(self, message: str) -> NoReturn:
        raise RigInputError(f"{message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand of the contract."""
    parser = _OneLineParser(
        prog="rig",
        description="Run, rehearse and review experiments on an actuator test stand.",
    )
    parser.add_argument("--version", action="version", version=f"rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (config_cmd, preview_cmd, run_cmd, review_cmd, health_cmd, sim_cmd):
        module.register(subparsers)
    return parser


#: Library loggers whose lines the program reports in its own words, not on stderr: the
#: SDO client's abandoned transfer is the `safe` event's "not confirmed".
QUIET_LIBRARIES = ("canopen.sdo.client",)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run the command, return its exit status."""
    for library in QUIET_LIBRARIES:
        logger = logging.getLogger(library)
        if not logger.handlers:
            logger.addHandler(logging.NullHandler())
    parser = build_parser()
    arguments = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(arguments)
    except RigInputError as exc:  # a command line that asked for JSON gets its refusal in JSON
        report_input_error(exc, as_json="--json" in arguments)
        return EXIT_BAD_INPUT
    try:
        status: int = args.handler(args)
    except RigInputError as exc:
        report_input_error(exc, as_json=getattr(args, "json", False))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_TRIPPED
    return status
