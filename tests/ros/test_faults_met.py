"""A lost coil met in lockstep, with real node processes: a scenario injects it at an exact
plant time while the body holds; the driver finds it from the delivered currents, the
controller names it and distributes the efforts over the thirteen coils left within a few
answers; the body holds and steps as before. (Sensor faults and the other rows:
tests/ros/test_faults_matrix.py.)"""

import json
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
