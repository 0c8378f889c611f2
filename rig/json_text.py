"""Strict JSON text for everything rig prints or stores as JSON.

Python's `json` writes NaN and infinities as bare `NaN` / `Infinity`, which
RFC 8259 does not allow and strict parsers (JavaScript's `JSON.parse`, Go,
jq in strict mode) refuse. A result that could not be measured is NaN in the
analysis; in JSON it is `null`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any


def to_json(payload: Any, *, indent: int | None = None) -> str:
    """JSON text of `payload`: numpy values made plain, NaN and infinities as null."""
    return json.dumps(plain(payload), indent=indent, allow_nan=False)


def plain(value: Any) -> Any:
    """`value` as JSON's types: dicts, lists, str, int, float (finite), bool and None."""
    if isinstance(value, Mapping):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (str, int, bool)):
        return value
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return plain(value.tolist())
    raise TypeError(f"cannot put {type(value).__name__} in JSON")
