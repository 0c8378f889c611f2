"""The terminal a run shares: a live progress display and the operator's prompts take turns.

A prompt written under a live display is redrawn over ten times a second and
its `[y/N]` is read as markup, so the display steps aside first: the command
line registers what stops it (`on_prompt`), a prompt runs inside
`prompting()`, and the display stays down until the prompt is answered.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_prompting = threading.Event()
_before_prompt: list[Callable[[], None]] = []


def on_prompt(step_aside: Callable[[], None]) -> Callable[[], None]:
    """Call `step_aside` before each prompt is written; return what unregisters it."""
    with _lock:
        _before_prompt.append(step_aside)

    def unregister() -> None:
        with _lock:
            if step_aside in _before_prompt:
                _before_prompt.remove(step_aside)

    return unregister


def prompt_open() -> bool:
    """True while an operator prompt waits for its answer."""
    return _prompting.is_set()


@contextmanager
def prompting() -> Iterator[None]:
    """Hold the terminal for one prompt: live displays step aside until it is answered."""
    _prompting.set()
    try:
        with _lock:
            callbacks = list(_before_prompt)
        for step_aside in callbacks:
            step_aside()
        yield
    finally:
        _prompting.clear()
