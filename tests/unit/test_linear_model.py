"""Tests of maglev_sim.linear_model: Eq. 47-58 of Choi et al. (1995), docs/physics.md s. 3 and 7."""

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from maglev_description.machine import AXIS_NAMES, DEFAULT, PAPER
from maglev_description.linear_model import (
    PAPER_PRINTED, PRESET_NAMES, TABLE3, ActuatorConstants, AxisModel, as_dict, coefficients,
    preset)

REL = 5e-3  # 0.5 %

#: docs/physics.md section 3, Table-3 constants with the DEFAULT machine: (a1, a0, b0).
DESIGN_DEFAULT = {
    "x": (0.0992, -532.727, 0.5636),
    "y": (0.1488, -532.727, 0.5636),
    "z": (1.2562, 1045.455, 3.2045),
    "roll": (0.5199, 407.898, 43.870),
    "pitch": (0.5199, 407.898, 43.870),
    "yaw": (0.0360, -412.997, 10.490),
}

#: Eq. 53-58 as printed: (a1, a0, b0).
PRINTED = {
    "x": (0.0, -532.727, 0.564),
    "y": (-0.050, -532.727, 0.564),
    "z": (1.256, 1045.455, 3.205),
    "roll": (0.490, 407.898, 43.870),
    "pitch": (0.490, 407.898, 43.870),
    "yaw": (0.0399, -457.672, 11.625),
}


def _triple(model):
    return (model.a1, model.a0, model.b0)


# --- coefficients and presets --------------------------------------------------------------------

@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_default_coefficients_within_half_percent_of_design_table(axis):
    got = coefficients(TABLE3, DEFAULT)[axis]
    assert _triple(got) == pytest.approx(DESIGN_DEFAULT[axis], rel=REL)


def test_coefficients_keyed_by_axis_names_in_rep103_order():
    assert tuple(coefficients(TABLE3)) == AXIS_NAMES


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_default_preset_is_the_design_table(axis):
    # against the independent design table, not against the function the preset calls
    assert _triple(preset("default")[axis]) == pytest.approx(DESIGN_DEFAULT[axis], rel=REL)


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_paper_preset_equals_printed_eq53_to_58(axis):
    assert _triple(preset("paper")[axis]) == PRINTED[axis]
    assert _triple(PAPER_PRINTED[axis]) == PRINTED[axis]


def test_preset_returns_a_fresh_dict_so_callers_cannot_corrupt_it():
    p = preset("paper")
    p["x"] = AxisModel(1.0, 1.0, 1.0)
    assert _triple(preset("paper")["x"]) == PRINTED["x"]


def test_unknown_preset_raises_listing_allowed_names():
    with pytest.raises(ValueError) as exc:
        preset("nonesuch")
    for name in PRESET_NAMES:
        assert name in str(exc.value)
    assert set(PRESET_NAMES) == {"default", "paper"}


def test_as_dict_is_json_serialisable_and_round_trips():
    models = preset("default")
    d = as_dict(models)
    assert list(d) == list(AXIS_NAMES)
    back = json.loads(json.dumps(d))
    for axis, mdl in models.items():
        assert back[axis] == {"a1": mdl.a1, "a0": mdl.a0, "b0": mdl.b0}
        assert AxisModel(**back[axis]) == mdl


def test_zero_back_emf_gives_zero_damping_on_every_axis():
    current_mode = dataclasses.replace(TABLE3, K_bc=0.0, K_bs=0.0, K_bl=0.0)
    for mdl in coefficients(current_mode).values():
        assert mdl.a1 == 0.0


def test_pitch_uses_iyy_and_roll_uses_ixx():
    m = dataclasses.replace(DEFAULT, body=dataclasses.replace(DEFAULT.body, iyy_kgm2=2 * 4.58e-4))
    c = coefficients(TABLE3, m)
    assert c["pitch"].a0 == pytest.approx(c["roll"].a0 / 2, rel=1e-12)
    assert c["pitch"].b0 == pytest.approx(c["roll"].b0 / 2, rel=1e-12)
    assert c["roll"] == coefficients(TABLE3, DEFAULT)["roll"]


# --- errata (docs/physics.md section 7) ----------------------------------------------------------------

def test_erratum5_printed_yaw_row_is_table3_formula_with_izz_4_16e_4():
    assert PAPER.body.izz_kgm2 == 4.16e-4
    formula = coefficients(TABLE3, PAPER)["yaw"]
    assert _triple(formula) == pytest.approx(PRINTED["yaw"], rel=REL)


def test_erratum5_printed_yaw_row_is_1_108_times_table3_izz_row():
    printed, default = PAPER_PRINTED["yaw"], coefficients(TABLE3, DEFAULT)["yaw"]
    ratio = DEFAULT.body.izz_kgm2 / PAPER.body.izz_kgm2
    assert ratio == pytest.approx(1.108, abs=1e-3)
    for p, d in zip(_triple(printed), _triple(default)):
        assert p / d == pytest.approx(ratio, rel=REL)


def test_erratum5_paper_machine_changes_only_yaw():
    paper, default = coefficients(TABLE3, PAPER), coefficients(TABLE3, DEFAULT)
    for axis in ("x", "y", "z", "roll", "pitch"):
        assert paper[axis] == default[axis]


def test_erratum3_printed_roll_damping_0_490_is_the_levitating_term_only():
    c, ixx = DEFAULT.geometry.c_m, DEFAULT.body.ixx_kgm2
    levitating_only = 4 * c ** 2 * TABLE3.K_iat * TABLE3.K_bl / ixx
    assert levitating_only == pytest.approx(0.490, rel=REL)
    without_centering = coefficients(dataclasses.replace(TABLE3, K_bc=0.0))
    for axis in ("roll", "pitch"):
        assert without_centering[axis].a1 == pytest.approx(PAPER_PRINTED[axis].a1, rel=REL)
        assert coefficients(TABLE3)[axis].a1 > PAPER_PRINTED[axis].a1


def test_erratum3_paper_damping_ratio_0_013_matches_full_damping_not_0_490():
    assert round(coefficients(TABLE3)["roll"].damping_ratio, 3) == 0.013
    assert round(PAPER_PRINTED["roll"].damping_ratio, 3) != 0.013


def test_erratum2_printed_y_damping_has_the_wrong_sign():
    physical = coefficients(TABLE3)["y"].a1
    assert physical > 0
    assert PAPER_PRINTED["y"].a1 < 0
    assert physical == pytest.approx(0.1488, rel=REL)


def test_erratum1_printed_x_has_no_damping_but_physical_x_does():
    assert PAPER_PRINTED["x"].a1 == 0.0
    assert coefficients(TABLE3)["x"].a1 == pytest.approx(0.0992, rel=REL)
    assert PAPER_PRINTED["x"].a0 == pytest.approx(coefficients(TABLE3)["x"].a0, rel=REL)


# --- open-loop figures (docs/physics.md section 3) -----------------------------------------------------

@pytest.mark.parametrize("axis", ["x", "y"])
def test_x_y_open_loop_unstable_pole_23_rad_s_e_folding_43_ms(axis):
    mdl = coefficients(TABLE3)[axis]
    assert mdl.unstable_pole_rad_s == pytest.approx(23.0, rel=REL)
    assert round(1e3 / mdl.unstable_pole_rad_s) == 43  # e-folding time [ms], 43.4 to 43.5
    assert math.isnan(mdl.natural_frequency_hz) and math.isnan(mdl.damping_ratio)


def test_yaw_open_loop_unstable_pole_20_3_rad_s():
    assert coefficients(TABLE3)["yaw"].unstable_pole_rad_s == pytest.approx(20.3, rel=REL)


def test_z_open_loop_5_146_hz_damping_0_0194():
    mdl = coefficients(TABLE3)["z"]
    assert mdl.natural_frequency_hz == pytest.approx(5.146, rel=REL)
    assert mdl.damping_ratio == pytest.approx(0.0194, rel=REL)
    assert math.isnan(mdl.unstable_pole_rad_s)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_roll_pitch_open_loop_3_214_hz_damping_0_0129(axis):
    mdl = coefficients(TABLE3)[axis]
    assert mdl.natural_frequency_hz == pytest.approx(3.214, rel=REL)
    assert mdl.damping_ratio == pytest.approx(0.0129, rel=REL)


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_poles_are_roots_of_characteristic_polynomial_and_eigenvalues_of_a(axis):
    mdl = coefficients(TABLE3)[axis]
    p = mdl.poles
    assert p.shape == (2,)
    for s in p:
        assert abs(s * s + mdl.a1 * s + mdl.a0) < 1e-9 * max(1.0, abs(mdl.a0))
    eig = np.linalg.eigvals(mdl.state_space()[0])
    assert np.allclose(sorted(eig, key=lambda z: (z.real, z.imag)),
                       sorted(p, key=lambda z: (z.real, z.imag)))
    assert p[0].real >= p[1].real
    if mdl.a0 < 0:
        assert p[0].real == pytest.approx(mdl.unstable_pole_rad_s)


# --- state space and discretisation --------------------------------------------------------------

def test_state_space_matrices_for_state_q_qdot():
    mdl = AxisModel(a1=0.3, a0=-4.0, b0=2.0)
    a, b, c, d = mdl.state_space()
    assert np.array_equal(a, [[0.0, 1.0], [4.0, -0.3]])
    assert np.array_equal(b, [[0.0], [2.0]])
    assert np.array_equal(c, [[1.0, 0.0]])
    assert np.array_equal(d, [[0.0]])


@pytest.mark.parametrize("axis", AXIS_NAMES)
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-2])
def test_discretisation_is_the_closed_form_of_the_2x2_exponential(axis, dt):
    """Sylvester's formula for q'' + a1 q' + a0 q = b0 u with poles l1 != l2 (complex on the
    oscillating axes): e^(A t) = (l1 e^(l2 t) - l2 e^(l1 t))/(l1 - l2) I
    + (e^(l1 t) - e^(l2 t))/(l1 - l2) A, and its integral for the zero-order-held input."""
    mdl = coefficients(TABLE3)[axis]
    ad, bd = mdl.discretize(dt)
    assert ad.shape == (2, 2) and bd.shape == (2, 1)
    l1, l2 = np.roots([1.0, mdl.a1, mdl.a0]).astype(complex)
    a = np.array([[0.0, 1.0], [-mdl.a0, -mdl.a1]])
    e1, e2 = np.exp(l1 * dt), np.exp(l2 * dt)
    exact = ((l1 * e2 - l2 * e1) * np.eye(2) + (e1 - e2) * a) / (l1 - l2)
    g1, g2 = (e1 - 1) / l1, (e2 - 1) / l2  # the integrals of e^(l t) over the step
    held = ((l1 * g2 - l2 * g1) * np.eye(2) + (g1 - g2) * a) / (l1 - l2) @ [0.0, mdl.b0]
    np.testing.assert_allclose(ad, exact.real, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bd[:, 0], held.real, rtol=1e-9, atol=1e-15)
    assert np.abs(exact.imag).max() < 1e-9 and np.abs(held.imag).max() < 1e-12


@pytest.mark.parametrize("name", PRESET_NAMES)
@pytest.mark.parametrize("axis", AXIS_NAMES)
@pytest.mark.parametrize("dt", [1e-3, 2e-2])
def test_discretisation_matches_fine_numerical_integration_over_one_step(name, axis, dt):
    mdl = preset(name)[axis]
    a, b, _, _ = mdl.state_space()
    x0 = np.array([1e-4, -3e-3])
    u = 0.37
    sol = solve_ivp(lambda t, x: a @ x + b[:, 0] * u, (0.0, dt), x0, method="DOP853",
                    rtol=1e-12, atol=1e-15)
    assert sol.success
    ad, bd = mdl.discretize(dt)
    predicted = ad @ x0 + bd[:, 0] * u
    assert np.allclose(predicted, sol.y[:, -1], rtol=1e-9, atol=1e-13)


def test_discretised_step_from_rest_converges_to_static_gain_for_stable_axis():
    mdl = coefficients(TABLE3)["z"]
    ad, bd = mdl.discretize(1e-3)
    x = np.zeros(2)
    for _ in range(200000):  # 200 s, about 150 decay times of the 0.63 s envelope
        x = ad @ x + bd[:, 0]
    assert x[0] == pytest.approx(mdl.b0 / mdl.a0, rel=1e-6)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, -math.inf, True, "0.001", None])
def test_discretize_rejects_nonpositive_or_nonfinite_step(dt):
    with pytest.raises(ValueError, match="dt_s"):
        coefficients(TABLE3)["x"].discretize(dt)


# --- validation ---------------------------------------------------------------------------------

_FIELDS = [f.name for f in dataclasses.fields(ActuatorConstants)]


def test_actuator_constants_fields_are_the_table3_names():
    assert _FIELDS == ["K_iat", "K_at", "K_rl", "K_iac", "K_ias", "K_bc", "K_bs", "K_bl"]
    assert dataclasses.asdict(TABLE3) == {
        "K_iat": 0.705, "K_at": 57.5, "K_rl": 29.3, "K_iac": 0.124, "K_ias": 0.124,
        "K_bc": 0.044, "K_bs": 0.044, "K_bl": 0.098}


@pytest.mark.parametrize("field", _FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_actuator_constants_nonfinite_or_non_number_raises_naming_field(field, bad):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(TABLE3, **{field: bad})


@pytest.mark.parametrize("field", ["K_iat", "K_iac", "K_ias"])
@pytest.mark.parametrize("bad", [0.0, -0.1])
def test_actuator_constants_force_per_amp_must_be_positive_naming_field(field, bad):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(TABLE3, **{field: bad})


@pytest.mark.parametrize("field", ["K_bc", "K_bs", "K_bl"])
def test_actuator_constants_back_emf_must_be_non_negative_naming_field(field):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(TABLE3, **{field: -1e-3})
    assert getattr(dataclasses.replace(TABLE3, **{field: 0.0}), field) == 0.0


def test_actuator_constants_stiffnesses_may_take_either_sign():
    k = dataclasses.replace(TABLE3, K_at=-1.0, K_rl=-2.0)
    assert coefficients(k)["z"].a0 < 0 and coefficients(k)["x"].a0 > 0


def test_actuator_constants_accept_numpy_scalars_and_store_floats():
    k = ActuatorConstants(**{f: np.float32(getattr(TABLE3, f)) for f in _FIELDS})
    for f in _FIELDS:
        assert type(getattr(k, f)) is float
    json.dumps(dataclasses.asdict(k))


def test_actuator_constants_and_axis_model_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TABLE3.K_iat = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER_PRINTED["x"].a0 = 1.0


@pytest.mark.parametrize("field", ["a1", "a0", "b0"])
def test_axis_model_nonfinite_raises_naming_field(field):
    kwargs = {"a1": 0.1, "a0": 1.0, "b0": 1.0, field: math.nan}
    with pytest.raises(ValueError, match=field):
        AxisModel(**kwargs)
