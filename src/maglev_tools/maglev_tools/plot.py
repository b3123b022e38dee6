"""Time responses from a bag, in the style of the paper's Fig. 15 (``maglev plot BAG``), and the
step metrics of the set-point steps found in it (``maglev demo``'s table).

Time base: one truth pose per plant step, so plant time is known exactly from the truth
stream: the header stamps in lockstep (sim time: they advance by exactly one period), else
sample count x the plant period (in real time the stamps are the wall clock, which runs ahead
of the simulation when the loop is late). Estimates and references are placed on that time base
by their receive times.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from maglev_experiments import step_metrics as metrics

from maglev_tools import bag
from maglev_ros import cdr, contract

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
#: Display unit per axis: (label, factor from SI).
UNITS = {a: ("um", 1e6) for a in AXES[:3]} | {a: ("mrad", 1e3) for a in AXES[3:]}
#: Precision unit per axis (as in ``maglev reproduce``).
PRECISION_UNITS = {a: ("um", 1e6) for a in AXES[:3]} | {a: ("urad", 1e6) for a in AXES[3:]}


@dataclass
class Responses:
    """The pose streams of one bag on the plant's time base [s]; poses are n x 6 (SI)."""

    t: np.ndarray
    truth: np.ndarray
    t_estimate: np.ndarray
    estimate: np.ndarray
    t_reference: np.ndarray
    reference: np.ndarray
    namespace: str
    lockstep: bool
    #: the controller's set-point parameter changes: per axis (plant time [s], value)
    setpoints: Dict[str, List[tuple]] = None

    def estimate_on_truth(self) -> np.ndarray:
        """The estimate at the truth samples (previous value held)."""
        return _hold(self.t_estimate, self.estimate, self.t)

    def reference_on_truth(self) -> np.ndarray:
        return _hold(self.t_reference, self.reference, self.t)


def _hold(t_src, values, t_dst) -> np.ndarray:
    if len(t_src) == 0:
        return np.full((len(t_dst), 6), np.nan)
    idx = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 1)
    return values[idx]


def _stack_namespace(topics: List[str]) -> str:
    truth = [t for t in topics if t.endswith("/" + contract.POSE_TRUTH)]
    if not truth:
        raise ValueError("the bag has no pose/truth topic (record the plant's topics)")
    names = sorted(truth, key=lambda t: (t != f"{contract.NAMESPACE}/{contract.POSE_TRUTH}", t))
    return names[0][: -len("/" + contract.POSE_TRUTH)]


def load(path, period_s: float = 1e-3) -> Responses:
    """Truth, estimate and reference poses of the stack recorded in bag ``path``
    (``period_s``: the plant period of a real-time bag)."""
    meta = bag.info(path)
    topics = [t["name"] for t in meta["topics"]]
    ns = _stack_namespace(topics)
    names = {f"{ns}/{contract.POSE_TRUTH}": "truth", f"{ns}/{contract.POSE}": "estimate",
             f"{ns}/{contract.REFERENCE}": "reference"}
    series: Dict[str, List] = {v: [] for v in names.values()}
    stamps: Dict[str, List] = {v: [] for v in names.values()}
    # read from the bytes: a demo's bag holds tens of thousands of poses, and a message object
    # per pose cost most of the time to read it
    events: List[tuple] = []  # (stamp [ns], axis, value) of the controller's set-point changes
    controller = f"{ns}/controller"
    wanted = list(names) + (["/parameter_events"] if "/parameter_events" in topics else [])
    for topic, _, _, raw in bag.read(path, topics=wanted, raw=True):
        if topic == "/parameter_events":
            events.extend(_setpoint_changes(raw, controller))
            continue
        try:
            pose, stamp = cdr.read_raw_pose(raw), cdr.read_raw_stamp(raw)
        except ValueError:  # a malformed message the bag kept
            continue
        key = names[topic]
        series[key].append(pose)
        stamps[key].append(stamp)
    if len(series["truth"]) < 2:
        raise ValueError(f"{path}: fewer than two truth poses")
    # sim time: the truth stamps advance by exactly one period (wall-clock stamps never do)
    truth_ns = np.array(stamps["truth"], dtype=np.int64)
    lockstep = len(set(np.diff(truth_ns).tolist())) == 1
    n = len(truth_ns)
    t = (truth_ns - truth_ns[0]) * 1e-9 if lockstep else np.arange(n) * period_s
    # the other streams by their stamps, not by when the recorder took them: a recorder that
    # takes hundreds of messages at once gives them all one receive time
    rel_truth = (np.maximum.accumulate(truth_ns) - truth_ns[0]).astype(float)

    def on_timeline(key):
        rel = (np.array(stamps[key], dtype=np.int64) - truth_ns[0]).astype(float)
        return np.interp(rel, rel_truth, t) if rel.size else rel
    setpoints: Dict[str, List[tuple]] = {a: [] for a in AXES}
    if events:
        rel = (np.array([e[0] for e in events], dtype=np.int64) - truth_ns[0]).astype(float)
        for (_, axis, value), te in zip(events, np.interp(rel, rel_truth, t)):
            setpoints[axis].append((float(te), value))
    return Responses(t=t, truth=np.array(series["truth"]),
                     t_estimate=on_timeline("estimate"),
                     estimate=np.array(series["estimate"]).reshape(-1, 6),
                     t_reference=on_timeline("reference"),
                     reference=np.array(series["reference"]).reshape(-1, 6),
                     namespace=ns, lockstep=lockstep, setpoints=setpoints)


def _setpoint_changes(raw: bytes, node: str) -> List[tuple]:
    """(stamp [ns], axis, value) of each ``setpoint.<axis>`` of ``node`` that a
    rcl_interfaces/ParameterEvent's bytes set; [] for another node or malformed bytes."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import deserialize_message
    try:
        msg = deserialize_message(raw, ParameterEvent)
    except Exception:  # the rmw's own errors for bytes that are not the type
        return []
    if msg.node != node:
        return []
    ns = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
    out = []
    for p in list(msg.new_parameters) + list(msg.changed_parameters):
        axis = p.name[len("setpoint."):] if p.name.startswith("setpoint.") else None
        if axis in AXES:
            out.append((ns, axis, float(p.value.double_value)))
    return out


@dataclass
class Step:
    axis: str
    t_s: float  #: plant time of the step [s]
    before: float
    after: float
    hold_s: float  #: until the next reference change (or the end) [s]


#: The longest shaped move (the model-based law's reference from one set-point to the next)
#: that counts as a step; the lift-off and landing sequences take longer.
MOVE_MAX_S = 0.25


def find_steps(r: Responses, min_step: Optional[Dict[str, float]] = None) -> List[Step]:
    """The set-point steps of the reference stream, per axis (at least half the demo's step):
    a jump of the reference (the I-PD tracks the set-point), or a shaped move of at most
    MOVE_MAX_S (the model-based law), timed by the set-point's change (the controller's
    parameter event at or before the move; else the move's first sample)."""
    min_step = min_step or {a: 0.5 * metrics.STEP_SIZES[a] for a in AXES}
    steps: List[Step] = []
    ref = r.reference
    if len(ref) < 2:
        return steps
    # a hold ends at the next change of the reference on any axis (the next step, a landing)
    any_change = np.nonzero(np.any(np.abs(np.diff(ref, axis=0)) > 1e-12, axis=1))[0] + 1
    for k, axis in enumerate(AXES):
        change = np.nonzero(np.abs(np.diff(ref[:, k])) > 1e-12)[0] + 1
        # runs of consecutive changes: one or two samples are a step (a set-point change may
        # land between two samples), a longer run a ramp (lift-off and landing move the
        # reference over 0.5 s) and not a step
        runs = np.split(change, np.nonzero(np.diff(change) > 1)[0] + 1) if change.size else []
        starts = [run[0] for run in runs]
        for j, run in enumerate(runs):
            i = run[0]
            before = ref[i - 1, k]
            end = starts[j + 1] if j + 1 < len(starts) else len(ref)
            after = ref[end - 1, k]
            if abs(after - before) < min_step[axis]:
                continue
            t0 = r.t_reference[i]
            if len(run) > 2:  # a ramp: a shaped move if it is short enough
                if r.t_reference[run[-1]] - t0 > MOVE_MAX_S:
                    continue
                t0 = _set_at(r, axis, t0)
            nxt = any_change[any_change > run[-1]]
            t1 = r.t_reference[nxt[0]] if nxt.size else r.t[-1]
            steps.append(Step(axis, float(t0), float(before), float(after), float(t1 - t0)))
    return sorted(steps, key=lambda s: s.t_s)


def _set_at(r: Responses, axis: str, t_move: float, within_s: float = 0.01) -> float:
    """The time of the set-point change of ``axis`` that started a move at ``t_move`` (the
    last one at or before it, within ``within_s``), or ``t_move`` without one."""
    times = [t for t, _ in (r.setpoints or {}).get(axis, ()) if t <= t_move + 1e-9]
    return times[-1] if times and t_move - times[-1] <= within_s else t_move


def step_table(r: Responses, hold_s: float = 0.5) -> List[Dict[str, float]]:
    """Rise, 2 % settling, overshoot and precision (maglev_experiments.step_metrics) of every step."""
    rows = []
    estimate = r.estimate_on_truth()
    for s in find_steps(r):
        k = AXES.index(s.axis)
        hold = min(hold_s, s.hold_s)
        m = metrics.step_metrics(r.t, r.truth[:, k], s.before, s.after, s.t_s,
                                 measured=estimate[:, k], hold_s=hold,
                                 window_s=min(0.2, 0.4 * hold))
        unit, f = PRECISION_UNITS[s.axis]
        rows.append({"axis": s.axis, "t_s": s.t_s, "step": s.after - s.before,
                     "rise_ms": m["rise_ms"], "settling_ms": m["settling_ms"],
                     "overshoot_pct": m["overshoot_pct"], "precision": m["precision"] * f,
                     "precision_true": m["precision_true"] * f, "unit": unit})
    return rows


def format_table(rows: List[Dict[str, float]]) -> str:
    """The steps beside the paper's figures (settling ~100 ms, precision +-1 um)."""
    lines = [f"  {'axis':6s}{'step':>11s}{'rise':>8s}{'settle':>8s}{'overshoot':>10s}"
             f"{'precision':>12s}{'(true)':>8s}   paper",
             ]
    for row in rows:
        su, sf = UNITS[row["axis"]]
        paper = "~100 ms, +-1 um" if row["axis"] in AXES[:3] else "~100 ms"
        lines.append(f"  {row['axis']:6s}{row['step'] * sf:+7.0f}{su:>4s}{row['rise_ms']:6.0f}ms"
                     f"{row['settling_ms']:6.0f}ms{row['overshoot_pct']:9.2f}%"
                     f"{row['precision']:8.2f}{row['unit']:>4s}{row['precision_true']:8.2f}"
                     f"   {paper}")
    return "\n".join(lines)


def step_window(r: Responses, margin_s: float = 0.3):
    """(start, end) [s] of the set-point steps of a bag (from ``margin_s`` before the first to
    the end of the last hold), None if it has none: lift-off and landing (a body tumbling on the
    stops) would set the scales otherwise."""
    steps = find_steps(r)
    if not steps:
        return None
    return (max(r.t[0], steps[0].t_s - margin_s), max(s.t_s + s.hold_s for s in steps))


def figure(r: Responses, title: str = "", window=None):
    """A matplotlib Figure: per axis the reference, estimate and truth, and beside it the errors
    (truth - reference: tracking; estimate - truth: estimation), in um / mrad; ``window``:
    (start, end) of plant time [s] to show (default: all)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(6, 2, figsize=(12, 13), sharex=True,
                             gridspec_kw={"width_ratios": [3, 2]})
    ref, est = r.reference_on_truth(), r.estimate_on_truth()
    if window is not None:
        sel = (r.t >= window[0]) & (r.t <= window[1])
        sel_e = (r.t_estimate >= window[0]) & (r.t_estimate <= window[1])
        r = Responses(r.t[sel], r.truth[sel], r.t_estimate[sel_e], r.estimate[sel_e],
                      r.t_reference, r.reference, r.namespace, r.lockstep)
        ref, est = ref[sel], est[sel]
    for k, axis in enumerate(AXES):
        unit, f = UNITS[axis]
        left, right = axes[k]
        left.plot(r.t, ref[:, k] * f, "k--", lw=1.0, label="reference")
        left.plot(r.t_estimate, r.estimate[:, k] * f, color="tab:orange", lw=0.6, alpha=0.8,
                  label="estimate (Hall)")
        left.plot(r.t, r.truth[:, k] * f, color="tab:blue", lw=1.0, label="truth")
        left.set_ylabel(f"{axis} [{unit}]")
        right.plot(r.t, (r.truth[:, k] - ref[:, k]) * f, color="tab:blue", lw=0.6,
                   label="truth - reference")
        right.plot(r.t, (est[:, k] - r.truth[:, k]) * f, color="tab:orange", lw=0.6,
                   alpha=0.8, label="estimate - truth")
        right.set_ylabel(f"error [{unit}]")
        for a in (left, right):
            a.grid(True, lw=0.3)
    axes[0][0].legend(loc="upper right", fontsize=8)
    axes[0][1].legend(loc="upper right", fontsize=8)
    axes[-1][0].set_xlabel("plant time [s]")
    axes[-1][1].set_xlabel("plant time [s]")
    fig.suptitle(title or "maglev step responses (Fig. 15 style)")
    fig.tight_layout()
    return fig


def plot(path, output=None, period_s: float = 1e-3, title: str = "",
         full: bool = False, responses: Optional[Responses] = None) -> pathlib.Path:
    """Write the Fig. 15-style PNG of bag ``path`` (default: ``<bag>/<bag name>.png``): the
    set-point steps and their surroundings, or the whole bag with ``full`` (or without steps).
    ``responses``: ``load(path, period_s)`` when the caller has it already."""
    import matplotlib.pyplot as plt

    r = load(path, period_s) if responses is None else responses
    window = None if full else step_window(r)
    bag_path = pathlib.Path(path)
    out = pathlib.Path(output) if output else (
        bag_path / f"{bag_path.name}.png" if bag_path.is_dir() else bag_path.with_suffix(".png"))
    mode = "lockstep" if r.lockstep else "real time"
    fig = figure(r, title or f"{bag_path.name}: {r.namespace} ({mode}), "
                             f"{r.t[-1]:.2f} s of plant time", window)
    try:
        fig.savefig(out, dpi=90)
    finally:
        plt.close(fig)
    return out

