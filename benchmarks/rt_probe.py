"""Where do the late answers of the real-time loop come from? A probe for the investigation that
docs/investigations/why-the-loop-was-late.md records.

    python benchmarks/rt_probe.py [--seconds 60] [--hogs N] [--perf] [--speed] [--priority P]
                                  [--param node.name=value ...] [-o DIR]

Starts the real-time stack (as ``maglev bench`` does: own domain, namespace /bench, the driver
active, levitated), optionally with N busy-loop processes beside it, measures the plant's
per-sample timing for ``--seconds`` and, with ``--perf``, records the scheduler's events of the
whole machine (``perf sched record``) meanwhile. It prints the per-second on-time share, and for
every late or unanswered sample what the three nodes' threads were doing while it waited: how
long each was runnable but not running (the scheduling delay), on which CPU, and who ran there
instead. With ``--speed``, a light process beside the stack measures the machine's speed: every
20 ms the CPU time (its own thread's, so not the time it waited for a core) of one fixed piece of
Python work; per second, that cost beside the loop's on-time share tells a machine that got
slower (every thread's work costs more: the host) from a stack that did something else.
Everything lands in DIR (timing.npy, perf.data, speed.json, the nodes' logs).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def _value(text: str):
    import yaml
    return yaml.safe_load(text)


def start_hogs(n: int, policy: str = "other"):
    """N busy-loop processes; ``policy`` "idle" puts them on SCHED_IDLE (they run only on a CPU
    that would otherwise idle: the vCPU never halts, every other thread preempts them)."""
    code = "while True: pass"
    prefix = ["chrt", "--idle", "0"] if policy == "idle" else []
    return [subprocess.Popen(prefix + [sys.executable, "-c", code]) for _ in range(n)]


SPEED_PROBE = """
import json, sys, time
out, end = [], time.time() + float(sys.argv[2])
while time.time() < end:
    c0 = time.thread_time_ns()
    s = 0
    for i in range(20000):
        s += i * i
    out.append((time.time_ns(), (time.thread_time_ns() - c0) / 1e3))
    time.sleep(0.02)
json.dump(out, open(sys.argv[1], "w"))
"""


def start_speed_probe(path: pathlib.Path, seconds: float):
    """The speed probe (module docstring) for ``seconds``, writing [(time ns, µs of CPU)]."""
    return subprocess.Popen([sys.executable, "-c", SPEED_PROBE, str(path), str(seconds)])


def speed_per_second(path: pathlib.Path, t0_ns: int, seconds: int):
    """Median µs of CPU of the probe's work per second of the window (None: no reading)."""
    import json as _json
    sp = np.array(_json.load(open(path)), dtype=float).reshape(-1, 2)
    sec = ((sp[:, 0] - t0_ns) // 1e9).astype(int)
    return [float(np.median(sp[sec == k, 1])) if np.any(sec == k) else None
            for k in range(seconds)]


def per_second(rec: np.ndarray, period_ns: float):
    """(second index, samples, on time %) of a timing record (publish ns, latency ns)."""
    t0 = rec[0, 0]
    sec = ((rec[:, 0] - t0) // 1_000_000_000).astype(int)
    out = []
    for s in range(sec.max() + 1):
        sel = rec[sec == s]
        if len(sel) == 0:
            continue
        on = np.sum((sel[:, 1] >= 0) & (sel[:, 1] < period_ns))
        out.append((s, len(sel), 100.0 * on / len(sel)))
    return out


_LINE = re.compile(r"^\s*([\d.]+)\s+\[(\d+)\]\s+(.+?)\[(\d+)(?:/(\d+))?\]\s+([\d.]+)\s+([\d.]+)"
                   r"\s+([\d.]+)")


def timehist(perf_data: pathlib.Path):
    """Parsed ``perf sched timehist``: (time s, cpu, comm, tid, pid, wait ms, sch delay ms,
    run ms) per switch-out."""
    out = subprocess.run(["perf", "sched", "timehist", "-i", str(perf_data)],
                         capture_output=True, text=True)
    rows = []
    for line in out.stdout.splitlines():
        m = _LINE.match(line)
        if m:
            t, cpu, comm, a, b, wait, delay, run = m.groups()
            tid, pid = (int(b), int(a)) if b else (int(a), int(a))
            rows.append((float(t), int(cpu), comm.strip(), tid, pid, float(wait), float(delay),
                         float(run)))
    return rows


def _cpu_s(pids) -> dict:
    """utime + stime [s] of each node process (all its threads)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for name, pid in pids.items():
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        out[name] = (int(fields[11]) + int(fields[12])) / tick
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--hogs", type=int, default=0)
    parser.add_argument("--hog-policy", choices=("other", "idle"), default="other",
                        help="the hogs' scheduling: SCHED_OTHER, or SCHED_IDLE")
    parser.add_argument("--pin", default=None,
                        help="taskset CPU list for every thread of the three nodes, after lift-off")
    parser.add_argument("--perf", action="store_true")
    parser.add_argument("--speed", action="store_true",
                        help="measure the machine's speed per second beside the stack")
    parser.add_argument("--priority", type=int, default=None,
                        help="one realtime_priority for all three nodes (default: each node's "
                             "own, 50 / 51 / 52 by its stage)")
    parser.add_argument("--idle", action="store_true", help="do not levitate")
    parser.add_argument("--from-start", action="store_true",
                        help="hogs and perf from before the stack starts; the window is the "
                             "start-up (as maglev up, then a user, see it)")
    parser.add_argument("--param", action="append", default=[],
                        help="node.name=value, e.g. plant.answer_timeout_s=0.05")
    parser.add_argument("-o", "--output", type=pathlib.Path, default=None)
    args = parser.parse_args(argv)

    from maglev_tools import process

    import bench
    out_dir = args.output or pathlib.Path(tempfile.mkdtemp(prefix="maglev-rt-probe-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    domain = process.fresh_domain_id()
    timing_file = out_dir / "timing.npy"
    params = {"plant": {}, "controller": {}, "driver": {}}
    if args.priority is not None:
        for n in params:
            params[n]["realtime_priority"] = args.priority
    for p in args.param:
        key, value = p.split("=", 1)
        node, name = key.split(".", 1)
        params[node][name] = _value(value)
    stack = process.Stack(domain_id=domain, namespace="/bench", params=params, log_dir=out_dir)
    os.environ["MAGLEV_PLANT_TIMING_FILE"] = str(timing_file)
    hogs, perf, ros, speed = [], None, None, None
    offset_ns = time.time_ns() - time.monotonic_ns()
    if args.from_start:
        hogs = start_hogs(args.hogs, args.hog_policy)
        if args.perf:
            perf = subprocess.Popen(["perf", "sched", "record", "-a", "-k", "CLOCK_MONOTONIC",
                                     "-o", str(out_dir / "perf.data")],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(0.5)
    t0_ns = time.time_ns()
    try:
        stack.start()
        ros = bench._Rclpy(domain, "/bench")
        assert ros.client.wait_for_nodes(("plant", "controller", "driver"), timeout_s=60.0)
        ros.client.activate_driver(timeout_s=60.0)
        assert ros.wait_for_steps("/bench/pose/truth", timeout_s=60.0)
        if not args.idle:
            ros.client.levitate(timeout_s=30.0)
        pids = {n: p.pid for n, p in stack.processes.items()}
        if args.pin is not None:
            for pid in pids.values():
                subprocess.run(["taskset", "-a", "-p", "-c", args.pin, str(pid)], check=True,
                               stdout=subprocess.DEVNULL)
        if not args.from_start:
            time.sleep(1.5)
            hogs = start_hogs(args.hogs, args.hog_policy)
            if args.perf:
                perf = subprocess.Popen(["perf", "sched", "record", "-a", "-k",
                                         "CLOCK_MONOTONIC", "-o", str(out_dir / "perf.data")],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                time.sleep(0.5)
            t0_ns = time.time_ns()
        speed = (start_speed_probe(out_dir / "speed.json", args.seconds + 1.0) if args.speed
                 else None)
        cpu0, cpu_t0_ns = _cpu_s(pids), time.time_ns()
        time.sleep(args.seconds)
        t1_ns = time.time_ns()
        cpu1 = _cpu_s(pids)
        if perf is not None:
            perf.send_signal(signal.SIGINT)
            perf.wait(timeout=60)
        state = ros.client.lifecycle_state("driver", timeout_s=10.0)
    finally:
        if speed is not None:
            speed.wait(timeout=30)
        for h in hogs:
            h.kill()
        if ros is not None:
            ros.close()
        stack.stop()
    rec = np.load(timing_file)
    rec = rec[(rec[:, 0] >= t0_ns) & (rec[:, 0] < t1_ns)]
    period = 1e6
    lat = rec[:, 1]
    on = np.sum((lat >= 0) & (lat < period))
    n_cyc = max(1, int(np.sum(rec[:, 0] >= cpu_t0_ns)))  # the samples of the CPU's window
    print("CPU ms per cycle (plant / controller / driver): " + " / ".join(
        f"{1e3 * (cpu1[n] - cpu0[n]) / n_cyc:.3f}" for n in pids))
    print(f"driver after: {state}; samples {len(rec)}; on time {100.0 * on / len(rec):.2f} %; "
          f"unanswered {int(np.sum(lat < 0))}; "
          f"p50 {np.percentile(lat[lat >= 0], 50) / 1e3:.0f} us; p99 {np.percentile(lat[lat >= 0], 99) / 1e3:.0f} us")
    secs = per_second(rec, period)
    print("per second on time %: " + " ".join(f"{p:.1f}" for _, _, p in secs))
    log = (out_dir / "driver.log").read_text()
    print(f"driver: {log.count('not a fault')} zero-command gaps, "
          f"{log.count('watchdog tripped')} trips")
    json.dump({"pids": pids, "offset_ns": offset_ns, "t0_ns": t0_ns, "t1_ns": t1_ns},
              open(out_dir / "probe.json", "w"))
    if speed is not None:
        cost = speed_per_second(out_dir / "speed.json", t0_ns, len(secs))
        pairs = [(p, c) for (_, _, p), c in zip(secs, cost) if c is not None]
        good = [c for p, c in pairs if p >= 99.9]
        bad = [c for p, c in pairs if p < 99.5]
        print("speed probe (µs of CPU for its fixed work) per second: "
              + " ".join(f"{c:.0f}" if c is not None else "-" for c in cost))
        if len(pairs) > 2:
            r = np.corrcoef([p for p, _ in pairs], [c for _, c in pairs])[0, 1]
            print(f"seconds at >= 99.9 % on time: probe median {np.median(good):.0f} µs "
                  f"({len(good)} s); below 99.5 %: "
                  + (f"{np.median(bad):.0f} µs ({len(bad)} s)" if bad else "none")
                  + f"; correlation of on-time share and probe cost {r:.2f}")
    if perf is None:
        return 0
    # the nodes' threads
    tids = {}
    for name, pid in pids.items():
        for tid in os.listdir(f"/proc/{pid}/task") if os.path.isdir(f"/proc/{pid}/task") else []:
            tids[int(tid)] = name
    rows = timehist(out_dir / "perf.data")
    node_rows = [r for r in rows if r[4] in pids.values()]
    by_pid = {pid: name for name, pid in pids.items()}
    late = rec[(lat < 0) | (lat >= period)]
    print(f"{len(late)} late or unanswered samples; perf rows {len(rows)}, node rows "
          f"{len(node_rows)}")
    # for each late sample: node switch-ins with a large scheduling delay inside its window
    blame = Counter()
    for t_pub, l in late[:400]:
        t_a = (t_pub - offset_ns) * 1e-9
        t_b = t_a + (l if l >= 0 else 20e6) * 1e-9
        worst = None
        for r in node_rows:
            t, cpu, comm, tid, pid, wait, delay, run = r
            start = t - run * 1e-3  # the switch-in
            if t_a <= start <= t_b and (worst is None or delay > worst[6]):
                worst = r
        if worst is not None and worst[6] > 0.2:
            t, cpu, comm, tid, pid, wait, delay, run = worst
            # who ran on that cpu just before
            others = [r for r in rows if r[1] == cpu and t - run * 1e-3 - delay * 1e-3 <= r[0]
                      <= t - run * 1e-3 and r[4] not in pids.values()]
            who = Counter(o[2] for o in others)
            blame[(by_pid[pid], comm, tuple(sorted(who)))] += 1
        else:
            blame[("no scheduling delay > 0.2 ms", "", ())] += 1
    for k, v in blame.most_common(20):
        print(v, k)
    delays = defaultdict(list)
    for r in node_rows:
        delays[(by_pid[r[4]], r[2])].append(r[6])
    print("scheduling delay per node thread (ms): p50 / p99 / max / n")
    for k, d in sorted(delays.items()):
        d = np.array(d)
        print(f"  {k}: {np.median(d):.3f} / {np.percentile(d, 99):.3f} / {d.max():.3f} / {len(d)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
