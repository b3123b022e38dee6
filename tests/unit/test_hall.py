"""Tests of maglev_description.hall: the Hall-sensor chain of docs/physics.md section 5."""

import dataclasses
import math

import numpy as np
import pytest

from maglev_description.hall import (
    HallArray, HallChainModel, field_gradient_t_per_m, field_t, gap_map,
    pose_to_gaps_small_angle)
from maglev_description.machine import DEFAULT, HallChain, HallSensor

CHAIN = DEFAULT.hall
SENSORS = DEFAULT.sensors
D0 = CHAIN.nominal_gap_m
MM = 1e-3


@pytest.fixture(scope="module")
def model():
    return HallChainModel(CHAIN)


def _printed_field(d, chain=CHAIN):
    """B(d) exactly as docs/physics.md section 5 prints it."""
    br, r, length = chain.magnet_remanence_t, chain.magnet_diameter_m / 2, chain.magnet_length_m
    e = d + length
    return br / 2 * (e / np.sqrt(r ** 2 + e ** 2) - d / np.sqrt(r ** 2 + d ** 2))


# --- field ---------------------------------------------------------------------------------------

def test_field_at_nominal_gap_is_43_54_mT_with_gradient_minus_28_82_T_per_m():
    assert field_t(D0, CHAIN) == pytest.approx(43.54e-3, rel=1e-3)
    assert field_gradient_t_per_m(D0, CHAIN) == pytest.approx(-28.82, rel=1e-3)


def test_field_equals_the_printed_formula_of_design_md():
    d = np.linspace(0.1 * MM, 20 * MM, 500)
    np.testing.assert_allclose(field_t(d, CHAIN), _printed_field(d), rtol=1e-11)


def test_analytic_field_gradient_matches_central_finite_differences():
    d = np.linspace(0.5 * MM, 15 * MM, 300)
    h = 1e-7
    fd = (field_t(d + h, CHAIN) - field_t(d - h, CHAIN)) / (2 * h)
    np.testing.assert_allclose(field_gradient_t_per_m(d, CHAIN), fd, rtol=1e-6)


def test_field_is_vectorised_and_keeps_the_input_shape():
    d = np.full((2, 3), D0)
    assert field_t(d, CHAIN).shape == (2, 3)
    assert field_gradient_t_per_m(d, CHAIN).shape == (2, 3)
    assert np.ndim(field_t(D0, CHAIN)) == 0


# --- the chain curve -----------------------------------------------------------------------------

def test_chain_reads_zero_volts_with_slope_minus_10_V_per_mm_at_nominal_gap(model):
    assert model.voltage(D0) == pytest.approx(0.0, abs=1e-12)
    assert model.voltage_slope_v_per_m(D0) * MM == pytest.approx(-10.0, rel=5e-3)


def test_output_over_plus_minus_1mm_of_gap_spans_minus_6_8_to_plus_16_4_V(model):
    assert model.voltage(D0 + 1 * MM) == pytest.approx(-6.8, abs=0.05)
    assert model.voltage(D0 - 1 * MM) == pytest.approx(16.4, abs=0.05)


def test_slope_is_2_6_times_nominal_at_2mm_and_0_45_times_at_4mm(model):
    s0 = model.voltage_slope_v_per_m(D0)
    assert model.voltage_slope_v_per_m(2 * MM) / s0 == pytest.approx(2.6, abs=0.05)
    assert model.voltage_slope_v_per_m(4 * MM) / s0 == pytest.approx(0.45, abs=0.01)


def test_voltage_slope_matches_finite_differences_inside_the_rails(model):
    d = np.linspace(model.gap_min_m + 1e-6, 12 * MM, 200)
    h = 1e-8
    fd = (model.voltage(d + h) - model.voltage(d - h)) / (2 * h)
    np.testing.assert_allclose(model.voltage_slope_v_per_m(d), fd, rtol=1e-5)


def test_voltage_decreases_strictly_and_saturates_at_plus_rail_for_small_gaps(model):
    d = np.linspace(model.gap_min_m, model.gap_max_m, 10001)
    assert np.all(np.diff(model.voltage(d)) < 0)
    small = np.array([0.01, 0.5, 1.0, 1.8, 1.9]) * MM
    assert np.all(model.voltage(small) == CHAIN.rail_v)
    assert np.all(model.voltage_slope_v_per_m(small) == 0.0)
    # The rail binds at 1.94 mm, before the raw sensor saturates (1.83 mm, 19.6 V unclipped).
    assert model.gap_min_m == pytest.approx(1.94 * MM, abs=0.01 * MM)


def test_far_field_tends_to_minus_15_11_V_and_never_reaches_the_negative_rail(model):
    asymptote = CHAIN.amplifier_gain * (CHAIN.null_v - model.nominal_raw_v)
    assert asymptote == pytest.approx(-15.11, abs=0.01)
    far = model.voltage(np.array([0.02, 0.1, 1.0, 100.0]))
    assert np.all(far > asymptote) and np.all(far > -CHAIN.rail_v)


def test_resting_pose_reads_minus_8_8_V_on_the_three_bottom_sensors(model):
    q_rest = np.array([0, 0, -DEFAULT.stops.translation_m, 0, 0, 0])
    gaps = pose_to_gaps_small_angle(q_rest, SENSORS, CHAIN)
    v = HallArray(SENSORS, CHAIN, seed=0, noise=False).measure(gaps)
    bottom = [i for i, s in enumerate(SENSORS) if s.direction == (0.0, 0.0, 1.0)]
    others = [i for i in range(len(SENSORS)) if i not in bottom]
    assert len(bottom) == 3
    np.testing.assert_allclose(gaps[bottom], 4.5 * MM, rtol=1e-12)
    np.testing.assert_allclose(v[bottom], -8.8, atol=0.1)
    np.testing.assert_allclose(v[others], 0.0, atol=1e-12)
    assert np.all(model.gap(v)[1])  # in range: the loop can lift off from rest


# --- the inverse ---------------------------------------------------------------------------------

def test_round_trip_gap_to_voltage_to_gap_is_exact_to_1e_12_m_over_the_in_rail_range(model):
    rng = np.random.default_rng(7)
    d = np.concatenate([np.linspace(model.gap_min_m, model.gap_max_m, 100001),
                        rng.uniform(model.gap_min_m, model.gap_max_m, 100000)])
    g, ok = model.gap(model.voltage(d))
    assert np.all(ok)
    assert np.max(np.abs(g - d)) <= 1e-12


def test_round_trip_voltage_to_gap_to_voltage_is_exact_over_the_valid_voltages(model):
    v = np.linspace(model.v_min, model.v_max, 100001)
    g, ok = model.gap(v)
    assert np.all(ok)
    assert np.all((g >= model.gap_min_m) & (g <= model.gap_max_m))
    # Exact in gap: the voltage residual is at most |dv/dd| x 1e-13 m (plus rounding).
    resid = np.abs(model.voltage(g) - v)
    assert np.all(resid <= np.abs(model.voltage_slope_v_per_m(g)) * 1e-13 + 1e-13)


def test_inverse_costs_at_most_two_vectorised_newton_steps(model):
    assert 1 <= model.newton_iterations <= 2


def test_inverse_covers_the_whole_range_the_stops_allow(model):
    # Largest gap within the stops on the default layout: z down 1.5 mm, roll and pitch 1.5 deg.
    q = np.array([0, 0, -1.5 * MM, -math.radians(1.5), -math.radians(1.5), 0])
    assert np.max(pose_to_gaps_small_angle(q, SENSORS, CHAIN)) < model.gap_max_m
    assert model.gap_max_m == pytest.approx(5 * D0)


def test_rail_out_of_range_and_non_finite_samples_are_flagged_invalid_with_nan_gap(model):
    rail = CHAIN.rail_v
    v_far = float(model.voltage(model.gap_max_m))
    samples = np.array([rail, -rail, rail + 3.0, rail - 1e-7, rail - model.rail_margin_v,
                        np.nan, np.inf, -np.inf, v_far - 1e-3, -15.2,
                        0.0, rail - 2e-6, v_far + 1e-9])
    expect = np.array([False] * 10 + [True] * 3)
    g, ok = model.gap(samples)
    assert ok.dtype == bool
    np.testing.assert_array_equal(ok, expect)
    assert np.all(np.isnan(g[~expect]))
    assert np.all(np.isfinite(g[expect]))
    np.testing.assert_array_equal(model.valid(samples), expect)


def test_gap_flags_instead_of_raising_and_keeps_shape_for_scalars_and_arrays(model):
    g, ok = model.gap(np.nan)
    assert np.isnan(g) and not ok and np.ndim(g) == 0
    g, ok = model.gap(0.0)
    assert g == pytest.approx(D0, abs=1e-15) and bool(ok)
    g, ok = model.gap(np.zeros((2, 3)))
    assert g.shape == ok.shape == (2, 3)


def test_noisy_reading_at_nominal_gap_inverts_to_a_third_of_a_micron_rms():
    # Paper section 5: +-10 mV (3 sigma) of noise -> +-1 um at 10 V/mm.
    arr = HallArray(SENSORS, CHAIN, seed=3, noise=True)
    gaps = np.full(len(SENSORS), D0)
    err = np.concatenate([arr.gaps(arr.measure(gaps))[0] - D0 for _ in range(5000)])
    assert np.std(err) == pytest.approx(0.333e-6, rel=0.03)


def test_raw_sensor_saturation_bounds_the_valid_range_when_the_rails_are_wider():
    wide = HallChainModel(dataclasses.replace(CHAIN, rail_v=25.0))
    top = CHAIN.amplifier_gain * (CHAIN.supply_v - wide.nominal_raw_v)  # 19.59 V
    assert top == pytest.approx(19.59, abs=0.01)
    assert wide.voltage(1.0 * MM) == pytest.approx(top, abs=1e-12)
    assert not wide.gap(top)[1] and wide.gap(top - 1e-3)[1]
    d = np.linspace(wide.gap_min_m, wide.gap_max_m, 20001)
    g, ok = wide.gap(wide.voltage(d))
    assert np.all(ok) and np.max(np.abs(g - d)) <= 1e-12


def test_model_is_frozen_and_its_tables_are_read_only(model):
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.rail_margin_v = 0.0
    with pytest.raises(ValueError):
        model._d_nodes[0] = 0.0


# --- the array and its noise ---------------------------------------------------------------------

def test_noise_sigma_is_3_33_mV_from_many_seeded_samples():
    arr = HallArray(SENSORS, CHAIN, seed=12345, noise=True)
    gaps = np.full(len(SENSORS), D0)  # noise-free output 0 V, far from the rails
    v = np.array([arr.measure(gaps) for _ in range(20000)])
    assert np.std(v) == pytest.approx(3.33e-3, rel=0.03)
    assert abs(np.mean(v)) < 3.33e-3 / math.sqrt(v.size) * 5
    # White: no correlation between successive samples nor between sensors.
    assert abs(np.corrcoef(v[:-1, 0], v[1:, 0])[0, 1]) < 0.05
    assert abs(np.corrcoef(v[:, 0], v[:, 1])[0, 1]) < 0.05


def test_same_seed_gives_identical_sequences_and_different_seeds_differ():
    gaps = pose_to_gaps_small_angle(np.array([1e-4, -2e-4, 3e-4, 1e-3, -1e-3, 5e-4]),
                                    SENSORS, CHAIN)
    a, b, c = (HallArray(SENSORS, CHAIN, seed=s, noise=True) for s in (42, 42, 43))
    seq_a = np.array([a.measure(gaps) for _ in range(50)])
    seq_b = np.array([b.measure(gaps) for _ in range(50)])
    seq_c = np.array([c.measure(gaps) for _ in range(50)])
    np.testing.assert_array_equal(seq_a, seq_b)
    assert np.all(seq_a != seq_c)
    assert np.all(seq_a[0] != seq_a[1])  # fresh noise on every call


def test_disabled_noise_gives_the_noise_free_curve(model):
    gaps = np.linspace(1.5 * MM, 6 * MM, len(SENSORS))
    arr = HallArray(SENSORS, CHAIN, seed=None, noise=False)
    np.testing.assert_array_equal(arr.measure(gaps), model.voltage(gaps))
    zero = HallArray(SENSORS, dataclasses.replace(CHAIN, noise_sigma_v=0.0), seed=1)
    np.testing.assert_array_equal(zero.measure(gaps), model.voltage(gaps))


def test_noise_is_added_before_the_output_rails_clip(model):
    g_top, _ = model.gap(CHAIN.rail_v - 1e-3)  # noise-free 1 mV below the rail
    arr = HallArray(SENSORS, CHAIN, seed=5, noise=True)
    v = np.array([arr.measure(np.full(len(SENSORS), g_top)) for _ in range(500)])
    assert v.max() == CHAIN.rail_v  # clipped, never above
    assert np.any(v == CHAIN.rail_v) and np.any(v < CHAIN.rail_v - 1e-3)


def test_array_exposes_its_sensors_chain_and_model():
    arr = HallArray(SENSORS, CHAIN, seed=0, noise=True)
    assert arr.names == DEFAULT.sensor_names and arr.sensors == SENSORS
    assert arr.chain == CHAIN and arr.model.chain == CHAIN
    assert arr.seed == 0 and arr.noise is True
    out = arr.measure(np.full(6, D0))
    assert out.shape == (6,) and out.dtype == float


# --- geometry ------------------------------------------------------------------------------------

def test_gap_map_rows_by_hand_from_the_sensor_positions():
    """A magnet at p moves by dq + w x p; its gap shrinks by that along the sensor's axis.
    z1 at (45, 0, -25) mm: -dz + 0.045 pitch; z2 at (-45, 35): -dz - 0.035 roll - 0.045 pitch;
    z3 at (-45, -35): -dz + 0.035 roll - 0.045 pitch; x1 at (50, 0, 0) along x: -dx;
    y1 at (35, 50, 0) along y: -dy - 0.035 yaw; y2 at (-35, 50, 0): -dy + 0.035 yaw."""
    assert [(s.name, s.magnet_body_m, s.direction) for s in SENSORS] == [
        ("z1", (0.045, 0.0, -0.025), (0.0, 0.0, 1.0)),
        ("z2", (-0.045, 0.035, -0.025), (0.0, 0.0, 1.0)),
        ("z3", (-0.045, -0.035, -0.025), (0.0, 0.0, 1.0)),
        ("x1", (0.05, 0.0, 0.0), (1.0, 0.0, 0.0)),
        ("y1", (0.035, 0.05, 0.0), (0.0, 1.0, 0.0)),
        ("y2", (-0.035, 0.05, 0.0), (0.0, 1.0, 0.0))]
    by_hand = np.array([[0, 0, -1, 0.0, 0.045, 0.0],
                        [0, 0, -1, -0.035, -0.045, 0.0],
                        [0, 0, -1, 0.035, -0.045, 0.0],
                        [-1, 0, 0, 0.0, 0.0, 0.0],
                        [0, -1, 0, 0.0, 0.0, -0.035],
                        [0, -1, 0, 0.0, 0.0, 0.035]])
    np.testing.assert_allclose(gap_map(SENSORS), by_hand, atol=1e-15)


def test_gap_map_is_the_first_order_of_the_exact_rigid_motion():
    def rot(roll, pitch, yaw):  # REP-103: R = Rz(yaw) Ry(pitch) Rx(roll)
        cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                                  math.sin(pitch), math.cos(yaw), math.sin(yaw))
        return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                         [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                         [-sp, cp * sr, cp * cr]])

    q = 1e-6 * np.array([1.0, -2.0, 0.5, 3.0, -1.0, 2.0])  # metres and radians
    r = rot(*q[3:])
    exact = np.array([D0 - np.dot(s.direction, r @ np.array(s.magnet_body_m) + q[:3]
                                  - np.array(s.magnet_body_m)) for s in SENSORS])
    np.testing.assert_allclose(pose_to_gaps_small_angle(q, SENSORS, CHAIN) - D0, exact - D0,
                               rtol=1e-4, atol=1e-14)


def test_gap_map_condition_number_is_35_in_SI_and_1_9_with_angles_scaled_by_50mm():
    m = gap_map(SENSORS)
    assert np.linalg.cond(m) == pytest.approx(35.0, abs=1.0)
    # An angle column per 50 mm of arc: theta = (arc length) / 0.05 m.
    scaled = m @ np.diag([1, 1, 1, 1 / 0.05, 1 / 0.05, 1 / 0.05])
    assert np.linalg.cond(scaled) == pytest.approx(1.9, abs=0.1)


def test_pose_to_gaps_small_angle_is_d0_plus_map_times_pose():
    q = np.array([1e-4, -2e-4, 3e-4, 1e-3, -2e-3, 5e-4])
    np.testing.assert_allclose(pose_to_gaps_small_angle(q, SENSORS, CHAIN),
                               D0 + gap_map(SENSORS) @ q, rtol=0, atol=1e-18)
    np.testing.assert_array_equal(pose_to_gaps_small_angle(np.zeros(6), SENSORS, CHAIN),
                                  np.full(6, D0))


# --- validation ----------------------------------------------------------------------------------

_BAD_GAPS = [np.nan, np.inf, [D0, np.nan], "x", 0.0, -1e-3]


@pytest.mark.parametrize("bad", _BAD_GAPS)
@pytest.mark.parametrize("fn", [
    lambda g: field_t(g, CHAIN),
    lambda g: field_gradient_t_per_m(g, CHAIN),
    lambda g: HallChainModel(CHAIN).voltage(g),
    lambda g: HallChainModel(CHAIN).voltage_slope_v_per_m(g),
], ids=["field_t", "field_gradient", "voltage", "voltage_slope"])
def test_non_finite_non_numeric_or_non_positive_gap_raises_value_error_naming_gap_m(fn, bad):
    with pytest.raises(ValueError, match="^gap_m = "):
        fn(bad)


@pytest.mark.parametrize("bad", [np.full(5, D0), np.full((6, 1), D0), D0,
                                 [D0] * 5 + [np.nan], [D0] * 5 + [np.inf], [D0] * 5 + [0.0],
                                 ["a"] * 6, None])
def test_measure_rejects_wrong_shape_non_finite_or_non_positive_gaps_naming_gaps_m(bad):
    arr = HallArray(SENSORS, CHAIN, seed=0)
    with pytest.raises(ValueError, match="^gaps_m = "):
        arr.measure(bad)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((6, 1)), 0.0, [0.0] * 5 + [np.nan],
                                 [np.inf] + [0.0] * 5, None])
def test_pose_to_gaps_rejects_wrong_shape_or_non_finite_pose_naming_q(bad):
    with pytest.raises(ValueError, match="^q = "):
        pose_to_gaps_small_angle(bad, SENSORS, CHAIN)


@pytest.mark.parametrize("fn", [
    lambda c: field_t(D0, c), lambda c: field_gradient_t_per_m(D0, c), HallChainModel,
    lambda c: HallArray(SENSORS, c), lambda c: pose_to_gaps_small_angle(np.zeros(6), SENSORS, c),
], ids=["field_t", "field_gradient", "model", "array", "pose_to_gaps"])
def test_wrong_chain_raises_value_error_naming_chain(fn):
    with pytest.raises(ValueError, match="^chain = "):
        fn(object())


@pytest.mark.parametrize("bad", [(), [], None, (SENSORS[0], "z2"), SENSORS[0]])
def test_bad_sensor_list_raises_value_error_naming_sensors(bad):
    with pytest.raises(ValueError, match="^sensors = "):
        gap_map(bad)
    with pytest.raises(ValueError, match="^sensors = "):
        HallArray(bad, CHAIN)


@pytest.mark.parametrize("kwargs, name", [
    ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": True}, "seed"),
    ({"noise": "yes"}, "noise"), ({"noise": 1}, "noise"),
    ({"model": HallChainModel(dataclasses.replace(CHAIN, rail_v=20.0))}, "model"),
])
def test_bad_array_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name} = "):
        HallArray(SENSORS, CHAIN, **kwargs)


@pytest.mark.parametrize("kwargs, name", [
    ({"max_gap_m": D0}, "max_gap_m"), ({"max_gap_m": math.nan}, "max_gap_m"),
    ({"rail_margin_v": -1.0}, "rail_margin_v"), ({"rail_margin_v": math.inf}, "rail_margin_v"),
    ({"table_size": 4}, "table_size"), ({"table_size": 100.0}, "table_size"),
])
def test_bad_model_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name} = "):
        HallChainModel(CHAIN, **kwargs)


def test_chain_whose_raw_output_saturates_at_the_nominal_gap_is_rejected():
    with pytest.raises(ValueError, match="^chain = "):
        HallChainModel(dataclasses.replace(CHAIN, sensitivity_v_per_t=100.0))


def test_custom_sensor_tuple_works_with_fewer_sensors():
    one = (HallSensor("solo", (0.0, 0.0, -0.025), (0.0, 0.0, 1.0)),)
    assert gap_map(one).shape == (1, 6)
    arr = HallArray(one, HallChain(), seed=0, noise=False)
    assert arr.measure([D0])[0] == pytest.approx(0.0, abs=1e-12)

