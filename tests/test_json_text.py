"""JSON that rig prints or stores is strict RFC 8259: no bare NaN or Infinity."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.json_text import to_json
from rig.record import LogWriter
from rig.record.synthetic import stand_groups, synthetic_info


def _refuse(constant: str) -> None:
    raise ValueError(f"not strict JSON: {constant}")


def strict_loads(text: str) -> object:
    return json.loads(text, parse_constant=_refuse)


def test_values_that_could_not_be_measured_are_null() -> None:
    payload = {
        "lag_deg": math.nan,
        "peak": math.inf,
        "floor": -math.inf,
        "per_cycle": np.array([1.5, np.nan], dtype=np.float32),
        "count": np.int64(3),
        "ok": np.bool_(True),
        "nested": [{"x": np.float64("nan")}, (1, "a", None)],
    }
    assert strict_loads(to_json(payload)) == {
        "lag_deg": None,
        "peak": None,
        "floor": None,
        "per_cycle": [1.5, None],
        "count": 3,
        "ok": True,
        "nested": [{"x": None}, [1, "a", None]],
    }


def test_a_value_json_cannot_hold_is_refused() -> None:
    with pytest.raises(TypeError, match="cannot put object in JSON"):
        to_json({"x": object()})


def test_the_logs_results_json_is_strict(tmp_path: Path) -> None:
    path = tmp_path / "nan.h5"
    writer = LogWriter(path, synthetic_info("nan"), stand_groups())
    writer.write_results({"slope": math.nan, "loops": [{"area": math.nan}]})
    writer.close("completed")
    with h5py.File(path, "r") as f:
        text = f["results_json"][()].decode()
        assert strict_loads(text) == {"slope": None, "loops": [{"area": None}]}
        assert strict_loads(f["results"].attrs["loops"]) == [{"area": None}]
        assert math.isnan(f["results"].attrs["slope"])
