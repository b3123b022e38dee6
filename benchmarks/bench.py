"""Benchmarks (not tests): speed is measured here, reported, never asserted.

``maglev bench [--json] [--quick]`` (``python benchmarks/bench.py``, ``make bench``) measures,
in one run on one machine, the stack against the best the middleware and the numerics can do:

- ``machine``: CPU model, cores, RAM, Python, rclpy / rmw versions, load before and after;
- ``ring``: the baseline, three rclpy processes passing one 14-double Float64MultiArray around a
  ring (``ring``) the leanest way rclpy allows, as CDR bytes (what the stack's
  nodes do on the loop path): round trips per second, latency p50 / p99; for comparison
  ``ring_messages`` (the same wait with message objects), ``ring_stock_executor`` and
  ``ring_events_executor`` (rclpy's experimental EventsExecutor, CDR bytes); what
  bounds the stack's figures: the ring carrying the stack's per-cycle topics
  (``ring_stack_topics``) and the lockstep stack's topics and clock (``ring_lockstep_topics``),
  free running, and the stack-shaped ring paced at 1 and 2 kHz, alone
  (``paced_stack_topics_1khz`` / ``_2khz``: on-time share and the CPU of its three processes
  per cycle) -- the stack's cycle without its numerics and its own Python (``ring.py``);
- ``realtime_1khz``, ``realtime_2khz``: the three-node stack in real time (plant, controller and
  driver ``rate_hz``), levitating: achieved sample rate, ``on_time_pct`` (share of Hall samples
  whose delivered-current answer arrived less than one period after the sample, i.e. before the
  next sample is due), ``latency_p50_us`` / ``latency_p99_us`` from a Hall sample to its delivered
  current, CPU and peak RSS per node. The plant measures this itself (``maglev_sim.plant_node``,
  "Loop timing": publish time of sample k, rmw reception time of the first delivered-current
  message after it) and writes every sample to ``MAGLEV_PLANT_TIMING_FILE``; no 1 kHz observer
  process steals CPU. Beside them, per window and per second, the host's steal
  (``host_steal_ms_per_s_windows``, ``per_second_steal_ms``: the time the VM's host took its
  vCPUs away, ``maglev_tools.host``) and the on-time share of the seconds it stole less than a
  tick in (``on_time_pct_quiet_host_seconds``, ``quiet_host_seconds``);
- ``lockstep``: cycles per second of the three-node stack in lockstep mode and ``ratio_to_raw``
  against the ring (``bound_ratio_to_raw``: the lockstep-shaped ring's);
- ``offline``: ``maglev_experiments.closed_loop.ClosedLoop`` (nonlinear plant, 1 kHz, its compiled
  driver) ``realtime_factor`` and ``speedup_vs_solve_ivp`` against scipy's solve_ivp
  integrating the same closed loop (continuous plant between samples on the same compiled force
  code, ``maglev_sim.plant.derivatives``, zero-order-hold controller) to the same accuracy;
  under ``cycle_by_cycle``, the loop driven from Python one cycle at a time;
- ``micro``: the plant step, the Hall chain, the controller's cycle and the offline cycle,
  through their Python methods and as the compiled functions (median per call over batches);
- ``goals``: each figure beside its goal.

The figures go to ``BENCHMARKS.md`` (between its ``bench:begin`` / ``bench:end`` markers; the
prose around them is kept) and, with ``--json``, to stdout. ``--quick`` runs every part briefly
(seconds; the harness check, not a measurement) and writes a file only with ``--output``.
Every process it starts runs in its own ROS_DOMAIN_ID with localhost discovery.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import pathlib
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from maglev_ros import scheduling
from maglev_tools import host

GOALS = {
    "realtime_1khz.on_time_pct": (">=", 99.9),
    "realtime_1khz.latency_p99_us": ("<=", 1000.0),
    "realtime_1khz.nodes_cpu_ms_per_cycle": ("<=", 0.5),
    "realtime_1khz.own_cpu_ms_per_cycle": ("<=", 0.1),
    "realtime_1khz.display.on_time_pct_on_minus_off": (">=", -0.1),
    "realtime_2khz.on_time_pct": (">=", 99.0),
    "multihost.on_time_pct": (">=", 99.9),
    "multihost.on_time_pct_minus_localhost": (">=", -0.1),
    "lockstep.ratio_to_raw": (">=", 0.6),
    "offline.realtime_factor": (">=", 100.0),
    "offline.speedup_vs_solve_ivp": (">=", 10.0),
    "micro.lqg_cycle_extra_us": ("<=", 10.0),
    "realtime_2khz_one_process.on_time_pct": (">=", 99.9),
    "lockstep_one_process.cycles_per_s": (">=", 6000.0),
}
#: this directory (the ``bench`` and ``ring`` modules, for a child process that imports them)
HERE = pathlib.Path(__file__).resolve().parent
MARK_BEGIN = "<!-- bench:begin (written by `maglev bench`; edit outside the markers) -->"
MARK_END = "<!-- bench:end -->"


def _log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


# --- micro benchmarks (the plant step) ---------------------------------------------------------

def _per_call_us(fn: Callable[[], None], calls: int, batches: int,
                 per_call: int = 1) -> Dict[str, float]:
    """Median / min / max µs per unit over batches of ``calls`` calls, each call doing
    ``per_call`` units (steps, cycles)."""
    fn()  # warm up
    samples = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / (calls * per_call) * 1e6)
    return {"median_us": statistics.median(samples), "min_us": min(samples),
            "max_us": max(samples), "calls": calls * batches * per_call}


def plant_step(calls: int, batches: int) -> Dict[str, float]:
    """One 1 ms step of the nonlinear plant (voltage drive, 1 substep), hovering."""
    from maglev_sim.plant import Plant

    plant = Plant()
    plant.reset(np.zeros(6))
    trim = plant.trim_currents()
    rng = np.random.default_rng(0)
    currents = [trim + 1e-3 * rng.standard_normal(14) for _ in range(16)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % 16
        plant.step(currents[k[0]], 1e-3)
    return _per_call_us(step, calls, batches)


def plant_step_compiled(calls: int, batches: int) -> Dict[str, float]:
    """The same step as the compiled function itself (``maglev_sim.plant.step`` on the plant's
    arrays, what ``Plant.step`` calls after checking its input), per call from Python."""
    from maglev_sim import plant as physics
    from maglev_sim.plant import Plant

    plant = Plant()
    plant.reset(np.zeros(6))
    x0 = plant.x.copy()
    rng = np.random.default_rng(0)
    trim = plant.trim_currents()
    currents = [trim + 1e-3 * rng.standard_normal(14) for _ in range(16)]
    w, pk, k = plant.work, plant.consts, [0]

    def step():
        k[0] = (k[0] + 1) % 16
        if k[0] == 0:
            plant.x[:] = x0
        physics.step(plant.x, pk, currents[k[0]], plant.disturbance, 1, 1e-3, w.rot, w.geo,
                     w.offsets, w.currents, w.wrench)
    return _per_call_us(step, calls, batches)


def hall_measure_and_invert(calls: int, batches: int) -> Dict[str, float]:
    """Six Hall outputs from the plant's pose plus their exact inversion to gaps."""
    from maglev_sim.plant import Plant

    plant = Plant()
    plant.reset(np.zeros(6))

    def once():
        plant.hall.gaps(plant.hall_voltages())
    return _per_call_us(once, calls, batches)


def controller_update(calls: int, batches: int) -> Dict[str, float]:
    """One cycle of the control core with its output objects (``Controller.update``: Hall
    volts -> pose -> six I-PD -> 14 currents), holding."""
    from maglev_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop()
    loop.levitate(settle_s=0.1)
    volts = loop.plant.hall_voltages()
    ctrl = loop.controller
    return _per_call_us(lambda: ctrl.update(volts, 1e-3), calls, batches)


def controller_cycle(calls: int, batches: int, law: str = "ipd") -> Dict[str, float]:
    """The controller node's cycle: the same in one compiled call (``Controller.cycle``), with
    the control law ``law`` (the model-based filter runs under both)."""
    from maglev_control.controller import ControllerConfig
    from maglev_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop(controller_config=ControllerConfig(law=law))
    loop.levitate(settle_s=0.1)
    volts = loop.plant.hall_voltages()
    ctrl = loop.controller
    return _per_call_us(lambda: ctrl.cycle(volts, 1e-3), calls, batches)


def controller_cycle_lqg(calls: int, batches: int) -> Dict[str, float]:
    """``controller_cycle`` with the model-based law (``control_law: lqg``)."""
    return controller_cycle(calls, batches, law="lqg")


def closed_loop_cycle(calls: int, batches: int) -> Dict[str, float]:
    """One 1 ms cycle of the offline closed loop, cycle by cycle (``ClosedLoop.cycle``: the
    plant, Hall, controller and amplifier functions called from Python, with the record)."""
    from maglev_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop()
    loop.levitate(settle_s=0.1)
    return _per_call_us(loop.cycle, calls, batches)


def closed_loop_cycle_compiled(calls: int, batches: int) -> Dict[str, float]:
    """One cycle of the same loop in its compiled driver (``ClosedLoop.run``, 100 cycles per
    call, the figure per cycle)."""
    from maglev_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop()
    loop.levitate(settle_s=0.1)
    per = 100
    return _per_call_us(lambda: loop.run(per * loop.dt_s), max(1, calls // per), batches, per)


BENCHMARKS = {"plant_step_1ms": plant_step, "plant_step_1ms_compiled": plant_step_compiled,
              "hall_measure_invert": hall_measure_and_invert,
              "controller_update": controller_update, "controller_cycle": controller_cycle,
              "controller_cycle_lqg": controller_cycle_lqg,
              "closed_loop_cycle": closed_loop_cycle,
              "closed_loop_cycle_compiled": closed_loop_cycle_compiled}


def micro(calls: int = 2000, batches: int = 5) -> Dict[str, object]:
    """Every micro benchmark, and ``lqg_cycle_extra_us``: what the model-based law's compiled
    cycle costs beyond the I-PD's (their medians, in the same run)."""
    out: Dict[str, object] = {name: fn(calls, batches) for name, fn in BENCHMARKS.items()}
    out["lqg_cycle_extra_us"] = round(out["controller_cycle_lqg"]["median_us"]
                                      - out["controller_cycle"]["median_us"], 2)
    return out


# --- the machine -------------------------------------------------------------------------------

def _dist_version(*names: str) -> Optional[str]:
    from importlib import metadata
    for n in names:
        try:
            return metadata.version(n)
        except metadata.PackageNotFoundError:
            continue
    return None


def _cpu_times() -> List[int]:
    with open("/proc/stat") as f:
        return [int(v) for v in f.readline().split()[1:]]


def machine() -> Dict[str, object]:
    info: Dict[str, object] = {"cpu_model": platform.processor() or platform.machine()}
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
        m = re.search(r"^model name\s*:\s*(.+)$", text, re.M)
        if m:
            info["cpu_model"] = m.group(1).strip()
        m = re.search(r"^cpu MHz\s*:\s*(.+)$", text, re.M)
        if m:
            info["cpu_mhz"] = float(m.group(1))
    except OSError:
        pass
    info["cores"] = os.cpu_count()
    try:
        info["cores_usable"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    try:
        with open("/proc/meminfo") as f:
            kb = int(re.search(r"MemTotal:\s+(\d+)", f.read()).group(1))
        info["ram_gib"] = round(kb / 2 ** 20, 1)
    except (OSError, AttributeError):
        pass
    info["os"] = f"{platform.system()} {platform.release()}"
    info["python"] = platform.python_version()
    info["rclpy"] = _dist_version("ros-jazzy-rclpy", "ros-rclpy", "rclpy")
    info["rmw_implementation"] = os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)")
    info["rmw_fastrtps_cpp"] = _dist_version("ros-rmw-fastrtps-cpp")
    info["fastdds"] = _dist_version("ros-fastrtps")
    info["numpy"] = np.__version__
    info["scipy"] = _dist_version("scipy")
    from maglev_tools import process
    stack_env = process.ros_environment(0)  # what the stacks and the ring run with
    fastdds_env = {k: v for k, v in stack_env.items()
                   if k.startswith(("FASTDDS_", "FASTRTPS_", "RMW_FASTRTPS_"))
                   or k == "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    if "FASTRTPS_DEFAULT_PROFILES_FILE" in fastdds_env:  # the path says nothing on another clone
        fastdds_env["FASTRTPS_DEFAULT_PROFILES_FILE"] = pathlib.Path(
            fastdds_env["FASTRTPS_DEFAULT_PROFILES_FILE"]).name
    if fastdds_env:
        info["fastdds_environment"] = fastdds_env
    info["load_average"] = list(os.getloadavg())
    return info


# --- process figures ---------------------------------------------------------------------------

def _proc_cpu_s(pid: int) -> Optional[float]:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _pids_cpu_s(pids) -> Optional[float]:
    """utime + stime [s] of every thread of these processes, None if one is gone."""
    vals = [_proc_cpu_s(pid) for pid in pids]
    return None if any(v is None for v in vals) else sum(vals)


def _peak_rss_mib(pid: int) -> Optional[float]:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return None


def _pct(sorted_values, q: float) -> Optional[float]:
    n = len(sorted_values)
    if n == 0:
        return None
    return float(sorted_values[min(n - 1, int(math.ceil(q / 100.0 * n)) - 1 if q > 0 else 0)])


# --- the three-node stack ----------------------------------------------------------------------

class _Rclpy:
    """rclpy in its own context in the stack's domain (for the lifecycle and Trigger calls)."""

    def __init__(self, domain_id: int, namespace: str):
        import rclpy
        from maglev_bringup import environment
        from maglev_tools import process
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        environment.transport(os.environ)  # as the stack's processes (process.ros_environment)
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.client = process.Client("maglev_bench", namespace=namespace, context=self.context)

    def wait_for_steps(self, topic: str, timeout_s: float = 60.0) -> bool:
        """Spin until a message of ``topic`` arrives (best effort, polled): the plant steps.
        A node is in the graph as soon as it is created; its model takes a moment to build,
        and the loop to connect."""
        from maglev_tools import introspect
        graph_ = introspect.Graph(self.client)
        deadline = time.monotonic() + timeout_s
        obs = None
        while obs is None:
            try:
                obs = graph_.observe(topic, raw=True)  # waits a few seconds for the topic
            except introspect.GraphError:
                if time.monotonic() > deadline:
                    return False
        try:
            return self.client.spin_until(lambda: any(True for _ in obs.take()),
                                          max(0.0, deadline - time.monotonic()))
        finally:
            obs.close()

    def close(self) -> None:
        self.client.close()
        self.rclpy.try_shutdown(context=self.context)


def _window_figures(rec: np.ndarray, t0_ns: int, t1_ns: int, period_ns: float) -> dict:
    """The loop's figures over the samples published in [t0_ns, t1_ns) of a timing record
    (publish time [ns], latency [ns], -1: unanswered), and per second of the window."""
    sel = rec[(rec[:, 0] >= t0_ns) & (rec[:, 0] < t1_ns)]
    window_s = (t1_ns - t0_ns) * 1e-9
    lat = sel[:, 1]
    answered = np.sort(lat[lat >= 0]) * 1e-3
    n = len(sel)
    on = (lat >= 0) & (lat < period_ns)
    out = {"start_unix_s": round(t0_ns * 1e-9, 3), "seconds": round(window_s, 3),
           "samples": int(n),
           "achieved_rate_hz": round(n / window_s, 1),
           "unanswered": int(np.count_nonzero(lat < 0)),
           "on_time_pct": round(100.0 * np.count_nonzero(on) / n, 3) if n else None,
           "latency_p50_us": _round(_pct(answered, 50)),
           "latency_p99_us": _round(_pct(answered, 99)),
           "latency_p999_us": _round(_pct(answered, 99.9)),
           "latency_max_us": _round(float(answered[-1]) if len(answered) else None)}
    per_s, p99_s, index = [], [], []
    sec = (sel[:, 0] - t0_ns) // 1_000_000_000
    for k in range(int(window_s)):
        m = sec == k
        if np.any(m):
            index.append(k)  # the window's second k: a second without samples has no share
            per_s.append(100.0 * np.count_nonzero(on[m]) / np.count_nonzero(m))
            a = np.sort(lat[m][lat[m] >= 0]) * 1e-3
            p99_s.append(_pct(a, 99) if len(a) else None)
    out["per_second_on_time_pct"] = [round(v, 2) for v in per_s]
    out["per_second_index"] = index
    out["per_second_latency_p99_us"] = [_round(v) for v in p99_s]
    return out


def _window_steal_ms(t0_ns: int, seconds: float) -> List[Optional[float]]:
    """Sleep through a window that began at ``t0_ns`` (time.time_ns), reading the host's steal
    at each whole second of it: the steal of every second [ms, over all CPUs], aligned with
    ``_window_figures``' seconds."""
    samples = [host.read_steal_s()]
    for k in range(1, int(seconds) + 1):
        time.sleep(max(0.0, (t0_ns + k * 1_000_000_000 - time.time_ns()) * 1e-9))
        samples.append(host.read_steal_s())
    time.sleep(max(0.0, (t0_ns + int(seconds * 1e9) - time.time_ns()) * 1e-9))
    return host.steal_ms_per_interval(samples)


def _quiet_host_share(windows: List[dict]):
    """``host.share_by_steal`` over the windows' seconds: each second's on-time share beside the
    steal of the same second of its window (``per_second_index``: a second without samples has
    no share, and the seconds after it keep their own steal)."""
    return host.share_by_steal(
        [(p, w["per_second_steal_ms"][k]) for w in windows
         for p, k in zip(w["per_second_on_time_pct"], w["per_second_index"])
         if k < len(w["per_second_steal_ms"])])


def _display_halves(windows: List[dict]) -> dict:
    """The windows with the display topics on against those with them off: the mean on-time
    share, the nodes' CPU per cycle and the host's steal of each half, and the differences."""
    def mean(key, on):
        vals = [w[key] for w in windows if w.get("display") is on and w.get(key) is not None]
        return round(sum(vals) / len(vals), 3) if vals else None
    out = {}
    for key in ("on_time_pct", "nodes_cpu_ms_per_cycle", "host_steal_ms_per_s"):
        on, off = mean(key, True), mean(key, False)
        out[f"{key}_on"], out[f"{key}_off"] = on, off
        out[f"{key}_on_minus_off"] = (round(on - off, 3) if on is not None and off is not None
                                      else None)
    return out


def _summary(windows: List[dict], prefix: str = "") -> dict:
    """Figures over the windows: the worst window's on-time share and the worst p99, every
    window's share, and the per-second distribution over all windows."""
    per_s = [v for w in windows for v in w["per_second_on_time_pct"]]
    p99_s = [v for w in windows for v in w["per_second_latency_p99_us"] if v is not None]
    shares = [w["on_time_pct"] for w in windows if w["on_time_pct"] is not None]
    srt = sorted(per_s)
    return {f"{prefix}on_time_pct": min(shares) if shares else None,
            f"{prefix}on_time_pct_windows": shares,
            f"{prefix}latency_p99_us": max((w["latency_p99_us"] for w in windows
                                            if w["latency_p99_us"] is not None), default=None),
            f"{prefix}on_time_pct_per_s_min": round(srt[0], 2) if srt else None,
            f"{prefix}on_time_pct_per_s_p5": round(_pct(srt, 5), 2) if srt else None,
            f"{prefix}on_time_pct_per_s_median": round(_pct(srt, 50), 2) if srt else None,
            f"{prefix}worst_second_latency_p99_us": max(p99_s) if p99_s else None}


def run_stack(rate_hz: float = 1000.0, seconds: float = 10.0, lockstep: bool = False,
              levitate: bool = True, settle_s: float = 1.0, windows: int = 1,
              baseline: bool = False, one_process: bool = False,
              log_dir: Optional[pathlib.Path] = None,
              alternate_display: bool = False,
              controller_elsewhere: Sequence[str] = ()) -> Dict[str, object]:
    """Start plant, controller and driver (own domain, namespace /bench), activate the driver,
    levitate, let it settle, measure ``windows`` consecutive windows of ``seconds`` of wall
    time, stop; the plant's timing file and /proc give the figures. With ``baseline``, the
    paced ring (``ring.paced``: three processes, one round trip per tick, no numerics, the
    nodes' scheduling) runs in the same windows, beside the stack, in its own domain.
    ``one_process``: the three nodes in one process and one thread (maglev_ros.container);
    in lockstep the plant then steps from the start and the body is levitated by service.
    ``alternate_display``: the display topics (maglev_ros.display) on in the even windows and
    off in the odd ones (the plant's and the controller's ``display.enabled``, set between
    windows), and the figures of both halves (``display_on`` / ``display_off``).
    ``controller_elsewhere``: the command prefix that runs the controller on another host
    (``run_multihost``)."""
    from maglev_tools import process

    domain = process.fresh_domain_id()
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="maglev-bench-"))
    timing_file = tmp / "plant_timing.npy"
    params = {"plant": {"rate_hz": float(rate_hz)},
              "controller": {"rate_hz": float(rate_hz)},
              # 100 ms instead of 20 ms: a scheduling stall of the shared machine must not trip
              # the watchdog in the middle of a measurement (it does not change the loop)
              "driver": {"rate_hz": float(rate_hz), "command_timeout_s": 0.1}}
    staged = lockstep and not one_process  # the plant started once the driver is active
    if staged and levitate:
        params["controller"]["levitate_after_cycles"] = 50
    stack = process.Stack(domain_id=domain, lockstep=lockstep, namespace="/bench", params=params,
                          log_dir=log_dir or tmp, one_process=one_process,
                          elsewhere={"controller": list(controller_elsewhere)}
                          if controller_elsewhere else {})
    saved = os.environ.get("MAGLEV_PLANT_TIMING_FILE")
    os.environ["MAGLEV_PLANT_TIMING_FILE"] = str(timing_file)
    ros = ring_run = None
    out: Dict[str, object] = {"mode": "lockstep" if lockstep else "realtime",
                              "one_process": one_process, "rate_hz": float(rate_hz),
                              "domain_id": domain}
    spans = []
    try:
        if staged:
            stack.start(("controller", "driver"))
        else:
            stack.start()
        ros = _Rclpy(domain, "/bench")
        which = ("controller", "driver") if staged else ("plant", "controller", "driver")
        if not ros.client.wait_for_nodes(which, timeout_s=60.0):
            raise RuntimeError(f"the stack did not come up (logs in {stack.log_dir})")
        ros.client.activate_driver(timeout_s=60.0)
        if staged:
            stack.start(("plant",))
            if not ros.client.wait_for_nodes(("plant",), timeout_s=60.0):
                raise RuntimeError(f"the plant did not come up (logs in {stack.log_dir})")
        if not ros.wait_for_steps("/bench/pose/truth", timeout_s=60.0):
            raise RuntimeError(f"the plant did not start stepping (logs in {stack.log_dir})")
        levitated = False
        if levitate and not staged:
            r = ros.client.levitate(timeout_s=30.0)  # asked again while it has no sample yet
            if not r.success:
                raise RuntimeError(f"levitate refused: {r.message}")
            levitated = True
        elif levitate:
            levitated = True  # levitate_after_cycles
        if baseline:
            import ring
            ring_file = str(tmp / "ring_timing.npy")
            # the ring's ticks run from its connection until 1 s after the last window
            ring_run = ring.PacedRing(windows * seconds + settle_s + 1.5, rate_hz, ring_file,
                                      node_main_priority(), process.ros_environment(
                                          (domain + 49) % 100 + 1))  # a domain of its own
            try:
                ring_run.wait_ticking()  # its start-up is over before the windows begin
            except RuntimeError:
                ring_run = None  # collected: the error says why
                raise
        time.sleep(settle_s + (0.5 if levitate else 0.0))
        pids = {n: p.pid for n, p in stack.processes.items()}
        cpu0 = {n: _proc_cpu_s(pid) for n, pid in pids.items()}
        ring_cpu0 = _pids_cpu_s(ring_run.pids()) if ring_run is not None else None
        sys0 = _cpu_times()
        w0 = time.monotonic()
        steal = []  # the host's steal per second of each window [ms] (maglev_tools.host)
        window_cpu = []  # the nodes' CPU in each window [s]
        for k in range(windows):
            if alternate_display:
                for node in ("plant", "controller"):
                    ros.client.set_parameters(node, {"display.enabled": k % 2 == 0})
            c0 = [_proc_cpu_s(pid) for pid in pids.values()]
            t0_ns = time.time_ns()
            steal.append(_window_steal_ms(t0_ns, seconds))
            spans.append((t0_ns, time.time_ns()))
            c1 = [_proc_cpu_s(pid) for pid in pids.values()]
            window_cpu.append(sum(b - a for a, b in zip(c0, c1))
                              if None not in c0 + c1 else None)
        w1 = time.monotonic()
        sys1 = _cpu_times()
        cpu1 = {n: _proc_cpu_s(pid) for n, pid in pids.items()}
        ring_cpu1 = _pids_cpu_s(ring_run.pids()) if ring_run is not None else None
        wall = w1 - w0
        out["peak_rss_mib"] = {n: _peak_rss_mib(pid) for n, pid in pids.items()}
        # the nodes' realtime_priority as applied (SCHED_FIFO 50 / 51 / 52 by stage, or the normal scheduler)
        out["scheduling"] = {n: scheduling.describe(pid) for n, pid in pids.items()}
        cpu_s = {n: (cpu1[n] - cpu0[n]) if cpu0[n] is not None and cpu1[n] is not None else None
                 for n in pids}
        out["cpu_pct"] = {n: (round(100.0 * v / wall, 1) if v is not None else None)
                          for n, v in cpu_s.items()}
        busy = [b - a for a, b in zip(sys0, sys1)]
        total = sum(busy)
        idle = busy[3] + (busy[4] if len(busy) > 4 else 0)
        busy_pct = (round(100.0 * (total - idle) / total * (os.cpu_count() or 1), 1)
                    if total else None)
        nodes_pct = sum(v for v in out["cpu_pct"].values() if v is not None)
        # /proc/stat samples each CPU at the scheduler tick; a loop that phase-locks to the
        # tick (SCHED_FIFO nodes at 1 kHz) is missed and the figure falls below the nodes' own
        # (precise) CPU time: then it says nothing and is left out
        out["machine_busy_pct"] = (busy_pct if busy_pct is not None
                                   and busy_pct >= nodes_pct - 5.0 else None)
        out["levitated"] = levitated
        # "active" unless the watchdog tripped during the run (the figures are then suspect)
        out["driver_state_after"] = ros.client.lifecycle_state("driver", timeout_s=10.0)
    finally:
        if ros is not None:
            ros.close()
        # how the nodes ended on SIGINT (0; a negative code is the signal that ended one)
        out["exit_codes"] = stack.stop()
        ring_result = None
        if ring_run is not None:
            ring_result = ring_run.collect(timeout_s=120.0)
        if saved is None:
            os.environ.pop("MAGLEV_PLANT_TIMING_FILE", None)
        else:
            os.environ["MAGLEV_PLANT_TIMING_FILE"] = saved
    if not timing_file.is_file():
        raise RuntimeError(f"the plant wrote no timing file (logs in {stack.log_dir})")
    rec = np.load(timing_file)
    period_ns = 1e9 / rate_hz
    ws = [_window_figures(rec, a, b, period_ns) for a, b in spans]
    for w, ms in zip(ws, steal):
        w["per_second_steal_ms"] = ms
        known = [v for v in ms if v is not None]
        w["host_steal_ms_per_s"] = round(sum(known) / len(known), 1) if known else None
    for w, c in zip(ws, window_cpu):
        w["nodes_cpu_ms_per_cycle"] = round(1e3 * c / w["samples"], 3) if c and w["samples"] else None
    if alternate_display:
        for w, k in zip(ws, range(len(ws))):
            w["display"] = k % 2 == 0
        out["display"] = _display_halves(ws)
    out["windows"] = ws
    out["host_steal_ms_per_s_windows"] = [w["host_steal_ms_per_s"] for w in ws]
    out["on_time_pct_quiet_host_seconds"], out["quiet_host_seconds"] = _quiet_host_share(ws)
    for key in ("seconds", "samples", "achieved_rate_hz", "unanswered", "latency_p50_us",
                "latency_p999_us", "latency_max_us"):
        vals = [w[key] for w in ws if w[key] is not None]
        out[key] = (sum(vals) if key in ("seconds", "samples", "unanswered") else
                    round(min(vals), 1) if key == "achieved_rate_hz" else
                    max(vals) if vals else None) if vals else None
    out.update(_summary(ws))
    cycles = sum(w["samples"] for w in ws)
    total_cpu = sum(v for v in cpu_s.values() if v is not None)
    out["nodes_cpu_ms_per_cycle"] = round(1e3 * total_cpu / cycles, 3) if cycles else None
    if ring_result is not None:
        bw = [_window_figures(np.load(ring_file), a, b, period_ns) for a, b in spans]
        out["baseline_windows"] = [{k: w[k] for k in ("samples", "on_time_pct",
                                                      "latency_p99_us")} for w in bw]
        out.update(_summary(bw, prefix="baseline_"))
        ticks = sum(w["samples"] for w in bw)
        out["baseline_cpu_ms_per_cycle"] = (round(1e3 * (ring_cpu1 - ring_cpu0) / ticks, 3)
                                            if ticks and ring_cpu0 is not None
                                            and ring_cpu1 is not None else None)
        if out["baseline_cpu_ms_per_cycle"] is not None and out["nodes_cpu_ms_per_cycle"]:
            # what the stack's own code costs beyond the middleware's floor in the same run
            out["own_cpu_ms_per_cycle"] = round(out["nodes_cpu_ms_per_cycle"]
                                                - out["baseline_cpu_ms_per_cycle"], 3)
        out["baseline_per_second_on_time_pct"] = [v for w in bw
                                                  for v in w["per_second_on_time_pct"]]
        out["per_second_on_time_pct"] = [v for w in ws for v in w["per_second_on_time_pct"]]
    if lockstep:
        out["cycles_per_s"] = out["achieved_rate_hz"]
    if any(code != 0 for code in out["exit_codes"].values()):
        # a node that did not end cleanly: its log stays, and the end of it is reported
        out["log_dir"] = str(stack.log_dir)
        out["log_tails"] = {p.name: p.read_text(errors="replace")[-2000:]
                            for p in sorted(pathlib.Path(stack.log_dir).glob("*.log"))}
        return out
    try:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    except OSError:
        pass
    return out


def run_paced_alone(rate_hz: float, seconds: float, shape: str,
                    warmup_s: float = 2.0) -> Dict[str, object]:
    """The paced ring (``ring.paced``) alone, in ``shape`` (``ring.SHAPES``), for ``seconds``
    after it connected: the on-time figures and the CPU of its three processes per cycle. In
    the "stack" shape it is the stack's cycle without its numerics and its own Python (the
    same seven publishes, three takes, three wake-ups at the nodes' scheduling): what the
    middleware alone costs, the bound of ``nodes_cpu_ms_per_cycle`` and of the 2 kHz share."""
    import ring
    from maglev_tools import process
    with tempfile.TemporaryDirectory(prefix="maglev_paced_") as tmp:
        timing = str(pathlib.Path(tmp) / "timing.npy")
        # the window starts ``warmup_s`` after the ticks began and ends before they do
        run = ring.PacedRing(seconds + warmup_s + 1.0, rate_hz, timing, node_main_priority(),
                             process.ros_environment(process.fresh_domain_id()), shape=shape)
        try:
            run.wait_ticking()
            time.sleep(warmup_s)
            cpu0, t0 = _pids_cpu_s(run.pids()), time.time_ns()
            time.sleep(seconds)
            cpu1, t1 = _pids_cpu_s(run.pids()), time.time_ns()
        finally:
            run.collect(timeout_s=120.0)
        w = _window_figures(np.load(timing), t0, t1, 1e9 / rate_hz)
    return {"shape": shape, "rate_hz": rate_hz, "seconds": w["seconds"],
            "samples": w["samples"], "on_time_pct": w["on_time_pct"],
            "latency_p50_us": w["latency_p50_us"], "latency_p99_us": w["latency_p99_us"],
            "cpu_ms_per_cycle": (round(1e3 * (cpu1 - cpu0) / w["samples"], 3)
                                 if w["samples"] and cpu0 is not None and cpu1 is not None
                                 else None)}


def _scheduling_column(scheduling_: Dict[str, str], nodes) -> str:
    """The nodes' scheduling for the table: one value when all are alike, else per node in the
    table's node order."""
    values = [scheduling_[n] for n in nodes if n in scheduling_]
    if not values:
        return "–"
    return values[0] if len(set(values)) == 1 else " / ".join(values)


def node_main_priority() -> tuple:
    """The nodes' default realtime_priority, by stage (plant, controller, driver): the paced
    ring's origin and relays run with them."""
    p = scheduling.REALTIME_PRIORITIES
    return p["plant"], p["controller"], p["driver"]


def _round(v, nd: int = 1):
    return None if v is None else round(float(v), nd)


# --- offline: ClosedLoop against solve_ivp -----------------------------------------------------

#: atol per state component at tol = 1: position [m], quaternion, velocity [m/s], rate [rad/s]
_ATOL_SCALE = np.array([1e-3] * 3 + [1.0] * 4 + [1e-2] * 3 + [1.0] * 3)


def _ivp_run(loop, seconds: float, method: str, rtol: float, atol):
    """The closed loop with scipy's solve_ivp integrating the plant: per cycle, in the order of
    ``ClosedLoop.cycle``, the plant's sensing, the amplifiers, solve_ivp over the period on
    ``maglev_sim.plant.derivatives`` (the DKD step's own force code, f(x, u)) with the delivered
    currents held, then the controller's compiled cycle; the same state and noise stream.
    Returns (true pose per cycle, wall s, solve_ivp statistics)."""
    from scipy.integrate import solve_ivp

    from maglev_sim import plant as physics

    plant, ctrl, bank, dt = loop.plant, loop.controller, loop.amplifiers, loop.dt_s
    n = int(round(seconds / dt))
    pk, w = plant.consts, plant.work
    rot, geo, offs = np.empty(9), np.empty_like(w.geo), np.empty_like(w.offsets)
    cur, wr = np.empty_like(w.currents), np.empty(6)
    traj = np.empty((n, 6))
    stats = {"calls": 0, "nfev": 0, "seconds": 0.0}
    pending = np.array(loop._pending, dtype=float)
    delivered = np.zeros_like(pending)

    def fun(_t, y):
        dy = np.empty(13)
        if not physics.derivatives(y, pk, delivered, plant.disturbance, rot, geo, offs, cur, wr,
                                   dy):
            raise physics.DivergenceError("a magnet left its coil's force table")
        return dy

    t0 = time.perf_counter()
    for c in range(n):
        volts = plant.hall_voltages()
        bank.write(pending)
        bank.advance(dt)
        delivered[:] = bank.read()
        ts = time.perf_counter()
        sol = solve_ivp(fun, (0.0, dt), plant.x.copy(), method=method, rtol=rtol, atol=atol)
        y = sol.y[:, -1]
        y[3:7] /= math.sqrt(float(y[3:7] @ y[3:7]))
        plant.x[:] = y
        stats["calls"] += 1
        stats["nfev"] += sol.nfev
        stats["seconds"] += time.perf_counter() - ts
        if physics.diverged(plant.x, pk):
            raise plant.divergence(physics.DIVERGED)
        ctrl.cycle(volts, dt)
        pending[:] = ctrl.state.currents
        traj[c] = plant.pose()
    return traj, time.perf_counter() - t0, stats


def run_offline(seconds: float = 1.0, quick: bool = False) -> Dict[str, object]:
    """ClosedLoop (DKD plant step, 1 kHz, its compiled driver) against the same loop with
    solve_ivp for the plant, and the loop driven cycle by cycle from Python.

    All start from one levitated state (a deep copy: the same controller state, amplifier
    state and Hall-noise stream), step z by 100 um and hold for ``seconds``. Accuracy is judged
    against a reference solve_ivp run (DOP853, rtol 1e-10): the DKD loop's max deviation from it
    is the accuracy to match; solve_ivp (RK45) runs at the loosest tolerance of 1e-3, 1e-4, ...
    whose deviation is no larger, and is timed there."""
    from maglev_experiments.closed_loop import ClosedLoop, Record

    base = ClosedLoop()
    base.levitate(settle_s=0.2)
    base.record = Record()
    k_z = 2

    def prepare():
        loop = copy.deepcopy(base)
        loop.controller.set_setpoint({"z": 100e-6})
        return loop

    loop = prepare()
    t0 = time.perf_counter()
    loop.run(seconds)
    wall_dkd = time.perf_counter() - t0
    traj_dkd = np.array(loop.record.truth)
    loop_py = prepare()
    loop_py.compiled = False
    t0 = time.perf_counter()
    loop_py.run(seconds)
    wall_py = time.perf_counter() - t0
    traj_py = np.array(loop_py.record.truth)

    def ivp_run(method, rtol, atol_scale=1.0):
        return _ivp_run(prepare(), seconds, method, rtol, rtol * atol_scale * _ATOL_SCALE)

    ref_tol = 1e-8 if quick else 1e-10
    traj_ref, _, _ = ivp_run("DOP853", ref_tol, 1e-3)

    def deviation(traj):
        d = np.abs(traj - traj_ref)
        return float(d[:, :3].max()), float(d[:, 3:].max())

    dev_dkd = deviation(traj_dkd)
    chosen = None
    tried = []
    for tol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        traj, wall, stats = ivp_run("RK45", tol)
        dev = deviation(traj)
        tried.append({"rtol": tol, "max_dev_m": dev[0], "max_dev_rad": dev[1],
                      "wall_s": round(wall, 3), "nfev_per_cycle": stats["nfev"] / stats["calls"]})
        chosen = (tol, traj, wall, stats, dev)
        if dev[0] <= dev_dkd[0] and dev[1] <= dev_dkd[1]:
            break
    tol, traj_ivp, wall_ivp, stats, dev_ivp = chosen
    sim_s = len(traj_dkd) * base.dt_s
    between = np.abs(traj_dkd - traj_ivp)
    z_final = float(traj_dkd[-1, k_z])
    return {
        "sim_seconds": round(sim_s, 3), "experiment": "levitated, z step 100 um, hold",
        "closed_loop_wall_s": round(wall_dkd, 4),
        "realtime_factor": round(sim_s / wall_dkd, 2),
        "cycle_us": round(wall_dkd / len(traj_dkd) * 1e6, 2),
        "solve_ivp_method": "RK45", "solve_ivp_rtol": tol,
        "solve_ivp_atol": "rtol x (1e-3 m, 1 (quaternion), 1e-2 m/s, 1 rad/s)",
        "solve_ivp_wall_s": round(wall_ivp, 4),
        "solve_ivp_realtime_factor": round(sim_s / wall_ivp, 3),
        "solve_ivp_nfev_per_cycle": round(stats["nfev"] / stats["calls"], 2),
        "speedup_vs_solve_ivp": round(wall_ivp / wall_dkd, 2),
        "plant_integration_us": {"dkd": None, "solve_ivp": round(
            stats["seconds"] / stats["calls"] * 1e6, 1)},
        "reference": f"DOP853 rtol {ref_tol:g}",
        "max_deviation_from_reference": {
            "closed_loop_m": dev_dkd[0], "closed_loop_rad": dev_dkd[1],
            "solve_ivp_m": dev_ivp[0], "solve_ivp_rad": dev_ivp[1]},
        "max_deviation_closed_loop_vs_solve_ivp": {"m": float(between[:, :3].max()),
                                                   "rad": float(between[:, 3:].max())},
        "z_final_um": round(z_final * 1e6, 3),
        "solve_ivp_tolerances_tried": tried,
        "cycle_by_cycle": {
            "closed_loop_wall_s": round(wall_py, 4),
            "realtime_factor": round(sim_s / wall_py, 2),
            "max_deviation_from_compiled_driver_m": float(np.abs(traj_py - traj_dkd).max())},
    }


# --- everything --------------------------------------------------------------------------------

def _get(results: dict, dotted: str):
    v = results
    for k in dotted.split("."):
        if not isinstance(v, dict) or k not in v:
            return None
        v = v[k]
    return v


def goals(results: dict) -> Dict[str, Dict[str, object]]:
    out = {}
    for key, (op, target) in GOALS.items():
        v = _get(results, key)
        met = None if v is None else bool(v >= target if op == ">=" else v <= target)
        out[key] = {"value": v, "goal": f"{op} {target:g}", "met": met}
    return out


#: The highest loop rate ``max_rate`` tries [kHz], and the share on time it asks for [%].
MAX_RATE_TOP_KHZ = 10
MAX_RATE_HELD_PCT = 99.9


def max_rate(results: dict, one_process: bool, seconds: float, top_khz: int,
             levitate: bool = True, settle_s: float = 1.0) -> Dict[str, object]:
    """The highest loop rate, in steps of 1 kHz, at which the stack (in one process, or in
    three) holds ``MAX_RATE_HELD_PCT`` % of its answers on time over a window of ``seconds``:
    the 1 and 2 kHz parts already measured are read (their worst window), each higher rate is
    measured in one window, up to the first that fails or ``top_khz``."""
    suffix = "_one_process" if one_process else ""
    steps, held = [], 0
    for khz in range(1, top_khz + 1):
        g = results.get(f"realtime_{khz}khz{suffix}")
        if g is None:
            _log(f"max rate ({'one process' if one_process else 'three processes'}): "
                 f"{khz} kHz, one window of {seconds:g} s")
            g = run_stack(khz * 1000.0, seconds, levitate=levitate, settle_s=settle_s,
                          one_process=one_process)
        pct = g.get("on_time_pct")
        steps.append({"rate_hz": khz * 1000, "on_time_pct": pct})
        if pct is None or pct < MAX_RATE_HELD_PCT:
            break
        held = khz * 1000
    return {"max_rate_hz": held, "held_pct": MAX_RATE_HELD_PCT, "window_s": seconds,
            "steps": steps}


def run_multihost(rate_hz: float, seconds: float, windows: int, baseline: bool,
                  settle_s: float, levitate: bool) -> Dict[str, object]:
    """``run_stack`` with the rig (plant and driver, the bench's client and the paced ring) on
    one host and the controller on another: two network namespaces on a bridge
    (maglev_tools.netns), subnet discovery on maglev's UDP profile. This process cannot reach
    into a namespace, so ``run_stack`` runs in a child process on the rig's host and prints
    its figures; beside them the controller's link: bytes per cycle each way. Without the
    namespaces (not root, no ``ip``) the reason, as ``error``."""
    from maglev_tools import netns

    reason = netns.problem()
    if reason:
        return {"error": reason}
    kwargs = dict(rate_hz=rate_hz, seconds=seconds, windows=windows, baseline=baseline,
                  settle_s=settle_s, levitate=levitate)
    code = ("import json, sys\nsys.path.insert(0, sys.argv[1])\nimport bench\n"
            "r = bench.run_stack(**json.loads(sys.argv[2]), controller_elsewhere=sys.argv[3:])\n"
            "print(json.dumps(r))")
    with netns.Lan(("rig", "ctl")) as lan:
        env = {**lan.env("rig"), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        c0 = lan.counters("ctl")
        r = subprocess.run(lan.command("rig", [sys.executable, "-c", code, str(HERE),
                                               json.dumps(kwargs), *lan.command("ctl", [])]),
                           env=env, stdout=subprocess.PIPE, text=True,
                           timeout=windows * seconds + 600)
        c1 = lan.counters("ctl")
    if r.returncode != 0 or not r.stdout.strip():
        raise RuntimeError(f"multihost: the rig's run ended {r.returncode}: {r.stdout[-2000:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["hosts"] = "rig: plant, driver, client, paced ring; ctl: controller (namespaces, bridge)"
    cycles = out.get("samples") or 0
    # the whole run's traffic (start-up and settling too) over the measured cycles: an upper
    # figure of the loop's own bytes per cycle
    out["link_rx_bytes_per_cycle"] = round((c1[0] - c0[0]) / cycles) if cycles else None
    out["link_tx_bytes_per_cycle"] = round((c1[1] - c0[1]) / cycles) if cycles else None
    return out


def run_all(quick: bool = False, seconds: Optional[float] = None, parts=None,
            windows: Optional[int] = None, baseline: bool = True) -> Dict[str, object]:
    parts = set(parts or ("ring", "realtime_1khz", "realtime_2khz", "lockstep", "offline",
                          "micro", "realtime_1khz_one_process", "realtime_2khz_one_process",
                          "lockstep_one_process", "max_rate", "multihost"))
    rt_s = seconds if seconds is not None else (1.0 if quick else 60.0)
    n_win = windows if windows is not None else (1 if quick else 3)
    results: Dict[str, object] = {"quick": quick, "machine": machine()}
    t_start = time.monotonic()
    if "ring" in parts:
        import ring
        _log("ring (baseline: three rclpy processes, one 14-double message as CDR bytes)")
        results["ring"] = ring.run_ring(seconds=1.0 if quick else min(rt_s, 10.0),
                                        warmup_s=0.3 if quick else 1.0)
        if not quick:
            _log("ring with message objects")
            results["ring_messages"] = ring.run_ring(seconds=min(rt_s, 5.0), executor="lean")
            _log("ring with rclpy's SingleThreadedExecutor")
            results["ring_stock_executor"] = ring.run_ring(seconds=min(rt_s, 5.0),
                                                           executor="stock")
            _log("ring with rclpy's EventsExecutor (experimental)")
            results["ring_events_executor"] = ring.run_ring(seconds=min(rt_s, 5.0),
                                                            executor="events")
        # what bounds the stack's figures: the ring with the stack's topics, free running
        # (lockstep's bound) and paced at 1 and 2 kHz (CPU per cycle, the 2 kHz share)
        for shape in ("stack", "lockstep"):
            _log(f"ring in the {shape} shape (the {shape}'s topics, no numerics)")
            results[f"ring_{shape}_topics"] = ring.run_ring(
                seconds=1.0 if quick else min(rt_s, 10.0), warmup_s=0.3 if quick else 1.0,
                shape=shape)
        for rate in (1000.0, 2000.0):
            _log(f"paced ring alone in the stack shape at {rate:g} Hz")
            results[f"paced_stack_topics_{int(rate / 1000)}khz"] = run_paced_alone(
                rate, 1.0 if quick else min(rt_s, 30.0), "stack", 0.2 if quick else 2.0)
    for name, rate in (("realtime_1khz", 1000.0), ("realtime_2khz", 2000.0)):
        if name in parts:
            # the paced ring beside the 1 kHz run only: at 2 kHz the ring alone takes 0.8 of a
            # core, beside a stack that needs 1.6 of the two, and would measure their sum
            beside = baseline and rate == 1000.0
            _log(f"{name}: the stack in real time at {rate:g} Hz, {n_win} window(s) of {rt_s:g} s"
                 + (", beside the paced ring" if beside else ""))
            # at 1 kHz the display topics alternate on and off by window: what they cost
            results[name] = run_stack(rate, rt_s, levitate=not quick,
                                      windows=max(n_win, 2) if rate == 1000.0 else n_win,
                                      baseline=beside, settle_s=0.2 if quick else 1.0,
                                      alternate_display=rate == 1000.0)
    if "multihost" in parts:
        _log(f"multihost: the stack at 1 kHz with the controller on another host (network "
             f"namespaces), {n_win} window(s) of {rt_s:g} s" + (", beside the paced ring"
                                                                 if baseline else ""))
        m = run_multihost(1000.0, rt_s, n_win, baseline, 0.2 if quick else 1.0, not quick)
        local = _get(results, "realtime_1khz.on_time_pct")
        if m.get("on_time_pct") is not None and local is not None:
            m["on_time_pct_minus_localhost"] = round(m["on_time_pct"] - local, 3)
        results["multihost"] = m
    if "lockstep" in parts:
        _log(f"lockstep: the stack in lockstep for {min(rt_s, 20.0):g} s")
        r = run_stack(1000.0, min(rt_s, 20.0), lockstep=True, levitate=not quick,
                      settle_s=0.5 if quick else 1.0)
        ring_rate = _get(results, "ring.round_trips_per_s")
        r["ratio_to_raw"] = round(r["cycles_per_s"] / ring_rate, 3) if ring_rate else None
        shaped = _get(results, "ring_lockstep_topics.round_trips_per_s")
        # the same ratio for the ring that carries the lockstep stack's topics and clock:
        # the bound of ratio_to_raw with free numerics and free Python
        r["bound_ratio_to_raw"] = round(shaped / ring_rate, 3) if shaped and ring_rate else None
        # the stack against that ring: what its own work leaves of the middleware's rate
        r["ratio_to_lockstep_ring"] = round(r["cycles_per_s"] / shaped, 3) if shaped else None
        results["lockstep"] = r
    for name, rate in (("realtime_1khz_one_process", 1000.0),
                       ("realtime_2khz_one_process", 2000.0)):
        if name in parts:
            _log(f"{name}: the stack in one process in real time at {rate:g} Hz, {n_win} "
                 f"window(s) of {rt_s:g} s")
            results[name] = run_stack(rate, rt_s, levitate=not quick, windows=n_win,
                                      settle_s=0.2 if quick else 1.0, one_process=True)
    if "lockstep_one_process" in parts:
        _log(f"lockstep_one_process: the stack in one process in lockstep for "
             f"{min(rt_s, 20.0):g} s")
        results["lockstep_one_process"] = run_stack(
            1000.0, min(rt_s, 20.0), lockstep=True, levitate=not quick,
            settle_s=0.5 if quick else 1.0, one_process=True)
    if "max_rate" in parts:
        top = 3 if quick else MAX_RATE_TOP_KHZ
        for label, one in (("one_process", True), ("three_processes", False)):
            results[f"max_rate_{label}"] = search = max_rate(
                results, one, rt_s, top, levitate=not quick, settle_s=0.2 if quick else 1.0)
            results[f"max_rate_hz_{label}"] = search["max_rate_hz"]
    if "offline" in parts:
        _log("offline: ClosedLoop against solve_ivp")
        results["offline"] = run_offline(0.2 if quick else 1.0, quick=quick)
    if "micro" in parts:
        _log("micro benchmarks")
        results["micro"] = micro(200 if quick else 2000, 3 if quick else 5)
        if "offline" in results:
            results["offline"]["plant_integration_us"]["dkd"] = round(
                results["micro"]["plant_step_1ms_compiled"]["median_us"], 2)
    results["goals"] = goals(results)
    results["machine"]["load_average_after"] = list(os.getloadavg())
    results["bench_wall_s"] = round(time.monotonic() - t_start, 1)
    return results


# --- the report --------------------------------------------------------------------------------

def _f(v, fmt="{:.1f}") -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and not math.isfinite(v):
        return "–"
    return fmt.format(v) if isinstance(v, (int, float)) else str(v)


def figures_markdown(r: dict) -> str:
    m = r["machine"]
    lines = [f"Measured {time.strftime('%Y-%m-%d %H:%M')}"
             + (" with `--quick` (harness check, not a measurement)" if r.get("quick") else "")
             + f", {r.get('bench_wall_s', '?')} s.", "",
             "| machine | |", "|---|---|",
             f"| CPU | {m.get('cpu_model')} ({m.get('cores')} cores, {m.get('cores_usable', '?')} "
             "usable) |",
             f"| RAM | {m.get('ram_gib')} GiB |", f"| OS | {m.get('os')} |",
             f"| Python | {m.get('python')} |",
             f"| rclpy / rmw | rclpy {m.get('rclpy')}, {m.get('rmw_implementation')}, "
             f"rmw_fastrtps_cpp {m.get('rmw_fastrtps_cpp')}, Fast DDS {m.get('fastdds')} |",
             f"| numpy / scipy | {m.get('numpy')} / {m.get('scipy')} |",
             f"| load average before / after | "
             f"{', '.join(f'{x:.2f}' for x in m.get('load_average', []))} / "
             f"{', '.join(f'{x:.2f}' for x in m.get('load_average_after', []))} |"]
    if m.get("fastdds_environment"):
        lines.append(f"| Fast DDS environment | `{m['fastdds_environment']}` |")
    lines += ["", "| goal | value | target | met |", "|---|---|---|---|"]
    for k, g in r.get("goals", {}).items():
        fmt = ("{:.2f}" if k.endswith("_pct") else "{:.3f}" if isinstance(g["value"], float)
               and abs(g["value"]) < 10 else "{:.1f}")  # 99.96 % must not read 100.0
        lines.append(f"| `{k}` | {_f(g['value'], fmt)} "
                     f"| {g['goal']} | {'yes' if g['met'] else ('no' if g['met'] is False else '–')} |")
    rings = [(k, r[k]) for k in ("ring", "ring_messages", "ring_stock_executor",
                                 "ring_events_executor") if k in r]
    if rings:
        kinds = {"raw": "`ring`: lean wait, CDR bytes (the baseline)",
                 "lean": "`ring_messages`: lean wait, message objects",
                 "stock": "`ring_stock_executor`: SingleThreadedExecutor, message objects",
                 "events": "`ring_events_executor`: rclpy.experimental.EventsExecutor, "
                           "CDR bytes"}
        lines += ["", "Baseline ring (3 processes, 3 hops, one Float64MultiArray of 14 doubles, "
                  "reliable keep-last 10 writers, best-effort readers):", "",
                  "| ring | round trips/s | p50 µs | p99 µs | max µs | lost |",
                  "|---|---|---|---|---|---|"]
        for k, g in rings:
            lines.append(f"| {kinds.get(g['executor'], g['executor'])} | "
                         f"{_f(g['round_trips_per_s'], '{:.0f}')} | "
                         f"{_f(g['latency_p50_us'], '{:.0f}')} | {_f(g['latency_p99_us'], '{:.0f}')} | "
                         f"{_f(g['latency_max_us'], '{:.0f}')} | {g['lost']} |")
    shaped = [(k, r[k]) for k in ("ring_stack_topics", "ring_lockstep_topics") if k in r]
    paced = [(k, r[k]) for k in ("paced_stack_topics_1khz", "paced_stack_topics_2khz") if k in r]
    if shaped or paced:
        base = _get(r, "ring.round_trips_per_s")
        lines += ["", "The ring carrying the stack's topics, without the stack's numerics and "
                  "Python (`benchmarks/ring.py` shapes; each process publishes what the node "
                  "in its place publishes every cycle, to topics nobody subscribes to; "
                  "`lockstep`: and a clock to both relays, which they take first): what the "
                  "middleware alone costs the stack's cycle.", "",
                  "| ring | round trips/s | ratio to `ring` | p50 µs | p99 µs |",
                  "|---|---|---|---|---|"]
        for k, g in shaped:
            ratio = g["round_trips_per_s"] / base if base else None
            lines.append(f"| `{k}` (free running) | {_f(g['round_trips_per_s'], '{:.0f}')} | "
                         f"{_f(ratio, '{:.3f}')} | {_f(g['latency_p50_us'], '{:.0f}')} | "
                         f"{_f(g['latency_p99_us'], '{:.0f}')} |")
        if paced:
            lines += ["", "| paced, alone | on time % | p50 µs | p99 µs | CPU ms per cycle |",
                      "|---|---|---|---|---|"]
            for k, g in paced:
                lines.append(f"| `{k}` ({g['seconds']:.0f} s) | "
                             f"{_f(g['on_time_pct'], '{:.2f}')} | "
                             f"{_f(g['latency_p50_us'], '{:.0f}')} | "
                             f"{_f(g['latency_p99_us'], '{:.0f}')} | "
                             f"{_f(g['cpu_ms_per_cycle'], '{:.3f}')} |")
    stacks = [(k, r[k]) for k in ("realtime_1khz", "realtime_2khz", "multihost", "lockstep")
              if k in r and "error" not in r[k]]
    if stacks:
        lines += ["", "The three-node stack (plant → controller → driver → plant; figures from the "
                  "plant's per-sample timing):", "",
                  "| run | nominal Hz | achieved Hz | on time % | p50 µs | p99 µs | p99.9 µs | "
                  "max µs | unanswered | CPU % plant / ctrl / driver | machine busy % | "
                  "peak RSS MiB plant / ctrl / driver | scheduling | driver after |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for k, g in stacks:
            cpu, rss = g.get("cpu_pct", {}), g.get("peak_rss_mib", {})
            nodes = ("plant", "controller", "driver")
            lines.append(
                f"| `{k}` | {_f(g['rate_hz'], '{:.0f}')} | {_f(g['achieved_rate_hz'])} | "
                f"{_f(g['on_time_pct'], '{:.2f}') if k != 'lockstep' else '–'} | "
                f"{_f(g['latency_p50_us'], '{:.0f}')} | {_f(g['latency_p99_us'], '{:.0f}')} | "
                f"{_f(g['latency_p999_us'], '{:.0f}')} | {_f(g['latency_max_us'], '{:.0f}')} | "
                f"{g['unanswered']} | {' / '.join(_f(cpu.get(n), '{:.0f}') for n in nodes)} | "
                f"{_f(g.get('machine_busy_pct'), '{:.0f}')} | "
                f"{' / '.join(_f(rss.get(n), '{:.0f}') for n in nodes)} | "
                f"{_scheduling_column(g.get('scheduling', {}), nodes)} | "
                f"{g.get('driver_state_after', '–')} |")
        rt = [(k, g) for k, g in stacks if g.get("windows") and k != "lockstep"]
        if rt:
            lines += ["", "Windows (the goals read the worst); the paced ring (three processes, "
                      "one round trip per tick, no numerics, the nodes' scheduling) ran beside "
                      "the stack in the same windows:", "",
                      "| run | window | display | on time % | p99 µs | nodes CPU ms/cycle "
                      "| ring on time % | ring p99 µs | host steal ms/s |",
                      "|---|---|---|---|---|---|---|---|---|"]
            for k, g in rt:
                base = g.get("baseline_windows") or [{}] * len(g["windows"])
                for i, (w, b) in enumerate(zip(g["windows"], base)):
                    shown = {True: "on", False: "off"}.get(w.get("display"), "on")
                    lines.append(f"| `{k}` | {i + 1} ({w['seconds']:.0f} s) | {shown} | "
                                 f"{_f(w['on_time_pct'], '{:.2f}')} | "
                                 f"{_f(w['latency_p99_us'], '{:.0f}')} | "
                                 f"{_f(w.get('nodes_cpu_ms_per_cycle'), '{:.3f}')} | "
                                 f"{_f(b.get('on_time_pct'), '{:.2f}')} | "
                                 f"{_f(b.get('latency_p99_us'), '{:.0f}')} | "
                                 f"{_f(w.get('host_steal_ms_per_s'))} |")
            lines += ["", "| run | per-second on time % min / p5 / median | worst second's p99 µs "
                      "| ring min / p5 / median | ring worst second p99 µs | CPU ms per cycle: "
                      "nodes / ring |", "|---|---|---|---|---|---|"]
            for k, g in rt:
                def dist(pre):
                    return " / ".join(_f(g.get(f"{pre}on_time_pct_per_s_{q}"), "{:.2f}")
                                      for q in ("min", "p5", "median"))
                lines.append(f"| `{k}` | {dist('')} | "
                             f"{_f(g.get('worst_second_latency_p99_us'), '{:.0f}')} | "
                             f"{dist('baseline_')} | "
                             f"{_f(g.get('baseline_worst_second_latency_p99_us'), '{:.0f}')} | "
                             f"{_f(g.get('nodes_cpu_ms_per_cycle'), '{:.3f}')} / "
                             f"{_f(g.get('baseline_cpu_ms_per_cycle'), '{:.3f}')} |")
            d = _get(r, "realtime_1khz.display")
            if d:
                lines += ["", "Display topics at 1 kHz (markers, display/*; on in the odd "
                          f"windows, off in the even): on time {_f(d['on_time_pct_on'], '{:.2f}')}"
                          f" against {_f(d['on_time_pct_off'], '{:.2f}')} % "
                          f"(on − off {_f(d['on_time_pct_on_minus_off'], '{:+.2f}')} points), "
                          f"nodes' CPU {_f(d['nodes_cpu_ms_per_cycle_on'], '{:.3f}')} against "
                          f"{_f(d['nodes_cpu_ms_per_cycle_off'], '{:.3f}')} ms per cycle, host "
                          f"steal {_f(d['host_steal_ms_per_s_on'])} against "
                          f"{_f(d['host_steal_ms_per_s_off'])} ms/s."]
        if "lockstep" in r:
            lines += ["", f"Lockstep: {_f(r['lockstep']['cycles_per_s'])} cycles/s, "
                      f"ratio to the raw ring {_f(r['lockstep'].get('ratio_to_raw'), '{:.3f}')} "
                      f"(the ring with the lockstep stack's topics and clock: "
                      f"{_f(r['lockstep'].get('bound_ratio_to_raw'), '{:.3f}')}; the stack to "
                      f"that ring: {_f(r['lockstep'].get('ratio_to_lockstep_ring'), '{:.3f}')})."]
    one = [(k, r[k]) for k in ("realtime_1khz_one_process", "realtime_2khz_one_process",
                               "lockstep_one_process") if k in r]
    if one:
        lines += ["", "The same stack in one process and one executor thread "
                  "(`maglev up --one-process`):", "",
                  "| run | nominal Hz | achieved Hz | on time % (worst window) | "
                  "per-window on time % | p99 µs | max µs | unanswered | CPU % | "
                  "CPU ms per cycle | peak RSS MiB | driver after |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for k, g in one:
            lock = k.startswith("lockstep")
            per = " / ".join(_f(w["on_time_pct"], "{:.3f}") for w in g.get("windows", []))
            cpu = sum(v for v in g.get("cpu_pct", {}).values() if v is not None)
            rss = max((v for v in g.get("peak_rss_mib", {}).values() if v), default=None)
            lines.append(
                f"| `{k}` | {_f(g['rate_hz'], '{:.0f}')} | {_f(g['achieved_rate_hz'])} | "
                f"{'–' if lock else _f(g['on_time_pct'], '{:.2f}')} | "
                f"{'–' if lock else per} | {_f(g['latency_p99_us'], '{:.0f}')} | "
                f"{_f(g['latency_max_us'], '{:.0f}')} | {g['unanswered']} | "
                f"{_f(cpu, '{:.0f}')} | {_f(g.get('nodes_cpu_ms_per_cycle'), '{:.3f}')} | "
                f"{_f(rss, '{:.0f}')} | {g.get('driver_state_after', '–')} |")
        if "lockstep_one_process" in r and "lockstep" in r:
            a, b = r["lockstep_one_process"]["cycles_per_s"], r["lockstep"]["cycles_per_s"]
            lines += ["", f"Lockstep in one process: {_f(a)} cycles/s, "
                      f"{_f(a / b if a and b else None, '{:.2f}')} times three processes'."]
    rates = [(k, r[f"max_rate_{k}"]) for k in ("one_process", "three_processes")
             if f"max_rate_{k}" in r]
    if rates:
        lines += ["", "Highest loop rate holding " + _f(rates[0][1]["held_pct"], "{:g}")
                  + " % on time over a window, in steps of 1 kHz (`max_rate_hz_*`): "
                  + "; ".join(f"{k.replace('_', ' ')} {_f(g['max_rate_hz'], '{:.0f}')} Hz ("
                              + ", ".join(f"{st['rate_hz'] // 1000} kHz "
                                          f"{_f(st['on_time_pct'], '{:.2f}')} %"
                                          for st in g["steps"]) + ")" for k, g in rates) + "."]
    if "offline" in r:
        o = r["offline"]
        d = o["max_deviation_from_reference"]
        b = o["max_deviation_closed_loop_vs_solve_ivp"]
        lines += ["", f"Offline closed loop ({o['experiment']}, {o['sim_seconds']} s simulated):", "",
                  "| integrator | wall s | real-time factor | plant µs/cycle | max dev. from "
                  "reference (m / rad) |", "|---|---|---|---|---|",
                  f"| ClosedLoop (DKD, 1 step per 1 ms) | {o['closed_loop_wall_s']} | "
                  f"{o['realtime_factor']} | {_f(o['plant_integration_us'].get('dkd'))} | "
                  f"{d['closed_loop_m']:.2e} / {d['closed_loop_rad']:.2e} |",
                  f"| solve_ivp {o['solve_ivp_method']} rtol {o['solve_ivp_rtol']:g} "
                  f"({o['solve_ivp_nfev_per_cycle']} evaluations per cycle) | "
                  f"{o['solve_ivp_wall_s']} | {o['solve_ivp_realtime_factor']} | "
                  f"{_f(o['plant_integration_us'].get('solve_ivp'))} | "
                  f"{d['solve_ivp_m']:.2e} / {d['solve_ivp_rad']:.2e} |", "",
                  f"Speed-up {o['speedup_vs_solve_ivp']}×; reference {o['reference']}; the two "
                  f"trajectories differ by at most {b['m']:.2e} m / {b['rad']:.2e} rad "
                  f"(final z {o['z_final_um']} µm for the 100 µm step)."]
        cb = o.get("cycle_by_cycle")
        if cb:
            lines += ["", f"The same loop driven cycle by cycle from Python (`compiled=False`: "
                      f"the same compiled functions, one call each per cycle): "
                      f"{cb['closed_loop_wall_s']} s, {cb['realtime_factor']}× real time, "
                      f"max difference from the compiled driver "
                      f"{cb['max_deviation_from_compiled_driver_m']:.2e}."]
    if "micro" in r:
        lines += ["", "| micro benchmark | median µs | min µs | max µs |", "|---|---|---|---|"]
        for k, g in r["micro"].items():
            if isinstance(g, dict):
                lines.append(f"| `{k}` | {g['median_us']:.1f} | {g['min_us']:.1f} | "
                             f"{g['max_us']:.1f} |")
        if "lqg_cycle_extra_us" in r["micro"]:
            lines += ["", f"The model-based law's compiled cycle costs "
                          f"{r['micro']['lqg_cycle_extra_us']:.1f} µs more than the I-PD's "
                          "(medians of the same run; goal ≤ 10 µs)."]
    return "\n".join(lines)


DEFAULT_PREAMBLE = """# Benchmarks

`maglev bench [--json] [--quick]` measures; the figures below are rewritten by it.
"""


def default_output() -> pathlib.Path:
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "Makefile").is_file() and (parent / "src").is_dir():
            return parent / "BENCHMARKS.md"
    return pathlib.Path.cwd() / "BENCHMARKS.md"


def write_markdown(results: dict, path: pathlib.Path) -> None:
    block = f"{MARK_BEGIN}\n\n{figures_markdown(results)}\n\n{MARK_END}"
    text = path.read_text() if path.is_file() else DEFAULT_PREAMBLE
    if MARK_BEGIN in text and MARK_END in text:
        head, rest = text.split(MARK_BEGIN, 1)
        tail = rest.split(MARK_END, 1)[1]
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(text)


def _print_summary(r: dict) -> None:
    print(figures_markdown(r))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="maglev bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--quick", action="store_true",
                        help="every part briefly (seconds): checks the harness, measures little")
    parser.add_argument("--seconds", type=float, default=None,
                        help="length of each real-time measuring window (default 60, --quick 1; "
                             "the ring measures at most 10 s, lockstep at most 20 s)")
    parser.add_argument("--windows", type=int, default=None,
                        help="consecutive windows per real-time run; the goals read the worst "
                             "(default 3, --quick 1)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="leave out the paced ring that runs beside the 1 kHz run")
    parser.add_argument("--only", action="append",
                        choices=("ring", "realtime_1khz", "realtime_2khz", "lockstep", "offline",
                                 "realtime_1khz_one_process", "realtime_2khz_one_process",
                                 "lockstep_one_process", "max_rate", "multihost",
                                 "micro"), help="run only these parts (repeatable)")
    parser.add_argument("--output", type=pathlib.Path, default=None,
                        help="the Markdown file to write (default BENCHMARKS.md at the repository "
                             "root; --quick writes none unless given)")
    parser.add_argument("--no-write", action="store_true", help="write no Markdown file")
    args = parser.parse_args(argv)
    results = run_all(quick=args.quick, seconds=args.seconds, parts=args.only,
                      windows=args.windows, baseline=not args.no_baseline)
    out = args.output
    if out is None and not args.quick and not args.only:
        out = default_output()
    if out is not None and not args.no_write:
        write_markdown(results, out)
        _log(f"figures written to {out}")
    if args.json:
        json.dump(results, sys.stdout, indent=2)
        print()
    else:
        _print_summary(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
