"""Faults met in lockstep, with real node processes: a scenario injects a fault at an exact
plant time while the body holds. A failed Hall sensor: the controller names it at ERROR,
replaces its output and lands the body along a ramp instead of dropping it (free fall from the
levitation height, 1.5 mm, would hit the stops at sqrt(2 g h) = 0.17 m/s). A lost coil: the
driver finds it from the delivered currents, the controller names it and distributes the
efforts over the thirteen coils left; the body holds and steps as before."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.timeout(600)

#: Lift off, hold until z settled, then the fault 0.1 s later.
HOLDING = """\
scenario: fault
events:
  - at: 0.2s
    levitate: {}
  - after: 0.3s
    wait_until: {axis: z, within: 2um, for: 0.2s, timeout: 3s}
  - after: 0.1s
"""
SCENARIO = HOLDING + """\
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
    assert speed <= min(0.020, FREE_FALL / 5)  # the faults issue's bound on the impact


def test_a_stuck_lateral_sensor_is_found_and_the_body_lands_quickly(tmp_path):
    errors, (detect, touchdown, speed, excursion) = measure(tmp_path, "y1", "stuck")
    assert detect <= 0.011  # ten equal outputs in a row
    assert any("Hall sensor y1 stuck" in e for e in errors), errors
    assert touchdown <= 0.25  # the 0.15 s lateral fault landing: y unobserved and unstable
    assert speed <= min(0.020, FREE_FALL / 5)
    assert excursion < 200e-6  # the body stays well inside the +-1 mm the sensors cover


COIL = HOLDING + """\
    set: {node: driver, name: fault.coil.G, value: open}
  - after: 0.3s
    step: {axis: z, value: 100um}
  - after: 0.5s
    end: {}
expect:             # tests/closed_loop/test_step_response.py's targets, with 13 coils
  z:
    settling_ms: {max: 110}
    overshoot_pct: {max: 2}
    peak_current_a: {max: 2.0}
"""


def test_a_lost_coil_is_found_and_the_body_holds_and_steps_on_the_thirteen_left(tmp_path):
    f = tmp_path / "coil.yaml"
    f.write_text(COIL)
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "scenario", "run", str(f),
                        "--lockstep", "-o", str(tmp_path), "--name", "bag", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr  # the step after the loss meets the bounds
    report = json.loads(r.stdout)
    (fault,) = [e for e in report["events"] if e["action"] == "set"]
    store = get_typestore(Stores.ROS2_JAZZY)
    errors, truth, g = [], [], []
    with Reader(tmp_path / "bag") as reader:
        for conn, _, raw in reader.messages():
            if conn.topic == "/rosout":
                m = store.deserialize_cdr(raw, conn.msgtype)
                if m.level >= 40:
                    errors.append(m.msg)
            elif conn.topic == "/maglev/pose/truth":
                m = store.deserialize_cdr(raw, conn.msgtype)
                truth.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                              m.pose.position.z))
            elif conn.topic == "/maglev/coil_currents/command":
                g.append(store.deserialize_cdr(raw, conn.msgtype).data[10])
    assert any(e.startswith("coil G open") and "13 coils left" in e for e in errors), errors
    k = round(fault["applied_s"] * 1e3)
    # the commands stop asking G for current within 5 answers and one cycle
    assert abs(g[k - 1]) > 0.5 and all(v == 0.0 for v in g[k + 6:])
    t, z = np.array(truth).T
    hold = (t > fault["applied_s"]) & (t < fault["applied_s"] + 0.3)
    sag = np.abs(z[hold] - z[(t > fault["applied_s"] - 0.05) & (t < fault["applied_s"])].mean())
    print(f"[measured] coil G open: largest z excursion before the step {sag.max() * 1e6:.1f} um")
    # it holds: a quarter of the lift missing for the ~6 ms to the redistribution sinks the body
    # by about (g / 4) (6 ms)^2 / 2 = 44 um before the loops catch it; within a tenth of the
    # 1.5 mm above the stops, nowhere near them
    assert sag.max() < 150e-6
