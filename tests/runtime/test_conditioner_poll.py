"""The conditioners' status poll beside a paced run: what it finds reaches the loop."""

from __future__ import annotations

import time

import pytest
import serial

from rig.backends.stand_io import ConditionerAdapter


class Rack:
    """A conditioner driver's status call, answering or failing as told."""

    def __init__(self, failure: Exception | None = None) -> None:
        self.failure = failure
        self.asked = 0

    def status(self, slot: int) -> None:
        self.asked += 1
        if self.failure is not None:
            raise self.failure


def poll_until_done(adapter: ConditionerAdapter, rack: Rack) -> list[str]:
    """Start one background poll, wait for it, and collect what the next call reports."""
    assert adapter.poll() == []
    deadline = time.monotonic() + 10.0
    while rack.asked == 0 and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(0.05)
    return adapter.poll()


def test_a_port_that_fails_counts_as_a_silent_rack_and_polling_goes_on() -> None:
    rack = Rack(serial.SerialException("device reports readiness to read but returned no data"))
    adapter = ConditionerAdapter({"bridge_conditioner": rack}, {}, background=True)  # type: ignore[dict-item]
    assert poll_until_done(adapter, rack) == ["bridge_conditioner"]
    asked = rack.asked
    deadline = time.monotonic() + 10.0
    while rack.asked == asked and time.monotonic() < deadline:
        adapter.poll()
        time.sleep(0.005)
    assert rack.asked > asked, "the poll kept running after the port failed"


def test_an_unexpected_failure_of_the_poll_is_raised_on_the_loop_s_thread() -> None:
    rack = Rack(ValueError("a bug in the poll"))
    adapter = ConditionerAdapter({"bridge_conditioner": rack}, {}, background=True)  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="a bug in the poll"):
        poll_until_done(adapter, rack)
