"""The plant node refuses start-up parameters it cannot run with, survives delivered currents
its model refuses (the body goes back on its stops; the node keeps running), and in lockstep
publishes what stepping on each answer would."""

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from maglev_ros import cdr, diagnostics
from maglev_description.machine import DEFAULT
from maglev_sim.plant_node import PlantNode
from maglev_sim.plant_parameters import make_plant


@pytest.mark.parametrize("name, value", [("current_reject_a", math.inf),
                                         ("current_reject_a", -1.0),
                                         ("current_reject_a", math.nan), ("rate_hz", 0.0),
                                         ("answer_timeout_s", -0.1), ("lockstep_stall_s", 0.0)])
def test_a_start_up_parameter_out_of_range_is_refused_naming_it(context, name, value):
    with pytest.raises(ValueError, match=f"{name} = .* is invalid: allowed"):
        PlantNode(context=context, parameter_overrides=[Parameter(name, value=value)])


def test_currents_the_model_refuses_put_the_body_back_instead_of_crashing(context):
    node = PlantNode(context=context, parameter_overrides=[
        Parameter("mode", value="lockstep"), Parameter("current_reject_a", value=1e300)])
    try:
        node.plant.reset([1e-4, -1e-4, 0.0, 1e-3, 0.0, 0.0])  # in the air, off its stops
        node.lockstep.waiting = True  # as if a sample were waiting for its answer
        node.on_currents(cdr.ArrayMessage("coil", 14).encode([1e299] * 14))
        stops = DEFAULT.stops  # resting on the z stop: its travel plus the weight's sink
        rest_z = -(stops.translation_m + DEFAULT.weight_n / stops.stiffness_n_per_m)
        np.testing.assert_allclose(node.plant.pose(), [0, 0, rest_z, 0, 0, 0], atol=1e-12)
        node.lockstep.waiting = True
        assert node.on_currents(cdr.ArrayMessage("coil", 14).encode([0.0] * 14))
        assert node.divergences == 1 and node.steps == 2
    finally:
        node.destroy_node()


def test_lockstep_look_ahead_publishes_what_stepping_on_each_answer_would(context):
    """The lockstep plant takes its next step while the loop computes the answer (the step
    uses the previous answer's currents): the samples, truth poses and clock it publishes are
    those of stepping when each answer arrives, noise draws in the same order."""
    seed, n = 3, 40
    node = PlantNode(context=context, parameter_overrides=[
        Parameter("mode", value="lockstep"), Parameter("noise.seed", value=seed)])
    sent = {"hall": [], "truth": [], "clock": []}
    try:
        for name in sent:
            pub = getattr(node, f"{name}_pub")
            pub.publish = sent[name].append
        node.lockstep.started = True
        node._lockstep_publish()  # as on_lockstep_watch starts the loop
        answers = [[0.2 * math.sin(0.3 * k + c) for c in range(14)] for k in range(n)]
        for a in answers:
            assert node.on_currents(cdr.ArrayMessage("coil", 14).encode(a))
        values = {s.key: s.value for s in _diagnostics(node)}
    finally:
        node.destroy_node()

    ref = make_plant("nonlinear", "coaxial", "voltage", True, seed)
    hall, truth = cdr.ArrayMessage("hall", len(DEFAULT.sensors)), cdr.PoseEncoder()
    held = [0.0] * 14
    for k in range(n + 1):
        ns = k * 1_000_000
        assert sent["clock"][k] == cdr.encode_clock(ns), k
        assert sent["hall"][k] == hall.encode(ref.hall_voltages().tolist()), k
        assert sent["truth"][k] == truth.encode(ref.pose(), *divmod(ns, 10**9)), k
        if k < n:
            ref.step(held, 1e-3)  # the answer to sample k is applied one step later
            held = answers[k]
    assert len(sent["hall"]) == n + 1
    # the diagnostics describe the last published sample, not the prepared one
    assert values["steps"] == str(n) and values["sim_time_s"] == f"{n * 1e-3:.3f}"


def _diagnostics(node):
    out = []
    node.report.publisher.publish = out.append
    node.publish_diagnostics()
    return out[0].status[0].values


def test_lockstep_time_never_goes_on_without_an_answer_a_stall_is_reported(context):
    """No wall-clock timeout changes what a lockstep run computes: an unanswered sample is
    published again once (the same bytes), then the stall is reported at ERROR and the plant
    keeps waiting, before the first answer and after it alike."""
    node = PlantNode(context=context, parameter_overrides=[Parameter("mode", value="lockstep")])
    hall = []
    try:
        node.hall_pub.publish = hall.append
        statuses = []
        node.report.publisher.publish = statuses.append
        node.lockstep.started = True
        node._lockstep_publish()

        def stall():  # lockstep_stall_s of wall time without an answer
            node.lockstep.last_publish_s -= 2 * node.stall_s
            node.on_lockstep_watch()
        for _ in range(3):
            stall()
        assert (node.republished, node.stalls, node._shown.ns) == (1, 1, 0)
        assert hall == [hall[0]] * 2  # the first sample, once again, and no step
        assert statuses[-1].status[0].level == bytes([diagnostics.ERROR])
        assert "stalled: no answer to the sample at 0.000 s" in statuses[-1].status[0].message
        assert node.on_currents(cdr.ArrayMessage("coil", 14).encode([0.0] * 14))
        assert node._shown.ns == 1_000_000  # the answer steps it
        for _ in range(3):
            stall()
        assert (node.republished, node.stalls, node._shown.ns) == (2, 2, 1_000_000)
    finally:
        node.destroy_node()


def test_realtime_ticks_publish_what_stepping_after_each_sample_would(context):
    """In real time each tick publishes the sample (and truth) of the present state, then the
    period after it is integrated with the currents held then: the answer to sample k acts from
    the step after sample k + 1 (one sample of delay), noise draws in the same order as a plant
    stepped by hand."""
    seed, n = 5, 40
    node = PlantNode(context=context, parameter_overrides=[Parameter("noise.seed", value=seed)])
    sent = {"hall": [], "truth": []}
    try:
        assert node.mode == "realtime"
        for name in sent:
            getattr(node, f"{name}_pub").publish = sent[name].append
        answers = [[0.2 * math.sin(0.3 * k + c) for c in range(14)] for k in range(n)]
        for a in answers:
            node.on_tick()  # publishes sample k
            assert node.on_currents(cdr.ArrayMessage("coil", 14).encode(a))  # its answer
        node.on_tick()
    finally:
        node.destroy_node()

    ref = make_plant("nonlinear", "coaxial", "voltage", True, seed)
    hall, truth = cdr.ArrayMessage("hall", len(DEFAULT.sensors)), cdr.PoseEncoder()
    held = [0.0] * 14
    assert len(sent["hall"]) == len(sent["truth"]) == n + 1
    for k in range(n + 1):
        assert sent["hall"][k] == hall.encode(ref.hall_voltages().tolist()), k
        ns = cdr.read_raw_stamp(sent["truth"][k])  # the wall clock's: taken from the message
        assert sent["truth"][k] == truth.encode(ref.pose(), *divmod(ns, 10**9)), k
        ref.step(held, 1e-3)  # the period after sample k, with the currents held at it
        if k < n:
            held = answers[k]  # taken at the next tick: acts from the step after it


def test_the_disturbance_is_set_at_run_time_and_a_bad_one_changes_nothing(context):
    """disturbance.force and .torque reach the plant through the node's parameters (as rclpy
    hands a double array over); three finite numbers or nothing changes."""
    node = PlantNode(context=context, parameter_overrides=[
        Parameter("disturbance.torque", value=[0.0, 1e-4, 0.0])])
    try:
        assert node.plant.disturbance.tolist() == [0.0, 0.0, 0.0, 0.0, 1e-4, 0.0]
        (res,) = node.set_parameters([Parameter("disturbance.force", value=[0.0, 0.0, -0.098])])
        assert res.successful, res.reason
        assert node.plant.disturbance.tolist() == [0.0, 0.0, -0.098, 0.0, 1e-4, 0.0]
        (res,) = node.set_parameters([Parameter("disturbance.force", value=[0.0, math.nan, 0.0])])
        assert not res.successful and "disturbance.force" in res.reason
        (res,) = node.set_parameters([Parameter("disturbance.force", value=[1.0, 2.0])])
        assert not res.successful and "shape" in res.reason
        assert node.plant.disturbance.tolist() == [0.0, 0.0, -0.098, 0.0, 1e-4, 0.0]
    finally:
        node.destroy_node()


def test_a_plant_sharing_its_thread_defers_to_the_answer_instead_of_waiting(context):
    """share_thread (one process): a tick that finds the last sample unanswered returns at
    once and counts one late tick; the answer's arrival publishes the next sample; without an
    answer the first tick after the answer timeout does."""
    node = PlantNode(context=context)
    try:
        node.share_thread()
        assert node.polled == []  # the executor serves the delivered currents
        node.on_tick()
        assert node.steps == 1 and not node.answered
        node.on_tick()
        node.on_tick()
        assert node.steps == 1 and node.deferred and node.late_ticks == 1
        assert node.on_currents(cdr.ArrayMessage("coil", 14).encode([0.0] * 14))
        assert node.steps == 2 and not node.deferred and not node.answered
        node.last_sample_wall -= node.answer_timeout_s  # the answer timeout has passed
        node.on_tick()
        assert node.steps == 3 and node.late_ticks == 1
    finally:
        node.destroy_node()
