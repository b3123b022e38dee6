"""Sensor faults met in lockstep, with real node processes: a scenario injects a Hall fault at
an exact plant time while the body holds; the controller names it at ERROR, replaces the
sensor's output and lands the body along a ramp instead of dropping it. Free fall from the
levitation height (1.5 mm) would hit the stops at sqrt(2 g h) = 0.17 m/s."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.timeout(600)

SCENARIO = """\
scenario: fault
events:
  - at: 0.2s
    levitate: {}
  - after: 0.3s
    wait_until: {axis: z, within: 2um, for: 0.2s, timeout: 3s}
  - after: 0.1s
    set: {node: plant, name: fault.hall.%s, value: %s}
  - after: 0.7s
    end: {}
"""
FREE_FALL = math.sqrt(2 * 9.81 * 1.5e-3)


def run_fault(tmp_path, sensor, mode):
    f = tmp_path / f"{sensor}_{mode}.yaml"
    f.write_text(SCENARIO % (sensor, mode))
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "scenario", "run", str(f),
                        "--lockstep", "-o", str(tmp_path), "--name", "bag", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    (fault,) = [e for e in report["events"] if e["kind"] == "parameter"]
    store = get_typestore(Stores.ROS2_JAZZY)
    truth, ref, errors = [], [], []
    with Reader(tmp_path / "bag") as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in ("/maglev/pose/truth", "/maglev/reference"):
                m = store.deserialize_cdr(raw, conn.msgtype)
                row = (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.pose.position.x,
                       m.pose.position.y, m.pose.position.z)
                (truth if conn.topic.endswith("truth") else ref).append(row)
            elif conn.topic == "/rosout":
                m = store.deserialize_cdr(raw, conn.msgtype)
                if m.level >= 40:
                    errors.append(m.msg)
    return fault["applied_s"], np.array(truth), np.array(ref), errors


def landing(t_fault, truth, ref):
    """(detection delay [s], touchdown after the fault [s], speed before touchdown [m/s],
    largest lateral excursion until touchdown [m])."""
    t, z = truth[:, 0], truth[:, 3]
    moving = np.nonzero((ref[:, 0] >= t_fault) & (np.diff(ref[:, 3], prepend=ref[0, 3]) < 0))[0]
    detect = ref[moving[0], 0] - t_fault
    rest = z[t < 0.2].mean()  # on the stops before lift-off
    down = np.nonzero((t > t_fault) & (z <= rest + 20e-6))[0][0]
    speed = np.abs(np.diff(z[down - 10:down + 1])).max() / 1e-3
    after = (t >= t_fault) & (t <= t[down])
    excursion = np.abs(truth[after, 1:3]).max()
    return detect, t[down] - t_fault, speed, excursion


def measure(tmp_path, sensor, mode):
    t_fault, truth, ref, errors = run_fault(tmp_path, sensor, mode)
    detect, touchdown, speed, excursion = got = landing(t_fault, truth, ref)
    print(f"[measured] {sensor} {mode}: detected after {detect * 1e3:.0f} ms, touchdown after "
          f"{touchdown * 1e3:.0f} ms at {speed * 1e3:.1f} mm/s (free fall {FREE_FALL * 1e3:.0f}"
          f" mm/s), lateral excursion {excursion * 1e6:.1f} um")
    return errors, got


def test_a_dead_z_sensor_is_named_and_the_body_lands_instead_of_falling(tmp_path):
    errors, (detect, touchdown, speed, excursion) = measure(tmp_path, "z1", "dead")
    assert detect <= 0.0011  # the first sample at the rail (the landing starts with it)
    assert any("Hall sensor z1 at a rail" in e for e in errors), errors
    assert 0.3 <= touchdown <= 0.6  # along the 0.5 s vertical fault landing, not a drop
    assert speed < 0.25 * FREE_FALL


def test_a_stuck_lateral_sensor_is_found_and_the_body_lands_quickly(tmp_path):
    errors, (detect, touchdown, speed, excursion) = measure(tmp_path, "y1", "stuck")
    assert detect <= 0.011  # ten equal outputs in a row
    assert any("Hall sensor y1 stuck" in e for e in errors), errors
    assert touchdown <= 0.2  # the 0.1 s lateral fault landing: y is unobserved and unstable
    assert speed < 0.25 * FREE_FALL
    assert excursion < 200e-6  # the body stays well inside the +-1 mm the sensors cover
