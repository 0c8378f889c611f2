"""Variants of the drive's EDS for tests of drives that lack an object."""

from __future__ import annotations

from pathlib import Path

DRIVE_EDS = Path(__file__).resolve().parents[1] / "configs" / "eds" / "rig_drive402.eds"


def eds_without_consumer_heartbeat(directory: Path) -> Path:
    """The drive's EDS with object 0x1016 taken out, written into `directory`."""
    kept: list[str] = []
    in_1016 = False
    for line in DRIVE_EDS.read_text().splitlines():
        if line.startswith("["):
            in_1016 = line.startswith("[1016")
        if not in_1016 and line.split("=")[-1] != "0x1016":
            kept.append(line)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / DRIVE_EDS.name
    path.write_text("\n".join(kept) + "\n")
    return path
