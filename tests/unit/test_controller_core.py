"""The controller node's core alone (maglev_control.controller_core, no rclpy): its compiled and
its Python path command a flight alike, and the other messages it writes decode (rosbags'
typestore, a second decoder) to the controller's state, stamped with the sample's time; a
sensor that fails while the body flies lands it over that sensor's landing time; a lost coil
moves the efforts to the coils left; a lift-off is refused while a fault shows."""

import collections

import numpy as np
from rosbags.typesys import Stores, get_typestore

from maglev_control.controller import Controller, Mode
from maglev_control.controller_core import ControllerCore
from maglev_control.sensor_check import SensorCheck
from maglev_description import kinematics
from maglev_description.machine import DEFAULT
from maglev_ros import cdr

STORE = get_typestore(Stores.ROS2_JAZZY)
NAMES = DEFAULT.sensor_names
SIGMA = DEFAULT.hall.noise_sigma_v
HALL = cdr.ArrayMessage("hall", len(NAMES))
COMMAND = cdr.ArrayMessage("coil", 14)
LANDING_S = [0.11, 0.12, 0.13, 0.14, 0.15, 0.16]  # one per sensor, to tell them apart


class Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)

    warning = error = info


def make():
    c = Controller()
    chain = c.estimator.chain_model
    check = SensorCheck(NAMES, chain.consts.rail, chain.rail_margin_v, SIGMA)
    problems, reports = [], []
    core = ControllerCore(c, check, HALL.head, COMMAND.buffer(),
                          cdr.PoseEncoder().encode([0.0] * 6, 0, 0)[:-56],
                          cdr.ArrayMessage("axis", 6).buffer(), collections.defaultdict(int),
                          Log(), problems.append, lambda: reports.append(1),
                          fault_landing_s=LANDING_S, coil_landing_s=0.5)
    return core, problems, reports


def hover_samples(c, n, seed=0, z=0.0, rise=0):
    """Hall samples of a body at the nominal pose (``z`` [m] below it), with the chain's noise;
    ``rise``: the first samples rise from 100 um below it."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        pose = np.array([0.0, 0.0, z, 0.0, 0.0, 0.0])
        if k < rise:
            pose[2] -= 100e-6 * (1 - k / rise)
        v = c.estimator.voltages_from_pose(pose)
        out.append(v + SIGMA * rng.standard_normal(v.size))
    return out


def lift_off(core):
    """A few samples of the body 100 um below the nominal gap, then levitate."""
    for v in hover_samples(core.controller, 5, seed=5, z=-100e-6):
        core.command(v)
        core.after_command(0)
    core.levitate()


def flying(n=300):
    core, problems, reports = make()
    lift_off(core)
    for k, v in enumerate(hover_samples(core.controller, n, rise=200)):
        core.command(v)
        core.after_command(1_000_000 * (k + 1))
    assert core.controller.mode in (Mode.LEVITATING, Mode.HOLDING)
    return core, problems, reports


def test_the_compiled_and_the_python_path_command_a_flight_alike():
    fast, _, _ = make()
    slow, _, _ = make()
    for core in (fast, slow):
        lift_off(core)
    for k, v in enumerate(hover_samples(fast.controller, 400, rise=200)):
        t_ns = 5_000_000_000 + 1_000_000 * k
        stc = fast.sample_to_command
        assert stc.applies() and stc.read(HALL.encode(v.tolist()))
        a, b = fast.command_compiled(), slow.command(v)
        assert a == b
        out_a, out_b = fast.after_command(t_ns), slow.after_command(t_ns)
        assert out_a == out_b
    assert fast.compiled_cycles == 400 and slow.compiled_cycles == 0
    assert fast.controller.mode in (Mode.LEVITATING, Mode.HOLDING)
    assert fast.counts["cycles"] == 405
    np.testing.assert_array_equal(
        STORE.deserialize_cdr(a, "std_msgs/msg/Float64MultiArray").data,
        slow.controller.state.currents)
    pose, estimate, reference, efforts = out_b
    msg = STORE.deserialize_cdr(pose, "geometry_msgs/msg/PoseStamped")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 399_000_000)
    p, o = msg.pose.position, msg.pose.orientation
    cs = slow.controller.state
    assert (p.x, p.y, p.z) == tuple(cs.pose[:3])
    np.testing.assert_allclose((o.w, o.x, o.y, o.z), kinematics.quaternion_from_rpy(*cs.pose[3:]),
                               atol=1e-15)
    np.testing.assert_array_equal(
        STORE.deserialize_cdr(efforts, "std_msgs/msg/Float64MultiArray").data, cs.applied)


def test_a_sensor_that_fails_in_flight_lands_the_body_over_its_landing_time():
    core, problems, reports = flying()
    c = core.controller
    v = hover_samples(c, 1, seed=9)[0]
    v[3] = c.estimator.chain_model.consts.rail  # sensor 3 at its rail: dead
    core.command(v)
    assert c.mode is Mode.LANDING and c.failed_sensors[3]
    assert NAMES[3] in problems[-1] and "lands over 0.14 s" in problems[-1]
    assert core.counts["sensor_faults"] == 1 and reports


def test_a_lost_coil_moves_the_efforts_to_the_coils_left():
    core, problems, _ = flying()
    core.coils_failed(["G"], "G: open")
    # physics.md 6.4: without G the weight goes to H and J, 1.54 A each, within the 2 A limit
    assert "13 coils left" in problems[-1] and "1.54 A" in problems[-1]
    assert core.controller.mode is not Mode.LANDING
    assert core.controller.allocator.lost == ("G",)


def test_a_lift_off_is_refused_while_the_last_sample_shows_a_fault():
    core, _, _ = make()
    c = core.controller
    v = hover_samples(c, 1)[0]
    v[0] = -c.estimator.chain_model.consts.rail
    core.command(v)
    assert NAMES[0] in core.why_not_levitate(0.0)
    core.command(hover_samples(c, 1, seed=1)[0])  # the sensor recovered
    assert core.why_not_levitate(0.0) == ""
