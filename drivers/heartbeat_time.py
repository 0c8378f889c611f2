"""The consumer heartbeat time a CANopen drive holds (0x1016): whole milliseconds, 16 bits.

Kept free of canopen on purpose, so that the stand config checks a timeout
by the same rule as the driver without loading the CANopen stack.
"""

from __future__ import annotations

import math

#: The longest consumer heartbeat time 0x1016 holds (16 bits of ms).
MAX_HEARTBEAT_TIME_MS = 0xFFFF


def heartbeat_time_problem(
    timeout_s: float, cycle_period_s: float, cycles: str = "cycles"
) -> str | None:
    """What is wrong with `timeout_s` as the drive's watch on heartbeats sent once a cycle, or None.

    0 means not watched. Otherwise the drive holds the time in whole ms, and
    a heartbeat goes out once a cycle at most, so the rounded time must span
    two cycles (`cycles` names them in the message) and fit in 16 bits.
    """
    if timeout_s == 0:
        return None
    shortest_ms = max(1, math.ceil(round(2 * cycle_period_s * 1000, 9)))
    if shortest_ms <= round(timeout_s * 1000) <= MAX_HEARTBEAT_TIME_MS:
        return None
    return (
        f"expected 0 s (not watched) or {shortest_ms} ms (two {cycles}, whole ms)"
        f" to {MAX_HEARTBEAT_TIME_MS} ms, got {timeout_s * 1e3:g} ms"
    )
