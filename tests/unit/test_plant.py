"""The nonlinear plant of maglev_sim.plant: equilibrium, linear limit, energy, stops, input checks."""

import math

import numpy as np
import pytest

from maglev_description.machine import AXIS_NAMES, DEFAULT
from maglev_description.matrices import distribution_matrix
from maglev_description import linear_model
from maglev_sim import magnetics
from maglev_sim.plant import DivergenceError, Plant, PlantConfig


@pytest.fixture(scope="module")
def plant():
    return Plant()


def test_trim_currents_hold_the_nominal_pose(plant):
    plant.reset(np.zeros(6))
    plant.step(plant.trim_currents(), 1e-3)
    wrench = plant.force_per_amp().T @ plant.trim_currents()
    assert abs(wrench[2] - DEFAULT.weight_n) < 1e-9
    np.testing.assert_allclose(plant.pose(), 0.0, atol=1e-15)


def simulate(plant, effort, duration_s, dt_s):
    plant.reset(np.zeros(6))
    currents = plant.trim_currents() + distribution_matrix() @ effort
    out = []
    for _ in range(int(round(duration_s / dt_s))):
        plant.step(currents, dt_s)
        out.append(plant.pose())
    return np.array(out)


@pytest.mark.parametrize("drive", ["voltage", "current"])
@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_nonlinear_plant_agrees_with_linear_model_for_10_um_motions(axis, drive):
    """A step of axis effort that moves the axis by ~10 um (10 urad): the nonlinear response
    follows q'' + a1 q' + a0 q = b0 u with the field model's constants (Eq. 47-52)."""
    plant = Plant(config=PlantConfig(drive=drive, stops=False))
    consts = magnetics.actuator(DEFAULT).constants
    if drive == "current":
        consts = linear_model.ActuatorConstants(**{**consts.__dict__, "K_bc": 0.0, "K_bs": 0.0,
                                                   "K_bl": 0.0})
    model = linear_model.coefficients(consts, DEFAULT)[axis]
    k = AXIS_NAMES.index(axis)
    duration, dt = 0.1, 1e-3
    ad, bd = model.discretize(dt)
    x, unit = np.zeros(2), []
    for _ in range(int(round(duration / dt))):
        x = ad @ x + bd[:, 0]
        unit.append(x[0])
    u_mag = 1e-5 / np.abs(unit).max()  # the effort that moves the axis by 10 um (10 urad)
    lin = np.array(unit) * u_mag
    effort = np.zeros(6)
    effort[k] = u_mag
    y = simulate(plant, effort, duration, dt)
    scale = np.abs(lin).max()
    assert np.abs(y[:, k] - lin).max() < 0.02 * scale
    others = np.delete(y, k, axis=1)
    assert np.abs(others).max() < 0.01 * scale


def test_undamped_free_motion_conserves_energy():
    plant = Plant(config=PlantConfig(drive="current", stops=False))
    plant.reset([2e-5, -1e-5, 3e-5, 1e-4, -2e-4, 5e-5], [1e-4, 0, -2e-4, 1e-3, 0, -1e-3])
    trim = plant.trim_currents()
    plant.step(trim, 1e-3)
    e0 = plant.energy_j()
    energies, kinetic = [], []
    for _ in range(150):
        plant.step(trim, 1e-3)
        energies.append(plant.energy_j())
        kinetic.append(plant.kinetic_energy_j())
    swing = max(kinetic)
    assert swing > 1e-9
    assert max(abs(e - e0) for e in energies) < 1e-3 * swing


def test_voltage_drive_damps_z_and_current_drive_does_not():
    def amplitude(drive):
        p = Plant(config=PlantConfig(drive=drive, stops=False))
        p.reset([0, 0, 1e-5, 0, 0, 0])
        z = []
        for _ in range(500):
            p.step(p.trim_currents(), 1e-3)
            z.append(p.pose()[2])
        return np.abs(z[-200:]).max()
    assert amplitude("current") > 0.99e-5
    assert amplitude("voltage") < 0.85e-5


def test_stops_hold_the_resting_body_with_coils_off():
    plant = Plant()
    plant.reset()
    rest = plant.resting_pose()
    assert rest[2] == pytest.approx(-1.5e-3 - DEFAULT.weight_n / DEFAULT.stops.stiffness_n_per_m)
    for _ in range(500):
        plant.step(np.zeros(14), 1e-3)
    np.testing.assert_allclose(plant.pose(), rest, atol=1e-9)
    assert np.abs(plant.velocity()).max() < 1e-9


def test_body_dropped_from_nominal_lands_on_the_stops_and_settles():
    plant = Plant()
    plant.reset(np.zeros(6))
    for _ in range(1000):
        plant.step(np.zeros(14), 1e-3)
    assert plant.pose()[2] == pytest.approx(plant.resting_pose()[2], abs=1e-6)
    assert abs(plant.velocity()[2]) < 1e-5


def test_stops_limit_a_lateral_push():
    plant = Plant()
    plant.reset(np.zeros(6))
    currents = plant.trim_currents() + distribution_matrix() @ np.array([2.0, 0, 0, 0, 0, 0])
    for _ in range(300):
        plant.step(currents, 1e-3)
    assert 1.5e-3 < plant.pose()[0] < 1.6e-3


@pytest.mark.parametrize("bad,match", [
    (np.full(14, np.nan), "currents_a"), (np.ones(13), "currents_a"),
    ([1.0] * 13 + [math.inf], "currents_a"), ("fourteen", "currents_a"),
    ([None] * 14, "currents_a")])
def test_step_refuses_bad_currents_and_changes_nothing(plant, bad, match):
    plant.reset(np.zeros(6))
    before, t0 = plant.pose(), plant.time_s
    with pytest.raises(ValueError, match=match):
        plant.step(bad, 1e-3)
    np.testing.assert_array_equal(plant.pose(), before)
    assert plant.time_s == t0


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_step_refuses_bad_dt(plant, dt):
    with pytest.raises(ValueError, match="dt_s"):
        plant.step(np.zeros(14), dt)


def test_reset_refuses_bad_pose(plant):
    with pytest.raises(ValueError, match="pose"):
        plant.reset([0.0] * 5)
    with pytest.raises(ValueError, match="velocity"):
        plant.reset(np.zeros(6), [math.nan] * 6)


def test_divergence_raises_instead_of_returning_garbage():
    plant = Plant(config=PlantConfig(stops=False))
    plant.reset(np.zeros(6), [0.0, 0.0, -1.0, 0, 0, 0])
    with pytest.raises(DivergenceError):
        for _ in range(100):
            plant.step(np.zeros(14), 1e-3)


def test_plant_config_refuses_unknown_switches():
    with pytest.raises(ValueError, match="drive"):
        PlantConfig(drive="pwm")
    with pytest.raises(ValueError, match="field_model"):
        PlantConfig(field_model="fem")
    with pytest.raises(ValueError, match="max_substep_s"):
        PlantConfig(max_substep_s=0)


def test_sensor_gaps_follow_the_six_sensor_layout(plant):
    plant.reset(np.zeros(6))
    np.testing.assert_allclose(plant.sensor_gaps_m(), 3e-3)
    plant.reset([0, 0, -1.5e-3, 0, 0, 0])
    g = plant.sensor_gaps_m()
    np.testing.assert_allclose(g[:3], 4.5e-3)  # bottom sensors: the gap grows as it descends
    np.testing.assert_allclose(g[3:], 3e-3)


def test_layered_model_plant_uses_its_own_trim():
    p = Plant(config=PlantConfig(field_model="layered"))
    assert p.trim_current_a == pytest.approx(0.7867, abs=1e-3)


def test_hall_voltages_are_zero_at_nominal_and_read_rest_below_minus_8_v():
    p = Plant(config=PlantConfig(noise=False))
    p.reset(np.zeros(6))
    np.testing.assert_allclose(p.hall_voltages(), 0.0, atol=1e-9)
    p.reset()
    v = p.hall_voltages()
    assert np.all((v[:3] > -9.0) & (v[:3] < -8.5))


def test_hall_noise_is_seeded():
    def sample(seed):
        p = Plant(config=PlantConfig(seed=seed))
        p.reset(np.zeros(6))
        return np.array([p.hall_voltages() for _ in range(5)])
    np.testing.assert_array_equal(sample(3), sample(3))
    assert not np.array_equal(sample(3), sample(4))
    assert 1e-3 < np.std(sample(3)) < 1e-2


def test_an_external_force_and_torque_accelerate_the_free_body_by_newton():
    """No gravity, no stops, coils off: a constant force F moves the body by F t^2 / (2 m) and a
    torque tau about z turns it by tau t^2 / (2 Izz) (Newton, Euler: the body starts at rest
    and stays near its axes)."""
    plant = Plant(config=PlantConfig(gravity=False, stops=False, noise=False))
    plant.reset(np.zeros(6))
    m, izz = DEFAULT.body.mass_kg, DEFAULT.body.izz_kgm2
    plant.set_disturbance((0.002, -0.001, 0.003), (0.0, 0.0, 2e-6))
    t = 0.05
    for _ in range(50):
        plant.step(np.zeros(14), 1e-3)
    pose = plant.pose()
    want = 0.5 * np.array([0.002, -0.001, 0.003]) / m * t * t
    np.testing.assert_allclose(pose[:3], want, rtol=0.02)
    assert pose[5] == pytest.approx(0.5 * 2e-6 / izz * t * t, rel=0.02)


def test_a_bad_disturbance_is_refused_and_changes_nothing():
    plant = Plant(config=PlantConfig(noise=False))
    plant.set_disturbance((0.0, 0.0, -0.1))
    for force, torque, words in (((0.0, math.nan, 0.0), (0, 0, 0), "disturbance.force"),
                                 ((0.0, 0.0), (0, 0, 0), "disturbance.force has shape"),
                                 ((0, 0, 0), (0.0, 0.0, math.inf), "disturbance.torque")):
        with pytest.raises(ValueError, match=words):
            plant.set_disturbance(force, torque)
        np.testing.assert_array_equal(plant.disturbance, [0, 0, -0.1, 0, 0, 0])
