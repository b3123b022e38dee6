"""The controller core: set-points, gains, sequences, refusals (offline, no ROS)."""

import math

import numpy as np
import pytest

from maglev_control.controller import (DEFAULT_GAINS, AxisGains, Controller, ControllerConfig,
                                       ControllerStateError, Mode)
from maglev_control.tuning import pole_placement_gains
from maglev_description import linear_model
from maglev_sim.plant import Plant, PlantConfig


@pytest.fixture
def ctrl():
    return Controller()


def rest_voltages():
    p = Plant(config=PlantConfig(noise=False))
    return p.hall_voltages()


def test_idle_controller_commands_zero_current(ctrl):
    out = ctrl.update(rest_voltages())
    assert out.mode == Mode.IDLE and np.all(out.currents_a == 0)
    assert out.estimate.ok and out.estimate.pose[2] < -1.5e-3


@pytest.mark.parametrize("axis,value", [("z", 0.01), ("x", -1.1e-3), ("yaw", 0.02),
                                        ("roll", math.nan), ("y", math.inf)])
def test_out_of_range_setpoint_is_refused_with_value_and_range_and_changes_nothing(
        ctrl, axis, value):
    ctrl.set_setpoint({"z": 1e-4})
    with pytest.raises(ValueError) as err:
        ctrl.set_setpoint({"x": 5e-4, axis: value})
    assert f"setpoint.{axis}" in str(err.value) and "allowed" in str(err.value)
    np.testing.assert_array_equal(ctrl.setpoint, [0, 0, 1e-4, 0, 0, 0])


def test_setpoint_refuses_unknown_axis(ctrl):
    with pytest.raises(ValueError, match="axis"):
        ctrl.set_setpoint({"w": 0.0})


def test_several_setpoints_step_together(ctrl):
    ctrl.set_setpoint({"x": 1e-4, "yaw": 1e-3})
    np.testing.assert_array_equal(ctrl.setpoint, [1e-4, 0, 0, 0, 0, 1e-3])


@pytest.mark.parametrize("field,value", [("kp", -1.0), ("ki", math.nan), ("kd", 1e9),
                                         ("tau", 2.0)])
def test_invalid_gains_are_refused_naming_the_range(field, value):
    kw = dict(kp=1.0, ki=1.0, kd=1.0, tau=1e-3)
    kw[field] = value
    with pytest.raises(ValueError, match=f"{field} = .* allowed"):
        AxisGains(**kw)


def test_retune_is_bumpless_and_recorded():
    """Two controllers on the same samples, one of them retuned (z's ki doubled) 100 cycles
    into a lift-off, with a large integral term by then: the cycle after the retune commands
    what the other does (the integral is stored as the term, so a new ki does not rescale
    it), and the new gain acts from there on."""
    v = rest_voltages()
    ctrl, twin = Controller(), Controller()
    for c in (ctrl, twin):
        c.update(v)
        c.levitate()
    for _ in range(100):
        ctrl.update(v), twin.update(v)
    g = DEFAULT_GAINS[2]
    ctrl.set_gains("z", AxisGains(g.kp, 2 * g.ki, g.kd, g.tau))
    assert ctrl.gains("z").ki == 2 * g.ki
    assert ctrl.pids[2].config.ki == 2 * g.ki
    a, b = ctrl.update(v), twin.update(v)
    np.testing.assert_allclose(a.currents_a, b.currents_a, rtol=0, atol=1e-9)
    for _ in range(50):
        a, b = ctrl.update(v), twin.update(v)
    assert np.abs(a.currents_a - b.currents_a).max() > 0.05


def test_levitate_without_a_sample_is_refused_with_a_hint(ctrl):
    with pytest.raises(ControllerStateError, match="no valid pose"):
        ctrl.levitate()


def test_levitation_starts_bumplessly_from_rest(ctrl):
    v = rest_voltages()
    ctrl.update(v)
    ctrl.levitate()
    out = ctrl.update(v)
    assert out.mode == Mode.LEVITATING
    # the first output is the gravity feed-forward alone: the trim current on G, H, I, J
    np.testing.assert_allclose(out.currents_a[10:], 0.768, atol=1e-9)
    np.testing.assert_allclose(out.currents_a[:10], 0.0, atol=1e-9)


def test_invalid_samples_are_bridged_then_the_coils_released(ctrl):
    v = rest_voltages()
    ctrl.update(v)
    ctrl.levitate()
    held = ctrl.update(v).currents_a
    bad = np.full(6, np.nan)
    for _ in range(ctrl.config.max_invalid_samples):
        out = ctrl.update(bad)
        np.testing.assert_array_equal(out.currents_a, held)
    out = ctrl.update(bad)
    assert out.mode == Mode.RELEASING and "no valid pose" in out.fault
    for _ in range(200):
        out = ctrl.update(bad)
    assert out.mode == Mode.IDLE and np.all(out.currents_a == 0)


def test_bad_dt_is_refused(ctrl):
    with pytest.raises(ValueError, match="dt_s"):
        ctrl.update(rest_voltages(), 0.0)


def test_pole_placement_reproduces_the_design_gains():
    models = linear_model.preset("default")
    for (axis, m), g in zip(models.items(), DEFAULT_GAINS):
        got = pole_placement_gains(m.a1, m.a0, m.b0)
        for f in ("kp", "ki", "kd", "tau"):
            assert getattr(got, f) == pytest.approx(getattr(g, f), rel=2e-3), (axis, f)
        poles = np.sort_complex(np.linalg.eigvals(_closed_loop_matrix(m, got)))
        # a triple pole is split by rounding into a ring of radius ~ eps^(1/3): compare loosely
        np.testing.assert_allclose(poles, [-400, -80, -80, -80], rtol=1e-5, atol=0.01)


def _closed_loop_matrix(m, g):
    """State matrix of plant x'' + a1 x' + a0 x = b0 u under u = -kp x + ki z - kd (x - f)/tau,
    z' = -x, f' = (x - f)/tau (I-PD with a first-order derivative filter), states (x, x', z, f):
    built here from the block diagram, independent of tuning's polynomial."""
    kp, ki, kd, t = g.kp, g.ki, g.kd, g.tau
    u = np.array([-kp - kd / t, 0.0, ki, kd / t])  # u as a row over the states
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-m.a0, -m.a1, 0.0, 0.0],
                  [-1.0, 0.0, 0.0, 0.0],
                  [1.0 / t, 0.0, 0.0, -1.0 / t]])
    a[1] += m.b0 * u
    return a


def test_pole_placement_refuses_bad_poles():
    with pytest.raises(ValueError, match="poles_rad_s"):
        pole_placement_gains(1.0, 1.0, 1.0, (80, 80, -80, 400))


def test_controller_config_validates():
    with pytest.raises(ValueError, match="rate_hz"):
        ControllerConfig(rate_hz=0.0)
    with pytest.raises(ValueError, match="gains"):
        ControllerConfig(gains=DEFAULT_GAINS[:5])


def test_a_cycle_without_sample_holds_then_releases(ctrl):
    v = rest_voltages()
    ctrl.update(v)
    ctrl.levitate()
    held = ctrl.update(v).currents_a
    out = ctrl.update(None)
    np.testing.assert_array_equal(out.currents_a, held)
    assert not out.estimate.ok and out.estimate.reason == "no Hall sample"
    ctrl.abort("stale sensor stream")
    for _ in range(150):
        out = ctrl.update(None)
    assert out.mode == Mode.IDLE and out.fault == "stale sensor stream"
    assert np.all(out.currents_a == 0)


def test_a_fault_landing_during_a_landing_shortens_it_without_a_jump_or_a_release_in_the_air():
    """Half-way through a normal 0.5 s landing a fault asks for 0.15 s: the reference goes on
    from where it is (no jump), reaches the stops over at most the new duration, and the coils
    are released only then, not at once (the time the old ramp had already run)."""
    from maglev_control.controller import Mode
    from maglev_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop()
    loop.levitate(settle_s=0.3)
    c = loop.controller
    c.land()
    loop.run(0.25)  # half of the 0.5 s landing: SEQ_T is beyond the new 0.15 s
    before = c.state.reference.copy()
    c.land(0.15)
    assert c.mode is Mode.LANDING
    np.testing.assert_array_equal(c.state.reference, before)
    refs = []
    while c.mode is Mode.LANDING:
        loop.cycle()
        refs.append(c.state.reference[2])
    steps = np.abs(np.diff([before[2]] + refs))
    target = c.config.rest_height_m - c.config.land_press_m
    assert len(refs) == 150  # over the new duration, 0.15 s at 1 kHz, not at once
    assert refs[-1] == pytest.approx(target, abs=1e-12)  # on the stops
    assert c.mode is Mode.RELEASING  # released only now
    # what is left of the way, along a quintic: its peak speed is 1.875 times the mean
    assert steps.max() <= 1.875 * (before[2] - target) / 0.15 * 1e-3 * 1.001
