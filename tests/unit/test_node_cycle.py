"""The controller node's cycle in compiled code (maglev_control.node_cycle) and the byte
helpers it reads and writes with (maglev_ros.cdr_compiled).

The compiled call must be the node's Python path, byte for byte: the same command for every
sample of a flight (lift-off, holding, the sensors' noise), from the same state. What it does
not handle it must hand back without touching the state it does not own. The bytes are checked
against ``struct`` (the independent reading of little-endian float64), at every alignment."""

import copy
import struct

import numpy as np
import pytest

from maglev_control import node_cycle
from maglev_control.controller import Controller, Mode
from maglev_control.sensor_check import RAIL as RAIL_KIND
from maglev_control.sensor_check import SensorCheck
from maglev_description.machine import DEFAULT
from maglev_ros import cdr, cdr_compiled

NAMES = DEFAULT.sensor_names
SIGMA = DEFAULT.hall.noise_sigma_v
LAYOUT = cdr.ArrayMessage("hall", len(NAMES))
COMMAND = cdr.ArrayMessage("coil", 14)


def make(sigma=SIGMA):
    c = Controller()
    chain = c.estimator.chain_model
    chk = SensorCheck(NAMES, chain.consts.rail, chain.rail_margin_v, sigma)
    stc = node_cycle.SampleToCommand(c, chk, LAYOUT.head, chain.consts.rail, COMMAND.buffer())
    return c, chk, stc


def samples(c, n, seed=0):
    """n Hall samples of a body that rises from its stops to the nominal gap, with noise."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        s = min(k / (0.6 * n), 1.0)
        pose = np.zeros(6)
        pose[2] = -100e-6 * (1 - s)  # from 100 um below nominal up to it
        v = c.estimator.voltages_from_pose(pose)
        out.append(v + SIGMA * rng.standard_normal(v.size))
    return out


def state_copy(c, chk):
    return copy.deepcopy([list(c.state), list(chk.record)])


def assert_same_state(a, b):
    for x, y in zip(a[0] + a[1], b[0] + b[1]):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("offset", range(8))
def test_values_are_read_and_written_as_struct_packs_them_at_every_alignment(offset):
    rng = np.random.default_rng(offset)
    values = rng.uniform(-17.0, 17.0, len(NAMES))
    raw = LAYOUT.encode(values.tolist())
    assert raw[len(raw) - 8 * len(NAMES):] == struct.pack("<6d", *values)
    # the message's bytes at any address (a slice of a larger buffer)
    store = bytearray(offset) + bytearray(raw)
    view = np.frombuffer(memoryview(store)[offset:], dtype=np.uint8)
    out = np.zeros(len(NAMES))
    assert cdr_compiled.read_values(view, LAYOUT.head, 18.0, out)
    assert out.tolist() == list(struct.unpack_from("<6d", raw, len(raw) - 48))
    buf = COMMAND.buffer()
    currents = rng.uniform(-2.0, 2.0, 14)
    cdr_compiled.write_values(currents, buf)
    assert buf.tobytes() == COMMAND.encode(currents.tolist())


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 18.0001, -25.0])
def test_a_value_beyond_the_rails_or_not_finite_is_not_read(bad):
    v = [0.1] * len(NAMES)
    v[3] = bad
    out = np.zeros(len(NAMES))
    raw = np.frombuffer(LAYOUT.encode(v), dtype=np.uint8)
    assert not cdr_compiled.read_values(raw, LAYOUT.head, 18.0, out)
    v[3] = 18.0  # the rail itself is a value a chain can show
    assert cdr_compiled.read_values(np.frombuffer(LAYOUT.encode(v), np.uint8), LAYOUT.head,
                                    18.0, out)


@pytest.mark.parametrize("raw", [
    cdr.ArrayMessage("hall", 5).encode([0.0] * 5),            # one value short
    cdr.ArrayMessage("hall", 7).encode([0.0] * 7),            # one too many
    cdr.ArrayMessage("hallx", 6).encode([0.0] * 6),           # another label
    LAYOUT.encode([0.0] * 6)[:-1],                            # truncated
    b"\x00\x00" + LAYOUT.encode([0.0] * 6)[2:],               # big-endian header
])
def test_bytes_of_another_layout_are_not_read(raw):
    assert not cdr_compiled.read_values(np.frombuffer(raw, dtype=np.uint8), LAYOUT.head, 18.0,
                                        np.zeros(len(NAMES)))


def test_the_compiled_cycle_commands_what_the_python_path_commands_byte_for_byte():
    """Two controllers from the same start, one fed through ``sample_to_command``, the other
    through the node's Python path (sensor check, ``Controller.cycle``, the command's
    encoder): the same command bytes and the same state (the controller's, the sensor check's)
    after every sample of a lift-off and a hold."""
    fast, fast_chk, stc = make()
    slow, slow_chk, _ = make()
    stream = samples(fast, 1500)
    levitated = False
    for k, v in enumerate(stream):
        if k == 20:
            fast.levitate()
            slow.levitate()
            levitated = True
        assert stc.applies() and stc.read(LAYOUT.encode(v.tolist()))
        code = stc(fast.config.period_s)
        assert slow_chk.update(v, slow.clear_of_stops) == []
        want = slow.cycle(v, slow.config.period_s)
        assert code == want
        assert stc.command_bytes() == COMMAND.encode(slow.state.currents.tolist()), k
        assert_same_state([list(fast.state), list(fast_chk.record)],
                          [list(slow.state), list(slow_chk.record)])
    assert levitated and fast.mode in (Mode.LEVITATING, Mode.HOLDING)
    assert np.abs(fast.state.currents).max() > 0.1  # the coils carry current: a real test


def run(stc, v, dt=1e-3):
    assert stc.read(LAYOUT.encode(v.tolist()))
    return stc(dt)


@pytest.mark.parametrize("bad", [float("nan"), 30.0])
def test_a_refused_sample_is_not_read_and_changes_nothing(bad):
    c, chk, stc = make()
    for v in samples(c, 30):
        run(stc, v)
    before, command = state_copy(c, chk), stc.command_bytes()
    v = samples(c, 1, seed=3)[0]
    v[1] = bad
    assert not stc.read(LAYOUT.encode(v.tolist()))
    assert not stc.read(cdr.ArrayMessage("hall", 5).encode([0.0] * 5))
    assert_same_state(before, state_copy(c, chk))
    assert stc.command_bytes() == command


def test_a_sensor_found_faulty_is_handed_back_before_the_cycle_runs():
    c, chk, stc = make()
    for v in samples(c, 30):
        run(stc, v)
    c_before = copy.deepcopy(list(c.state))
    v = samples(c, 1, seed=4)[0]
    v[2] = c.estimator.chain_model.consts.rail  # a dead sensor at its rail
    assert run(stc, v) == node_cycle.NEW_SENSOR_FAULT
    for x, y in zip(c_before, c.state):  # the controller's state: untouched
        np.testing.assert_array_equal(x, y)
    assert chk.found[2] == RAIL_KIND and chk.latched[2] == 0  # found, left to latch
    assert stc.volts.tolist() == v.tolist()
    assert chk.latch_new() == [(2, "rail")]
    # latched, the same sample is no new fault: the cycle runs on it
    assert run(stc, v) >= 0


def test_it_does_not_apply_with_a_failed_sensor():
    c, chk, stc = make()
    assert stc.applies()
    c.fail_sensors([0])
    assert not stc.applies()


def test_the_cycles_other_messages_decode_to_the_state_records_values():
    """CycleOutputs: the pose, estimate and reference read back by rosbags' typestore (a
    second decoder) as position and the quaternion of their Z-Y-X angles, with the stamp
    given; the efforts as the applied efforts, in the efforts' layout."""
    from rosbags.typesys import Stores, get_typestore
    from scipy.spatial.transform import Rotation

    store = get_typestore(Stores.ROS2_JAZZY)
    efforts = cdr.ArrayMessage("axis", 6)
    out = node_cycle.CycleOutputs(cdr.PoseEncoder().encode([0.0] * 6, 0, 0)[:-56],
                                  efforts.buffer())
    c = Controller()
    cs = c.state
    rng = np.random.default_rng(2)
    for arr in (cs.pose, cs.estimate, cs.reference, cs.applied):
        arr[:] = rng.normal(0.0, 1e-3, 6)
    out.write(cs)
    for buf, want in ((out.pose, cs.pose), (out.estimate, cs.estimate),
                      (out.reference, cs.reference)):
        msg = store.deserialize_cdr(cdr_compiled.stamped(buf, 12, 345), "geometry_msgs/msg/PoseStamped")
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345)
        assert msg.header.frame_id == cdr.FRAME_ID
        p, o = msg.pose.position, msg.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z], want[:3])
        q = Rotation.from_euler("ZYX", want[3:][::-1]).as_quat()  # x, y, z, w
        np.testing.assert_allclose(np.abs(np.dot([o.x, o.y, o.z, o.w], q)), 1.0, atol=1e-15)
    arr = store.deserialize_cdr(out.efforts.tobytes(), "std_msgs/msg/Float64MultiArray")
    np.testing.assert_array_equal(arr.data, cs.applied)
    assert out.efforts.tobytes() == efforts.encode(cs.applied.tolist())
