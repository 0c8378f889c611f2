"""What the world relies on: sampling, determinism, conditioner hooks, faults at their time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.plant import FAULT_ARGUMENTS, Plant, PlantParameters
from sim_backend.ports import DriveCommand, DriveMode
from tests.plant.conftest import LBF, PSI, pressurised

PERIOD_S = 2e-4


def _column(plant: Plant, sensor: str) -> int:
    return plant.sensor_names.index(sensor)


def test_one_sensor_per_channel_in_order_with_volts_per_sample(
    params: PlantParameters,
) -> None:
    plant = Plant(params)
    assert plant.sensor_names == tuple(sensor.name for sensor in params.sensors)
    volts = plant.advance_sampled(5, PERIOD_S)
    assert volts.shape == (5, len(params.sensors))
    assert volts.dtype == np.float64
    assert plant.time_s == pytest.approx(5 * PERIOD_S)
    assert plant.advance_sampled(0, PERIOD_S).shape == (0, len(params.sensors))


def test_sensors_read_their_quantity_in_channel_units_times_volts_per_unit(
    params: PlantParameters,
) -> None:
    plant = pressurised(params, "small")
    plant.inject("screw-jam")
    plant.set_valve_current(0.5 * params.valve.rated_current_a)
    plant.advance(1.0)
    truth = plant.truth()
    volts = plant.advance_sampled(500, PERIOD_S).mean(axis=0)
    for sensor, quantity, per_unit in (
        ("thrust_rod", "rod_force_n", LBF),
        ("thrust_bearing", "bearing_force_n", LBF),
        ("pressure_supply", "supply_pressure_pa", PSI),
        ("pressure_cap", "cap_pressure_pa", PSI),
        ("valve_current", "valve_current_a", 1e-3),
    ):
        channel = params.sensors[_column(plant, sensor)]
        expected = truth[quantity] / per_unit * channel.volts_per_unit + channel.offset_v
        noise_v = channel.noise_units * channel.volts_per_unit
        assert volts[_column(plant, sensor)] == pytest.approx(expected, abs=5 * noise_v / 20)


def test_noise_has_the_channel_sigma_and_bandwidth_limits_a_step(
    params: PlantParameters,
) -> None:
    plant = Plant(params, seed=3)
    volts = plant.advance_sampled(4000, PERIOD_S)
    j = _column(plant, "pressure_supply")
    channel = params.sensors[j]
    assert volts[:, j].std() == pytest.approx(
        channel.noise_units * channel.volts_per_unit, rel=0.05
    )
    j = _column(plant, "valve_current")
    channel = params.sensors[j]
    plant.set_valve_current(5e-3)
    tau_s = 1 / (2 * math.pi * channel.bandwidth_hz)
    step = plant.advance_sampled(1, tau_s)[0, j]
    final = 5.0 * channel.volts_per_unit
    assert step == pytest.approx(final * (1 - math.exp(-1)), abs=0.02 * final)


def test_outputs_saturate_at_the_conditioner_rails(params: PlantParameters) -> None:
    plant = Plant(params)
    plant.set_valve_current(0.030)  # twice the channel's range
    volts = plant.advance_sampled(50, PERIOD_S)
    assert volts[-1, _column(plant, "valve_current")] == params.sensors[0].rail_v


def test_same_seed_same_volts_however_the_calls_are_cut(params: PlantParameters) -> None:
    def run(seed: int, chunks: list[int]) -> np.ndarray:
        plant = Plant(params, seed=seed)
        plant.set_pump(running=True, loaded=True)
        plant.command_drive(DriveCommand(DriveMode.VELOCITY, 20.0))
        return np.vstack([plant.advance_sampled(n, PERIOD_S) for n in chunks])

    first = run(11, [5] * 40)
    assert np.array_equal(first, run(11, [5] * 40))
    assert np.array_equal(first, run(11, [1, 7, 100, 92]))
    assert not np.array_equal(first, run(12, [5] * 40))


def test_shunt_calibration_shifts_a_bridge_by_its_resistor(params: PlantParameters) -> None:
    plant = Plant(params, seed=5)
    j = _column(plant, "thrust_rod")
    before = plant.advance_sampled(200, PERIOD_S)[:, j].mean()
    plant.set_shunt("thrust_rod", engaged=True)
    shifted = plant.advance_sampled(200, PERIOD_S)[:, j].mean()
    sensor = params.sensors[j]
    assert shifted - before == pytest.approx(sensor.shunt_output_v, abs=0.005)
    assert sensor.shunt_output_v == pytest.approx(
        350 / (2 * 350 + 4 * 59_000) * 10 * 399.4, rel=1e-3
    )
    plant.set_shunt("thrust_rod", engaged=False)
    assert plant.advance_sampled(200, PERIOD_S)[:, j].mean() == pytest.approx(before, abs=0.005)
    with pytest.raises(ValueError, match="not a bridge"):
        plant.set_shunt("axial_position", engaged=True)


def test_auto_zero_nulls_the_present_load(params: PlantParameters) -> None:
    plant = pressurised(params, "small")
    plant.inject("screw-jam")
    plant.set_valve_current(0.3 * params.valve.rated_current_a)
    plant.advance(1.0)
    j = _column(plant, "thrust_rod")
    loaded = plant.advance_sampled(100, PERIOD_S)[:, j].mean()
    removed = plant.auto_zero("thrust_rod")
    assert removed == pytest.approx(loaded, abs=0.01)
    assert plant.advance_sampled(100, PERIOD_S)[:, j].mean() == pytest.approx(0.0, abs=0.01)


def test_sensor_faults_switch_at_their_time(params: PlantParameters) -> None:
    plant = Plant(params, seed=2)
    j = _column(plant, "thrust_rod")
    plant.schedule_fault(0.0103, "sensor-open", sensor="thrust_rod")
    volts = plant.advance_sampled(100, PERIOD_S)
    times = PERIOD_S * np.arange(1, 101)
    assert np.all(volts[times < 0.0103, j] < 1.0)
    assert np.all(volts[times >= 0.0103, j] == params.sensors[j].rail_v)
    assert not plant.bridge_ok("thrust_rod")
    assert plant.bridge_ok("thrust_bearing")
    plant.set_shunt("thrust_rod", engaged=True)
    assert np.all(plant.advance_sampled(5, PERIOD_S)[:, j] == params.sensors[j].rail_v)


def test_stuck_sensor_freezes_and_noisy_sensor_grows_its_noise(params: PlantParameters) -> None:
    plant = Plant(params, seed=4)
    stuck = _column(plant, "pressure_supply")
    noisy = _column(plant, "pressure_cap")
    plant.inject("sensor-stuck", sensor="pressure_supply")
    plant.inject("sensor-noise", sensor="pressure_cap", factor=10.0)
    volts = plant.advance_sampled(1000, PERIOD_S)
    channel = params.sensors[noisy]
    baseline = channel.noise_units * channel.volts_per_unit
    assert volts[:, noisy].std() == pytest.approx(10 * baseline, rel=0.1)
    plant.set_pump(running=True, loaded=True)
    volts = plant.advance_sampled(1000, PERIOD_S)
    assert plant.supply_pressure_pa > 1000 * PSI
    assert np.all(volts[:, stuck] == volts[0, stuck])


def test_stuck_valve_ignores_its_current(params: PlantParameters) -> None:
    plant = pressurised(params, "small", article="none")
    plant.inject("valve-stuck", position=0.2)
    plant.set_valve_current(-params.valve.rated_current_a)
    plant.advance(0.05)
    truth = plant.truth()
    assert truth["spool_position"] == 0.2
    assert truth["nut_velocity_m_s"] > 0
    plant.clear_fault("valve-stuck")
    plant.advance(0.05)
    assert plant.truth()["spool_position"] < 0


def test_pressure_loss_collapses_the_supply_with_the_pump_running(
    params: PlantParameters,
) -> None:
    plant = pressurised(params, settle_s=3.0)
    plant.schedule_fault(plant.time_s + 0.1, "pressure-loss")
    plant.advance(0.1)
    assert plant.supply_pressure_pa > 2400 * PSI
    plant.advance(1.0)
    assert plant.supply_pressure_pa < 100 * PSI
    assert "pressure-loss" in plant.active_faults


def test_flux_weakening_lowers_the_true_torque_constant(params: PlantParameters) -> None:
    plant = Plant(params)
    plant.fit_cylinder(None)
    plant.inject("flux-weakening", fraction=0.7)
    plant.command_drive(DriveCommand(DriveMode.TORQUE, 10.0))
    plant.advance(0.05)
    truth = plant.truth()
    state = plant.drive_state()
    assert truth["motor_torque_nm"] == pytest.approx(0.7 * state.torque_nm, rel=1e-6)


def test_fault_arguments_are_checked(params: PlantParameters) -> None:
    plant = Plant(params)
    with pytest.raises(ValueError, match="unknown plant fault"):
        plant.inject("estop")
    with pytest.raises(ValueError, match="missing sensor"):
        plant.schedule_fault(1.0, "sensor-open")
    with pytest.raises(ValueError, match="missing factor"):
        plant.inject("bearing-wear", factor=None)
    with pytest.raises(ValueError, match="no sensor"):
        plant.inject("sensor-open", sensor="nonesuch")
    with pytest.raises(ValueError, match="unknown colour"):
        plant.inject("pressure-loss", colour="red")
    assert set(FAULT_ARGUMENTS) == {
        "sensor-open",
        "sensor-stuck",
        "sensor-noise",
        "valve-stuck",
        "pressure-loss",
        "screw-jam",
        "bearing-wear",
        "flux-weakening",
    }


def test_set_up_codes_and_limits(params: PlantParameters) -> None:
    plant = Plant(params)
    assert plant.fitted_cylinder == params.cylinders[0].name
    for cylinder in params.cylinders:
        plant.fit_cylinder(cylinder.name)
        assert plant.fitted_cylinder_coding == cylinder.coding
    plant.fit_cylinder(None)
    assert plant.fitted_cylinder is None
    assert plant.fitted_cylinder_coding == 0
    with pytest.raises(ValueError, match="no cylinder"):
        plant.fit_cylinder("huge")
    with pytest.raises(ValueError, match="article"):
        plant.set_article("actuator")
    with pytest.raises(ValueError, match="binds"):
        plant.set_side_load_compression(2 * params.transverse.max_compression_m)
    plant.set_side_load(1000 * LBF)
    assert plant.truth()["side_load_n"] == pytest.approx(1000 * LBF)


def test_drive_state_reports_the_encoder_view_and_the_drive_torque(
    params: PlantParameters,
) -> None:
    plant = Plant(params)
    plant.fit_cylinder(None)
    plant.command_drive(DriveCommand(DriveMode.VELOCITY, 30.0))
    plant.advance(0.3)
    state = plant.drive_state()
    truth = plant.truth()
    ratio = params.driveline.gear_ratio
    assert state.time_s == plant.time_s
    assert state.speed_rad_s == pytest.approx(ratio * truth["screw_speed_rad_s"])
    assert state.angle_rad == pytest.approx(ratio * truth["screw_angle_rad"])
    assert state.speed_rad_s == pytest.approx(30.0, rel=0.01)
    assert state.current_a == truth["armature_current_a"]
    assert state.torque_nm == pytest.approx(params.drive.torque_constant_nm_per_a * state.current_a)


def test_a_fault_on_a_sample_instant_is_seen_by_that_sample_late_in_a_run(
    params: PlantParameters,
) -> None:
    """Far into a run the instants carry rounding; a fault due on one must still land on it."""
    plant = Plant(params)
    j = _column(plant, "thrust_rod")
    plant.advance(7.3)
    late = []
    for block in range(40):
        start_s = plant.time_s
        due = block % 10
        plant.schedule_fault(start_s + (due + 1) * PERIOD_S, "sensor-open", sensor="thrust_rod")
        volts = plant.advance_sampled(10, PERIOD_S)
        first_open = int(np.flatnonzero(np.abs(volts[:, j]) >= 9.99)[0])
        if first_open != due:
            late.append((block, due, first_open))
        plant.clear_fault("sensor-open", sensor="thrust_rod")
    assert late == []
