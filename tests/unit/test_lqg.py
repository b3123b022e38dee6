"""maglev_control.lqg through the controller: the switch between the laws and a retune are
bumpless, a switch mid-sequence is refused with the reason, a set-point step becomes a move of
the planned duration, a load moves the filter to its load noise and the innovations' monitor
counts, and the feedforward of a move drives the axis model along it (checked by integrating
the continuous model independently)."""

import math

import numpy as np
import pytest
import scipy.integrate

from maglev_control import lqg, lqg_design, shaping
from maglev_control.controller import ControllerConfig, ControllerStateError, Mode
from maglev_experiments.closed_loop import ClosedLoop
from maglev_sim.plant import PlantConfig


def _holding(law="ipd", noise=True):
    loop = ClosedLoop(controller_config=ControllerConfig(law=law),
                      plant_config=PlantConfig(noise=noise))
    loop.levitate(settle_s=0.3)
    return loop


def _mid_step(law):
    """Holding, 30 ms into a step of x: the law's commands are busy (noise off)."""
    loop = _holding(law, noise=False)
    loop.controller.set_setpoint({"x": 1e-4})
    loop.run(0.03)
    return loop


@pytest.mark.parametrize("to", ["lqg", "ipd"])
def test_switching_the_law_mid_step_is_bumpless(to):
    """The first command of the new law continues the old one's (the change from one cycle to
    the next no larger than the old law's own), and the step completes under the new law."""
    loop = _mid_step("ipd" if to == "lqg" else "lqg")
    e = loop.record.efforts_a
    own = np.max(np.abs(np.asarray(e[-1]) - np.asarray(e[-2])))
    before = np.asarray(e[-1]).copy()
    loop.controller.set_law(to)
    loop.run(0.001)
    assert loop.controller.law == to
    assert np.max(np.abs(loop.record.efforts_a[-1] - before)) <= 2 * own + 1e-6
    loop.run(0.3)
    assert loop.record.truth[-1][0] == pytest.approx(1e-4, abs=2e-6)


def test_an_unmatched_switch_would_jump():
    """What the matching prevents: mid-step, the model-based law's command from its prior
    differs from the I-PD's last efforts by far more than a cycle's change; matched, not."""
    loop = _mid_step("ipd")
    mb = loop.controller.model_based
    last = loop.controller.state.efforts.copy()
    gap = np.abs(mb.command_from_prior() - last)
    mb.match(last)
    assert np.max(gap) > 0.05
    assert np.max(np.abs(mb.command_from_prior() - last)) < 1e-12


def test_a_switch_during_a_sequence_is_refused_with_the_reason_and_changes_nothing():
    loop = ClosedLoop(controller_config=ControllerConfig(law="ipd"))
    loop.cycle()
    loop.controller.levitate()
    loop.run(0.05)
    with pytest.raises(ControllerStateError, match="refused while levitating"):
        loop.controller.set_law("lqg")
    assert loop.controller.law == "ipd"
    with pytest.raises(ValueError, match="allowed ipd, lqg"):
        loop.controller.set_law("pid")


def test_a_retune_while_holding_is_bumpless():
    loop = _holding("lqg", noise=False)
    loop.run(0.1)
    c = loop.controller
    before = c.model_based.command_from_prior()
    cfg = lqg_design.with_parameters(c.config.lqg, {"lqg.x.hold_noise": 3e-5,
                                                    "lqg.z.hold_drift": 2e-4})
    c.set_lqg(cfg)
    assert c.model_based.command_from_prior() == pytest.approx(before, abs=1e-12)
    assert c.config.lqg == cfg
    loop.run(0.3)
    assert np.max(np.abs(loop.record.truth[-1])) < 2e-6


@pytest.mark.parametrize("step", [1e-3, 15e-3])
def test_a_step_becomes_a_move_of_the_planned_duration(step):
    """A yaw step becomes the quintic h (10 s^3 - 15 s^4 + 6 s^5), s = t / T, from the second
    sample on, with T the shortest duration whose peak model-inverse effort (the quintic's peak
    acceleration 10 / sqrt(3) h / T^2 over b0, plus holding the end against a0) is half the
    effort headroom, and at least the 20 ms minimum: the minimum binds for 1 mrad, the
    current for 15 mrad (closed forms here, not shaping's)."""
    loop = _holding("lqg", noise=False)
    c = loop.controller
    n0 = len(loop.record.t)
    c.set_setpoint({"yaw": step})
    dur = c.state.lqg_st[5, lqg.MOVE_DUR]
    m = c.config.lqg.model.axis_models()["yaw"]
    up, down = shaping.effort_headroom(2.0, c.config.trim_current_a)
    spare = 0.5 * min(up[5], down[5]) - abs(m.a0 * step) / m.b0
    by_current = math.sqrt(10.0 / math.sqrt(3.0) * step / (m.b0 * spare))
    assert dur == pytest.approx(max(0.02, by_current), rel=1e-12)
    assert (by_current < 0.02) == (step == 1e-3)
    loop.run(dur + 0.01)
    ref = np.array(loop.record.reference[n0:])[:, 5]
    s = np.clip((np.arange(len(ref)) - 1) * c.config.period_s / dur, 0.0, 1.0)
    np.testing.assert_allclose(ref, step * (10 * s**3 - 15 * s**4 + 6 * s**5), rtol=0,
                               atol=1e-12 * step)

def test_the_feedforward_of_a_move_drives_the_continuous_model_along_it():
    """The model-inverse commands of a move (the law's efforts with the feedback at zero
    error), applied with the loop's one period of delay to the continuous axis model
    integrated by solve_ivp, keep it on the reference within 0.2 % of the step."""
    loop = _holding("lqg", noise=False)
    c = loop.controller
    cs = c.state
    k = 0
    size = 1e-4
    c.set_setpoint({"x": size})
    mdl = c.config.lqg.model.axis_models()["x"]
    dt = c.config.period_s
    ffs, refs = [], []
    for _ in range(40):
        # the law's command at zero error: the efforts with the estimate on the reference
        lqg.advance_moves(cs, dt)
        args = (cs.lqg_st[k], 0.0, 0.0, cs.reference[k], False, 0.0, 1.0)
        q, v, a = lqg._reference_at(*args, 0.0)
        cs.kf_post[k] = (q, v, lqg._period_effort(*args, mdl.a1, mdl.a0, mdl.b0, 0.0, dt), 0.0)
        lqg.control(cs, False, 0.0, 1.0, dt)
        ffs.append(cs.efforts[k] - cs.ff[k])
        refs.append(q)
    # sample j's command acts over [t_{j+1}, t_{j+2}]
    x = np.zeros(2)
    err = []
    for j in range(len(ffs) - 1):
        u = ffs[j - 1] if j >= 1 else 0.0
        sol = scipy.integrate.solve_ivp(lambda t, s: [s[1], mdl.b0 * u - mdl.a1 * s[1]
                                                      - mdl.a0 * s[0]], (0, dt), x,
                                        rtol=1e-11, atol=1e-15)
        x = sol.y[:, -1]
        err.append(x[0] - refs[j + 1])
    assert max(abs(e) for e in err) < 2e-3 * size


def test_a_load_runs_the_load_filter_and_is_counted_while_the_innovations_are_high():
    loop = _holding("lqg")
    loop.run(0.2)
    mb = loop.controller.model_based
    assert list(mb.filters_in_use) == [lqg_design.HOLD] * 6
    loop.plant.set_disturbance((0.0, 0.0, -0.0981))
    loop.run(0.005)
    assert mb.filters_in_use[2] == lqg_design.LOAD
    assert mb.innovation_high_s[2] > 0.0
    loop.run(0.3)
    assert mb.filters_in_use[2] == lqg_design.HOLD  # the load is known: the model holds again
    assert abs(loop.record.truth[-1][2]) < 1e-6


def test_the_estimate_follows_the_truth_and_rests_with_the_pose_on_the_stops():
    loop = ClosedLoop(controller_config=ControllerConfig(law="lqg"))
    loop.run(0.01)
    c = loop.controller
    assert c.mode is Mode.IDLE
    np.testing.assert_array_equal(c.estimate, c.state.pose)  # idle: the measured pose
    c.levitate()
    loop.run(1.0)
    truth = np.array(loop.record.truth[-200:])
    est = np.array(loop.record.filtered[-200:])
    assert np.max(np.abs(est - truth)[:, :3]) < 0.6e-6
    assert np.max(np.abs(est - truth)[:, 3:]) < 15e-6
