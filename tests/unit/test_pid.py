"""Tests of maglev_control.pid: the discrete PID of the control stack (algorithm only, no ROS)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from maglev_control.pid import AntiWindup, Pid, PidConfig

DT = 1e-3  # the 1 kHz control period [s]

#: z axis of the default machine: q'' + a1 q' + a0 q = b0 u (tests/unit/test_linear_model.py).
Z_A1, Z_A0, Z_B0 = 1.2562, 1045.455, 3.2045
Z_GAINS = dict(kp=3519.0, ki=1.001e5, kd=49.87, tau_s=1.566e-3)


def cfg(**kw):
    base = dict(kp=0.0, ki=0.0, kd=0.0, tau_s=0.0)
    base.update(kw)
    return PidConfig(**base)


def observable(pid):
    """Every piece of state the public API shows."""
    return (pid.integral, pid.last_output, pid.saturated, pid.terms, pid.config)


def z_plant_discrete(dt=DT):
    """The exact zero-order-hold discretisation (matrix exponential) of the z axis."""
    m = np.zeros((3, 3))
    m[:2, :2] = [[0.0, 1.0], [-Z_A0, -Z_A1]]
    m[1, 2] = Z_B0
    e = scipy.linalg.expm(m * dt)
    return e[:2, :2], e[:2, 2]


def simulate_z(config, setpoints, x0=(0.0, 0.0), frozen_steps=0):
    """Closed loop of ``Pid(config)`` with the z plant and one sample of computation delay.

    The output computed from the sample at t_k is held over [t_{k+1}, t_{k+2}). During the first
    ``frozen_steps`` samples the body is held in place (stuck at x0), and it is released after.
    Returns the sampled positions, the outputs and the integral after each update.
    """
    ad, bd = z_plant_discrete()
    pid = Pid(config)
    x = np.array(x0, dtype=float)
    u_prev = 0.0
    ys, us, integrals = [], [], []
    for k, r in enumerate(setpoints):
        y = float(x[0])
        u = pid.update(float(r), y, DT)
        if k >= frozen_steps:
            x = ad @ x + bd * u_prev
        u_prev = u
        ys.append(y)
        us.append(u)
        integrals.append(pid.integral)
    return np.array(ys), np.array(us), np.array(integrals)


# --- the three terms ---------------------------------------------------------------------------

@pytest.mark.parametrize("beta", [0.0, 0.3, 1.0])
def test_p_only_output_is_kp_times_beta_r_minus_y(beta):
    pid = Pid(cfg(kp=2.5, setpoint_weight_p=beta))
    for r, y in [(1.0, 0.0), (0.4, -0.2), (-3.0, 1.5), (0.0, 0.0)]:
        assert pid.update(r, y, DT) == pytest.approx(2.5 * (beta * r - y), abs=1e-15)
        assert pid.terms == (pytest.approx(2.5 * (beta * r - y), abs=1e-15), 0.0, 0.0)


def test_i_only_integrates_a_constant_error_linearly_at_ki_e_per_second():
    ki, e, dt = 40.0, 0.25, 2e-3
    pid = Pid(cfg(ki=ki))
    outputs = [pid.update(e, 0.0, dt) for _ in range(500)]
    # Forward Euler: the output at step k uses the errors of steps 0 ... k-1.
    expected = ki * e * dt * np.arange(500)
    np.testing.assert_allclose(outputs, expected, rtol=1e-12, atol=1e-12)
    slope = np.polyfit(dt * np.arange(500), outputs, 1)[0]
    assert slope == pytest.approx(ki * e, rel=1e-12)
    assert pid.integral == pytest.approx(ki * e * dt * 500, rel=1e-12)


def test_i_pd_has_no_proportional_and_no_derivative_kick_on_a_setpoint_step():
    pid = Pid(cfg(kp=100.0, ki=10.0, kd=5.0, tau_s=1e-3))  # beta = gamma = 0: I-PD
    for _ in range(5):
        pid.update(0.0, 0.0, DT)
    before = pid.last_output
    u = pid.update(1.0, 0.0, DT)  # the set-point steps from 0 to 1
    assert pid.terms == (0.0, 0.0, 0.0)
    assert u == before == 0.0
    # The step then acts only through the integral, at ki e per second.
    assert pid.update(1.0, 0.0, DT) == pytest.approx(10.0 * 1.0 * DT, rel=1e-12)


def test_set_point_weights_of_one_give_the_proportional_and_derivative_kicks():
    kp, kd, tau = 100.0, 5.0, 1e-3
    pid = Pid(cfg(kp=kp, kd=kd, tau_s=tau, setpoint_weight_p=1.0, setpoint_weight_d=1.0))
    pid.update(0.0, 0.0, DT)
    pid.update(1.0, 0.0, DT)
    p, i, d = pid.terms
    assert p == pytest.approx(kp)
    assert d == pytest.approx(kd * 1.0 / (tau + DT), rel=1e-12)  # backward Euler, one step


def test_derivative_filter_ramp_response_converges_to_minus_kd_slope_with_time_constant_tau():
    kd, tau, slope, dt = 2.0, 5e-3, 3.0, 1e-3
    pid = Pid(cfg(kd=kd, tau_s=tau))  # gamma = 0: derivative on measurement
    n = 200
    d = []
    for k in range(n):
        pid.update(0.0, slope * k * dt, dt)
        d.append(pid.terms[2])
    d = np.array(d)
    # Backward Euler: a single real pole a = tau / (tau + dt), so D_k = -kd slope (1 - a^k).
    a = tau / (tau + dt)
    np.testing.assert_allclose(d, -kd * slope * (1.0 - a ** np.arange(n)), rtol=1e-12, atol=1e-15)
    assert d[-1] == pytest.approx(-kd * slope, rel=1e-12)
    assert np.all(np.diff(d) <= 1e-12)  # monotone approach, no ringing (to rounding of y)


def test_derivative_filter_time_constant_is_tau_in_the_fine_sampling_limit():
    kd, tau, slope = 1.0, 2e-3, 1.0
    dt = tau / 1000
    pid = Pid(cfg(kd=kd, tau_s=tau))
    for k in range(1001):  # the last sample is at t = tau
        pid.update(0.0, slope * k * dt, dt)
    # After one time constant, 1 - 1/e of the final value has been reached.
    assert pid.terms[2] / (-kd * slope) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-3)


def test_derivative_with_tau_zero_is_a_plain_backward_difference():
    kd, dt = 3.0, 1e-3
    pid = Pid(cfg(kd=kd, tau_s=0.0))
    ys = [0.0, 0.5, 0.7, 0.7, -0.1]
    d = []
    for y in ys:
        pid.update(0.0, y, dt)
        d.append(pid.terms[2])
    expected = [0.0] + [-kd * (b - a) / dt for a, b in zip(ys, ys[1:])]
    np.testing.assert_allclose(d, expected, rtol=1e-12, atol=1e-12)


def test_first_update_after_construction_and_after_reset_has_no_derivative_kick():
    pid = Pid(cfg(kd=10.0, tau_s=1e-3, setpoint_weight_d=1.0))
    pid.update(5.0, -2.0, DT)
    assert pid.terms[2] == 0.0
    pid.update(5.0, -1.0, DT)
    assert pid.terms[2] != 0.0
    pid.reset()
    pid.update(-4.0, 3.0, DT)
    assert pid.terms[2] == 0.0


def test_output_is_the_sum_of_the_terms_and_the_feedforward_clamped_to_the_limits():
    pid = Pid(cfg(kp=2.0, ki=50.0, kd=0.1, tau_s=2e-3, setpoint_weight_p=0.5,
                  output_min=-1.0, output_max=1.5))
    rng = np.random.default_rng(1)
    for _ in range(300):
        r, y, ff = rng.normal(0.0, 0.5, 3)
        u = pid.update(float(r), float(y), DT, float(ff))
        unsat = sum(pid.terms) + ff
        assert u == pytest.approx(min(max(unsat, -1.0), 1.5), abs=1e-15)
        assert pid.saturated == (unsat > 1.5 or unsat < -1.0)
        assert pid.last_output == u


# --- anti-windup --------------------------------------------------------------------------------

def _held_error_reversal(antiwindup, hold_steps):
    """Open loop: error +1 for ``hold_steps`` samples, then -1. Output limits +-1.

    Returns the number of samples after the reversal that the output stays at the upper limit,
    and the largest integral seen.
    """
    pid = Pid(cfg(kp=0.5, ki=20.0, setpoint_weight_p=1.0, output_min=-1.0, output_max=1.0,
                  antiwindup=antiwindup))
    largest = 0.0
    for _ in range(hold_steps):
        pid.update(1.0, 0.0, DT)
        largest = max(largest, abs(pid.integral))
    stuck = 0
    while pid.update(-1.0, 0.0, DT) >= 1.0:
        largest = max(largest, abs(pid.integral))
        stuck += 1
    return stuck, largest


def test_clamp_and_back_calculation_leave_saturation_at_once_after_the_error_reverses():
    none_stuck, none_integral = _held_error_reversal(AntiWindup.NONE, 1000)
    # Without anti-windup the integral has grown to ki e t = 20 and needs as long to unwind.
    assert none_integral == pytest.approx(20.0, rel=1e-9)
    assert none_stuck > 900
    for aw in (AntiWindup.CLAMP, AntiWindup.BACK_CALCULATION):
        stuck, integral = _held_error_reversal(aw, 1000)
        assert stuck <= 5, aw
        assert integral <= 1.0 + 1e-12, aw  # bounded by the output limit


@pytest.mark.parametrize("aw", [AntiWindup.CLAMP, AntiWindup.BACK_CALCULATION])
def test_anti_windup_integral_stays_bounded_however_long_the_saturation_lasts(aw):
    _, short = _held_error_reversal(aw, 1000)
    _, long_ = _held_error_reversal(aw, 100_000)
    assert long_ == pytest.approx(short, rel=1e-9, abs=1e-12)
    _, none_long = _held_error_reversal(AntiWindup.NONE, 100_000)
    assert none_long == pytest.approx(2000.0, rel=1e-9)  # grows without bound


def test_anti_windup_recovers_from_a_stuck_body_with_far_less_overshoot_than_none():
    """The body sits at the lower stop (z = -1.5 mm) for 300 ms with the set-point at 0, so the
    error is large and does not go away, and the current limit is +-1 A. Then the body is
    released."""
    z0, frozen = -1.5e-3, 300
    results = {}
    for aw in AntiWindup:
        config = PidConfig(**Z_GAINS, output_min=-1.0, output_max=1.0, antiwindup=aw)
        ys, us, integrals = simulate_z(config, np.zeros(1300), x0=(z0, 0.0), frozen_steps=frozen)
        after = ys[frozen:]
        results[aw] = dict(peak=after.max(), overshoot_steps=int(np.sum(after > 0.02 * abs(z0))),
                           integral=np.abs(integrals).max(), final=abs(after[-100:]).max())
    none = results[AntiWindup.NONE]
    assert none["integral"] > 40.0  # ~ ki |z0| t = 45 A: wound up far beyond the 1 A limit
    assert none["peak"] > abs(z0)  # overshoots by more than the whole step
    for aw in (AntiWindup.CLAMP, AntiWindup.BACK_CALCULATION):
        r = results[aw]
        assert r["integral"] < 2.0, aw
        assert r["peak"] < 0.25 * abs(z0), aw
        assert r["peak"] < 0.1 * none["peak"], aw
        assert r["overshoot_steps"] < 0.3 * none["overshoot_steps"], aw
        assert r["final"] < 1e-9, aw  # settled on the set-point


def test_clamp_keeps_integrating_when_the_error_leads_out_of_saturation():
    pid = Pid(cfg(kp=10.0, ki=100.0, output_max=1.0, setpoint_weight_p=1.0))
    pid.update(1.0, 0.0, DT)  # P = 10: saturated high; e > 0 pushes further: frozen
    assert pid.saturated and pid.integral == 0.0
    pid.update(-0.5, -0.7, DT)  # P = 2, still saturated high, but e = 0.2 > 0: still frozen
    assert pid.saturated and pid.integral == 0.0
    pid.update(0.5, 0.7, DT)  # P = -2: not saturated, integrates e = -0.2
    assert pid.integral == pytest.approx(-0.02)
    pid2 = Pid(cfg(kp=10.0, ki=100.0, output_max=1.0, setpoint_weight_p=0.0, kd=0.0))
    pid2.update(0.0, -1.0, DT)  # P = +10: saturated high
    pid2.update(-1.0, -0.5, DT)  # P = +5, saturated high, e = -0.5 leads out: integrates
    assert pid2.saturated and pid2.integral == pytest.approx(-0.05)


def test_back_calculation_default_tracking_time_follows_the_sqrt_ti_td_rule():
    c = PidConfig(**Z_GAINS, antiwindup="back_calculation")
    ti, td = c.kp / c.ki, c.kd / c.kp
    assert c.effective_tracking_time_s == pytest.approx(math.sqrt(ti * td), rel=1e-12)
    assert c.with_gains(kd=0.0).effective_tracking_time_s == pytest.approx(ti, rel=1e-12)
    assert c.with_gains(ki=0.0).effective_tracking_time_s == math.inf
    assert c.with_gains(tracking_time_s=0.01).effective_tracking_time_s == 0.01


def test_back_calculation_moves_the_integral_by_dt_over_tt_of_the_excess():
    tt = 0.05
    pid = Pid(cfg(kp=10.0, ki=2.0, setpoint_weight_p=1.0, output_min=-1.0, output_max=1.0,
                  antiwindup=AntiWindup.BACK_CALCULATION, tracking_time_s=tt))
    pid.update(1.0, 0.0, DT)  # u_unsat = 10, u = 1
    assert pid.integral == pytest.approx(DT * (2.0 * 1.0 + (1.0 - 10.0) / tt), rel=1e-12)


def test_back_calculation_with_a_tracking_time_shorter_than_dt_is_deadbeat_not_unstable():
    pid = Pid(cfg(ki=100.0, output_min=-1.0, output_max=1.0,
                  antiwindup=AntiWindup.BACK_CALCULATION, tracking_time_s=1e-5))
    pid.reset(integral=50.0)
    integrals = []
    for _ in range(50):
        pid.update(0.0, 0.0, DT)
        integrals.append(pid.integral)
    # With e = 0 the tracking gain is capped at 1: one step brings the integral to the limit.
    assert integrals == [1.0] * 50


# --- retune and reset ---------------------------------------------------------------------------

def _drive(pid, n, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        pid.update(1e-4, float(1e-4 * math.sin(0.05 * k) + 1e-6 * rng.normal()), DT)


def test_retune_of_ki_leaves_the_next_output_unchanged_to_1e_12():
    config = PidConfig(**Z_GAINS, setpoint_weight_p=0.5, setpoint_weight_d=0.5,
                       output_min=-2.0, output_max=2.0)
    a, b = Pid(config), Pid(config)
    _drive(a, 137)
    _drive(b, 137)
    integral = b.integral
    b.retune(config.with_gains(ki=3.0 * config.ki))
    assert b.integral == integral
    ua = a.update(1e-4, 3e-5, DT)
    ub = b.update(1e-4, 3e-5, DT)
    assert ub == pytest.approx(ua, abs=1e-12)
    assert a.integral != b.integral  # the new ki acts from this sample's increment on


def test_retune_of_kp_and_kd_acts_immediately():
    config = PidConfig(**Z_GAINS)
    a, b = Pid(config), Pid(config)
    _drive(a, 50)
    _drive(b, 50)
    b.retune(config.with_gains(kp=2.0 * config.kp, kd=0.5 * config.kd))
    a.update(1e-4, 3e-5, DT)
    b.update(1e-4, 3e-5, DT)
    (pa, ia, da), (pb, ib, db) = a.terms, b.terms
    assert pb == pytest.approx(2.0 * pa, rel=1e-12)
    assert db == pytest.approx(0.5 * da, rel=1e-12)
    assert ib == ia


def test_retune_of_the_derivative_set_point_weight_gives_no_kick():
    config = cfg(kd=1.0, tau_s=1e-3, setpoint_weight_d=0.0)
    a, b = Pid(config), Pid(config)
    for pid in (a, b):
        pid.update(2.0, 0.0, DT)
        pid.update(2.0, 0.0, DT)
    b.retune(config.with_gains(setpoint_weight_d=1.0))
    assert b.update(2.0, 0.0, DT) == a.update(2.0, 0.0, DT) == 0.0


def test_retune_of_output_limits_takes_effect_on_the_next_update():
    config = cfg(kp=1.0, setpoint_weight_p=1.0, output_min=-10.0, output_max=10.0)
    pid = Pid(config)
    assert pid.update(5.0, 0.0, DT) == 5.0 and not pid.saturated
    pid.retune(config.with_gains(output_min=-2.0, output_max=3.0))
    assert pid.update(5.0, 0.0, DT) == 3.0 and pid.saturated
    assert pid.update(-5.0, 0.0, DT) == -2.0 and pid.saturated
    pid.retune(config.with_gains(output_min=-math.inf, output_max=math.inf))
    assert pid.update(50.0, 0.0, DT) == 50.0 and not pid.saturated
    assert pid.config.output_max == math.inf


def test_retune_keeps_the_state_and_swaps_the_config():
    config = PidConfig(**Z_GAINS)
    pid = Pid(config)
    _drive(pid, 20)
    before = observable(pid)
    new = config.with_gains(antiwindup=AntiWindup.NONE)
    pid.retune(new)
    assert pid.config is new
    assert observable(pid)[:4] == before[:4]
    with pytest.raises(TypeError):
        pid.retune(dataclasses.asdict(new))


def test_reset_sets_the_integral_term_and_clears_the_rest():
    pid = Pid(cfg(kp=1.0, ki=10.0, kd=1.0, tau_s=1e-3))
    _drive(pid, 20)
    pid.reset(integral=0.7)
    assert (pid.integral, pid.last_output, pid.saturated, pid.terms) == (0.7, 0.0, False,
                                                                         (0.0, 0.0, 0.0))
    assert pid.update(0.0, 0.0, DT) == 0.7  # no derivative memory left
    with pytest.raises(ValueError, match="integral"):
        pid.reset(integral=math.nan)


def test_config_is_a_read_only_property_and_the_config_is_frozen():
    pid = Pid(PidConfig(**Z_GAINS))
    with pytest.raises(AttributeError):
        pid.config = PidConfig(**Z_GAINS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        pid.config.kp = 1.0


# --- guards -------------------------------------------------------------------------------------

def test_dt_zero_returns_the_previous_output_and_changes_no_state():
    config = PidConfig(**Z_GAINS, setpoint_weight_p=1.0, setpoint_weight_d=1.0)
    a, b = Pid(config), Pid(config)
    assert a.update(1.0, 0.0, 0.0) == 0.0  # nothing computed yet
    _drive(a, 30)
    _drive(b, 30)
    before = observable(a)
    assert a.update(5.0, -3.0, 0.0, 2.0) == before[1]
    assert observable(a) == before
    assert a.update(1e-4, 2e-5, DT) == b.update(1e-4, 2e-5, DT)  # memory untouched too


@pytest.mark.parametrize("dt", [-1e-3, -1e-300, math.nan, math.inf, -math.inf])
def test_negative_or_non_finite_dt_raises_naming_dt_s_and_changes_nothing(dt):
    config = PidConfig(**Z_GAINS)
    a, b = Pid(config), Pid(config)
    _drive(a, 30)
    _drive(b, 30)
    before = observable(a)
    with pytest.raises(ValueError, match="dt_s"):
        a.update(1e-4, 0.0, dt)
    assert observable(a) == before
    assert a.update(1e-4, 2e-5, DT) == b.update(1e-4, 2e-5, DT)


@pytest.mark.parametrize("arg", ["setpoint", "measurement", "feedforward"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_setpoint_measurement_or_feedforward_raises_naming_the_argument(arg, bad):
    config = PidConfig(**Z_GAINS)
    a, b = Pid(config), Pid(config)
    _drive(a, 30)
    _drive(b, 30)
    before = observable(a)
    kwargs = dict(setpoint=1e-4, measurement=0.0, dt_s=DT, feedforward=0.0)
    kwargs[arg] = bad
    with pytest.raises(ValueError, match=arg):
        a.update(**kwargs)
    with pytest.raises(ValueError, match=arg):  # even with dt = 0
        a.update(**{**kwargs, "dt_s": 0.0})
    assert observable(a) == before
    assert a.update(1e-4, 2e-5, DT) == b.update(1e-4, 2e-5, DT)


# --- PidConfig validation ------------------------------------------------------------------------

def test_config_validation_message_names_field_value_and_allowed_range():
    with pytest.raises(ValueError) as err:
        cfg(ki=-1.0)
    assert str(err.value) == "ki = -1.0 is invalid: allowed [0, inf)"


@pytest.mark.parametrize("field, value", [
    ("kp", -1.0), ("kp", math.nan), ("kp", math.inf), ("ki", -1e-9), ("ki", math.inf),
    ("kd", -2.0), ("kd", math.nan), ("tau_s", -1e-3), ("tau_s", math.inf),
    ("setpoint_weight_p", -0.1), ("setpoint_weight_p", 1.5), ("setpoint_weight_p", math.nan),
    ("setpoint_weight_d", 2.0), ("setpoint_weight_d", -1e-12),
    ("output_min", math.nan), ("output_min", math.inf), ("output_max", math.nan),
    ("output_max", -math.inf), ("output_max", -5.0),
    ("tracking_time_s", 0.0), ("tracking_time_s", -1.0), ("tracking_time_s", math.inf),
    ("tracking_time_s", math.nan),
    ("antiwindup", "integrator_clamping"), ("antiwindup", 3),
    ("kp", "1.0"), ("ki", None), ("kd", True),
])
def test_config_validation_names_each_bad_field(field, value):
    kw = dict(output_min=-1.0) if field == "output_max" else {}
    kw[field] = value
    with pytest.raises(ValueError) as err:
        cfg(**kw)
    msg = str(err.value)
    assert msg.startswith(f"{field} = {value!r} is invalid"), msg
    assert "allowed" in msg


def test_output_min_must_be_below_output_max():
    with pytest.raises(ValueError, match=r"output_max = 1.0 is invalid: allowed \(output_min"):
        cfg(output_min=1.0, output_max=1.0)


def test_config_accepts_enum_strings_and_infinite_limits_and_stores_floats():
    c = cfg(kp=1, ki=2, kd=0, tau_s=0, antiwindup="clamp")
    assert c.antiwindup is AntiWindup.CLAMP
    assert isinstance(c.kp, float) and isinstance(c.ki, float)
    assert cfg(antiwindup="back_calculation").antiwindup is AntiWindup.BACK_CALCULATION
    assert cfg(antiwindup="none").antiwindup is AntiWindup.NONE
    d = cfg()
    assert (d.output_min, d.output_max) == (-math.inf, math.inf)
    assert (d.setpoint_weight_p, d.setpoint_weight_d) == (0.0, 0.0)
    assert d.antiwindup is AntiWindup.CLAMP and d.tracking_time_s is None


def test_with_gains_replaces_fields_and_validates_again():
    c = PidConfig(**Z_GAINS)
    c2 = c.with_gains(kp=1.0, tau_s=2e-3)
    assert (c2.kp, c2.tau_s, c2.ki, c2.kd) == (1.0, 2e-3, c.ki, c.kd)
    assert c.kp == Z_GAINS["kp"]  # the original is untouched
    with pytest.raises(ValueError, match=r"kd = -1.0 is invalid"):
        c.with_gains(kd=-1.0)


# --- closed loop with the maglev z axis ----------------------------------------------------------

def _step_metrics(ys, r, start):
    y = ys[start:]
    outside = np.nonzero(np.abs(y - r) > 0.02 * abs(r))[0]
    settle_s = (outside[-1] + 1) * DT if outside.size else 0.0
    overshoot = (y.max() - r) / r
    return settle_s, overshoot


def test_closed_loop_z_axis_settles_a_100_um_step_to_2_percent_in_100_ms_overshoot_below_5_pct():
    r, start = 100e-6, 10
    setpoints = np.where(np.arange(1000) >= start, r, 0.0)
    ys, us, _ = simulate_z(PidConfig(**Z_GAINS), setpoints)  # I-PD: beta = gamma = 0
    settle_s, overshoot = _step_metrics(ys, r, start)
    assert 0.07 < settle_s < 0.130, settle_s  # 93 ms with this discretisation
    assert overshoot < 0.05, overshoot
    assert abs(ys[-1] - r) < 1e-9 * r  # integral action: no steady-state error
    assert us[-1] == pytest.approx(Z_A0 / Z_B0 * r, rel=1e-9)  # the static force balance


def test_closed_loop_z_axis_is_asymptotically_stable():
    """The loop of the previous test as one linear map; its spectral radius is below 1.

    State before sample k: [z_k, z'_k, u_{k-1}, I_k, v_{k-1}, z_{k-1}], with v the filtered
    rate of the derivative, for r = 0. The map is checked against the Pid object first, so
    the eigenvalues belong to the implementation and not only to this model.
    """
    kp, ki, kd, tau = (Z_GAINS[k] for k in ("kp", "ki", "kd", "tau_s"))
    ad, bd = z_plant_discrete()
    f = np.zeros((6, 6))
    # v_k = (tau v_{k-1} - z_k + z_{k-1}) / (tau + dt)
    v_row = np.array([-1.0, 0.0, 0.0, 0.0, tau, 1.0]) / (tau + DT)
    u_row = np.array([-kp, 0.0, 0.0, 1.0, 0.0, 0.0]) + kd * v_row
    f[0:2, 0:2] = ad
    f[0:2, 2] = bd
    f[2] = u_row
    f[3] = [-ki * DT, 0.0, 0.0, 1.0, 0.0, 0.0]
    f[4] = v_row
    f[5, 0] = 1.0
    # Cross-check against the Pid: released from 20 um with the set-point at 0.
    n = 400
    ys, _, _ = simulate_z(PidConfig(**Z_GAINS), np.zeros(n), x0=(20e-6, 0.0))
    s = np.array([20e-6, 0.0, 0.0, 0.0, 0.0, 20e-6])  # the memory starts from the first sample
    model = []
    for _ in range(n):
        model.append(s[0])
        s = f @ s
    np.testing.assert_allclose(ys, model, rtol=0.0, atol=1e-18)
    radius = max(abs(np.linalg.eigvals(f)))
    assert radius < 0.97, radius  # slowest mode decays with a time constant of at most ~33 ms
