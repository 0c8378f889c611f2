"""A drive that cannot be set up stops the run before anything is pressurised, stand safe."""

from __future__ import annotations

import shutil
from pathlib import Path

from rig.planning import RunRequest
from rig.session import exit_status, run
from tests.eds import eds_without_consumer_heartbeat

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"


def test_a_drive_without_a_consumer_heartbeat_stops_the_run_at_start_up(tmp_path: Path) -> None:
    eds_without_consumer_heartbeat(tmp_path / "eds")
    shutil.copy(STAND, tmp_path / "stand.toml")
    request = RunRequest(
        "load_tracking",
        config_path=str(tmp_path / "stand.toml"),
        out_dir=str(tmp_path / "out"),
        yes=True,
    )
    result = run(request)
    assert exit_status(result.status) == 1
    trip = next(event for event in result.events if event.severity == "trip")
    assert trip.source == "drive" and 'lost_master_timeout = "0 s"' in trip.message
    assert not any(event.kind == "hydraulics" for event in result.events)  # the pump never ran
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert safe.severity == "info" and "drive disabled" in safe.message, safe.message
