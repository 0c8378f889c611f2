"""Experiment parameters: declared with units, given as text, converted once.

An experiment declares its parameters (name, default, unit, description). The
operator overrides them from a TOML file (`--params F`) or the command line
(`--set peak_force="90 kip"`); both carry units like the stand config. The
resolved set keeps SI values for the plan and the text as given for the log.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import tomli_w

from rig.errors import RigInputError
from rig.units import QuantityError, convert, parse_quantity

Kind = Literal["quantity", "quantity_list", "integer", "number", "text", "choice"]


@dataclass(frozen=True)
class Parameter:
    """One experiment parameter.

    `unit` is the SI unit the plan receives (quantities); `default` is text with
    a unit for quantities ("80 kip"), a list of such texts for quantity lists.
    A quantity list may be empty only where `empty_allowed` says so.
    """

    name: str
    kind: Kind
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    empty_allowed: bool = False

    def convert(self, value: Any, origin: str) -> Any:
        """The SI value of `value`, or an input error naming the parameter and `origin`."""
        where = f"{origin}: parameter {self.name!r}"
        try:
            converted = self._convert(value)
        except (QuantityError, ValueError, TypeError) as exc:
            raise RigInputError(f"{where}: {exc}") from None
        for number in converted if isinstance(converted, list) else [converted]:
            if isinstance(number, int | float) and not isinstance(number, bool):
                self._check_bounds(number, where)
        return converted

    def _convert(self, value: Any) -> Any:
        if self.kind == "quantity":
            return parse_quantity(self._text(value), self.unit)
        if self.kind == "quantity_list":
            items = _split_list(value)
            if not items and not self.empty_allowed:
                raise ValueError("expected a non-empty list of quantities")
            return [parse_quantity(self._text(item), self.unit) for item in items]
        if self.kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int | str):
                raise ValueError(f"expected a whole number, got {value!r}")
            try:
                return int(value)
            except ValueError:
                raise ValueError(f"expected a whole number, got {value!r}") from None
        if self.kind == "number":
            if isinstance(value, bool):
                raise ValueError(f"expected a number, got {value!r}")
            number = float(value)
            if not math.isfinite(number):
                raise ValueError(f"expected a finite number, got {value!r}")
            return number
        if self.kind == "choice":
            if value not in self.choices:
                raise ValueError(
                    f"expected one of {', '.join(self.choices)}; got {_as_typed(value)}"
                )
            return value
        if not isinstance(value, str):
            raise ValueError(f"expected text, got {value!r}")
        return value

    def _text(self, value: Any) -> str:
        """A quantity's text; a bare number is refused with the unit it lacks shown."""
        if isinstance(value, bool) or not isinstance(value, str):
            raise ValueError(
                f"expected a quantity with its unit, as in {self._example()!r};"
                f" got {_as_typed(value)}"
            )
        return value

    def _example(self) -> str:
        """A quantity as the default writes it: its first item, or `1` in the SI unit."""
        if isinstance(self.default, list | tuple):
            return str(self.default[0]) if self.default else f"1 {self.unit}"
        return str(self.default)

    def _check_bounds(self, number: float, where: str) -> None:
        if self.minimum is not None and number < self.minimum:
            raise RigInputError(
                f"{where}: {self._shown(number)} is below the minimum {self._shown(self.minimum)}"
            )
        if self.maximum is not None and number > self.maximum:
            raise RigInputError(
                f"{where}: {self._shown(number)} is above the maximum {self._shown(self.maximum)}"
            )

    def _shown(self, number: float) -> str:
        """A value in the unit the parameter's default is written in ("0.01 in", not 0.000254)."""
        if self.kind not in ("quantity", "quantity_list"):
            return f"{number:g}"
        parts = self._example().split(maxsplit=1)
        unit = parts[1] if len(parts) == 2 else self.unit
        return f"{convert(number, self.unit, unit):.6g} {unit}".strip()


def _as_typed(value: Any) -> str:
    """A value as the user typed it: TOML's `false`, not Python's `False`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, str) else str(value)


def _split_list(value: Any) -> list[Any]:
    if isinstance(value, list):
        return value
    if isinstance(value, str):
        items = [item.strip() for item in value.strip("[] ").split(",")]
        if any(not item for item in items) and any(items):
            raise ValueError(f"an empty item in the list {value!r}")
        return [item for item in items if item]
    raise ValueError(f"expected a list, got {value!r}")


class ParameterSet(Mapping[str, Any]):
    """Resolved parameter values (SI) with the text each was given as."""

    def __init__(self, values: dict[str, Any], given: dict[str, Any]) -> None:
        self._values = values
        self._given = given

    def __getitem__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise KeyError(f"no parameter {name!r}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    @property
    def given(self) -> Mapping[str, Any]:
        """The values as the operator wrote them (units as text)."""
        return self._given

    def to_toml(self) -> str:
        """The parameters as used, in the same form a `--params` file takes."""
        return tomli_w.dumps({"params": dict(self._given)})


def resolve(
    parameters: Sequence[Parameter],
    params_file: str | Path | None = None,
    overrides: Sequence[str] = (),
    recorded: tuple[str, str] | None = None,
) -> ParameterSet:
    """Defaults, then the file, then each `KEY=VALUE` override; every value converted.

    `recorded` is (where, TOML text) of parameters as a log recorded them
    (`ParameterSet.to_toml`), read in the file's place.
    """
    declared = {parameter.name: parameter for parameter in parameters}
    given: dict[str, Any] = {name: parameter.default for name, parameter in declared.items()}
    origins: dict[str, str] = dict.fromkeys(declared, "default")
    if params_file is not None:
        recorded = (str(params_file), _read_text(Path(params_file)))
    if recorded is not None:
        origin, text = recorded
        for name, value in params_table(text, origin).items():
            _require_known(name, declared, origin)
            given[name] = value
            origins[name] = origin
    overridden: dict[str, str] = {}
    for override in overrides:
        name, _, text = override.partition("=")
        name = name.strip()
        if not _ or not name:
            raise RigInputError(f"--set {override!r}: expected KEY=VALUE")
        _require_known(name, declared, f"--set {override!r}")
        if name in overridden:  # which one was meant is not for the program to guess
            raise RigInputError(
                f"--set {name} given twice ({overridden[name]!r}, then {text.strip()!r});"
                " expected each parameter once"
            )
        overridden[name] = text.strip()
        given[name] = _override_value(text.strip())
        origins[name] = f"--set {name}"
    values = {name: declared[name].convert(given[name], origins[name]) for name in declared}
    return ParameterSet(values, given)


def _require_known(name: str, declared: Mapping[str, Parameter], origin: str) -> None:
    if name not in declared:
        known = ", ".join(declared)
        raise RigInputError(f"{origin}: unknown parameter {name!r} (expected one of: {known})")


def _override_value(text: str) -> Any:
    """A `--set` value: a TOML literal if it is one (numbers, lists), else the text itself."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text.strip("'\"")


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise RigInputError(f"{path}: no such parameter file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RigInputError(f"{path}: cannot be read: {exc}") from None


def params_table(text: str, origin: str) -> dict[str, Any]:
    """The parameters of a TOML text: at its top level, or in a `[params]` table."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RigInputError(f"{origin}: TOML syntax error: {exc}") from None
    table = data.get("params", data)
    if not isinstance(table, dict) or (set(data) - {"params"} and "params" in data):
        raise RigInputError(f"{origin}: expected parameters at top level or in a [params] table")
    return table
