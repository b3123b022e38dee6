"""The driver's core alone (maglev_driver.driver_core, no rclpy): the compiled path and the
Python path (a bank without a record) answer one flight's commands with the same bytes, which
decode (rosbags' typestore) to the bank's currents within the limit; inactive, the answer is
zeros and the bank still advances; the node's time never goes back; a gap in the commands
trips the watchdog once, ramps to zero and then asks the node to deactivate."""

import numpy as np
from rosbags.typesys import Stores, get_typestore

from maglev_description.machine import COIL_NAMES
from maglev_driver.amplifier import SimulatedAmplifierBank
from maglev_driver.driver_core import DriverCore
from maglev_driver.watchdog import CommandWatchdog, WatchdogConfig
from maglev_ros import cdr

STORE = get_typestore(Stores.ROS2_JAZZY)
LAYOUT = cdr.ArrayMessage("coil", len(COIL_NAMES))
LIMIT = 2.0


class Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(("info", text))

    warning = error = info


def core(record=True, timeout_s=0.02, ramp_s=0.01):
    trips = []
    c = DriverCore(COIL_NAMES, LAYOUT.head, LAYOUT.buffer(), Log(), lambda: trips.append(1))
    bank = SimulatedAmplifierBank()
    bank.open()
    if not record:
        bank.record = None  # as a backend without a compiled step: the Python path
    c.configure(bank, CommandWatchdog(WatchdogConfig(timeout_s=timeout_s, ramp_down_s=ramp_s)),
                LIMIT)
    return c, trips


def decode(raw):
    return np.array(STORE.deserialize_cdr(raw, "std_msgs/msg/Float64MultiArray").data)


def test_the_compiled_and_the_python_path_answer_alike_within_the_limit():
    rng = np.random.default_rng(4)
    fast, _ = core()
    slow, _ = core(record=False)
    for c in (fast, slow):
        c.bank.enable()
        c.activate(0.0)
    for k in range(300):
        command = np.clip(rng.normal(0.0, 1.5, len(COIL_NAMES)), -3.0, 3.0)  # some beyond 2 A
        raw = LAYOUT.encode(command.tolist())
        answers = []
        for c in (fast, slow):
            assert c.read(raw, 10.0)
            data, found = c.cycle(1e-3 * (k + 1))
            assert found == []
            answers.append(data)
        assert answers[0] == answers[1]
        delivered = decode(answers[0])
        assert np.all(np.abs(delivered) <= LIMIT)
        np.testing.assert_array_equal(delivered, np.clip(slow.bank.read(), -LIMIT, LIMIT))
    assert fast.compiled_cycles == 300 and slow.compiled_cycles == 0
    assert abs(fast.delivered_peak - LIMIT) < 1e-9  # commands beyond the limit: clamped to it


def test_inactive_the_answer_is_zeros_and_the_bank_still_advances():
    c, _ = core()
    c.bank.enable()
    c.activate(0.0)
    for t in (0.1, 0.2):  # the first advances the bank by nothing
        assert c.read(LAYOUT.encode([1.0] * len(COIL_NAMES)), 10.0)
        c.cycle(t)
    assert c.delivered_max > 0.0
    c.active = False  # deactivated (as the node's on_deactivate does)
    assert c.read(LAYOUT.encode([1.0] * len(COIL_NAMES)), 10.0)
    data, found = c.cycle(0.5)
    assert found == [] and np.all(decode(data) == 0.0)
    assert c.delivered_max == 0.0  # what the answer carries, for the diagnostics
    assert c.t_advance == 0.5  # the bank advanced to the command's time (the coils cool)
    assert np.all(decode(c.tick(0.6)) == 0.0) and c.delivered_max == 0.0


def test_the_node_time_never_goes_back():
    c, _ = core()
    assert c.now(2_000_000_000) == 2.0
    assert c.now(1_000_000_000) == 2.0  # the clock jumped back (a simulation restarted)
    assert c.now(1_500_000_000) == 2.5  # and goes on from there


def test_a_gap_trips_once_ramps_to_zero_and_asks_to_deactivate():
    c, trips = core(timeout_s=0.02, ramp_s=0.01)
    c.bank.enable()
    c.activate(0.0)
    assert c.read(LAYOUT.encode([1.0] * len(COIL_NAMES)), 10.0)
    c.cycle(0.001)
    t, out = 0.001, []
    while t < 0.2 and not c.deactivate_after_trip:
        t += 0.001
        out.append(decode(c.tick(t)))  # the timer while the commands are missing
    assert trips == [1] and c.watchdog.tripped
    assert c.deactivate_after_trip and 0.021 < t <= 0.033  # 20 ms gap, then a 10 ms ramp
    assert np.all(out[-1] == 0.0)
