"""A load cell that sticks while the load is held is caught by the other cell in series.

transverse holds 30 kip while the nut strokes at 6 in/s. A stuck cell reads
a load the loop is content with, so no loop error grows: the rod and bearing
cells, which carry the same load in series, are compared instead
(`safety.errors.load_cells`: 3 kip for 20 ms in the shipped config).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import tomli_w

from experiments.logdata import LogData
from rig.cli import main
from rig.config import load_stand
from rig.planning import RunRequest
from rig.runner import Runner
from rig.sequence import Plan, hold
from rig.session import exit_status, run
from tests.runtime.fake_stand import FakeStand, sim_run_options

STAND_PATH = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"

FAULT_TIME_S = 6.5
#: Fault to trip: the stuck cell's reading parts from the true load as the strokes swing it.
BOUND_S = 1.5


@pytest.mark.parametrize("cell", ["thrust_rod", "thrust_bearing"])
def test_a_stuck_load_cell_trips_on_the_disagreement_before_the_load_runs_away(
    cell: str, tmp_path: Path
) -> None:
    request = RunRequest(
        "transverse",
        overrides=("cycles=3",),
        out_dir=str(tmp_path),
        faults=(f"sensor-stuck@{FAULT_TIME_S}:{cell}",),
        yes=True,
    )
    result = run(request)
    assert exit_status(result.status) == 1
    [trip] = [event for event in result.events if event.severity == "trip"]
    assert trip.source == "load-cell disagreement", trip.message
    assert 0 < trip.t_s - FAULT_TIME_S < BOUND_S
    other = "thrust_bearing" if cell == "thrust_rod" else "thrust_rod"
    with LogData(result.log) as log:
        _, true_load_lbf = log.series(other, FAULT_TIME_S, trip.t_s)
    assert true_load_lbf.min() > 25_000 and true_load_lbf.max() < 40_000, "caught in time"


def test_a_stand_config_without_the_table_is_valid_and_compares_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tomllib.loads(STAND_PATH.read_text())
    del data["safety"]["errors"]["load_cells"]
    drive = data["devices"]["drive"]
    drive["eds"] = str(STAND_PATH.parent / drive["eds"])
    config = tmp_path / "stand.toml"
    config.write_bytes(tomli_w.dumps(data).encode())
    assert main(["check-config", str(config)]) == 0
    capsys.readouterr()
    stand = load_stand(config)
    plan = Plan("hold", (hold("hold", "large", "force", 0.0, 0.1),))
    assert Runner(FakeStand(stand), stand, plan, sim_run_options())._load_cell_error is None
