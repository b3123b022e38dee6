"""maglev_sim.plant_cycle, the plant node's step and sensing in one compiled call: its bytes
decode (rosbags' typestore, a second decoder) to the samples the plant object gives for the
same seed and currents (``Plant.step``, ``hall_voltages``, ``pose``), noise rows in the same
order; a step that diverges hands back its code and senses nothing."""

import numpy as np
from rosbags.typesys import Stores, get_typestore

from maglev_description import kinematics
from maglev_ros import cdr
from maglev_sim.plant import DONE, Plant, PlantConfig
from maglev_sim.plant_cycle import PlantCycle

STORE = get_typestore(Stores.ROS2_JAZZY)
HALL = cdr.ArrayMessage("hall", 6)
TRUTH = cdr.PoseEncoder()


COILS = cdr.ArrayMessage("coil", 14)


def cycle_for(p):
    return PlantCycle(p, 1e-3, HALL.encode([0.0] * 6)[:-48], TRUTH.encode(np.zeros(6), 0, 0)[:-56],
                      COILS.head)


def coil_message(values, label="coil"):
    """A Float64MultiArray's bytes as rosbags' typestore (a second encoder) writes them."""
    m = STORE.types["std_msgs/msg/Float64MultiArray"]
    dim = STORE.types["std_msgs/msg/MultiArrayDimension"](label=label, size=len(values),
                                                             stride=len(values))
    layout = STORE.types["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    msg = m(layout=layout, data=np.array(values, dtype=np.float64))
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


def test_the_delivered_currents_are_read_from_the_drivers_bytes_and_refused_otherwise():
    c = cycle_for(Plant(config=PlantConfig(noise=False)))
    values = [0.1 * k - 0.6 for k in range(14)]
    np.testing.assert_array_equal(c.read_currents(coil_message(values), 2.0), values)
    assert c.read_currents(coil_message(values), 0.65) is None  # 0.7 A beyond the reject limit
    assert c.read_currents(coil_message([*values[:13], float("nan")]), 2.0) is None
    assert c.read_currents(coil_message(values[:13]), 2.0) is None  # 13 values
    assert c.read_currents(coil_message(values, label="hall"), 2.0) is None  # another layout


def decoded(c, sec, nsec):
    hall = STORE.deserialize_cdr(c.hall.tobytes(), "std_msgs/msg/Float64MultiArray")
    truth = STORE.deserialize_cdr(c.truth_bytes(sec, nsec), "geometry_msgs/msg/PoseStamped")
    return np.array(hall.data), truth


def test_the_cycles_samples_are_the_plants_for_one_seed_and_currents():
    ref, p = Plant(config=PlantConfig(seed=3)), Plant(config=PlantConfig(seed=3))
    c = cycle_for(p)
    c.sense()
    currents = ref.trim_currents() * 1.3  # it lifts: the pose changes every step
    for k in range(50):
        volts, truth = decoded(c, 7, 1000 * k)
        np.testing.assert_array_equal(volts, ref.hall_voltages())
        pose = ref.pose()
        pos, o = truth.pose.position, truth.pose.orientation
        assert (pos.x, pos.y, pos.z) == (pose[0], pose[1], pose[2])
        assert (o.w, o.x, o.y, o.z) == kinematics.quaternion_from_rpy(*pose[3:])
        assert (truth.header.stamp.sec, truth.header.stamp.nanosec) == (7, 1000 * k)
        assert truth.header.frame_id == cdr.FRAME_ID
        np.testing.assert_array_equal(c.pose, pose)
        ref.step(currents, 1e-3)
        assert c.step_and_sense(currents) == DONE
    assert p.time_s == ref.time_s and ref.pose()[2] > -1.4e-3  # off the stops
    np.testing.assert_array_equal(p.x, ref.x)


def test_a_step_that_diverges_returns_its_code_and_senses_nothing():
    p = Plant(config=PlantConfig(seed=1))
    c = cycle_for(p)
    c.sense()
    before = c.hall.copy()
    assert c.step_and_sense(np.full(14, 1e12)) != DONE
    np.testing.assert_array_equal(c.hall, before)
