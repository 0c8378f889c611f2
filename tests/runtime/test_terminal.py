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


@pytest.mark.parametrize(
    ("typed", "decision"),
    [
        ("y\n", "go"),
        ("YES\n", "go"),
        ("e\n", "end"),
        ("end\n", "end"),
        ("\n", "decline"),
        ("", "decline"),
    ],
)
def test_a_gate_asks_whether_to_go_on_decline_or_end_the_plan_here(
    monkeypatch: pytest.MonkeyPatch, typed: str, decision: str
) -> None:
    stderr = io.StringIO()
    monkeypatch.setattr("sys.stderr", stderr)
    monkeypatch.setattr("sys.stdin", io.StringIO(typed))
    assert TerminalOperator().decide("Apply the 100 kip design shock?") == decision
    assert stderr.getvalue() == "\nApply the 100 kip design shock? [y/N/e = end the plan here] "
