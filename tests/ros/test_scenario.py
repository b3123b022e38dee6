"""`maglev scenario run` with real node processes. In lockstep an event takes effect at exactly
the plant step of its time (the set-point step shows in the reference stamped with that time),
two runs of one scenario give byte-identical loop topics (`maglev bag diff` exits 0), a failed
`expect` exits 1 naming the bound, `record: stop` leaves its span out of the bag, a malformed
file is refused (exit 2, with its line) before any node starts, and an event a node cannot
apply ends the run with exit 2 and the node's reason. In real time the report gives each
event's lateness."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.timeout(600)

LOOP = ["/maglev/hall_voltages", "/maglev/coil_currents/command", "/maglev/coil_currents",
        "/maglev/pose", "/maglev/pose/truth", "/maglev/reference", "/maglev/axis_efforts"]

SHORT = """\
scenario: short
events:
  - at: 0.15s
    levitate: {}
  - at: 0.299s
    record: stop
  - after: 0.1s
    record: start
  - after: 0.1s
    wait_until: {axis: z, within: 5um, for: 0.05s, timeout: 2s}
  - after: 0.1s
    step: {axis: z, value: 50um}
  - after: 0.3s
    set: {node: controller, name: land_duration_s, value: 1}
  - after: 0.1s
    end: {}
expect:
  z:
    overshoot_pct: {max: %s}
"""


def maglev(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "maglev_tools.cli", *args],
                          capture_output=True, text=True, timeout=timeout)


def read(bag, topics):
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {t: [] for t in topics}
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in out:
                out[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The short scenario twice in lockstep: with a bound it meets, and with one it cannot."""
    d = tmp_path_factory.mktemp("scenario")
    out = {}
    for name, bound in (("a", "5"), ("b", "0.001")):
        f = d / f"{name}.yaml"
        f.write_text(SHORT.replace("%s", bound))
        r = maglev("scenario", "run", str(f), "--lockstep", "-o", str(d), "--name", name,
                   "--json")
        out[name] = (r, d / name)
    return out


def test_a_scenario_that_meets_its_bounds_exits_0(runs):
    r, bag = runs["a"]
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert report["passed"] and report["failures"] == []
    assert [e["action"] for e in report["events"]] == ["levitate", "step", "set"]


def test_a_failed_expect_exits_1_and_names_the_bound(runs):
    r, _ = runs["b"]
    assert r.returncode == 1, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert len(report["failures"]) == 1
    assert "expect.z.overshoot_pct" in report["failures"][0]
    assert "> max 0.001" in report["failures"][0]


def test_two_lockstep_runs_give_byte_identical_loop_topics(runs):
    (_, a), (_, b) = runs["a"], runs["b"]
    r = maglev("bag", "diff", str(a), str(b), "--topic", *LOOP)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("identical") == len(LOOP) + 1


def test_the_step_takes_effect_at_exactly_the_plant_step_of_its_time(runs):
    r, bag = runs["a"]
    report = json.loads(r.stdout)
    (wait,) = report["waits"]
    t_step = wait["next_s"] + 0.1  # 'after: 0.1s' from the wait's time
    step = next(e for e in report["events"] if e["action"] == "step")
    assert step["t_s"] == pytest.approx(t_step, abs=1e-9)
    assert step["applied_s"] == pytest.approx(t_step, abs=1e-9)
    refs = read(bag, ["/maglev/reference"])["/maglev/reference"]
    stamped = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.pose.position.z)
               for m in refs]
    k = round(t_step * 1e9)
    before = [z for t, z in stamped if t < k]
    after = [z for t, z in stamped if t >= k]
    # the reference (set-point) of the sample of time t_step is the first with the step
    assert after[0] - before[-1] == pytest.approx(50e-6, abs=1e-12)
    assert all(abs(b - before[-1]) < 1e-12 for b in before[-20:])


def test_record_stop_leaves_its_span_out_of_the_bag(runs):
    _, bag = runs["a"]
    truth = read(bag, ["/maglev/pose/truth"])["/maglev/pose/truth"]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in truth]
    assert stamps[0] == 0  # the first step is in the bag
    gaps = [(a, b) for a, b in zip(stamps, stamps[1:]) if b - a != 1_000_000]
    # 'record: stop' at 0.299 s, 'start' 0.1 s later: samples 0.299 .. 0.398 s are left out
    assert gaps == [(298_000_000, 399_000_000)]
    hall = read(bag, ["/maglev/hall_voltages"])["/maglev/hall_voltages"]
    assert len(hall) == len(stamps)


def test_a_malformed_file_is_refused_with_its_line_before_any_node_starts(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("events:\n  - at: 0.1s\n    step: {axis: z, value: 5 furlongs}\n"
                 "  - after: 1s\n    end: {}\n")
    r = maglev("scenario", "run", str(f), "--lockstep", "-o", str(tmp_path))
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{f}:3:" in r.stderr and "'furlongs' is not a unit of length" in r.stderr
    assert "ROS_DOMAIN_ID" not in r.stdout + r.stderr  # nothing was started
    assert list(tmp_path.iterdir()) == [f]  # and no bag


def test_an_event_a_node_cannot_apply_ends_the_run_with_its_reason(tmp_path):
    f = tmp_path / "unknown.yaml"
    f.write_text("events:\n  - at: 0.05s\n    set: {node: controller, name: no_such, value: 1}\n"
                 "  - after: 1s\n    end: {}\n")
    r = maglev("scenario", "run", str(f), "--lockstep", "-o", str(tmp_path))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "controller failed event 0" in r.stderr
    assert "no_such is not a parameter of /maglev/controller" in r.stderr


def test_the_same_script_in_real_time_reports_how_late_each_event_was(tmp_path):
    f = tmp_path / "rt.yaml"
    f.write_text("events:\n  - at: 0.3s\n    levitate: {}\n  - after: 0.8s\n"
                 "    step: {axis: z, value: 50um}\n  - after: 0.5s\n    end: {}\n")
    r = maglev("scenario", "run", str(f), "-o", str(tmp_path), "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert not report["lockstep"]
    for e in report["events"]:
        assert e["applied_s"] is not None, e
        # applied at the first cycle at or after its time: never early
        assert e["late_ms"] >= 0.0, e
    # the loop's own timing over the run's seconds (the plant's /diagnostics) and the host's
    # steal meanwhile, beside the step table: what a real-time run's figures stand on
    assert 0.0 <= report["loop_on_time_pct"] <= 100.0 and report["loop_unanswered"] >= 0
    assert report["host_steal_ms_per_s"] is not None and report["host_steal_ms_per_s"] >= 0.0


FAULTS = """\
scenario: faults
events:
  - at: 0.1s
    levitate: {}
  - at: 0.6s
    set: {node: driver, name: fault.coil.G, value: open}
  - at: 0.7s
    set: {node: plant, name: fault.hall.z1, value: dead}
  - after: 0.05s
    end: {}
"""


def test_injected_faults_take_effect_at_the_plant_step_of_their_time(tmp_path):
    """The driver's open coil G from the answer to the sample of 0.6 s on, the plant's dead
    sensor z1 from the sample of 0.7 s on: exactly there, not a step earlier or later."""
    f = tmp_path / "faults.yaml"
    f.write_text(FAULTS)
    r = maglev("scenario", "run", str(f), "--lockstep", "-o", str(tmp_path), "--name", "f")
    assert r.returncode == 0, r.stdout + r.stderr
    got = read(tmp_path / "f", ["/maglev/coil_currents", "/maglev/hall_voltages"])
    g = [m.data[10] for m in got["/maglev/coil_currents"]]  # A A' B B' C C' D D' E F G ...
    z1 = [m.data[0] for m in got["/maglev/hall_voltages"]]
    assert abs(g[599]) > 0.1  # G carries part of the weight while levitated
    assert all(v == 0.0 for v in g[600:])
    assert z1[699] < 17.0 and all(v == 18.0 for v in z1[700:])


LAW = """\
scenario: law
parameters:
  controller:
    control_law: ipd
events:
  - at: 0.15s
    levitate: {}
  - after: 0.3s
    wait_until: {axis: z, within: 5um, for: 0.05s, timeout: 2s}
  - after: 0.05s
    set: {node: controller, name: control_law, value: lqg}
  - after: 0.05s
    step: {axis: x, value: 100um}
  - after: 0.3s
    set: {node: plant, name: disturbance.force, value: [0.0, 0.0, -0.098]}
  - after: 0.2s
    end: {}
expect:
  x:
    settling_ms: {max: 110}
expect_for:
  lqg:
    x:
      settling_ms: {max: 30}
"""


def test_the_model_based_law_on_the_stack_switched_in_flight_steps_and_takes_a_payload(
        tmp_path):
    """A lockstep stack lifts off with the I-PD, switches to the model-based law while
    holding (a scenario event), steps x within 30 ms on the truth from the set-point's change
    (the bag's step table finds the shaped move), takes 10 g placed on the body (the plant's
    disturbance from an event) and publishes the filter's estimate on pose/estimate. Started
    as ipd, the verdict is ``expect``'s; ``--law lqg`` would judge by ``expect_for``'s."""
    f = tmp_path / "law.yaml"
    f.write_text(LAW)
    r = maglev("scenario", "run", str(f), "--lockstep", "-o", str(tmp_path), "--name", "law",
               "--json")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (x,) = [s for s in json.loads(r.stdout)["steps"] if s["axis"] == "x"]
    assert x["settling_ms"] <= 30.0, x  # the I-PD takes about 95 ms
    msgs = read(tmp_path / "law", ["/maglev/pose/estimate", "/maglev/pose/truth"])
    est, truth = msgs["/maglev/pose/estimate"], msgs["/maglev/pose/truth"]
    assert len(est) > 500
    assert abs(est[-1].pose.position.x - truth[-1].pose.position.x) < 1e-6
    # the payload's 10 g pushed the body down (17 um at its peak) and the law took it up
    z = np.array([m.pose.position.z for m in truth])
    assert z[-250:].min() < -5e-6
    assert abs(z[-1]) < 2e-6


ATTACHED = """\
scenario: attached
parameters:
  controller: {land_duration_s: 0.4}
events:
  - at: 0.3s
    levitate: {}
  - after: 0.8s
    step: {axis: z, value: 50um}
  - after: 0.5s
    land: {}
  - after: 0.6s
    end: {}
"""


def test_a_scenario_attached_to_a_running_stack_plays_on_it_and_leaves_it_running(tmp_path):
    """`scenario run --attach` starts nothing: on the stack a `maglev up` runs (found by its
    record, namespace included) it sets the scenario's parameters, plays the events in real
    time and records them, then puts the parameters back and leaves the stack running. A
    parameter the running nodes cannot take (the plant's rate is fixed at start-up) ends the
    run with exit 2, the node's reason, and nothing changed."""
    ns = f"/att{os.getpid()}"
    up = subprocess.Popen([sys.executable, "-m", "maglev_tools.cli", "up", "--namespace", ns],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in up.stdout:
            lines.append(line)
            if "In another shell" in line:
                break
        assert up.poll() is None, "".join(lines)
        f = tmp_path / "attached.yaml"
        f.write_text(ATTACHED)
        r = maglev("scenario", "run", str(f), "--attach", "-o", str(tmp_path), "--json")
        assert r.returncode == 0, r.stdout + r.stderr
        report = json.loads(r.stdout)
        assert not report["lockstep"] and all(e["applied_s"] is not None
                                              for e in report["events"])
        assert "the running stack left running" in r.stderr, r.stderr
        truth = read(report["bag"], [f"{ns}/pose/truth"])[f"{ns}/pose/truth"]
        z = np.array([m.pose.position.z for m in truth])
        assert len(z) > 1000 and 45e-6 < z.max() < 55e-6, z.max()  # the 50 um step flew
        assert up.poll() is None, "the stack was left running"
        got = maglev("param", "get", "controller", "land_duration_s", "--namespace", ns)
        assert got.returncode == 0 and float(got.stdout) == 0.5, got.stdout + got.stderr
        # refused as a whole before any event: the plant's rate is fixed at start-up
        f.write_text(ATTACHED.replace("  controller: {land_duration_s: 0.4}",
                                      "  controller: {land_duration_s: 0.4}\n"
                                      "  plant: {rate_hz: 500.0}"))
        r = maglev("scenario", "run", str(f), "--attach", "-o", str(tmp_path), "--name", "no")
        assert r.returncode == 2 and "refused" in r.stderr and "rate_hz" in r.stderr, r.stderr
        assert up.poll() is None
        got = maglev("param", "get", "controller", "land_duration_s", "--namespace", ns)
        assert float(got.stdout) == 0.5, "the controller's parameter put back"
        got = maglev("param", "get", "plant", "rate_hz", "--namespace", ns)
        assert float(got.stdout) == 1000.0
    finally:
        up.send_signal(2)
        out, _ = up.communicate(timeout=60)
    assert up.returncode == 0, "".join(lines) + out
