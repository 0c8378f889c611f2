"""The health monitor on a real duty-cycle run of the simulated stand, on line and from the log.

The drive's motor loses 30 % of its flux five seconds in (`--fault
flux-weakening@5:0.7`): the on-line monitor must flag it in the run's results,
`rig health estimate` must give the run's own verdict again from the log, and a
run without the fault must raise no alarm.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.cli import main
from rig.planning import RunRequest
from rig.session import RunResult, run

FAULT_TIME_S = 5.0
KM_FRACTION = 0.7


def duty_cycle(out_dir: Path, faults: tuple[str, ...] = ()) -> RunResult:
    result = run(RunRequest("duty_cycle", out_dir=str(out_dir), faults=faults, yes=True, seed=2))
    assert result.status == "completed", result.as_json()["events"]
    return result


@pytest.fixture(scope="module")
def weakened(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    out_dir = tmp_path_factory.mktemp("flux-weakening")
    return duty_cycle(out_dir, (f"flux-weakening@{FAULT_TIME_S}:{KM_FRACTION}",))


def test_on_line_monitor_flags_the_weakened_motor(weakened: RunResult) -> None:
    results = weakened.results
    assert results["health_fault"] is True
    assert results["verdict"].startswith("health:")
    assert results["km_fraction_final"] == pytest.approx(KM_FRACTION, rel=0.03)
    assert FAULT_TIME_S < results["health_detection_time_s"] < FAULT_TIME_S + 2.0


def test_health_estimate_finds_the_fault_again_in_the_log(
    weakened: RunResult, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["health", "estimate", weakened.log, "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    summary = json.loads(captured.out)
    assert summary["method"] == "ekf"
    assert summary["fault_detected"] is True
    # The run's own verdict again: same stretch of samples, same noise settings.
    on_line = weakened.results
    # On line an event is stamped at its tick's end, off line at the tick's newest scan.
    tick_s = 1e-3
    assert summary["detection_time_s"] == pytest.approx(
        on_line["health_detection_time_s"], abs=tick_s
    )
    assert summary["km_final_fraction"] == pytest.approx(on_line["km_fraction_final"], abs=1e-6)
    with h5py.File(weakened.log, "r") as log:
        monitored = int(np.isfinite(log["health/km_fraction"][()]).sum())
    assert summary["samples"] == monitored
    assert any("the on-line monitor ran from" in note for note in summary["notes"])


def test_no_alarm_without_the_fault(tmp_path: Path) -> None:
    results = duty_cycle(tmp_path).results
    assert results["health_fault"] is False
    assert results["km_fraction_final"] == pytest.approx(1.0, abs=0.05)
