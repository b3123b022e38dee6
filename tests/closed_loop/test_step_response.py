"""The offline closed loop against the paper's Fig. 15 and the issue's targets (noise on, 1 kHz,
one sample of computation delay, amplifier model, nonlinear plant)."""

import math

import numpy as np
import pytest

from maglev_experiments.closed_loop import ClosedLoop, step_response
from maglev_experiments.step_metrics import step_metrics
from maglev_control.controller import ControllerConfig, Mode
from maglev_control.tuning import pole_placement_gains
from maglev_description import linear_model
from maglev_sim import magnetics


def within_the_limit(loop):
    """The controller never asked for more than the 2 A limit and never had to limit an effort
    (the delivered current is clamped to 2 A by the amplifier whatever the loop asks)."""
    limited = np.asarray(loop.record.limited)
    return loop.max_abs_command_a < 2.0 and not (limited.size and limited.any())


@pytest.fixture(scope="module")
def fig15():
    out = {}
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        loop = ClosedLoop()
        out[axis] = {**step_response(axis, loop=loop), "within_limit": within_the_limit(loop)}
    return out


@pytest.mark.parametrize("axis", ["x", "y", "z", "roll", "pitch", "yaw"])
def test_every_axis_settles_within_110_ms_without_overshoot(fig15, axis):
    m = fig15[axis]
    assert m["settling_ms"] <= 110.0
    assert m["overshoot_pct"] <= 2.0
    assert 30.0 <= m["rise_ms"] <= 80.0


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_translation_precision_is_within_1_2_um_at_3_sigma(fig15, axis):
    assert fig15[axis]["precision"] <= 1.2
    assert fig15[axis]["precision_true"] <= 1.2


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_rotation_precision_is_within_30_urad_at_3_sigma(fig15, axis):
    assert fig15[axis]["precision"] <= 30.0
    assert fig15[axis]["precision_true"] <= 30.0


def test_no_coil_beyond_2_a_in_the_fig15_experiment(fig15):
    assert all(m["within_limit"] for m in fig15.values())


def test_1_mm_step_on_x_stays_stable_and_within_limits():
    m = step_response("x", 1e-3)
    assert m["settling_ms"] <= 110.0 and m["overshoot_pct"] <= 2.0
    assert m["peak_current_a"] == pytest.approx(0.8, abs=0.1)  # docs/physics.md section 6


def test_1_degree_step_on_yaw_stays_stable_and_within_limits():
    loop = ClosedLoop()
    m = step_response("yaw", math.radians(1.0), loop=loop)
    assert m["settling_ms"] <= 110.0 and m["overshoot_pct"] <= 2.0
    assert m["peak_current_a"] == pytest.approx(1.5, abs=0.1)  # docs/physics.md section 6
    assert within_the_limit(loop)


def test_levitate_from_rest_and_land_back_on_the_stops():
    loop = ClosedLoop()
    rest = loop.plant.pose()
    assert rest[2] < -1.5e-3
    loop.levitate()
    assert np.abs(loop.plant.pose()).max() < 5e-6
    loop.land()
    assert loop.controller.mode == Mode.IDLE
    assert loop.plant.pose()[2] == pytest.approx(rest[2], abs=2e-6)
    assert np.all(loop.record.command_a[-1] == 0.0)
    modes = loop.record.mode
    assert modes.index("holding") < modes.index("landing") < modes.index("releasing")
    assert within_the_limit(loop)


def test_stable_at_500_hz_after_a_retune():
    models = linear_model.coefficients(linear_model.TABLE3)
    gains = tuple(pole_placement_gains(m.a1, m.a0, m.b0, (50, 50, 50, 250))
                  for m in models.values())
    cfg = ControllerConfig(rate_hz=500.0, gains=gains)
    for axis in ("x", "z", "yaw"):
        m = step_response(axis, controller_config=cfg)
        assert m["overshoot_pct"] <= 2.0
        assert m["settling_ms"] <= 200.0


def test_holding_is_stable_for_two_seconds_at_1_khz():
    loop = ClosedLoop()
    loop.levitate()
    loop.run(2.0)
    truth = np.array(loop.record.truth[-1000:])
    assert np.abs(truth[:, :3]).max() < 2e-6
    assert np.abs(truth[:, 3:]).max() < 3e-5


def test_default_gravity_feed_forward_is_the_field_models_trim():
    assert ControllerConfig().trim_current_a == pytest.approx(
        magnetics.hover_trim_current_a(), rel=0.005)


def test_step_metrics_of_an_ideal_first_order_response():
    t = np.arange(0, 0.6, 1e-3)
    y = np.where(t > 0.1, 1 - np.exp(-(t - 0.1) / 0.02), 0.0)
    m = step_metrics(t, y, 0.0, 1.0, 0.1, measured=y)
    assert m["rise_ms"] == pytest.approx(0.02 * math.log(9) * 1e3, abs=1.5)
    assert m["settling_ms"] == pytest.approx(0.02 * math.log(50) * 1e3, abs=1.5)
    assert m["overshoot_pct"] == 0.0
