"""The fault matrix's verdict, shared by its lockstep rows (maglev_tools.fault_matrix) and its
process rows (maglev_tools.process_fault_rows): a row as ``maglev faults --json`` gives it, the
bag's arrays it is judged from, the touchdown found in them and the landing criterion (the
faults issue: touchdown at <= 20 mm/s and <= 1/5 of the free-fall drop from the levitation
height)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from maglev_ros import cdr, contract
from maglev_tools import bag

#: The impact bound: touchdown at most this fast [m/s], and at most DROP_SHARE of the drop.
IMPACT_MAX = 0.020
DROP_SHARE = 0.2
#: The body is on its stops within this of the resting height before lift-off [m].
TOUCHDOWN_BAND = 20e-6
#: The nodes' refusal bound for coil arrays (the driver's command_reject_a, the plant's
#: current_reject_a; their defaults) [A].
REJECT_A = 10.0


def impact_bound(drop: float) -> float:
    """The fastest touchdown of a controlled landing [m/s], given the free-fall speed ``drop``
    from the levitation height [m/s]."""
    return min(IMPACT_MAX, DROP_SHARE * drop)


def landing(speed: float, drop: float) -> str:
    """"controlled" for a touchdown at ``speed`` [m/s] within ``impact_bound(drop)``, else
    "dropped"."""
    return "controlled" if speed <= impact_bound(drop) else "dropped"


@dataclass
class Row:
    """One row of the matrix, as ``maglev faults --json`` gives it."""

    name: str
    detected: bool = False
    detection_ms: Optional[float] = None
    reaction: str = ""
    max_current_a: float = 0.0
    landing: str = "levitated"
    impact_velocity_mm_s: Optional[float] = None
    touchdown_ms: Optional[float] = None  # from the fault to the touchdown, plant clock
    max_lateral_um: float = 0.0
    recovered: bool = False
    crashes: int = 0
    named_ms: Optional[float] = None
    drawn_failed_ms: Optional[float] = None  # the plant's markers first draw it failed
    failures: List[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    def as_dict(self) -> Dict[str, object]:
        d = dataclasses.asdict(self)
        d["passed"] = self.passed
        return d


@dataclass
class Data:
    """The bag's arrays: truth (t, x, y, z), reference (t, z), the largest |command| and
    |delivered current| per sample, every /diagnostics status (t, name, level, message,
    values), the driver's coil reports, and per ``markers`` message (t, the names of the coils
    and sensors drawn failed)."""

    truth: np.ndarray
    ref: np.ndarray
    command_t: np.ndarray
    command_max: np.ndarray
    current_max: np.ndarray
    diag: List[Tuple[float, str, int, str, Dict[str, str]]]
    coil_reports: List[Tuple[float, dict]]
    lockstep: bool = True
    drawn_failed: List[Tuple[float, frozenset]] = field(default_factory=list)


def load(path, lockstep: bool, dt: float = 1e-3, t0_s: float = 0.0) -> Data:
    """The arrays of the matrix's bag, on the run's clock: plant time, or in real time the
    wall time less ``t0_s`` (the scenario's 0)."""
    from maglev_description.machine import COIL_NAMES

    truth, ref, cmd, cur, diag, reports, drawn = [], [], [], [], [], [], []
    log_truth, log_cmd = [], []
    coil = cdr.ArrayMessage("coil", len(COIL_NAMES))
    wanted = [t["name"] for t in bag.info(path)["topics"] if t["name"] == contract.DIAGNOSTICS
              or t["name"].endswith(_LOADED)]
    # The loop's messages are read from their bytes (a matrix's bag holds hundreds of
    # thousands; a message object each cost most of the time to read it); a message in
    # another layout, and the rare diagnostics and fault reports, are deserialized.
    for topic, type_name, log_ns, raw in bag.read(path, topics=wanted, raw=True):
        if topic.endswith("/" + contract.POSE_TRUTH) or topic.endswith("/" + contract.REFERENCE):
            row = _stamped_position(raw, type_name)
            if row is None:
                continue
            if topic.endswith("truth"):
                truth.append(row)
                log_truth.append(log_ns)
            else:
                ref.append(row)
            continue
        if topic.endswith("/" + contract.COIL_COMMAND) or topic.endswith(
                "/" + contract.COIL_CURRENTS):
            peak = _loop_array_raw(raw, type_name, coil)
            if peak is None:
                continue  # a malformed message of the flood: not the loop's
            if topic.endswith("command"):
                cmd.append(peak)
                log_cmd.append(log_ns)
            else:
                cur.append(peak)
            continue
        msg = _deserialized(raw, type_name)
        if msg is None:
            continue
        if topic == contract.DIAGNOSTICS:
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            for st in msg.status:
                level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                diag.append((t, st.name, level, st.message,
                             {kv.key: kv.value for kv in st.values}))
        elif topic.endswith("/" + contract.MARKERS):
            drawn.append(_drawn_failed(msg))
        elif topic.endswith("/" + contract.COIL_FAULTS):
            try:
                d = json.loads(msg.data)
            except ValueError:
                continue
            if isinstance(d, dict) and isinstance(d.get("t_ns"), int):
                reports.append((d["t_ns"] * 1e-9, d))
    truth, ref = np.array(truth).reshape(-1, 4), np.array(ref).reshape(-1, 4)
    n = min(len(cmd), len(cur))
    if lockstep and len(cmd) == len(truth):
        command_t = np.arange(n) * dt  # the k-th command answers sample k
    else:  # by the time each was taken, on the truth poses' clock
        command_t = np.interp(np.array(log_cmd[:n], float), np.array(log_truth, float),
                              truth[:, 0]) if len(truth) else np.zeros(n)
    if t0_s:
        truth[:, 0] -= t0_s
        ref[:, 0] -= t0_s
        command_t = command_t - t0_s
        diag = [(d[0] - t0_s,) + tuple(d[1:]) for d in diag]
        reports = [(t - t0_s, d) for t, d in reports]
        drawn = [(t - t0_s, names) for t, names in drawn]
    return Data(truth, ref, command_t, np.array(cmd[:n]), np.array(cur[:n]), diag, reports,
                lockstep, drawn)


#: The topics ``load`` reads besides /diagnostics (by their ends: any namespace).
_LOADED = tuple("/" + t for t in (contract.POSE_TRUTH, contract.REFERENCE, contract.COIL_COMMAND,
                                  contract.COIL_CURRENTS, contract.COIL_FAULTS,
                                  contract.MARKERS))


def _drawn_failed(msg) -> Tuple[float, frozenset]:
    """(stamp [s], the coils and sensors drawn in scene.FAILED_RGBA) of a ``markers``
    message (maglev_ros.display: namespaces ``coils`` and ``sensors``, ids in their orders)."""
    from maglev_description import scene
    from maglev_description.machine import COIL_NAMES, DEFAULT

    names = {"coils": COIL_NAMES, "sensors": DEFAULT.sensor_names}
    failed = np.array(scene.FAILED_RGBA, dtype=np.float32)
    out = set()
    for m in msg.markers:
        order = names.get(m.ns)
        if order is not None and 0 <= m.id < len(order) and np.allclose(
                np.float32((m.color.r, m.color.g, m.color.b, m.color.a)), failed):
            out.add(order[m.id])
    head = msg.markers[0].header.stamp if msg.markers else None
    return (head.sec + head.nanosec * 1e-9 if head else 0.0), frozenset(out)


def _deserialized(raw: bytes, type_name: str):
    """The message of ``raw`` (a ``type_name``), or None for bytes that are not one (a bag
    keeps malformed messages too); ValueError for a type that cannot be imported."""
    from rclpy.serialization import deserialize_message

    from maglev_tools import interfaces
    cls = interfaces.message_type(type_name)  # outside the try: an unknown type is an error
    try:
        return deserialize_message(raw, cls)
    except Exception:  # noqa: BLE001 -- the rmw's own errors for bytes that are not the type
        return None


def _stamped_position(raw: bytes, type_name: str) -> Optional[Tuple[float, float, float, float]]:
    """(stamp [s], x, y, z) of a PoseStamped's bytes, None for a malformed one."""
    try:
        x, y, z = cdr.read_raw_pose(raw)[:3]
        sec, nsec = divmod(cdr.read_raw_stamp(raw), 1_000_000_000)
    except ValueError:  # not the bytes of a pose with a unit quaternion: as a message
        msg = _deserialized(raw, type_name)
        if msg is None:
            return None
        s, p = msg.header.stamp, msg.pose.position
        return (s.sec + s.nanosec * 1e-9, p.x, p.y, p.z)
    return (sec + nsec * 1e-9, float(x), float(y), float(z))


def _loop_array_raw(raw: bytes, type_name: str, layout: cdr.ArrayMessage) -> Optional[float]:
    """``_loop_array`` of a message's bytes: read from them when they are the loop's
    ``layout`` (one dimension labelled coil, 14 values), else from the deserialized message."""
    if layout.matches(raw):
        return _loop_peak(layout.values(raw))
    msg = _deserialized(raw, type_name)
    return None if msg is None else _loop_array(msg)


def _loop_peak(values) -> Optional[float]:
    """The largest |value| of ``values`` if all are finite and within REJECT_A, else None."""
    data = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(data)) or np.abs(data).max() > REJECT_A:
        return None
    return float(np.abs(data).max())


def _loop_array(msg) -> Optional[float]:
    """The largest |value| of a coil array the loop sends (14 finite values within the nodes'
    refusal bound REJECT_A, labelled coil); None for anything else."""
    from maglev_description.machine import COIL_NAMES

    dims = msg.layout.dim
    if len(msg.data) != len(COIL_NAMES) or len(dims) != 1 or dims[0].label != "coil":
        return None
    return _loop_peak(msg.data)


def touchdown(data: Data, t_from: float, t_to: float, rest_z: float, dt: float = 1e-3):
    """(time, speed [m/s]) of the first touchdown in [t_from, t_to) — z within TOUCHDOWN_BAND of
    the resting height, the speed the largest |dz| per plant step ``dt`` over the 10 steps
    before (each truth pose is one step: in real time the plant slows down rather than step
    without an answer, so the poses' wall stamps can be further apart than a step) — or None."""
    t, z = data.truth[:, 0], data.truth[:, 3]
    hit = np.nonzero((t >= t_from) & (t < t_to) & (z <= rest_z + TOUCHDOWN_BAND))[0]
    if not hit.size:
        return None
    k = int(hit[0])
    lo = max(0, k - 10)
    if k - lo < 1:
        return float(t[k]), math.nan
    return float(t[k]), float(np.abs(np.diff(z[lo:k + 1])).max() / dt)
