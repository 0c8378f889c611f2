"""The live view writes an .rrd that Rerun reads back: decimated series, steps, trips, blueprint."""

from __future__ import annotations

import os
import threading
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from rerun.chunk import RrdReader

from rig.cli import main
from rig.live import LiveView, MinMaxDecimator, bucket_samples, spawn_local_viewer
from rig.record import ChannelSpec, ClockedGroup, Panel
from rig.record.synthetic import write_synthetic_run
from rig.viewer import viewer_executable, viewer_problem

SECONDS = 2.0
FAST_HZ = 25_000.0


def _read_rrd(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], list[str]]:
    """Per entity: times (s) and scalar values of every row, plus every text-log line."""
    times: dict[str, list[np.ndarray]] = defaultdict(list)
    values: dict[str, list[np.ndarray]] = defaultdict(list)
    texts: list[str] = []
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" in names and "run_time" in names:
            t = batch.column("run_time").cast(pa.int64()).to_numpy() / 1e9
            scalars = pc.list_flatten(batch.column("Scalars:scalars")).to_numpy()
            times[chunk.entity_path].append(t)
            values[chunk.entity_path].append(scalars)
        if "TextLog:text" in names:
            texts += pc.list_flatten(batch.column("TextLog:text")).to_pylist()
    join = {key: np.concatenate(parts) for key, parts in times.items()}
    return join, {key: np.concatenate(parts) for key, parts in values.items()}, texts


def _blueprint_strings(path: Path) -> str:
    """Every text value in the blueprint store of an .rrd (view names, entity paths)."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    texts: list[str] = []
    for chunk in reader.stream(store=store).to_chunks():
        for column in chunk.to_record_batch().columns:
            kind = column.type
            flat = column
            if pa.types.is_list(kind):
                flat, kind = pc.list_flatten(column), kind.value_type
            if pa.types.is_string(kind) or pa.types.is_large_string(kind):
                texts += [str(text) for text in flat.to_pylist()]
    return "\n".join(texts)


@pytest.fixture(scope="module")
def live_rrd(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    path = tmp_path_factory.mktemp("live") / "run.rrd"
    fast = ClockedGroup(
        "analog", "channels", FAST_HZ, [ChannelSpec("thrust_rod", "lbf"), ChannelSpec("x", "in")]
    )
    slow = ClockedGroup("control", "control", 1000.0, [ChannelSpec("feedback", "lbf")])
    rng = np.random.default_rng(1)
    signal = rng.normal(size=(int(SECONDS * FAST_HZ), 2)).astype(np.float32)
    live = LiveView(
        path,
        "live-test",
        [fast, slow],
        panels=[Panel("Forces", ["channels/thrust_rod", "control/feedback"])],
    )
    live.step_started(0, "preload", "hold", 0.0)
    for tick in range(int(SECONDS * 1000)):
        live.append("analog", signal[tick * 25 : (tick + 1) * 25])
        live.append("control", np.array([[tick * 1.0]]))
    live.step_finished(0, 1.0, "passed")
    live.step_started(1, "cycle", "cycle", 1.0)
    live.event(1.5, "trip", "limit", "safety", "rod_force above 105 kip")
    live.close()
    return path, signal


def test_fast_series_are_decimated_to_at_most_2_khz(live_rrd: tuple[Path, np.ndarray]) -> None:
    path, signal = live_rrd
    times, values, _ = _read_rrd(path)
    thrust_t, thrust = times["/channels/thrust_rod"], values["/channels/thrust_rod"]
    assert len(thrust) <= 2000 * SECONDS
    assert len(thrust) >= 0.9 * 2000 * SECONDS
    assert np.all(np.diff(thrust_t) >= 0)
    bucket = bucket_samples(FAST_HZ, 2000.0)
    whole = signal[: (len(signal) // bucket) * bucket, 0]
    assert thrust.max() == pytest.approx(whole.max())
    assert thrust.min() == pytest.approx(whole.min())
    per_second = np.histogram(thrust_t, bins=np.arange(0.0, SECONDS + 0.5, 0.5))[0] / 0.5
    assert per_second.max() <= 2000


def test_slow_series_are_sent_whole(live_rrd: tuple[Path, np.ndarray]) -> None:
    times, values, _ = _read_rrd(live_rrd[0])
    np.testing.assert_array_equal(values["/control/feedback"], np.arange(2000.0))
    np.testing.assert_allclose(times["/control/feedback"], np.arange(2000) / 1000.0)


def test_steps_and_trips_are_on_the_timeline(live_rrd: tuple[Path, np.ndarray]) -> None:
    times, values, texts = _read_rrd(live_rrd[0])
    assert any("step 0 preload (hold) started" in text for text in texts)
    assert any("ended: passed" in text for text in texts)
    assert any("rod_force above 105 kip" in text for text in texts)
    # a staircase: each index held to the next step's start, the last to the end of the run
    assert values["/sequence/step"].tolist() == [0.0, 0.0, 1.0, 1.0]
    assert times["/sequence/step"].tolist() == [0.0, 1.0, 1.0, SECONDS]
    assert times["/sequence/trip"].tolist() == [1.5]


def test_the_blueprint_is_in_the_file(live_rrd: tuple[Path, np.ndarray]) -> None:
    blueprint_text = _blueprint_strings(live_rrd[0])
    assert "Forces" in blueprint_text
    assert "Events" in blueprint_text


def test_a_panel_that_mixes_units_becomes_one_view_per_unit(tmp_path: Path) -> None:
    """One y axis per view: a shaft torque in in*lbf is not drawn against one in N*m."""
    analog = ClockedGroup(
        "analog",
        "channels",
        1000.0,
        [ChannelSpec("shaft_torque", "in*lbf"), ChannelSpec("torque_arm_1", "lbf")],
    )
    drive = ClockedGroup("drive", "channels", 1000.0, [ChannelSpec("motor_torque", "N*m")])
    path = tmp_path / "units.rrd"
    torque = ["channels/shaft_torque", "channels/motor_torque", "channels/torque_arm_1"]
    live = LiveView(path, "units-test", [analog, drive], panels=[Panel("Torque", torque)])
    live.close()
    names = _blueprint_strings(path).splitlines()
    assert {"Torque [in*lbf]", "Torque [N*m]", "Torque [lbf]"} <= set(names)
    assert "Torque" not in names


def test_health_estimates_are_drawn_at_200_points_a_second_with_their_extremes(
    tmp_path: Path,
) -> None:
    health = ClockedGroup("health", "health", 1000.0, [ChannelSpec("km_fraction", "")])
    path = tmp_path / "health.rrd"
    live = LiveView(path, "health-test", [health])
    estimate = np.linspace(1.0, 0.7, 2000)
    estimate[1234] = 0.2  # one sample far off: the screen must still show it
    for tick in range(2000):
        live.append("health", estimate[tick : tick + 1, None])
    live.close()
    times, values, _ = _read_rrd(path)
    assert len(values["/health/km_fraction"]) <= 2 * 200
    assert values["/health/km_fraction"].min() == pytest.approx(0.2)
    assert 1.234 in times["/health/km_fraction"].round(6).tolist()


def test_a_flat_bucket_is_one_point_and_a_nan_hides_no_peak() -> None:
    samples = np.array([[3.0], [3.0], [3.0], [3.0], [1.0], [9.0], [np.nan], [2.0]])
    ((indices, values),) = MinMaxDecimator(1, 4).add(0, samples)
    assert indices.tolist() == [0, 4, 5]  # the flat first bucket once; 1 and 9 of the second
    assert values.tolist() == [3.0, 1.0, 9.0]


def test_an_empty_block_gives_no_points_and_leaves_the_carry_as_it_was() -> None:
    decimator = MinMaxDecimator(3, 10)
    assert [len(i) for i, _ in decimator.add(0, np.ones((4, 3)))] == [0, 0, 0]
    assert [len(i) for i, _ in decimator.add(4, np.empty((0, 3)))] == [0, 0, 0]
    assert [i.tolist() for i, _ in decimator.add(4, np.ones((6, 3)))] == [[0], [0], [0]]
    empty_start = MinMaxDecimator(2, 10)
    assert [len(i) for i, _ in empty_start.add(0, np.empty((0, 2)))] == [0, 0]


def test_decimation_does_not_depend_on_how_blocks_are_cut() -> None:
    signal = np.random.default_rng(2).normal(size=(10_000, 1))
    whole = MinMaxDecimator(1, 25).add(0, signal)[0]
    pieces = MinMaxDecimator(1, 25)
    cut = [pieces.add(start, signal[start : start + 37])[0] for start in range(0, 10_000, 37)]
    np.testing.assert_array_equal(np.concatenate([c[0] for c in cut]), whole[0])
    np.testing.assert_array_equal(np.concatenate([c[1] for c in cut]), whole[1])


def test_replay_rebuilds_the_recorded_blueprint(tmp_path: Path) -> None:
    log = tmp_path / "run.h5"
    write_synthetic_run(log, 1.0, scan_rate_hz=5000.0, status="tripped")
    out = tmp_path / "replay.rrd"
    assert main(["review", "replay", str(log), "-o", str(out)]) == 0
    _, values, texts = _read_rrd(out)
    assert len(values["/channels/thrust_rod"]) <= 2000
    assert len(values["/control/setpoint"]) == 1000
    assert any("rod_force above 105 kip" in text for text in texts)
    blueprint_text = _blueprint_strings(out)
    assert "Command vs feedback" in blueprint_text and "Pressures" in blueprint_text


def test_the_viewer_is_spawned_bound_to_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    """The spawn itself is replaced: no viewer may start in tests."""
    spawned: list[dict[str, object]] = []
    monkeypatch.setattr(
        "rig.live.view.rerun_bindings.spawn", lambda **kwargs: spawned.append(kwargs)
    )
    monkeypatch.setattr("rig.live.view.viewer_executable", lambda: "/opt/rerun/bin/rerun")
    assert spawn_local_viewer(9876) == "rerun+http://127.0.0.1:9876/proxy"
    assert spawned == [
        {
            "port": 9876,
            "executable_path": "/opt/rerun/bin/rerun",
            "extra_args": ["--bind", "127.0.0.1"],
        }
    ]


def test_the_viewer_the_wheel_ships_is_found_without_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "")
    found = viewer_executable()
    assert found is not None and Path(found).name == "rerun" and os.access(found, os.X_OK)


@pytest.mark.parametrize(
    ("display", "wayland", "installed", "problem"),
    [
        (":0", None, True, None),
        (None, "wayland-0", True, None),
        (None, None, True, "there is no display"),
        (":0", None, False, "not installed"),
    ],
)
def test_a_viewer_needs_an_executable_and_on_linux_a_display(
    monkeypatch: pytest.MonkeyPatch,
    display: str | None,
    wayland: str | None,
    installed: bool,
    problem: str | None,
) -> None:
    monkeypatch.setattr("rig.viewer.sys.platform", "linux")
    monkeypatch.setattr("rig.viewer.os.name", "posix")
    monkeypatch.setattr("rig.viewer.viewer_executable", lambda: "/opt/rerun" if installed else None)
    for name, value in (("DISPLAY", display), ("WAYLAND_DISPLAY", wayland)):
        if value is None:
            monkeypatch.delenv(name, raising=False)
        else:
            monkeypatch.setenv(name, value)
    found = viewer_problem()
    assert found is None if problem is None else problem in (found or "")


def test_a_missing_viewer_is_an_error_not_a_spawn(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("rig.live.view.viewer_executable", lambda: None)
    with pytest.raises(RuntimeError, match="not installed"):
        spawn_local_viewer(9876)


def test_a_view_that_fails_keeps_taking_blocks_and_texts_and_closes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(self: LiveView, block: object) -> None:
        raise RuntimeError("viewer went away")

    monkeypatch.setattr(LiveView, "_send_block", broken)
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("feedback", "lbf")])
    live = LiveView(tmp_path / "run.rrd", "broken", [group], queue_blocks=4)
    for tick in range(20_000):  # far more batches and texts than the queue holds
        live.append("control", np.array([[float(tick)]]))
        live._hand_over("control")  # a batch a tick: the queue of 4 would fill at once
        if tick % 100 == 0:
            live.event(tick / 1000, "info", "state", "runner", "tick")
    live.close()
    assert isinstance(live.failure, RuntimeError)


def test_a_stuck_viewer_never_holds_up_the_tick(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    released = threading.Event()

    def stuck(self: LiveView, block: object) -> None:
        released.wait()

    monkeypatch.setattr(LiveView, "_send_block", stuck)
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("feedback", "lbf")])
    live = LiveView(tmp_path / "run.rrd", "stuck", [group], queue_blocks=4)
    for tick in range(200):  # the viewer takes one batch and sticks on it; the queue fills
        live.append("control", np.array([[float(tick)]]))
        live._hand_over("control")
        live.event(tick / 1000, "trip", "limit", "safety", "an event the view cannot take")
    assert live.skipped_blocks > 0 and live.skipped_texts > 0
    released.set()
    live.close()
    assert live.failure is None


def test_a_viewer_thread_still_sending_when_the_view_closes_is_a_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A replay must not take a view the thread had not finished for a whole one."""
    released = threading.Event()

    def slow(self: LiveView, block: object) -> None:
        released.wait()

    monkeypatch.setattr(LiveView, "_send_block", slow)
    monkeypatch.setattr("rig.live.view._CLOSE_TIMEOUT_S", 0.2)
    group = ClockedGroup("control", "control", 1000.0, [ChannelSpec("feedback", "lbf")])
    live = LiveView(tmp_path / "run.rrd", "slow", [group], block_when_full=True)
    live.append("control", np.array([[1.0]]))
    try:
        live.close()
        assert isinstance(live.failure, TimeoutError)
    finally:
        released.set()
