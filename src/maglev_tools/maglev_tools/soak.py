"""``maglev soak --minutes M``: the real-time stack kept levitated for M minutes, a set-point
step every ``step_s`` (z between 0 and +50 µm), watched from a light process: the plant's
per-second answer timing (``/diagnostics``: answered, unanswered, on time) beside the host's
steal of the same second (``maglev_tools.host``), the driver's lifecycle transitions (a
watchdog trip deactivates it: counted, then the driver is re-activated and the body levitated
again, so the run goes on), and each node's resident memory (``/proc/<pid>/status``, every
10 s). ``--record`` records every topic beside it.

Reported: the on-time share over the run and the worst minute's, unanswered samples, watchdog
trips (and re-levitations the controller refused), the RSS growth per node in MiB/h
(least-squares slope after a 2-minute warm-up), the host's steal (mean per second, the worst
minute's, and the on-time share of the seconds it stole less than one tick in), and with
``--record`` the bag's size and whether ``rosbags`` opens it.
"""

from __future__ import annotations

import math
import pathlib
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from maglev_ros import contract
from maglev_tools import bag, host, process

#: The RSS slope leaves out this much of the start (allocations that settle) [s].
WARM_UP_S = 120.0
RSS_PERIOD_S = 10.0
STEP_UM = 50.0


def rss_mib(pid: int) -> Optional[float]:
    """Resident memory of process ``pid`` [MiB] (None if it is gone)."""
    try:
        for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def growth_mib_per_h(samples: List[Tuple[float, float]], warm_up_s: float = WARM_UP_S
                     ) -> Optional[float]:
    """The least-squares slope of (t [s], RSS [MiB]) after ``warm_up_s``, in MiB/h (None with
    fewer than 3 points)."""
    pts = [(t, m) for t, m in samples if t >= warm_up_s]
    if len(pts) < 3:
        return None
    t, m = np.array(pts).T
    return float(np.polyfit(t, m, 1)[0] * 3600.0)


@dataclass
class Seconds:
    """The plant's per-second reports: (t [s], answered, unanswered, on time, the host's
    steal since the report before [ms] or None)."""

    rows: List[Tuple[float, int, int, int, Optional[float]]] = field(default_factory=list)

    def add(self, t: float, values: Dict[str, str], steal_ms: Optional[float] = None) -> bool:
        """Add one report; False (nothing added) for one without the plant's figures."""
        try:
            answered = int(values["answered_samples"])
            unanswered = int(values["unanswered_samples"])
            pct = float(values.get("on_time_pct", "nan"))
        except (KeyError, ValueError):
            return False
        n = answered + unanswered
        on_time = int(round(pct * n / 100.0)) if math.isfinite(pct) else 0
        self.rows.append((t, answered, unanswered, on_time, steal_ms))
        return True

    def share(self, lo: float = -math.inf, hi: float = math.inf) -> Optional[float]:
        sel = [(a, u, o) for t, a, u, o, _ in self.rows if lo <= t < hi]
        n = sum(a + u for a, u, _ in sel)
        return 100.0 * sum(o for _, _, o in sel) / n if n else None

    def steal_ms_per_s(self, lo: float = -math.inf, hi: float = math.inf) -> Optional[float]:
        """The host's mean steal per reported second in [lo, hi) [ms/s over all CPUs]."""
        sel = [ms for t, _, _, _, ms in self.rows if lo <= t < hi and ms is not None]
        return sum(sel) / len(sel) if sel else None

    def minutes(self) -> List[Tuple[float, float]]:
        """The start [s] and end of every whole minute of the run (the run itself if shorter)."""
        if not self.rows:
            return []
        end = self.rows[-1][0]
        whole = [(m * 60.0, (m + 1) * 60.0) for m in range(int(end // 60) + 1)
                 if (m + 1) * 60.0 <= end + 1.0]
        return whole or [(-math.inf, math.inf)]

    def worst_minute(self) -> Optional[float]:
        return min((s for s in (self.share(a, b) for a, b in self.minutes()) if s is not None),
                   default=None)

    def worst_minute_span(self) -> Optional[Tuple[float, float]]:
        spans = [(self.share(a, b), (a, b)) for a, b in self.minutes()]
        spans = [x for x in spans if x[0] is not None]
        return min(spans)[1] if spans else None

    def per_second(self) -> List[Tuple[float, Optional[float]]]:
        """(on-time share [%], steal [ms]) of every reported second with samples."""
        return [(100.0 * o / (a + u), ms) for _, a, u, o, ms in self.rows if a + u]


def run(minutes: float, record_dir: Optional[str] = None, step_s: float = 5.0,
        write: Callable[[str], None] = lambda s: print(s, flush=True),
        log_dir=None) -> Dict[str, object]:
    """Soak the stack; the report as a dict."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.msg import TransitionEvent

    if not (isinstance(minutes, (int, float)) and 0 < minutes <= 24 * 60):
        raise ValueError(f"--minutes {minutes!r} is invalid: allowed (0, 1440]")
    domain = process.fresh_domain_id()
    process.apply_ros_environment(domain)
    stack = process.Stack(domain_id=domain, namespace=contract.NAMESPACE,
                          log_dir=pathlib.Path(log_dir) if log_dir else None)
    seconds = Seconds()
    trips: List[float] = []
    trips_steal_ms: List[Optional[float]] = []
    refused: List[str] = []  # re-levitations after a trip that the controller refused
    steal_last: List[Optional[float]] = [host.read_steal_s()]
    rss: Dict[str, List[Tuple[float, float]]] = {}
    t_start = time.monotonic()
    recorder = thread = None
    errors: List[BaseException] = []
    out: Dict[str, object] = {"minutes": minutes}
    stack.start()
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    client = process.Client("maglev_soak", namespace=contract.NAMESPACE)
    plant_name = f"{contract.NAMESPACE}/plant"

    def on_diag(msg) -> None:
        for st in msg.status:
            if st.name.startswith(plant_name):
                now_steal = host.read_steal_s()
                steal_ms = host.steal_ms_per_interval([steal_last[0], now_steal])[0]
                if seconds.add(time.monotonic() - t_start,
                               {kv.key: kv.value for kv in st.values}, steal_ms):
                    steal_last[0] = now_steal  # a report without figures: its steal goes on

    def on_transition(msg) -> None:
        if msg.goal_state.label == "inactive" and msg.start_state.label == "deactivating":
            trips.append(time.monotonic() - t_start)
            # the host's steal since the last per-second report (at most about a second)
            trips_steal_ms.append(host.steal_ms_per_interval([steal_last[0],
                                                              host.read_steal_s()])[0])

    client.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diag, 50)
    client.node.create_subscription(TransitionEvent,
                                    f"{contract.NAMESPACE}/driver/transition_event",
                                    on_transition, 10)
    try:
        if record_dir is not None:
            target = pathlib.Path(record_dir) / time.strftime("soak_%Y_%m_%d-%H_%M_%S")
            recorder = bag.Recorder(target, all_topics=True, namespace=contract.NAMESPACE,
                                    log=write)

            def record():
                try:
                    recorder.run()
                except BaseException as err:  # noqa: BLE001 -- reported below
                    errors.append(err)

            thread = threading.Thread(target=record, name="recorder", daemon=True)
            thread.start()
        if not client.wait_for_nodes(("plant", "controller", "driver"), 60.0):
            raise RuntimeError("the nodes did not all join the graph within 60 s")
        client.activate_driver(timeout_s=60.0)
        client.spin_until(lambda: False, 1.0)
        res = client.levitate(timeout_s=30.0)
        if not res.success:
            raise RuntimeError(f"levitate refused: {res.message}")
        write(f"soak: levitated; {minutes:g} min, a z step every {step_s:g} s")
        t_start = time.monotonic()
        steal_run = host.read_steal_s()
        seconds.rows.clear()
        end = t_start + minutes * 60.0
        next_step, next_rss, up = t_start + step_s, t_start, False
        rearmed = 0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_step:
                up = not up
                client.set_parameters("controller", {"setpoint.z": STEP_UM * 1e-6 if up else 0.0})
                next_step += step_s
            if now >= next_rss:
                for name, p in stack.processes.items():
                    m = rss_mib(p.pid)
                    if m is not None:
                        rss.setdefault(name, []).append((now - t_start, m))
                next_rss += RSS_PERIOD_S
                if int(now - t_start) % 60 < RSS_PERIOD_S:
                    share = seconds.share()
                    write(f"soak: {(now - t_start) / 60:5.1f} min, on time "
                          f"{share if share is not None else float('nan'):.3f} %, "
                          f"trips {len(trips)}")
            for name, alive in stack.alive().items():
                if not alive:
                    raise RuntimeError(f"the {name} node exited")
            if len(trips) > rearmed:  # counted; the soak goes on levitated
                rearmed = len(trips)
                write(f"soak: watchdog trip at {trips[-1] / 60:.2f} min: the driver is "
                      "re-activated and the body levitated again")
                # the controller refuses to levitate until its release after the trip is
                # over: asked again until it accepts, or the refusal is counted
                try:
                    client.activate_driver(timeout_s=10.0)
                    res = client.levitate(timeout_s=30.0)
                    if not res.success:
                        refused.append(res.message)
                        write(f"soak: levitating again was refused: {res.message}")
                except (TimeoutError, RuntimeError) as err:
                    refused.append(str(err))
                    write(f"soak: re-arming failed: {err}")
            client.executor.spin_once(timeout_sec=0.05)
        steal_end, t_end = host.read_steal_s(), time.monotonic()
        if steal_run is not None and steal_end is not None and t_end > t_start:
            out["host_steal_ms_per_s"] = round(
                1e3 * (steal_end - steal_run) / (t_end - t_start), 1)
        client.trigger("controller/land", timeout_s=10.0)
    finally:
        if recorder is not None:
            recorder.stop()
            if thread is not None:
                thread.join(timeout=60.0)
            result = recorder.close()
            out["bag"] = str(result.path)
            out["bag_mib"] = round(sum(f.stat().st_size for f in result.path.iterdir())
                                   / 2 ** 20, 1)
        client.close()
        rclpy.try_shutdown()
        stack.stop()
    if recorder is not None:
        try:
            from rosbags.rosbag2 import Reader

            with Reader(out["bag"]) as reader:
                out["bag_messages"] = reader.message_count
            out["bag_opens"] = True
        except Exception as err:  # noqa: BLE001 -- reported
            out["bag_opens"] = False
            out["bag_error"] = repr(err)
    unanswered = sum(u for _, _, u, _, _ in seconds.rows)
    per_s = seconds.per_second()
    quiet_pct, quiet_n = host.share_by_steal(per_s)
    worst = seconds.worst_minute_span()
    out.update({
        "on_time_pct": _round(seconds.share()),
        "worst_minute_on_time_pct": _round(seconds.worst_minute()),
        "seconds": len(seconds.rows),
        "on_time_pct_per_s_min": _round(min((p for p, _ in per_s), default=None)),
        "unanswered_samples": unanswered,
        "watchdog_trips": len(trips),
        "watchdog_trips_at_min": [round(t / 60.0, 2) for t in trips],
        # the steal from the per-second report before each trip to the trip's deactivation
        # (a window of up to about a second)
        "watchdog_trips_steal_ms": trips_steal_ms,
        "relevitations_refused": len(refused),
        # the host's steal (what a VM's guest cannot hold its deadlines through), over the
        # run's wall time: a lost per-second report loses none of it
        "host_steal_ms_per_s": out.get("host_steal_ms_per_s"),
        "host_steal_ms_per_s_worst_minute": _round(
            seconds.steal_ms_per_s(*worst) if worst else None, 1),
        "on_time_pct_quiet_host_seconds": _round(quiet_pct),
        "quiet_host_seconds": quiet_n,
        "rss_growth_mib_per_h": {n: _round(growth_mib_per_h(v), 2) for n, v in rss.items()},
        "rss_mib_last": {n: _round(v[-1][1], 1) for n, v in rss.items() if v},
        "recorder_error": repr(errors[0]) if errors else "",
    })
    return out


def _round(v, digits: int = 3):
    return None if v is None else round(float(v), digits)


def passed(report: Dict[str, object]) -> List[str]:
    """The goals (the faults issue) the report misses: >= 99.9 % on time, 0 trips, RSS growth
    <= 5 MiB/h per node, and a bag that opens when one was recorded."""
    out = []
    if report.get("on_time_pct") is None or report["on_time_pct"] < 99.9:
        out.append(f"on time {report.get('on_time_pct')} % (goal >= 99.9)")
    if report["watchdog_trips"]:
        out.append(f"{report['watchdog_trips']} watchdog trips (goal 0)")
    if report.get("relevitations_refused"):
        out.append(f"{report['relevitations_refused']} re-levitations refused after a trip")
    for n, g in report["rss_growth_mib_per_h"].items():
        if g is not None and g > 5.0:
            out.append(f"{n} RSS grows {g} MiB/h (goal <= 5)")
    if "bag_opens" in report and not report["bag_opens"]:
        out.append("the bag does not open")
    return out


def format_report(report: Dict[str, object]) -> str:
    lines = [f"soak: {report['minutes']:g} min on the real-time stack",
             f"  on time {report['on_time_pct']} % (worst minute "
             f"{report['worst_minute_on_time_pct']} %, worst second "
             f"{report['on_time_pct_per_s_min']} %), {report['unanswered_samples']} unanswered,"
             f" {report['watchdog_trips']} watchdog trips"
             + (" (the host's steal since the report before each: " + ", ".join(
                 "?" if v is None else f"{v:g} ms" for v in report["watchdog_trips_steal_ms"])
                + ")" if report["watchdog_trips"] else ""),
             f"  host steal {report['host_steal_ms_per_s']} ms/s (worst minute "
             f"{report['host_steal_ms_per_s_worst_minute']} ms/s); on time "
             f"{report['on_time_pct_quiet_host_seconds']} % in the "
             f"{report['quiet_host_seconds']} s with less than "
             f"{host.QUIET_STEAL_MS:g} ms of steal",
             "  RSS growth [MiB/h]: " + ", ".join(f"{n} {g}" for n, g in
                                                 report["rss_growth_mib_per_h"].items())
             + "  (now " + ", ".join(f"{n} {m} MiB" for n, m in report["rss_mib_last"].items())
             + ")"]
    if "bag" in report:
        lines.append(f"  bag {report['bag']}: {report['bag_mib']} MiB, "
                     + ("opens" if report.get("bag_opens") else
                        f"does NOT open ({report.get('bag_error')})"))
    missed = passed(report)
    lines.append("goals met" if not missed else "goals missed: " + "; ".join(missed))
    return "\n".join(lines)
