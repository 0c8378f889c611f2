"""An operator prompt gets the terminal to itself: live displays step aside before it is written."""

from __future__ import annotations

import io

import pytest

from rig import terminal
from rig.backends.stand_io import TerminalOperator


@pytest.mark.parametrize(("typed", "confirmed"), [("y\n", True), ("yes\n", True), ("\n", False)])
def test_the_prompt_is_written_whole_after_the_display_steps_aside(
    monkeypatch: pytest.MonkeyPatch, typed: str, confirmed: bool
) -> None:
    stderr = io.StringIO()
    monkeypatch.setattr("sys.stderr", stderr)
    monkeypatch.setattr("sys.stdin", io.StringIO(typed))
    seen: list[tuple[str, bool]] = []
    unregister = terminal.on_prompt(
        lambda: seen.append((stderr.getvalue(), terminal.prompt_open()))
    )
    try:
        assert TerminalOperator().confirm("Apply the 100 kip design shock?") is confirmed
    finally:
        unregister()
    assert seen == [("", True)], "the display steps aside before anything is written"
    assert stderr.getvalue() == "\nApply the 100 kip design shock? [y/N] "
    assert not terminal.prompt_open()


def test_an_unregistered_display_is_left_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stderr", io.StringIO())
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    calls: list[int] = []
    terminal.on_prompt(lambda: calls.append(1))()
    assert TerminalOperator().confirm("Run it?") is False
    assert calls == []
