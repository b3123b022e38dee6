"""Tests of maglev_control.estimation: Hall voltages -> pose (docs/physics.md section 5).

The gaps are checked against the rigid motion computed in the test; the plant (maglev_sim),
which shares the description's sensor model, must agree with the estimator to the last bits,
and the estimator itself must not import it (checked in a subprocess).
"""

import math
import subprocess
import sys

import numpy as np
import pytest

from maglev_control.estimation import PoseEstimate, PoseEstimator, solve
from maglev_description.hall import gap_map
from maglev_description.machine import AXIS_NAMES, DEFAULT, HallSensor
from maglev_sim.plant import Plant, PlantConfig

MM = 1e-3
DEG = math.radians(1.0)
EXACT = 1e-12  # [m] and [rad]: the round trip asked by the issue
NAMES = DEFAULT.sensor_names
#: A redundant seventh sensor: x again, off the x axis (sees x and yaw).
X2 = HallSensor("x2", (-50 * MM, 20 * MM, 0.0), (1.0, 0.0, 0.0))
SEVEN = DEFAULT.sensors + (X2,)


@pytest.fixture(scope="module")
def est():
    return PoseEstimator()


@pytest.fixture(scope="module")
def linear():
    return PoseEstimator(method="linear")


@pytest.fixture(scope="module")
def est7():
    return PoseEstimator(sensors=SEVEN)


@pytest.fixture(scope="module")
def plant():
    return Plant(config=PlantConfig(noise=False))


def in_chain_range(estimator, pose):
    """True if every gap at ``pose`` lies where the chain can be inverted (not on a rail)."""
    g = estimator.gaps_from_pose(pose)
    m = estimator.chain_model
    return bool(np.all((g > m.gap_min_m) & (g < m.gap_max_m)))


def random_poses(seed, count, translation_m=1 * MM, rotation_rad=DEG, estimator=None):
    """Seeded uniform poses in the box +-translation_m, +-rotation_rad on every axis, keeping
    those whose gaps the chain covers (at the box corners a bottom sensor sits on the rail)."""
    rng = np.random.default_rng(seed)
    estimator = estimator or PoseEstimator()
    out = []
    while len(out) < count:
        q = np.concatenate([rng.uniform(-translation_m, translation_m, 3),
                            rng.uniform(-rotation_rad, rotation_rad, 3)])
        if in_chain_range(estimator, q):
            out.append(q)
    return out


def _solve(est, gaps):
    """The compiled solve of the full layout, fed gaps directly (no chain inverse)."""
    pose = np.empty(6)
    iterations, converged = solve(est.plan, np.asarray(gaps, dtype=float), pose)
    return pose, iterations, converged


def axis_pose(axis, value):
    q = np.zeros(6)
    q[AXIS_NAMES.index(axis)] = value
    return q


# --- kinematics and the forward model ------------------------------------------------------------

def rigid_gaps(q):
    """The gaps [m] of the sensors for pose q from the rigid motion itself, with scipy's
    rotations (R = Rz(yaw) Ry(pitch) Rx(roll), docs/physics.md section 5): each sensor magnet
    moves from b to p + R b, and its gap shrinks by that motion along s."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("xyz", q[3:]).as_matrix()  # extrinsic x-y-z: Rz Ry Rx
    return np.array([DEFAULT.hall.nominal_gap_m - np.dot(
        x.direction, q[:3] + rot @ np.array(x.magnet_body_m) - np.array(x.magnet_body_m))
        for x in DEFAULT.sensors])


def test_gaps_from_pose_are_the_rigid_motions(est):
    """Against the rigid motion computed here (not the shared sensor_gaps), over the whole
    +-1 mm / +-1 deg box: a wrong sign, lever arm or rotation order shows."""
    for q in random_poses(2, 30) + [axis_pose("yaw", DEG), axis_pose("z", -1.5 * MM)]:
        np.testing.assert_allclose(est.gaps_from_pose(q), rigid_gaps(q), rtol=0, atol=1e-15)


def test_gaps_and_voltages_from_pose_equal_the_plants(est, plant):
    for q in random_poses(1, 20) + [np.zeros(6), plant.resting_pose()]:
        plant.reset(q)
        np.testing.assert_allclose(est.gaps_from_pose(q), plant.sensor_gaps_m(), rtol=0,
                                   atol=1e-16)
        np.testing.assert_allclose(est.voltages_from_pose(q), plant.hall_voltages(), rtol=0,
                                   atol=1e-11)


def test_gap_map_is_the_design_map_with_condition_number_35(est):
    np.testing.assert_array_equal(est.gap_map, gap_map(DEFAULT.sensors))
    assert est.condition_number == pytest.approx(35.0, abs=0.05)
    s = np.array([x.direction for x in DEFAULT.sensors])
    p = np.array([x.magnet_body_m for x in DEFAULT.sensors])
    np.testing.assert_array_equal(est.gap_map, -np.hstack([s, np.cross(p, s)]))


def test_sensor_names_follow_the_layout(est, est7):
    assert est.sensor_names == NAMES == ("z1", "z2", "z3", "x1", "y1", "y2")
    assert est7.sensor_names == NAMES + ("x2",)


# --- exact round trip ----------------------------------------------------------------------------

@pytest.mark.parametrize("axis", AXIS_NAMES)
@pytest.mark.parametrize("fraction", [-1.0, -0.5, -0.1, 0.1, 0.5, 1.0])
def test_round_trip_is_exact_for_each_axis_alone(est, axis, fraction):
    q = axis_pose(axis, fraction * (MM if AXIS_NAMES.index(axis) < 3 else DEG))
    e = est.estimate(est.voltages_from_pose(q))
    assert e.ok and e.reason == ""
    assert np.max(np.abs(e.pose - q)) <= EXACT
    assert np.all(e.valid)


def test_round_trip_is_exact_for_random_combined_poses(est):
    worst_pose = worst_gap = 0.0
    for q in random_poses(2, 300):
        e = est.estimate(est.voltages_from_pose(q))
        assert e.ok, e.reason
        worst_pose = max(worst_pose, np.max(np.abs(e.pose - q)))
        worst_gap = max(worst_gap, np.max(np.abs(e.gaps_m - est.gaps_from_pose(q))))
    assert worst_pose <= EXACT
    assert worst_gap <= 1e-13  # the chain inverse's own round-trip bound


def test_nominal_pose_is_estimated_as_zero(est):
    e = est.estimate(np.zeros(6))  # 0 V on every channel is the nominal gap
    assert e.ok
    np.testing.assert_allclose(e.gaps_m, DEFAULT.hall.nominal_gap_m, rtol=0, atol=1e-15)
    assert np.max(np.abs(e.pose)) <= EXACT


def test_round_trip_reaches_the_stops_where_the_sensors_can_see(est):
    """+-1.5 mm / +-1.5 deg (the stops) wherever no sensor is on a rail."""
    worst = 0.0
    for q in random_poses(3, 150, 1.5 * MM, 1.5 * DEG):
        e = est.estimate(est.voltages_from_pose(q))
        assert e.ok, e.reason
        worst = max(worst, np.max(np.abs(e.pose - q)))
    assert worst <= EXACT


def test_linear_method_is_exact_for_translations_only(est, linear):
    q = np.array([1 * MM, -0.7 * MM, 0.4 * MM, 0.0, 0.0, 0.0])
    assert np.max(np.abs(linear.estimate(linear.voltages_from_pose(q)).pose - q)) <= EXACT
    # Combined rotations: small but nonzero error (second order, theta^2 |b|): why the
    # nonlinear solve exists.
    q = np.array([0.0, 0.0, 0.0, DEG, -DEG, DEG])
    v = linear.voltages_from_pose(q)
    err = np.abs(linear.estimate(v).pose - q)
    assert 1e-6 < np.max(err[:3]) < 5e-5  # m: ~15 um
    assert 1e-6 < np.max(err[3:]) < 1e-3  # rad
    assert np.max(np.abs(est.estimate(v).pose - q)) <= EXACT
    worst = max(np.max(np.abs(linear.estimate(linear.voltages_from_pose(p)).pose - p))
                for p in random_poses(4, 50))
    assert 1e-7 < worst < 5e-5


# --- agreement with the simulator ----------------------------------------------------------------

def test_estimate_agrees_with_the_plants_sensors_for_random_poses(est, plant):
    for q in random_poses(5, 40):
        plant.reset(q)
        e = est.estimate(plant.hall_voltages())
        assert e.ok, e.reason
        np.testing.assert_allclose(e.gaps_m, plant.sensor_gaps_m(), rtol=0, atol=1e-13)
        assert np.max(np.abs(e.pose - plant.pose())) <= EXACT


def test_resting_pose_is_estimated_for_lift_off(est, plant):
    q = axis_pose("z", -1.5 * MM)
    v = est.voltages_from_pose(q)
    np.testing.assert_allclose(v[:3], -8.8, atol=0.1)  # the three bottom sensors at 4.5 mm
    e = est.estimate(v)
    assert e.ok and np.max(np.abs(e.pose - q)) <= EXACT
    plant.reset()  # on the stops, sunk into the contact spring
    e = est.estimate(plant.hall_voltages())
    assert e.ok and np.max(np.abs(e.pose - plant.resting_pose())) <= EXACT


# --- invalid samples -----------------------------------------------------------------------------

@pytest.mark.parametrize("sensor", NAMES)
def test_a_sample_at_the_positive_rail_makes_the_estimate_invalid_naming_the_sensor(est, sensor):
    i = NAMES.index(sensor)
    v = est.voltages_from_pose(np.zeros(6))
    v[i] = DEFAULT.hall.rail_v
    e = est.estimate(v)
    assert not e.ok
    assert f"sensor {sensor} at rail" in e.reason
    assert np.all(np.isnan(e.pose))
    assert e.valid.tolist() == [k != i for k in range(6)]
    assert np.isnan(e.gaps_m[i]) and np.all(np.isfinite(np.delete(e.gaps_m, i)))


def test_a_gap_closed_onto_the_rail_is_flagged_not_used(est):
    q = axis_pose("z", 1.2 * MM)  # bottom gaps 1.8 mm: the +18 V rail clips them
    e = est.estimate(est.voltages_from_pose(q))
    assert not e.ok and all(f"sensor z{k} at rail" in e.reason for k in (1, 2, 3))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_sample_makes_the_estimate_invalid_naming_the_sensor(est, bad):
    v = est.voltages_from_pose(np.zeros(6))
    v[NAMES.index("x1")] = bad
    e = est.estimate(v)  # data, not an exception
    assert not e.ok and e.reason == "non-finite sample from x1"
    assert np.all(np.isnan(e.pose))


def test_every_invalid_sensor_is_named(est):
    v = est.voltages_from_pose(np.zeros(6))
    v[1], v[3], v[5] = DEFAULT.hall.rail_v, math.nan, -DEFAULT.hall.rail_v
    reason = est.estimate(v).reason
    assert "sensor z2 at rail" in reason and "non-finite sample from x1" in reason
    assert "sensor y2 at rail" in reason


def test_a_missing_magnet_reads_beyond_the_largest_gap(est):
    v = est.voltages_from_pose(np.zeros(6))
    v[0] = -15.0  # the far-gap asymptote (-15.11 V), beyond 15 mm
    e = est.estimate(v)
    assert not e.ok and "sensor z1 reads beyond the largest gap" in e.reason


def test_linear_method_flags_invalid_samples_too(linear):
    v = linear.voltages_from_pose(np.zeros(6))
    v[4] = math.nan
    e = linear.estimate(v)
    assert not e.ok and e.reason == "non-finite sample from y1"


# --- redundant sensors ---------------------------------------------------------------------------

def test_seven_sensors_are_exact_by_least_squares(est7):
    for q in random_poses(6, 60, estimator=est7):
        e = est7.estimate(est7.voltages_from_pose(q))
        assert e.ok and np.all(e.valid)
        assert np.max(np.abs(e.pose - q)) <= EXACT


@pytest.mark.parametrize("bad", [math.nan, math.inf, DEFAULT.hall.rail_v])
def test_seven_sensors_drop_one_invalid_sample_and_stay_exact(est7, bad):
    i = est7.sensor_names.index("x1")
    for q in random_poses(7, 40, estimator=est7):
        v = est7.voltages_from_pose(q)
        v[i] = bad
        e = est7.estimate(v)
        assert e.ok and e.reason == ""
        assert e.valid.tolist() == [k != i for k in range(7)]
        assert np.isnan(e.gaps_m[i])
        assert np.max(np.abs(e.pose - q)) <= EXACT


def test_seven_sensors_cannot_drop_a_sample_the_map_needs(est7):
    v = est7.voltages_from_pose(np.zeros(6))
    v[0] = math.nan  # z1: two bottom sensors cannot give z, roll and pitch
    e = est7.estimate(v)
    assert not e.ok and np.all(np.isnan(e.pose))
    assert "non-finite sample from z1" in e.reason and "rank 5 < 6" in e.reason


def test_dropping_rows_respects_max_condition():
    m = gap_map(SEVEN)
    cond_without_y1 = np.linalg.cond(np.delete(m, 4, axis=0))  # 123: x2 alone carries yaw
    cond_without_x1 = np.linalg.cond(np.delete(m, 3, axis=0))  # 35
    assert cond_without_x1 < 100 < cond_without_y1
    est = PoseEstimator(sensors=SEVEN, max_condition=100)
    v = est.voltages_from_pose(np.zeros(6))
    w = v.copy()
    w[4] = math.nan
    e = est.estimate(w)
    assert not e.ok and "non-finite sample from y1" in e.reason
    assert "max_condition" in e.reason
    w = v.copy()
    w[3] = math.nan
    assert est.estimate(w).ok
    assert PoseEstimator(sensors=SEVEN).estimate(v).ok  # default limit 1e3


# --- noise -----------------------------------------------------------------------------------

def test_hall_noise_gives_one_micrometre_at_three_sigma():
    """sigma = 3.33 mV (+-10 mV at 3 sigma) at 10 V/mm: +-1 um on x (one sensor), less where
    several sensors average; rotations within +-30 urad."""
    assert DEFAULT.hall.noise_sigma_v == pytest.approx(3.33e-3)
    noisy = Plant(config=PlantConfig(noise=True, seed=11))
    noisy.reset(np.zeros(6))
    est = PoseEstimator()
    errors = []
    for _ in range(3000):
        e = est.estimate(noisy.hall_voltages())
        assert e.ok
        errors.append(e.pose)
    three_sigma = 3.0 * np.std(np.array(errors), axis=0)
    assert np.all(three_sigma[:3] < 1.5e-6)
    assert three_sigma[0] == pytest.approx(1.0e-6, rel=0.1)
    assert np.all(three_sigma[3:] < 30e-6)
    assert np.all(np.abs(np.mean(errors, axis=0)) < three_sigma / 10)  # unbiased


def test_noise_away_from_nominal_follows_the_chains_slope():
    """Off nominal the gaps differ, and so does the slope of the chain: the pose noise is the
    gap noise sigma / |dv/dd| of each sensor carried through the map (within sampling error)."""
    rng = np.random.default_rng(12)
    est = PoseEstimator()
    sigma = DEFAULT.hall.noise_sigma_v
    m_inv = np.linalg.inv(est.gap_map)
    for q in random_poses(13, 4, 0.5 * MM, 0.5 * DEG):
        v = est.voltages_from_pose(q)
        errors = np.array([est.estimate(v + rng.normal(0.0, sigma, 6)).pose - q
                           for _ in range(1000)])
        slope = est.chain_model.voltage_slope_v_per_m(est.gaps_from_pose(q))
        predicted = 3.0 * np.sqrt(np.diag(m_inv @ np.diag((sigma / slope) ** 2) @ m_inv.T))
        np.testing.assert_allclose(3.0 * np.std(errors, axis=0), predicted, rtol=0.12)


# --- the solver ------------------------------------------------------------------------------

def test_gauss_newton_early_exit_is_certified(est):
    """The early exit uses Newton's quadratic error bound: wherever it stops, the error from
    exact gaps is below tolerance_m; over +-1 mm / +-1 deg it needs at most 2 iterations, at
    the stops 3."""
    for box, most in (((1 * MM, DEG), 2), ((1.5 * MM, 1.5 * DEG), 3)):
        for q in random_poses(8, 300, *box):
            pose, iterations, converged = _solve(est, est.gaps_from_pose(q))
            assert converged and iterations <= most
            assert np.max(np.abs(np.array(pose) - q)) <= 1e-13


def test_non_convergence_is_flagged(est):
    one = PoseEstimator(max_iterations=1)
    q = np.array([0.0, 0.0, 0.0, DEG, -DEG, DEG])
    e = one.estimate(one.voltages_from_pose(q))
    assert not e.ok and "did not converge" in e.reason and np.all(np.isnan(e.pose))
    q = axis_pose("roll", 1e-5)  # tiny rotation: one step is certified
    e = one.estimate(one.voltages_from_pose(q))
    assert e.ok and one.iterations == 1 and np.max(np.abs(e.pose - q)) <= EXACT
    est.estimate(est.voltages_from_pose(axis_pose("z", 0.3 * MM)))
    assert est.iterations == 1  # translations enter linearly


def test_arbitrary_in_range_samples_never_raise(est, est7):
    """Voltages anywhere inside the chain's range (most combinations are no physical pose):
    the estimate is either usable (and then reproduces its own gaps) or flagged, never an
    exception."""
    rng = np.random.default_rng(9)
    m = est.chain_model
    for estimator in (est, est7):
        n = len(estimator.sensor_names)
        for _ in range(300):
            v = rng.uniform(m.v_min, m.v_max, n)
            e = estimator.estimate(v)
            if e.ok:
                assert np.all(np.isfinite(e.pose))
                if n == 6:  # an exact solution of the six gap equations
                    np.testing.assert_allclose(estimator.gaps_from_pose(e.pose), e.gaps_m,
                                               rtol=0, atol=1e-12)
            else:
                assert "did not converge" in e.reason and np.all(np.isnan(e.pose))


def test_solver_gives_up_on_impossible_gaps_without_raising(est):
    for g in ([1.0, -1.0, 0.5, 3.0, -2.0, 1.0], [0.003] * 5 + [1e3], [1e300, 0, 0, 0, 0, -1e300]):
        pose, iterations, converged = _solve(est, g)
        assert not converged and iterations <= 4


# --- interface -------------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), [0.0] * 5, np.zeros((1, 6)), 0.0,
                                 None, ["a"] * 6, [0.0] * 5 + [None], [[0.0], [0.0, 0.0]],
                                 np.zeros(6, dtype=complex)])
def test_wrong_length_or_non_numeric_input_raises_naming_voltages_v(est, bad):
    with pytest.raises(ValueError, match="voltages_v"):
        est.estimate(bad)


def test_lists_and_integer_arrays_are_accepted(est):
    a = est.estimate([0.0] * 6)
    b = est.estimate(np.zeros(6, dtype=int))
    c = est.estimate(np.zeros(6, dtype=np.float32))
    for e in (a, b, c):
        assert e.ok and np.max(np.abs(e.pose)) <= EXACT


def test_estimate_is_frozen_with_read_only_arrays(est):
    e = est.estimate(np.zeros(6))
    assert isinstance(e, PoseEstimate)
    assert e.pose.shape == (6,) and e.gaps_m.shape == (6,) and e.valid.dtype == bool
    with pytest.raises(ValueError):
        e.pose[0] = 1.0
    with pytest.raises(AttributeError):
        e.ok = False


@pytest.mark.parametrize("kwargs, name", [
    ({"method": "exact"}, "method"), ({"max_iterations": 0}, "max_iterations"),
    ({"max_iterations": 2.5}, "max_iterations"), ({"tolerance_m": 0.0}, "tolerance_m"),
    ({"max_condition": math.nan}, "max_condition"), ({"sensors": DEFAULT.sensors[:5]}, "sensors"),
    ({"chain": "hall"}, "chain"),
    ({"sensors": DEFAULT.sensors[:5] + (DEFAULT.sensors[0],)}, "sensors"),
])
def test_constructor_rejects_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PoseEstimator(**kwargs)


def test_method_error_names_the_allowed_values():
    with pytest.raises(ValueError, match="nonlinear.*linear"):
        PoseEstimator(method="kalman")


def test_a_layout_without_full_rank_is_rejected():
    flat = tuple(HallSensor(f"z{i}", (0.01 * i, 0.02 * (i % 2), 0.0), (0.0, 0.0, 1.0))
                 for i in range(6))
    with pytest.raises(ValueError, match="rank"):
        PoseEstimator(sensors=flat)
    with pytest.raises(ValueError, match="max_condition"):
        PoseEstimator(max_condition=10.0)  # the default map has cond 35


@pytest.mark.parametrize("bad", [np.zeros(5), [0.0] * 5 + [math.nan], "pose"])
def test_forward_model_rejects_a_bad_pose(est, bad):
    with pytest.raises(ValueError, match="pose"):
        est.gaps_from_pose(bad)


def test_estimator_imports_neither_the_simulator_nor_rclpy():
    code = ("import sys, maglev_control.estimation as e; e.PoseEstimator().estimate([0.0] * 6);"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('maglev_sim', 'rclpy')];"
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
