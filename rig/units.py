"""Quantities with units, parsed once at load time by pint.

Config files and `--set` values carry their unit as text ("100 kip",
"7 in/s"). This module turns such text into a float in a stated unit and
rejects text whose dimension is wrong, so nothing downstream ever guesses.
"""

from __future__ import annotations

import math
import re
from functools import cache

import pint


class QuantityError(ValueError):
    """Text that is not a quantity of the expected dimension."""


@cache
def registry() -> pint.UnitRegistry:
    """The one unit registry of the program, with the stand's few extra names."""
    ureg: pint.UnitRegistry = pint.UnitRegistry()
    ureg.define("rev = revolution")
    return ureg


#: One number, then a unit expression in which digits appear only as exponents.
_NUMBER = re.compile(r"\s*[-+]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf(?:inity)?)", re.I)
#: What a unit expression may not hold once its exponents are taken out: a second number,
#: arithmetic between quantities, separators, or a non-finite word.
_NOT_IN_A_UNIT = re.compile(r"[\d=,;+-]|\b(?:nan|inf(?:inity)?)\b", re.I)
_EXPONENT = re.compile(r"(?:\^|\*\*)\s*\(?[-+]?\d+(?:\.\d+)?\)?")


def parse_quantity(text: str, unit: str) -> float:
    """Convert quantity text such as "2500 psi" to a float in `unit`.

    Raises QuantityError naming the expected dimension when the text is not
    one number and a unit ("2 s 3" is not six seconds), has no unit while
    one is required, has the wrong dimension, or is not finite.
    """
    ureg = registry()
    target = ureg.Unit(unit)
    cleaned = text.replace("±", "").strip()
    number = _NUMBER.match(cleaned)
    unit_text = cleaned[number.end() :] if number else cleaned
    if number is not None and not math.isfinite(float(number.group())):
        raise QuantityError(f"{text!r} is not a finite quantity (expected {describe(unit)})")
    if number is None or re.search(
        r"[\d=,;+-]|\b(?:nan|inf(?:inity)?)\b", _EXPONENT.sub("", unit_text), re.I
    ):
        raise QuantityError(f"{text!r} is not one number and a unit (expected {describe(unit)})")
    try:
        quantity: pint.Quantity = ureg.Quantity(cleaned)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as exc:
        raise QuantityError(f"unknown unit in {text!r} (expected {describe(unit)})") from exc
    except Exception as exc:  # pint's parser raises several unrelated types on garbage
        raise QuantityError(f"{text!r} is not a quantity (expected {describe(unit)})") from exc
    if not isinstance(quantity, pint.Quantity):
        raise QuantityError(f"{text!r} is not a quantity (expected {describe(unit)})")
    if quantity.dimensionless and not target.dimensionless:
        raise QuantityError(f"{text!r} has no unit (expected {describe(unit)})")
    try:
        value = float(quantity.to(target).magnitude)
    except pint.errors.DimensionalityError as exc:
        raise QuantityError(
            f"{text!r} is {dimension_name(str(quantity.units))}, expected {describe(unit)}"
        ) from exc
    if not math.isfinite(value):
        raise QuantityError(f"{text!r} is not a finite quantity (expected {describe(unit)})")
    return value


def convert(value: float, from_unit: str, to_unit: str) -> float:
    """Convert a plain number between two units of the same dimension."""
    ureg = registry()
    return float(ureg.Quantity(value, from_unit).to(to_unit).magnitude)


def conversion_factor(from_unit: str, to_unit: str) -> float:
    """The factor f such that value_in_to_unit = f * value_in_from_unit."""
    return convert(1.0, from_unit, to_unit)


def is_unit(text: str) -> bool:
    """True when `text` names a unit pint knows."""
    try:
        registry().Unit(text)
    except Exception:
        return False
    return True


#: Readable dimension names, keyed by an example unit of that dimension.
_DIMENSION_EXAMPLES = {
    "m": "a length",
    "kg": "a mass",
    "s": "a time",
    "A": "a current",
    "N": "a force",
    "Pa": "a pressure",
    "m/s": "a speed",
    "m^3/s": "a volume flow",
    "m^3": "a volume",
    "Hz": "a frequency",
    "N*m": "a torque or energy",
    "N/m": "a stiffness",
    "N*s/m": "a linear damping",
    "V": "a voltage",
    "ohm": "a resistance",
    "N*m/A": "a torque constant",
    "H": "an inductance",
    "kg*m^2": "a moment of inertia",
    "N*m*s": "a rotary damping",
    "W": "a power",
    "kg/m^3": "a density",
    "m^3/s/Pa": "a leakage coefficient",
    "N/s": "a force rate",
    "A/s": "a current rate",
    "V/s": "a voltage rate",
    "A/V": "an amplifier gain",
    "dimensionless": "a plain number",
}


def dimension_name(unit: str) -> str:
    """A readable name for the dimension of `unit` ("a force", "a pressure")."""
    ureg = registry()
    dimensionality = ureg.Unit(unit).dimensionality
    for example, name in _DIMENSION_EXAMPLES.items():
        if ureg.Unit(example).dimensionality == dimensionality:
            return name
    return f"a quantity of dimension {dimensionality}"


def describe(unit: str) -> str:
    """What the caller expected, e.g. "a force such as '10 lbf'"."""
    return f"{dimension_name(unit)} such as '1 {unit}'"
