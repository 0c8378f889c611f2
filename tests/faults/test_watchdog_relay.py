"""A loop that hangs finds the supply vented by the watchdog relay when it comes back."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.planning import RunRequest
from rig.session import run

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
HANG = "tick-overrun@3:0.3"  # one 0.3 s gap in the loop, longer than the DAQ's FIFO holds


def _stand(tmp_path: Path, relay: bool) -> Path:
    """The stand, with or without its relay; the drive switched off at the end of its stop.

    A drive that holds its stop lets the held load off before it is switched
    off (decision 0026), and that takes longer than the supply takes to vent:
    it would hide what the relay saves.
    """
    text = STAND.read_text().replace('quick_stop_end = "hold"', 'quick_stop_end = "disable"')
    if not relay:
        start, end = text.index("[digital.controller_ok]"), text.index("[digital.estop_chain]")
        text = text[:start] + text[end:]
    tmp_path.mkdir()
    config = tmp_path / "stand.toml"
    config.write_text(text)
    (tmp_path / "eds").symlink_to(STAND.parent / "eds")
    return config


def _safe_after_hang_s(tmp_path: Path, config: Path) -> float:
    request = RunRequest(
        "load_tracking",
        config_path=str(config),
        out_dir=str(tmp_path / "out"),
        seed=3,
        faults=(HANG,),
        yes=True,
    )
    result = run(request)
    assert result.status == "tripped"
    (safe,) = [event for event in result.events if event.kind == "safe"]
    assert "supply vented" in safe.message and safe.severity == "info", safe.message
    assert result.extra["safe_time_s"] is not None
    return float(result.extra["safe_time_s"])


def test_the_relay_has_vented_the_supply_before_the_hung_loop_returns(tmp_path: Path) -> None:
    with_relay = _safe_after_hang_s(tmp_path / "relay", _stand(tmp_path / "relay", True))
    without_relay = _safe_after_hang_s(tmp_path / "plain", _stand(tmp_path / "plain", False))
    # the relay dropped out 50 ms into the 0.3 s hang: the pressure switch was open on return
    assert with_relay == pytest.approx(0.0, abs=0.01)
    # without it, the vent starts only when the loop is back and takes its own time
    assert without_relay > 0.1
