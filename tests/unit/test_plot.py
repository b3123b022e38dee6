"""The bag plot and its step metrics, on a synthetic bag written without ROS processes: a known
first-order response to a step and back, then a landing ramp that is not a step."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from maglev_tools import plot

from maglev_tools import bag
from maglev_ros import cdr, contract

TAU_S = 0.02  # first-order lag of the synthetic truth: rise 2.2 tau, 2 % settling 3.9 tau


def synthetic_bag(path, lockstep=True, batch=1):
    """2.6 s at 1 kHz: x steps +100 um at 1.0 s and back at 1.5 s; z ramps down from 2.0 s;
    ``batch``: the recorder takes that many samples at once (one receive time for them all)."""
    n = 2600
    t = np.arange(n) * 1e-3
    ref = np.zeros((n, 6))
    ref[(t >= 1.0) & (t < 1.5), 0] = 100e-6
    ramp = (t >= 2.0)
    ref[ramp, 2] = -1.5e-3 * np.minimum(1.0, (t[ramp] - 2.0) / 0.5)
    truth = np.zeros((n, 6))
    for k in range(1, n):
        truth[k] = truth[k - 1] + (ref[k - 1] - truth[k - 1]) * (1 - math.exp(-1e-3 / TAU_S))
    rng = np.random.default_rng(0)
    estimate = truth + rng.normal(0.0, 0.2e-6, truth.shape)
    t0_ns = 1_700_000_000 * 10**9
    with bag.BagWriter(path) as w:
        topics = {name: w.add_topic(f"/maglev/{name}", "geometry_msgs/msg/PoseStamped")
                  for name in (contract.POSE_TRUTH, contract.POSE, contract.REFERENCE)}
        if lockstep:
            clock = w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(n):
            log = t0_ns + (k // batch) * batch * 1_000_000 + 123_456  # receive times
            ns = k * 10**6 + (0 if lockstep else int(rng.integers(0, 300_000)))  # wall jitter
            stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            for name, pose in ((contract.POSE_TRUTH, truth[k]), (contract.POSE, estimate[k]),
                               (contract.REFERENCE, ref[k])):
                w.write(topics[name], serialize_message(cdr.pose_msg(pose, stamp)),
                        log + (name != contract.POSE_TRUTH))
            if lockstep:
                w.write(clock, serialize_message(Clock(clock=stamp)), log)
    return t, ref, truth


@pytest.fixture(scope="module")
def lockstep_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "synthetic"
    synthetic_bag(path)
    return path


@pytest.fixture(scope="module")
def responses(lockstep_bag):
    return plot.load(lockstep_bag)


def test_load_puts_every_stream_on_the_plant_time_base(responses):
    r = responses
    assert r.lockstep and r.namespace == "/maglev"
    assert len(r.t) == 2600 and r.t[1] == pytest.approx(1e-3)
    assert r.t_reference[1000] == pytest.approx(1.0, abs=1e-6)
    assert np.array_equal(r.reference_on_truth()[:, 0] > 50e-6, (r.t >= 1.0) & (r.t < 1.5))


def test_find_steps_finds_the_step_and_back_but_not_the_landing_ramp(responses):
    steps = plot.find_steps(responses)
    assert [(s.axis, round(s.t_s, 3), s.after - s.before) for s in steps] == [
        ("x", 1.0, pytest.approx(100e-6)), ("x", 1.5, pytest.approx(-100e-6))]
    assert steps[0].hold_s == pytest.approx(0.5, abs=1e-6)
    assert steps[1].hold_s == pytest.approx(0.501, abs=1e-6)  # ends where the landing begins


def test_step_table_measures_the_known_first_order_response(responses):
    rows = plot.step_table(responses)
    assert len(rows) == 2
    for row in rows:
        assert row["rise_ms"] == pytest.approx(2.197 * TAU_S * 1e3, abs=1.5)
        assert row["settling_ms"] == pytest.approx(3.912 * TAU_S * 1e3, abs=1.5)
        assert row["overshoot_pct"] == 0.0
        assert row["precision_true"] < 0.01 and row["unit"] == "um"
        assert row["precision"] == pytest.approx(0.6, rel=0.25)  # 3 sigma of 0.2 um noise
    text = plot.format_table(rows)
    assert "+100  um" in text and "-100  um" in text


def test_a_real_time_bag_uses_sample_count_times_the_plant_period(tmp_path):
    path = tmp_path / "rt"
    synthetic_bag(path, lockstep=False)
    r = plot.load(path, period_s=2e-3)
    assert not r.lockstep and r.t[-1] == pytest.approx(2599 * 2e-3)


def test_a_real_time_bag_places_the_steps_by_their_stamps_not_by_when_they_were_taken(tmp_path):
    """A recorder that fell behind took 300 samples at a time (one receive time each batch): the
    steps are still found at 1.0 s and 1.5 s to within the stamps' jitter, and the rise is the
    first-order lag's 2.2 tau."""
    path = tmp_path / "late"
    synthetic_bag(path, lockstep=False, batch=300)
    rows = plot.step_table(plot.load(path))
    assert [r["t_s"] for r in rows] == pytest.approx([1.0, 1.5], abs=1e-3)
    for row in rows:
        assert row["rise_ms"] == pytest.approx(2.2 * TAU_S * 1e3, abs=2.0)


def test_plot_writes_a_png_into_the_bag_and_refuses_a_bag_without_truth(lockstep_bag, tmp_path):
    out = plot.plot(lockstep_bag)
    assert out == lockstep_bag / "synthetic.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    empty = tmp_path / "empty"
    with bag.BagWriter(empty) as w:
        w.add_topic("/other", "geometry_msgs/msg/PoseStamped")
    with pytest.raises(ValueError, match="no pose/truth topic"):
        plot.load(empty)


def test_a_step_with_no_sample_in_its_hold_is_measured_as_nan_not_an_error():
    """A set-point change followed at once by the next (a run whose events came bunched): the
    step's metrics are NaN, which every expect bound refuses, instead of an exception that
    loses the whole step table."""
    from maglev_experiments import step_metrics as metrics

    t = np.arange(100) * 1e-3
    m = metrics.step_metrics(t, np.zeros(100), 0.0, 1.0, 0.05, measured=np.zeros(100),
                                 hold_s=1e-7)
    y = (t > 0.05).astype(float)  # a step with samples in its hold: the same figures, measured
    full = metrics.step_metrics(t, y, 0.0, 1.0, 0.05, measured=y, hold_s=0.04)
    assert set(m) == set(full) and not any(math.isnan(v) for v in full.values())
    assert all(math.isnan(v) for v in m.values())


def test_load_reads_poses_in_either_byte_order_and_skips_what_is_not_a_pose(tmp_path):
    """Poses serialized by rosbags (not by rclpy or the product), big endian for the truth and
    little endian for the reference, with junk the bag kept on the truth topic: bytes that are
    no PoseStamped and a pose whose quaternion is not a unit one."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types

    def pose(k, yaw):
        return T["geometry_msgs/msg/PoseStamped"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=k * 10**6),
                frame_id="maglev_base"),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=1e-6 * k, y=0.0, z=-2e-6 * k),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
    typ = "geometry_msgs/msg/PoseStamped"
    with bag.BagWriter(tmp_path / "b") as w:
        truth = w.add_topic("/maglev/pose/truth", typ)
        ref = w.add_topic("/maglev/reference", typ)
        for k in range(20):
            w.write(truth, bytes(store.serialize_cdr(pose(k, 1e-3 * k), typ,
                                                     little_endian=False)), 10**18 + 10 * k)
            w.write(ref, bytes(store.serialize_cdr(pose(k, 0.0), typ)), 10**18 + 10 * k + 1)
            if k == 7:
                w.write(truth, b"\x00\x01\x00\x00\x05", 10**18 + 10 * k + 2)
                bad = pose(k, 0.0)
                bad.pose.orientation.w = 0.5
                w.write(truth, bytes(store.serialize_cdr(bad, typ)), 10**18 + 10 * k + 3)
    r = plot.load(tmp_path / "b")
    k = np.arange(20)
    assert r.lockstep and len(r.t) == 20  # the junk is not a pose
    np.testing.assert_allclose(r.t, k * 1e-3, atol=1e-12)
    np.testing.assert_array_equal(r.truth[:, 0], 1e-6 * k)
    np.testing.assert_array_equal(r.truth[:, 2], -2e-6 * k)
    np.testing.assert_allclose(r.truth[:, 5], 1e-3 * k, atol=1e-12)  # the yaw of each pose
    np.testing.assert_allclose(r.truth[:, 3:5], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.reference[:, 5], 0.0, atol=1e-12)
    assert len(r.reference) == 20


def test_a_shaped_move_is_a_step_timed_by_its_set_point_change_and_a_sequence_is_not():
    """The model-based law's reference: a 20 ms minimum-jerk move starting two samples after
    the set-point's parameter event is one step at the event's time; the lift-off's 0.5 s ramp
    is none."""
    from maglev_control import shaping
    t = np.arange(3000) * 1e-3
    ref = np.zeros((t.size, 6))
    ref[:500, 2] = [shaping.smoothstep_state(-1.5e-3, 0.0, 0.5, x)[0] for x in t[:500]]
    c = shaping.quintic(0.0, 0.0, 0.0, 1e-4, 0.02)
    for i in range(1002, t.size):
        ref[i, 0] = shaping.evaluate(c, 0.02, t[i] - t[1001])[0]
    r = plot.Responses(t=t, truth=ref.copy(), t_estimate=t, estimate=ref.copy(),
                       t_reference=t, reference=ref, namespace="/maglev", lockstep=True,
                       setpoints={a: [] for a in plot.AXES} | {"x": [(1.0, 1e-4)]})
    steps = plot.find_steps(r)
    assert [(s.axis, s.t_s, s.after) for s in steps] == [("x", 1.0, pytest.approx(1e-4))]
    # without the event the move is timed by its first sample
    r.setpoints = {a: [] for a in plot.AXES}
    assert plot.find_steps(r)[0].t_s == pytest.approx(t[1002])
