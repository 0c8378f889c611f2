"""Every experiment runs end to end on the simulated stand: exit 0, a log with its `/results`.

Each goes through the command line in-process (`rig run EXP --backend sim`),
with the defaults except where a default run is long (the transverse test's
200 cycles become 20). The transverse test also runs with a worn nut: the
wear must show in its trend, and not in the healthy run.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig import registry
from rig.cli import main
from rig.review.logfile import open_log

RUNS = {
    "transient": (),
    "transverse": ("cycles=20",),
    "friction": (),
    "duty_cycle": (),
    "passive_damping": (),
    "stiff_arm": (),
    "load_tracking": (),
}
#: Results a healthy default run leaves null by design, as its experiment's page says.
MAY_BE_NULL = {"passive_damping": [".rolloff_frequency_hz"]}  # no roll-off inside the sweep
#: Nut wear: friction six times the healthy nut's, play growing with travel under side load.
WORN_NUT = "bearing-wear@0:6"


def rig_run(
    capsys: pytest.CaptureFixture[str], out_dir: Path, experiment: str, *extra: str
) -> tuple[int, dict]:
    arguments = ["run", experiment, "--backend", "sim", "--yes", "--json", "--out", str(out_dir)]
    for override in RUNS[experiment]:
        arguments += ["--set", override]
    status = main([*arguments, *extra])
    captured = capsys.readouterr()
    return status, json.loads(captured.out) if captured.out.strip() else {"stderr": captured.err}


def unmeasured(results: object, key: str = "") -> list[str]:
    """The keys of results that came out NaN (null in the JSON), nested ones as a.b[0]."""
    if results is None:
        return [key]
    if isinstance(results, dict):
        return [
            bad for name, value in results.items() for bad in unmeasured(value, f"{key}.{name}")
        ]
    if isinstance(results, list):
        return [bad for i, value in enumerate(results) for bad in unmeasured(value, f"{key}[{i}]")]
    return []


@pytest.mark.parametrize("experiment", sorted(RUNS))
def test_default_run_completes_with_its_results_in_the_log(
    experiment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, report = rig_run(capsys, tmp_path, experiment)
    assert status == 0, report
    assert report["status"] == "completed"
    assert report["experiment"] == experiment
    log = Path(report["log"])
    assert log.is_file() and Path(report["rrd"]).is_file()
    run_log = open_log(log)
    stored = run_log.results()
    troubles = [
        f"{event['kind']}: {event['message']}"
        for event in run_log.events()
        if event["severity"] in ("warning", "error", "trip") and event["kind"] != "preview"
    ]
    assert troubles == [], "a default run logs no trouble beyond the preview's warnings"
    assert stored["verdict"] == report["results"]["verdict"]
    assert unmeasured(report["results"]) == MAY_BE_NULL.get(experiment, [])
    headline = registry.find(experiment).headline
    assert headline, "every experiment names the results `rig run` prints"
    for _, key, *_ in headline:
        value: object = report["results"]
        for part in key.split("."):
            assert isinstance(value, dict) and part in value, f"{key} is not in the results"
            value = value[part]
        assert value is not None or f".{key}" in MAY_BE_NULL.get(experiment, []), key
    assert stored["run_status"] == "completed"
    if experiment == "transverse":
        assert report["results"]["verdict"] == "no wear shown"


def test_a_worn_nut_shows_in_the_transverse_wear_trend(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, report = rig_run(capsys, tmp_path, "transverse", "--fault", WORN_NUT)
    assert status == 0, report
    results = report["results"]
    assert results["verdict"] == "wear shown"
    deflection = results["wear_trend"]["transverse_deflection"]
    assert deflection["significant"] is True
    assert deflection["growth"] > 0.02
