"""`maglev soak`, short, with real node processes: the stack stays levitated through its
set-point steps without a watchdog trip, the report has every figure the faults issue names,
and the recorded bag opens in `rosbags` with messages of the loop in it. (The figures
themselves are measurements: `maglev soak --minutes 60` for the long run.)"""

import json
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.timeout(600)
STORE = get_typestore(Stores.ROS2_JAZZY)


def test_a_short_soak_reports_every_figure_and_leaves_a_bag_that_opens(tmp_path):
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "soak", "--minutes", "0.5",
                        "--step-s", "2", "--record", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stdout[-2000:] + r.stderr[-2000:]  # 1: a goal missed
    report = json.loads(r.stdout)
    from maglev_tools import soak
    # the exit code is the verdict of the report's goals (tests/unit/test_soak_goals.py):
    # 0 exactly when none is missed (a 30 s run on a busy host may miss the on-time share)
    assert (r.returncode == 0) == (soak.passed(report) == []), soak.passed(report)
    for key in ("on_time_pct", "worst_minute_on_time_pct", "on_time_pct_per_s_min",
                "unanswered_samples", "watchdog_trips", "rss_growth_mib_per_h", "rss_mib_last",
                "bag", "bag_mib", "bag_opens", "relevitations_refused", "watchdog_trips_steal_ms",
                "host_steal_ms_per_s",
                "host_steal_ms_per_s_worst_minute", "on_time_pct_quiet_host_seconds",
                "quiet_host_seconds"):
        assert key in report, key
    print(f"[measured] 30 s soak: {report['on_time_pct']} % on time, "
          f"{report['unanswered_samples']} unanswered, {report['watchdog_trips']} trips")
    assert report["watchdog_trips"] == 0  # the stack never stops itself
    assert report["host_steal_ms_per_s"] is not None and report["host_steal_ms_per_s"] >= 0
    assert report["seconds"] >= 25  # the plant reported every second of the run
    assert set(report["rss_mib_last"]) == {"plant", "controller", "driver"}
    assert report["bag_opens"]
    with Reader(report["bag"]) as reader:
        topics = {c.topic for c in reader.connections}
        assert "/maglev/pose/truth" in topics and reader.message_count > 10_000
        def stamped_z(topic):
            conns = [c for c in reader.connections if c.topic == topic]
            msgs = [STORE.deserialize_cdr(raw, c.msgtype) for c, _, raw in
                    reader.messages(connections=conns)]
            return (np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]),
                    np.array([m.pose.position.z for m in msgs]))
        t, z = stamped_z("/maglev/pose/truth")
        t_ref, z_ref = stamped_z("/maglev/reference")
    # the soak ends with a land: the reference leaves the steps' band for the last time (it is
    # below it also before the lift); how much of the landing the bag holds depends on how soon
    # the recorder stops after it
    up = np.flatnonzero(z_ref > -20e-6)
    assert len(up), "the reference never lifted"
    if up[-1] + 1 < len(t_ref):
        z = z[t < t_ref[up[-1] + 1]]
    # levitated until the land: the last 10,000 samples before it (10 s of the 30 s
    # levitated; the bag begins before the lift) are within its 0 to 50 um steps, far from the
    # stops 1.5 mm below
    assert len(z) > 10_000
    assert -20e-6 < z[-10_000:].min() and z[-10_000:].max() < 70e-6, (z[-10_000:].min(),
                                                                     z[-10_000:].max())
