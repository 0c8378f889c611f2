"""The CIO-DAS16/330's pacer: which scan rates its clock and two 8254 divisors can make.

No numba and no port I/O, so that the stand config and the preview check a
scan rate by the same rule the driver applies when it programs the pacer:
a config that passes `rig check-config` is one the driver can scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.errors import ParameterError

#: The card's aggregate conversion rate, all inputs together.
MAX_CONVERSION_RATE_HZ = 330_000.0
#: Pacer clocks the card's jumper offers.
PACER_CLOCKS_HZ = (1e6, 10e6)
#: Relative error between the scan rate asked for and the one the divisors make.
DEFAULT_RATE_TOLERANCE = 0.01
MIN_DIVISOR = 2
MAX_DIVISOR = 65536


@dataclass(frozen=True)
class ScanTiming:
    """The pacer setting chosen for a requested scan rate, and the rates it really gives."""

    requested_scan_rate_hz: float
    scan_rate_hz: float
    conversion_rate_hz: float
    divisor1: int
    divisor2: int
    scanned_inputs: int


def pacer_divisors(clock_hz: float, conversion_rate_hz: float) -> tuple[int, int]:
    """Divisors (counter 1, counter 2) whose product comes closest to clock / rate.

    Products that would convert faster than the card can are excluded.
    """
    ideal = clock_hz / conversion_rate_hz
    smallest_product = math.ceil(clock_hz / MAX_CONVERSION_RATE_HZ - 1e-9)
    first = np.arange(MIN_DIVISOR, MAX_DIVISOR + 1, dtype=np.float64)
    second = np.clip(np.rint(ideal / first), MIN_DIVISOR, MAX_DIVISOR)
    second = np.maximum(second, np.ceil(smallest_product / first))
    error = np.abs(first * second - ideal)
    error[second > MAX_DIVISOR] = np.inf
    best = int(np.argmin(error))
    return int(first[best]), int(second[best])


def scan_timing(
    clock_hz: float,
    scan_rate_hz: float,
    scanned: int,
    rate_tolerance: float = DEFAULT_RATE_TOLERANCE,
) -> ScanTiming:
    """The pacer setting for `scanned` inputs at `scan_rate_hz`; `ParameterError` if none fits."""
    if not (math.isfinite(scan_rate_hz) and scan_rate_hz > 0):
        raise ParameterError("scan_rate_hz", f"expected a positive rate, got {scan_rate_hz!r}")
    conversion_rate = scan_rate_hz * scanned
    if conversion_rate > MAX_CONVERSION_RATE_HZ * (1 + 1e-9):
        raise ParameterError(
            "scan_rate_hz",
            f"{scan_rate_hz:g} Hz x {scanned} scanned inputs ="
            f" {conversion_rate:g} conversions/s"
            f" exceeds the card's {MAX_CONVERSION_RATE_HZ:g}/s;"
            f" at most {fastest_scan_rate_hz(clock_hz, scanned):.6g} Hz for {scanned} inputs"
            f" at a {clock_hz / 1e6:g} MHz clock",
        )
    slowest = clock_hz / MAX_DIVISOR**2 / scanned
    if scan_rate_hz < slowest * (1 - 1e-9):
        raise ParameterError(
            "scan_rate_hz",
            f"{scan_rate_hz:g} Hz is below the slowest pacer rate, {slowest:.3g} Hz for"
            f" {scanned} inputs at a {clock_hz / 1e6:g} MHz clock",
        )
    divisor1, divisor2 = pacer_divisors(clock_hz, conversion_rate)
    achieved_conversion = clock_hz / (divisor1 * divisor2)
    achieved_scan = achieved_conversion / scanned
    error = abs(achieved_scan - scan_rate_hz) / scan_rate_hz
    if error > rate_tolerance:
        raise ParameterError(
            "scan_rate_hz",
            f"{scan_rate_hz:g} Hz cannot be made from a {clock_hz / 1e6:g} MHz clock within"
            f" {rate_tolerance:.2%}; the nearest is {achieved_scan:.6g} Hz"
            f" (divisors {divisor1} x {divisor2}); at most"
            f" {fastest_scan_rate_hz(clock_hz, scanned):.6g} Hz for {scanned} inputs",
        )
    return ScanTiming(scan_rate_hz, achieved_scan, achieved_conversion, divisor1, divisor2, scanned)


def fastest_scan_rate_hz(clock_hz: float, scanned: int) -> float:
    """The fastest scan rate the pacer makes for `scanned` inputs (divisors of at least 2)."""
    divisor1, divisor2 = pacer_divisors(clock_hz, MAX_CONVERSION_RATE_HZ)
    return clock_hz / (divisor1 * divisor2) / scanned
