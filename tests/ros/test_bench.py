"""`maglev bench --quick --json`: the harness runs end to end (ring, the stack in real time at
1 and 2 kHz and in lockstep, the offline loop against solve_ivp, the micro benchmarks) and
reports every key. Speed is measured, never asserted: no thresholds here (BENCHMARKS.md)."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(300)

STACK_KEYS = ("achieved_rate_hz", "on_time_pct", "latency_p50_us", "latency_p99_us",
              "peak_rss_mib", "cpu_pct", "samples", "nodes_cpu_ms_per_cycle",
              "on_time_pct_windows", "on_time_pct_per_s_min", "on_time_pct_per_s_p5",
              "on_time_pct_per_s_median", "worst_second_latency_p99_us",
              "host_steal_ms_per_s_windows", "on_time_pct_quiet_host_seconds",
              "quiet_host_seconds")
#: the paced ring beside each real-time run (issue: a baseline in the same windows)
BASELINE_KEYS = ("baseline_on_time_pct", "baseline_latency_p99_us", "baseline_on_time_pct_windows",
                 "baseline_on_time_pct_per_s_min", "baseline_per_second_on_time_pct",
                 "per_second_on_time_pct", "baseline_cpu_ms_per_cycle")


def test_quick_bench_prints_every_key_and_writes_the_markdown(tmp_path):
    out_md = tmp_path / "BENCHMARKS.md"
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "bench", "--quick", "--json",
                        "--output", str(out_md)], capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    for key in ("machine", "ring", "realtime_1khz", "realtime_2khz", "lockstep", "offline",
                "micro", "goals"):
        assert key in res, key
    for key in ("cpu_model", "cores", "ram_gib", "python", "rclpy", "rmw_implementation"):
        assert key in res["machine"], key
    for key in ("round_trips_per_s", "latency_p50_us", "latency_p99_us"):
        assert res["ring"][key] is not None, key
    # the ring in the stack's and the lockstep stack's shapes (what bounds the figures): a
    # lockstep-shaped round trip completes only when both relays took the clock
    for name in ("ring_stack_topics", "ring_lockstep_topics"):
        assert res[name]["round_trips"] > 0, name
    for name in ("paced_stack_topics_1khz", "paced_stack_topics_2khz"):
        assert res[name]["samples"] > 0 and res[name]["cpu_ms_per_cycle"] is not None, name
    for run in ("realtime_1khz", "realtime_2khz"):
        for key in STACK_KEYS + (BASELINE_KEYS if run == "realtime_1khz" else ()):
            assert key in res[run], (run, key)
        assert res[run]["samples"] > 0, run
        # one window with --quick; the worst window's share is the figure
        assert res[run]["on_time_pct"] == min(res[run]["on_time_pct_windows"]), run
        # at 1 kHz two windows: the display topics on in the first, off in the second
        assert len(res[run]["windows"]) == (2 if run == "realtime_1khz" else 1), run
        assert set(res[run]["peak_rss_mib"]) == {"plant", "controller", "driver"}
        assert set(res[run]["scheduling"]) == {"plant", "controller", "driver"}
    assert res["lockstep"]["cycles_per_s"] > 0
    # the same stack in one process: one process's figures, the same keys
    for run in ("realtime_1khz_one_process", "realtime_2khz_one_process",
                "lockstep_one_process"):
        assert res[run]["one_process"] and res[run]["samples"] > 0, run
        assert set(res[run]["peak_rss_mib"]) == {"stack"}, run
        assert res[run]["exit_codes"] == {"stack": 0}, (run, res[run].get("log_tails"))
        assert res[run]["nodes_cpu_ms_per_cycle"] is not None, run
    assert res["lockstep_one_process"]["cycles_per_s"] > 0
    # the controller on another host (a network namespace; CI runs as root): the same figures,
    # and the controller's link carried the loop (a Hall sample in, a command out per cycle)
    m = res["multihost"]
    assert "error" not in m, m.get("error")
    for key in STACK_KEYS + BASELINE_KEYS:
        assert key in m, ("multihost", key)
    assert m["samples"] > 0 and m["exit_codes"] == {"plant": 0, "controller": 0, "driver": 0}
    assert m["link_rx_bytes_per_cycle"] > 0 and m["link_tx_bytes_per_cycle"] > 0
    assert m["on_time_pct_minus_localhost"] == round(
        m["on_time_pct"] - res["realtime_1khz"]["on_time_pct"], 3)
    assert "`multihost`" in out_md.read_text()
    d = res["realtime_1khz"]["display"]
    assert [w["display"] for w in res["realtime_1khz"]["windows"]] == [True, False]
    assert d["on_time_pct_on"] == res["realtime_1khz"]["windows"][0]["on_time_pct"]
    assert d["on_time_pct_off"] == res["realtime_1khz"]["windows"][1]["on_time_pct"]
    assert "Display topics at 1 kHz" in out_md.read_text()
    # the stack's own CPU: the nodes' less the paced ring's beside it, in the same windows
    g = res["realtime_1khz"]
    assert g["own_cpu_ms_per_cycle"] == round(g["nodes_cpu_ms_per_cycle"]
                                              - g["baseline_cpu_ms_per_cycle"], 3)
    # the highest rate held: 1 kHz steps up to the first that misses 99.9 % (or the top)
    for label in ("one_process", "three_processes"):
        search = res[f"max_rate_{label}"]
        held = [st["rate_hz"] for st in search["steps"]
                if st["on_time_pct"] is not None and st["on_time_pct"] >= 99.9]
        rates = [st["rate_hz"] for st in search["steps"]]
        assert rates == list(range(1000, 1000 * len(rates) + 1, 1000)), label
        assert held == rates[:len(held)], label  # the search stops at the first miss
        assert res[f"max_rate_hz_{label}"] == (held[-1] if held else 0), label
    assert set(res["lockstep"]["scheduling"].values()) == {"SCHED_OTHER"}  # simulated time
    assert "ratio_to_raw" in res["lockstep"] and res["lockstep"]["bound_ratio_to_raw"] > 0
    shaped = res["ring_lockstep_topics"]["round_trips_per_s"]
    assert res["lockstep"]["ratio_to_lockstep_ring"] == round(
        res["lockstep"]["cycles_per_s"] / shaped, 3)
    for key in ("realtime_factor", "speedup_vs_solve_ivp", "solve_ivp_rtol",
                "max_deviation_closed_loop_vs_solve_ivp"):
        assert key in res["offline"], key
    assert "plant_step_1ms" in res["micro"]
    text = out_md.read_text()
    assert "bench:begin" in text and "bench:end" in text and "realtime_1khz" in text
    assert "realtime_1khz.nodes_cpu_ms_per_cycle" in text and "ring on time %" in text
    assert "host steal ms/s" in text
    assert "`realtime_2khz_one_process`" in text and "times three processes'" in text
    assert "Highest loop rate holding 99.9 % on time" in text and "the stack to that ring" in text
    # the host's steal, one figure per second of the window (the machine has /proc/stat)
    w = res["realtime_1khz"]["windows"][0]
    assert len(w["per_second_steal_ms"]) == int(w["seconds"] + 1e-6)
    assert all(v is not None and v >= 0 for v in w["per_second_steal_ms"])
    assert "`ring_lockstep_topics` (free running)" in text and "`paced_stack_topics_2khz`" in text
    print(f"\n[measured, --quick] bench ran in {res['bench_wall_s']} s")


def test_the_rings_read_as_the_stacks_loop_inputs_do_in_their_shape():
    """The baseline is the stack's middleware without its numerics, so its readers have the QoS
    of the stack's loop inputs (docs/interface.md): best effort on wall time (the free ring, the
    stack-shaped ring, the paced ring beside the real-time stack), reliable in the lockstep
    shape, as the lockstep stack reads. A shape the ring does not have is refused."""
    import pathlib
    from rclpy.qos import ReliabilityPolicy
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))
    try:
        import ring
    finally:
        sys.path.pop(0)
    assert ring.ring_qos("ring").reliability == ReliabilityPolicy.BEST_EFFORT
    assert ring.ring_qos("stack").reliability == ReliabilityPolicy.BEST_EFFORT
    assert ring.ring_qos("lockstep").reliability == ReliabilityPolicy.RELIABLE
    with pytest.raises(ValueError, match="'tree'.*one of"):
        ring.ring_qos("tree")


def test_each_seconds_share_is_paired_with_the_steal_of_that_same_second():
    """A 3-s window whose second 1 has no sample (a host stall that long): seconds 0 and 2 keep
    their own steal (0 and 0 ms), so both are quiet, and the stolen second 1 (900 ms) has no
    share to count. Paired by position instead, second 2 would get second 1's steal."""
    import pathlib

    import numpy as np
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench

    t0 = 10**18
    pub = [t0 + i * 10**6 for i in range(1000)] + [t0 + 2 * 10**9 + i * 10**6
                                                   for i in range(1000)]
    lat = [500_000] * 1000 + [2_000_000] * 500 + [500_000] * 500  # second 2: half late
    w = bench._window_figures(np.array([pub, lat], dtype=np.int64).T, t0, t0 + 3 * 10**9, 1e6)
    assert w["per_second_index"] == [0, 2]
    w["per_second_steal_ms"] = [0.0, 900.0, 0.0]
    assert bench._quiet_host_share([w]) == (pytest.approx(75.0), 2)
