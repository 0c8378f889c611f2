"""Copies of the shipped stand config with one line changed, for tests of one setting."""

from __future__ import annotations

from pathlib import Path

STAND = Path(__file__).resolve().parents[1] / "configs" / "stand.toml"


def stand_with_line(directory: Path, line: str, replacement: str) -> Path:
    """The stand config with `line` replaced, written into `directory` beside its EDS folder."""
    text = STAND.read_text()
    assert line in text, f"the shipped stand has no line {line!r}"
    directory.mkdir(parents=True, exist_ok=True)
    config = directory / "stand.toml"
    config.write_text(text.replace(line, replacement))
    (directory / "eds").symlink_to(STAND.parent / "eds")
    return config
