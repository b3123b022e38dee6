"""The fault matrix's pure parts (maglev_tools.fault_matrix, maglev_tools.fault_verdict,
maglev_tools.soak): the rows, the scenario they make, the touchdown speed and the verdict on
synthetic trajectories whose answer is known from kinematics, and the soak's figures."""

import math

import numpy as np
import pytest

from maglev_tools import fault_matrix, fault_verdict as verdict, scenario as sc, soak


def test_the_matrix_has_every_sensor_mode_and_coil_mode_and_the_probes():
    rows = fault_matrix.matrix(lockstep=True)
    names = [r.name for r in rows]
    assert len([r for r in rows if r.kind == "sensor"]) == 6 * 4
    assert len([r for r in rows if r.kind == "coil"]) == 14 * 2
    assert names[-3:] == ["malformed messages", "set-point beyond range", "/clock lost"]
    assert len(set(names)) == len(names)
    realtime = [r.name for r in fault_matrix.matrix(lockstep=False)]
    assert "/clock lost" not in realtime  # no /clock on the system clock
    assert {"controller killed", "controller stopped 10 ms", "controller stopped 50 ms",
            "controller stopped 500 ms",
            "driver killed", "plant killed"} <= set(realtime)


def test_only_selects_by_glob_and_refuses_a_pattern_that_matches_nothing():
    rows = fault_matrix.matrix(lockstep=True)
    got = fault_matrix.select(rows, ["hall z1 *", "coil A' open"])
    assert [r.name for r in got] == ["hall z1 stuck", "hall z1 dead", "hall z1 noisy",
                                     "hall z1 jump", "coil A' open"]
    with pytest.raises(ValueError, match="matches no fault"):
        fault_matrix.select(rows, ["hall q9 *"])


def test_the_scenario_of_the_whole_matrix_is_well_formed_and_sets_then_clears_each_fault():
    rows = fault_matrix.matrix(lockstep=True)
    s = sc.parse(fault_matrix.scenario_text(rows), "<matrix>")
    sets = [e for e in s.events if e.kind == "set"]
    fault_rows = [r for r in rows if r.kind in ("sensor", "coil")]
    assert len(sets) == 2 * len(fault_rows)
    for r, (inject, clear) in zip(fault_rows, zip(sets[::2], sets[1::2])):
        assert inject.name == clear.name and clear.value == "none" and inject.value == r.mode
    assert "fault.coil.A_prime" in {e.name for e in sets}  # A' by its parameter name
    # one lift-off per row plus the last row's recovery, each followed by a settled wait
    assert len([e for e in s.events if e.kind == "levitate"]) == len(fault_rows) + 2


def synthetic(t_land, v_land, rest=-1.5e-3, dt=1e-3, t_end=2.0):
    """Held at z = 0, then down at constant speed v_land onto the stops at t_land."""
    t = np.arange(0.0, t_end, dt)
    z = np.where(t < t_land - abs(rest) / v_land, 0.0, np.maximum(rest, -(t - (
        t_land - abs(rest) / v_land)) * v_land))
    z[t < 0.2] = rest
    truth = np.column_stack([t, 0 * t, 0 * t, z])
    return verdict.Data(truth, truth.copy(), t.copy(), np.full(len(t), 0.8),
                       np.full(len(t), 0.8), [], [])


def test_touchdown_speed_is_the_descent_speed_of_a_constant_speed_landing():
    data = synthetic(1.5, 0.010)  # 10 mm/s, on the stops at 1.5 s
    t, v = verdict.touchdown(data, 1.0, 2.0, -1.5e-3)
    # within the 20 um band of the stops: 2 ms before the contact
    assert t == pytest.approx(1.5 - 20e-6 / 0.010, abs=1.5e-3)
    assert v == pytest.approx(0.010, rel=1e-6)


def test_a_fast_landing_is_judged_a_drop_and_a_slow_one_controlled():
    drop = math.sqrt(2 * 9.80665 * 1.5e-3)
    case = fault_matrix.Case("sensor", "z1", "dead")
    diag = [(1.0, "/maglev/controller: control loop", 2, "Hall sensor z1 at a rail", {})]
    for speed, landing in ((0.010, "controlled"), (0.15, "dropped")):
        data = synthetic(1.5, speed)
        data.diag = diag
        data.drawn_failed = [(0.9, frozenset()), (1.033, frozenset({"z1"}))]
        row = fault_matrix.judge_fault(case, data, 1.0, 1.9, None, -1.5e-3, 2.0, drop)
        assert row.landing == landing and row.detected and row.detection_ms == 0.0
        assert row.drawn_failed_ms == pytest.approx(33.0)
        # on the stops at 1.5 s, the fault at 1.0 s: 500 ms less the 20 um band's crossing
        assert row.touchdown_ms == pytest.approx(500.0 - 20e-6 / speed * 1e3, abs=1.5)
        assert row.passed == (landing == "controlled"), row.failures


def test_a_fault_the_markers_never_draw_failed_fails():
    """Named and landed, but the plant's markers show another sensor failed, or this one only
    before the fault: the row fails and says so."""
    case = fault_matrix.Case("sensor", "z1", "dead")
    data = synthetic(1.5, 0.010)
    data.diag = [(1.0, "/maglev/controller: control loop", 2, "Hall sensor z1 at a rail", {})]
    data.drawn_failed = [(0.5, frozenset({"z1"})), (1.2, frozenset({"z2"}))]
    row = fault_matrix.judge_fault(case, data, 1.0, 1.9, None, -1.5e-3, 2.0, 0.17)
    assert row.detected and row.drawn_failed_ms is None and not row.passed
    assert any("never drawn failed" in f for f in row.failures)


def test_a_fault_never_named_or_beyond_the_current_limit_fails():
    data = synthetic(1.5, 0.010)
    data.command_max[1200] = 2.5
    row = fault_matrix.judge_fault(fault_matrix.Case("coil", "G", "open"), data, 1.0, 1.9, 1.8,
                             -1.5e-3, 2.0, 0.17)
    assert not row.detected and not row.passed
    assert any("2.5 A beyond" in f for f in row.failures)


def test_rss_growth_is_the_slope_after_the_warm_up():
    # 3 MiB in the first minute (allocations that settle), then 1 MiB per 10 minutes: 6 MiB/h
    samples = [(t, 100 + min(t, 60) / 20 + max(0.0, t - 60) / 600) for t in range(0, 3600, 10)]
    assert soak.growth_mib_per_h(samples) == pytest.approx(6.0, rel=1e-6)
    assert soak.growth_mib_per_h(samples[:5]) is None


def test_the_worst_minute_is_the_share_of_its_own_samples():
    s = soak.Seconds()
    for k in range(180):  # three minutes; the second one has 10 late answers per second
        late = 10 if 60 <= k < 120 else 0
        s.add(float(k), {"answered_samples": "1000", "unanswered_samples": "0",
                         "on_time_pct": f"{100 * (1000 - late) / 1000:.2f}"})
    assert s.worst_minute() == pytest.approx(99.0)
    assert s.share() == pytest.approx(100 - 10 * 60 / 180_000 * 100)


def test_the_refusal_bound_the_flood_and_the_verdict_assume_is_the_nodes_default():
    import yaml

    from maglev_bringup.environment import config_path

    cfg = yaml.safe_load(config_path().read_text())
    assert cfg["/**/driver"]["ros__parameters"]["command_reject_a"] == verdict.REJECT_A
    assert cfg["/**/plant"]["ros__parameters"]["current_reject_a"] == verdict.REJECT_A


# --- reading the matrix's bag ----------------------------------------------------------------

def _matrix_bag(path):
    """A bag as the matrix records it, serialized by rosbags (not by the product): 50 steps of
    truth, reference, command and delivered currents on /maglev, and what a flood leaves on the
    loop's topics: a two-dimensional coil array, a coil array with a NaN and one beyond the
    refusal bound, bytes that are no array, a truth pose whose quaternion is not a unit one;
    one /diagnostics message and one coil-fault report. Returns what ``load`` must find."""
    import json as json_

    from rosbags.typesys import Stores, get_typestore

    from maglev_tools import bag

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types

    def stamp(k):
        return T["builtin_interfaces/msg/Time"](sec=k // 1000, nanosec=(k % 1000) * 10**6 + 7)

    def pose(k, z, w=1.0):
        return T["geometry_msgs/msg/PoseStamped"](
            header=T["std_msgs/msg/Header"](stamp=stamp(k), frame_id="maglev_base"),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=1e-6 * k, y=-2e-6 * k, z=z),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=w)))

    def array(values, labels=("coil",)):
        dims = [T["std_msgs/msg/MultiArrayDimension"](label=lab, size=len(values),
                                                      stride=len(values)) for lab in labels]
        return T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0),
            data=np.array(values, dtype=float))

    types = {"/maglev/pose/truth": "geometry_msgs/msg/PoseStamped",
             "/maglev/reference": "geometry_msgs/msg/PoseStamped",
             "/maglev/coil_currents/command": "std_msgs/msg/Float64MultiArray",
             "/maglev/coil_currents": "std_msgs/msg/Float64MultiArray",
             "/maglev/pose": "geometry_msgs/msg/PoseStamped",
             "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
             "/maglev/driver/coil_faults": "std_msgs/msg/String"}
    want = {"truth": [], "ref": [], "cmd": [], "cur": []}
    with bag.BagWriter(path) as w:
        topics = {name: w.add_topic(name, typ) for name, typ in types.items()}
        t = [10**18]

        def put(name, msg=None, raw=None):
            t[0] += 1000
            data = raw if raw is not None else bytes(store.serialize_cdr(msg, types[name]))
            w.write(topics[name], data, t[0])
        for k in range(50):
            s = k // 1000 + ((k % 1000) * 10**6 + 7) * 1e-9
            put("/maglev/pose/truth", pose(k, -1.5e-3 + 1e-6 * k))
            want["truth"].append((s, 1e-6 * k, -2e-6 * k, -1.5e-3 + 1e-6 * k))
            put("/maglev/reference", pose(k, 0.0))
            want["ref"].append((s, 1e-6 * k, -2e-6 * k, 0.0))
            put("/maglev/pose", pose(k, 5.0))  # not read
            cmd = [0.01 * k * (-1) ** i for i in range(14)]
            put("/maglev/coil_currents/command", array(cmd))
            want["cmd"].append(max(abs(v) for v in cmd))
            cur = [0.5 + 0.001 * k] + [0.0] * 13
            put("/maglev/coil_currents", array(cur))
            want["cur"].append(0.5 + 0.001 * k)
            if k == 20:  # the flood's junk, which is not the loop's
                put("/maglev/coil_currents/command", array([0.1] * 14, ("coil", "x")))
                put("/maglev/coil_currents/command", array([0.1] * 6 + [math.nan] + [0.1] * 7))
                put("/maglev/coil_currents", array([verdict.REJECT_A * 2] + [0.0] * 13))
                put("/maglev/coil_currents", raw=b"\x00\x01\x00\x00\xff\xff")
                put("/maglev/pose/truth", pose(k, 1.0, w=0.5))  # read as a message
                want["truth"].append((s, 1e-6 * k, -2e-6 * k, 1.0))
        diag = T["diagnostic_msgs/msg/DiagnosticArray"](
            header=T["std_msgs/msg/Header"](stamp=stamp(30), frame_id=""),
            status=[T["diagnostic_msgs/msg/DiagnosticStatus"](
                level=1, name="/maglev/controller: controller", message="warned",
                hardware_id="", values=[T["diagnostic_msgs/msg/KeyValue"](key="a", value="1")])])
        put("/diagnostics", diag)
        report = {"id": 1, "t_ns": 31_000_000, "coils": ["G"], "text": "coil G open"}
        put("/maglev/driver/coil_faults", T["std_msgs/msg/String"](data=json_.dumps(report)))
    return want, report


def test_the_matrix_bag_reads_every_loop_message_and_no_junk(tmp_path):
    want, report = _matrix_bag(tmp_path / "m")
    data = verdict.load(tmp_path / "m", lockstep=True)
    np.testing.assert_array_equal(data.truth, np.array(want["truth"]))
    np.testing.assert_array_equal(data.ref, np.array(want["ref"]))
    np.testing.assert_array_equal(data.command_max, np.array(want["cmd"]))
    np.testing.assert_array_equal(data.current_max, np.array(want["cur"]))
    assert [(d[1], d[2], d[3], d[4]) for d in data.diag] == [
        ("/maglev/controller: controller", 1, "warned", {"a": "1"})]
    assert data.coil_reports == [(report["t_ns"] * 1e-9, report)]  # [s]
