"""A/B of the whole loop: this tree against a git revision, in interleaved fresh-process rounds.

    python -m bench.ab_runner REV [--depth loop] [--rounds 5]

A change of a few per cent in simulated seconds per wall second is smaller
than the drift of this machine over an hour, so the two sides are measured
side by side: the revision's files are exported (`git archive`) to a
temporary folder, and each round runs `measure(depth)` of bench_runner once
in each tree, alternating, each in a fresh interpreter. It prints the
median of each side and every round, so the spread is seen with the
difference.
"""

from __future__ import annotations

import argparse
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from bench.bench_runner import ROOT, in_fresh_process
from bench.common import markdown_table

DEPTHS = ("plant", "loop", "health", "full")


def export_revision(revision: str, folder: Path) -> Path:
    """The files of `revision` (any name git knows) under `folder`; the tree's path."""
    archive = subprocess.run(
        ["git", "archive", "--format=tar", revision], cwd=ROOT, capture_output=True, check=False
    )
    if archive.returncode != 0:
        raise SystemExit(f"ab_runner: {revision!r}: {archive.stderr.decode().strip()}")
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(folder, filter="data")
    return folder


def main(argv: list[str]) -> int:
    """Measure both sides and print a Markdown table of their ratios."""
    parser = argparse.ArgumentParser(prog="python -m bench.ab_runner", description=__doc__)
    parser.add_argument("revision", help="the git revision to compare this tree with")
    parser.add_argument("--depth", choices=DEPTHS, default="loop", help="what is measured")
    parser.add_argument("--rounds", type=int, default=5, help="rounds, each side once a round")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: expected at least 1")
    with tempfile.TemporaryDirectory(prefix="rig-ab-") as folder:
        trees = {args.revision: export_revision(args.revision, Path(folder)), "this tree": ROOT}
        ratios: dict[str, list[float]] = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                sim_s, wall_s = in_fresh_process(args.depth, tree)
                ratios[name].append(sim_s / wall_s)
    rows = [
        (name, statistics.median(values), " ".join(f"{value:.2f}" for value in values))
        for name, values in ratios.items()
    ]
    print(f"{args.depth}: simulated s per wall s, {args.rounds} interleaved rounds\n")
    print(markdown_table(("tree", "median", "rounds"), rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
