"""maglev_control.shaping: the moves' boundary conditions, their duration against the current
limit, and the minimum-time limit, checked by numerical derivatives, a dense evaluation, the
allocation itself and an independent ODE integration."""

import math

import numpy as np
import pytest
import scipy.integrate

from maglev_control import shaping
from maglev_control.allocation import Allocator
from maglev_control.lqg_design import ModelConfig
from maglev_description.linear_model import AxisModel
from maglev_description.machine import AXIS_NAMES

MODELS = ModelConfig().axis_models()


def _numeric(c, dur, t, h=1e-6):
    q = lambda x: shaping.evaluate(c, dur, x)[0]  # noqa: E731
    return q(t), (q(t + h) - q(t - h)) / (2 * h), (q(t + h) - 2 * q(t) + q(t - h)) / (h * h)


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (1e-4, 2e-3, -0.5), (-3e-4, -1e-2, 4.0)])
def test_a_move_starts_where_it_is_and_ends_at_rest_on_its_target(start):
    q0, v0, a0 = start
    dur = 0.02
    c = shaping.quintic(q0, v0, a0, 2e-4, dur)
    assert shaping.evaluate(c, dur, 0.0) == pytest.approx((q0, v0, a0), abs=1e-12)
    assert shaping.evaluate(c, dur, dur) == pytest.approx((2e-4, 0.0, 0.0), abs=1e-9)
    assert shaping.evaluate(c, dur, 1.0) == pytest.approx((2e-4, 0.0, 0.0), abs=1e-9)
    assert shaping.evaluate(c, dur, -1.0) == pytest.approx((q0, v0, a0), abs=1e-12)
    for t in (0.004, 0.011, 0.017):  # the analytic derivatives are the numerical ones
        q, v, a = shaping.evaluate(c, dur, t)
        assert (q, v, a) == pytest.approx(_numeric(c, dur, t), rel=1e-4, abs=1e-7)


def test_the_sequences_smoothstep_is_the_rest_to_rest_move():
    c = shaping.quintic(-1.5e-3, 0.0, 0.0, 0.0, 0.5)
    for t in np.linspace(0.0, 0.5, 11):
        assert shaping.smoothstep_state(-1.5e-3, 0.0, 0.5, t) == pytest.approx(
            shaping.evaluate(c, 0.5, t), rel=1e-9, abs=1e-15)


def test_peak_acceleration_constant_is_the_max_of_the_profile():
    """s(t) = 10 t^3 - 15 t^4 + 6 t^5 has s'' = 60 t - 180 t^2 + 120 t^3, extreme where its
    jerk 60 - 360 t + 360 t^2 is 0, at t = 1/2 -+ sqrt(3)/6: |s''| = 10 / sqrt(3) there."""
    t_peak = 0.5 - math.sqrt(3.0) / 6.0
    by_hand = 60 * t_peak - 180 * t_peak ** 2 + 120 * t_peak ** 3
    assert by_hand == pytest.approx(10.0 / math.sqrt(3.0), rel=1e-12)
    assert shaping.PEAK_ACCELERATION == pytest.approx(by_hand, rel=1e-12)
    t = np.linspace(0.0, 1.0, 2001)
    a = np.array([shaping.smoothstep_state(0.0, 1.0, 1.0, x)[2] for x in t])
    assert np.max(np.abs(a)) == pytest.approx(by_hand, rel=1e-4)


def test_effort_headroom_is_what_the_allocation_lets_each_axis_have():
    """The largest effort of each axis alone with every coil current (D u plus the hover trim
    on the levitating coils) within the limit, found by bisection on the allocator's D."""
    lim, trim = 2.0, 0.768
    alloc = Allocator(lim)
    up, down = shaping.effort_headroom(lim, trim)
    base = np.zeros(6)
    base[2] = 4 * trim
    for j, axis in enumerate(AXIS_NAMES):
        for sign, want in ((1.0, up[j]), (-1.0, down[j])):
            lo, hi = 0.0, 50.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                u = base.copy()
                u[j] += sign * mid
                if np.all(np.abs(alloc.D @ u) <= lim + 1e-12):
                    lo = mid
                else:
                    hi = mid
            assert lo == pytest.approx(want, rel=1e-9), (axis, sign)


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_a_move_needs_no_more_than_its_share_of_the_headroom(axis):
    """The model-inverse effort (q'' + a1 q' + a0 q) / b0 of the planned move, evaluated
    densely, stays within the fraction of the headroom; the duration is the shortest that
    does (a 10 % shorter one exceeds it) or the minimum."""
    j = AXIS_NAMES.index(axis)
    m = MODELS[axis]
    up, down = shaping.effort_headroom(2.0, 0.768)
    head = min(up[j], down[j])
    delta = 1e-3 if j < 3 else 1e-2  # large enough that the current, not the minimum, binds
    frac = 0.5

    def peak(dur):
        c = shaping.quintic(0.0, 0.0, 0.0, delta, dur)
        qva = np.array([shaping.evaluate(c, dur, t) for t in np.linspace(0, dur, 4001)])
        return np.max(np.abs((qva[:, 2] + m.a1 * qva[:, 1] + m.a0 * qva[:, 0]) / m.b0))

    dur = shaping.move_duration(delta, delta, m, head, frac, 0.001)
    assert peak(dur) <= frac * head * (1 + 1e-3)
    assert peak(0.9 * dur) > frac * head
    assert shaping.move_duration(1e-9, 1e-9, m, head, frac, 0.02) == 0.02


def test_minimum_time_of_a_double_integrator_in_closed_form():
    """q'' = b0 u, |u| <= U: rest to rest over d in 2 sqrt(d / (b0 U))."""
    m = AxisModel(0.0, 0.0, 2.0)
    assert shaping.minimum_time(m, 1e-4, 3.0, 3.0) == pytest.approx(
        2 * math.sqrt(1e-4 / 6.0), rel=1e-6)


@pytest.mark.parametrize("axis", ["x", "z", "yaw"])
def test_minimum_time_move_reaches_rest_at_the_target(axis):
    """Over the time found, the bang-bang effort, integrated by solve_ivp on the continuous
    model with the switch that ends at rest, ends on the target."""
    j = AXIS_NAMES.index(axis)
    m = MODELS[axis]
    up, down = shaping.effort_headroom(2.0, 0.768)
    d = 1e-4 if j < 3 else 1e-3
    t_min = shaping.minimum_time(m, d, float(up[j]), float(down[j]))

    def end_state(t1):
        def rhs(t, x):
            u = up[j] if t < t1 else -down[j]
            return [x[1], m.b0 * u - m.a1 * x[1] - m.a0 * x[0]]
        sol = scipy.integrate.solve_ivp(rhs, (0, t_min), [0.0, 0.0], rtol=1e-10, atol=1e-14,
                                        t_eval=[t_min], first_step=t_min / 1000)
        return sol.y[:, -1]

    # the switch that lands at rest, by bisection on the end velocity (it grows with the time
    # spent accelerating), independently of the solver
    lo, hi = 0.0, t_min
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if end_state(mid)[1] < 0:
            lo = mid
        else:
            hi = mid
    q, v = end_state(0.5 * (lo + hi))
    assert q == pytest.approx(d, rel=1e-3)
    assert 1e-3 < t_min < 0.02


def test_a_move_that_cannot_be_held_is_refused():
    with pytest.raises(ValueError, match="beyond"):
        shaping.minimum_time(MODELS["x"], 0.1, 8.0, 8.0)
