"""The ROS contract of INTERFACE.md in one place: names, QoS, message packing and checking,
diagnostics and loop statistics. Used by the three nodes and the ``maglev`` command.

Topic and service names are relative, so ``--ros-args -r __ns:=/other`` moves the whole stack;
the default namespace is ``/maglev``. Arrays travel as std_msgs/Float64MultiArray with
``layout.dim[0].label`` naming the element kind ("hall", "coil", "axis"), as ros2_control's
forward_command_controller does; the element names are read-only node parameters.
"""

from __future__ import annotations

import math
import struct
import sys
import time
from typing import Callable, Dict, Iterable, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from maglev_description import scheduling

NAMESPACE = "/maglev"
FRAME_ID = "maglev_base"

HALL_VOLTAGES = "hall_voltages"
COIL_COMMAND = "coil_currents/command"
COIL_CURRENTS = "coil_currents"
POSE = "pose"
POSE_TRUTH = "pose/truth"
REFERENCE = "reference"
SETPOINT = "setpoint"
AXIS_EFFORTS = "axis_efforts"
DIAGNOSTICS = "/diagnostics"

#: Reliable, volatile, keep-last 10: every cycle's message is delivered in order (REP 2003's
#: reliable default; a lost sample would cost a control cycle).
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: For the loop's inputs: a deep queue, so that a burst of junk on a topic cannot push the
#: stack's own samples out of it before the callback runs.
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def array_msg(values, label: str) -> Float64MultiArray:
    """Float64MultiArray of ``values`` with one labelled dimension."""
    msg = Float64MultiArray()
    data = [float(v) for v in values]
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg.data = data
    return msg


# --- CDR on the 1 kHz path ----------------------------------------------------------------------
# rclpy converts every message between Python objects and C structs field by field: a
# Float64MultiArray costs ~27 us to publish and ~30 us to take, plus ~12 us to check. The loop's
# own arrays and poses are written and read as their CDR bytes instead (``publish(bytes)``,
# ``raw=True`` subscriptions): ~15 us and ~7 us. The bytes are what
# ``rclpy.serialization.serialize_message`` gives (the same length and bytes; the alignment
# padding, which rclpy leaves uninitialised, is zero here: tests/unit/test_cdr.py), so nothing
# changes on the wire: any ROS tool sees ordinary messages.

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
_U32 = {True: struct.Struct("<I"), False: struct.Struct(">I")}


def _pad(offset: int, align: int) -> int:
    """Padding before a field at ``offset`` (from the start, encapsulation included): CDR aligns
    relative to the end of the 4-byte encapsulation header."""
    return -(offset - 4) % align


def cdr_string(text: str) -> bytes:
    """A little-endian CDR string (length with the NUL, bytes, NUL), as it appears at a 4-aligned
    offset of a message."""
    data = text.encode() + b"\x00"
    return struct.pack("<I", len(data)) + data


class ArrayMessage:
    """A Float64MultiArray with one labelled dimension, for 1 kHz publishing: ``encode`` gives
    its CDR bytes (publish those)."""

    def __init__(self, label: str, size: int):
        self.size = size
        head = _CDR_LE + struct.pack("<I", 1)  # one dimension
        head += cdr_string(label)
        head += b"\x00" * _pad(len(head), 4) + struct.pack("<III", size, size, 0)  # data_offset 0
        head += struct.pack("<I", size)
        head += b"\x00" * _pad(len(head), 8)
        self._head = head
        self._pack = struct.Struct(f"<{size}d").pack

    def encode(self, values) -> bytes:
        """The CDR bytes of the message with ``values`` (exactly ``size`` of them)."""
        return self._head + self._pack(*values)


def decode_array(raw: bytes):
    """(label of the first dimension or "", values) of a CDR Float64MultiArray; ValueError for
    bytes that are not one (truncated, unknown encapsulation)."""
    try:
        if raw[0] != 0 or raw[1] not in (0, 1):
            raise ValueError(f"unknown CDR encapsulation {raw[:2].hex()}")
        little = raw[1] == 1
        u32 = _U32[little].unpack_from
        o = 4
        (ndim,) = u32(raw, o)
        o += 4
        label = ""
        for k in range(ndim):
            (n,) = u32(raw, o)
            if k == 0:
                label = raw[o + 4:o + 3 + n].decode(errors="replace")
            o += 4 + n
            o += _pad(o, 4) + 8  # size, stride
            if o > len(raw):
                raise ValueError("truncated layout")
        o += 4  # data_offset
        (count,) = u32(raw, o)
        o += 4
        o += _pad(o, 8)
        if o + 8 * count > len(raw):
            raise ValueError(f"truncated data ({count} values announced)")
        return label, struct.unpack_from(f"{'<' if little else '>'}{count}d", raw, o)
    except (struct.error, IndexError) as err:
        raise ValueError(f"not a Float64MultiArray: {err}") from None


def read_raw_array(raw: bytes, n: int, what: str, max_abs: Optional[float] = None) -> list:
    """The n values of a CDR Float64MultiArray as floats, checked like :func:`read_array`."""
    try:
        _, vals = decode_array(raw)
    except ValueError as err:
        raise ValueError(f"{what}: {err}") from None
    if len(vals) != n:
        raise ValueError(f"{what}: {len(vals)} values, expected {n}")
    limit = sys.float_info.max if max_abs is None else max_abs  # inf is refused either way
    for k, v in enumerate(vals):
        if not -limit <= v <= limit:  # NaN fails every comparison
            if not math.isfinite(v):
                raise ValueError(f"{what}: non-finite value at index {k}")
            raise ValueError(f"{what}: value {v:g} at index {k} beyond +-{max_abs:g}")
    return list(vals)


_CLOCK = struct.Struct("<4siI")
_CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian, no options


def encode_clock(ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``ns`` nanoseconds as CDR bytes (what serialize_message writes):
    the lockstep plant publishes one per step."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return _CLOCK.pack(_CDR_HEADER, sec, nsec)


class PoseEncoder:
    """CDR bytes of a PoseStamped (frame ``frame_id``) from [x, y, z, roll, pitch, yaw] and a
    stamp, for 1 kHz publishing."""

    def __init__(self, frame_id: str = FRAME_ID):
        frame = cdr_string(frame_id)  # at offset 12, after the stamp
        self._frame = frame + b"\x00" * _pad(12 + len(frame), 8)
        self._stamp = struct.Struct("<iI").pack
        self._pose = struct.Struct("<7d").pack

    def encode(self, pose6, sec: int, nanosec: int) -> bytes:
        qx, qy, qz, qw = quaternion_from_rpy(pose6[3], pose6[4], pose6[5])
        return (_CDR_LE + self._stamp(sec, nanosec) + self._frame
                + self._pose(pose6[0], pose6[1], pose6[2], qx, qy, qz, qw))


def read_array(msg: Float64MultiArray, n: int, what: str,
               max_abs: Optional[float] = None) -> np.ndarray:
    """The n values of ``msg`` as floats; ValueError (saying why) for a wrong length, a non-finite
    value or one beyond ``max_abs``."""
    data = msg.data
    if len(data) != n:
        raise ValueError(f"{what}: {len(data)} values, expected {n}")
    a = np.array(data, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: non-finite value at index {int(np.argmin(np.isfinite(a)))}")
    if max_abs is not None and np.abs(a).max() > max_abs:
        k = int(np.argmax(np.abs(a)))
        raise ValueError(f"{what}: value {a[k]:g} at index {k} beyond +-{max_abs:g}")
    return a


def quaternion_from_rpy(roll: float, pitch: float, yaw: float):
    """(x, y, z, w) of Z-Y-X Euler angles (yaw, then pitch, then roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def rpy_from_quaternion(x: float, y: float, z: float, w: float):
    """Z-Y-X Euler angles (roll, pitch, yaw) of a unit quaternion."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def pose_msg(pose6, stamp, frame_id: str = FRAME_ID) -> PoseStamped:
    """PoseStamped of [x, y, z, roll, pitch, yaw] relative to nominal."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p = msg.pose.position
    p.x, p.y, p.z = float(pose6[0]), float(pose6[1]), float(pose6[2])
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_rpy(float(pose6[3]), float(pose6[4]), float(pose6[5]))
    return msg


def read_pose(msg: PoseStamped) -> np.ndarray:
    """[x, y, z, roll, pitch, yaw] of a PoseStamped; ValueError for non-finite values or an
    orientation that is not a unit quaternion (|q| off 1 by more than 1e-3)."""
    p, o = msg.pose.position, msg.pose.orientation
    vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("pose: non-finite value")
    norm = math.sqrt(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"pose: orientation is not a unit quaternion (|q| = {norm:g})")
    return np.array((p.x, p.y, p.z) + rpy_from_quaternion(o.x / norm, o.y / norm, o.z / norm,
                                                           o.w / norm))


class LoopStats:
    """Period and compute-time statistics of a periodic callback, reset at every report."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._last: Optional[float] = None
        self.count = 0
        self._p_sum = self._p_sq = 0.0
        self.period_max = 0.0
        self._c_sum = 0.0
        self.compute_max = 0.0

    def tick(self, now_s: float, compute_s: float) -> None:
        if self._last is not None:
            p = now_s - self._last
            self._p_sum += p
            self._p_sq += p * p
            self.period_max = max(self.period_max, p)
        self._last = now_s
        self.count += 1
        self._c_sum += compute_s
        self.compute_max = max(self.compute_max, compute_s)

    def values(self) -> Dict[str, str]:
        n = max(self.count - 1, 1)
        mean = self._p_sum / n
        std = math.sqrt(max(self._p_sq / n - mean * mean, 0.0))
        return {"cycles": str(self.count),
                "rate_hz": f"{(1.0 / mean) if mean > 0 else 0.0:.1f}",
                "period_mean_ms": f"{mean * 1e3:.3f}", "period_std_ms": f"{std * 1e3:.3f}",
                "period_max_ms": f"{self.period_max * 1e3:.3f}",
                "compute_mean_us": f"{self._c_sum / max(self.count, 1) * 1e6:.1f}",
                "compute_max_us": f"{self.compute_max * 1e6:.1f}"}


class Throttle:
    """True at most once per ``period_s`` of wall time (for throttled warnings)."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._next = 0.0

    def __call__(self) -> bool:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period_s
            return True
        return False


class AfterCycle:
    """A periodic report (diagnostics) run right after a control cycle instead of when its timer
    fires: ``timer()`` (the timer's callback) only marks it due while the loop runs, and the
    node calls ``cycle_done()`` after a cycle's publish, in the idle time before the next
    sample. Its ~0.2-0.5 ms of Python then no longer delays a sample that arrives meanwhile
    (measured: a third of the late answers at 1 kHz fell on the nodes' 1 Hz diagnostics). With
    no cycle for ``idle_s``, the timer runs the report itself."""

    def __init__(self, report: Callable[[], None], idle_s: float = 0.05) -> None:
        self.report = report
        self.idle_s = idle_s
        self.due = False
        self._last_cycle = -math.inf

    def timer(self) -> None:
        if self.due or time.monotonic() - self._last_cycle > self.idle_s:
            # idle, or still due from the last tick (no cycle ended since): report now
            self.due = False
            self.report()
        else:
            self.due = True

    def cycle_done(self) -> None:
        self._last_cycle = time.monotonic()
        if self.due:
            self.due = False
            self.report()


def status(name: str, hardware_id: str, level: int, message: str,
           values: Dict[str, object]) -> DiagnosticStatus:
    st = DiagnosticStatus()
    st.name, st.hardware_id, st.message = name, hardware_id, message
    st.level = bytes([level]) if isinstance(st.level, bytes) else level
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


def diagnostic_array(stamp, statuses: Iterable[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


OK, WARN, ERROR, STALE = 0, 1, 2, 3



def strip_event_handlers(node) -> int:
    """Remove the QoS-event waitables (incompatible-QoS and similar warnings) that rclpy adds to
    every publisher and subscription, including its own /rosout and /parameter_events ones.
    Each is polled at every executor wake-up: with ~12 of them a 1 kHz node spends ~0.2 ms of
    CPU per cycle on nothing. The stack's endpoints all use ``QOS``, so nothing is lost.
    Returns how many were removed."""
    from rclpy.event_handler import EventHandler

    removed = 0
    for w in list(node.waitables):
        if isinstance(w, EventHandler):
            node.remove_waitable(w)
            removed += 1
    # Their owners no longer list them either, so destroy_publisher / destroy_subscription do
    # not look for them; the handles are destroyed with them here.
    for entity in (*node.publishers, *node.subscriptions):
        for handler in getattr(entity, "event_handlers", ()):
            handler.destroy()
        if hasattr(entity, "event_handlers"):
            entity.event_handlers = []
    return removed


#: Simulated time: the longest a sample or a command waits (wall time) for the /clock message
#: of its time before it is used with the clock as it reads (``ClockCatchUp``) [s].
CLOCK_WAIT_S = 0.1


def take(sub):
    """The next message waiting on subscription ``sub`` as (message, message info), or None;
    taken directly, outside any executor (a raw subscription gives the CDR bytes)."""
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, sub.raw)


def take_all(sub):
    """Every message waiting on ``sub`` now, oldest first, as (message, message info)."""
    while True:
        taken = take(sub)
        if taken is None:
            return
        yield taken


class SubscriptionWait:
    """Block on one subscription outside the executor: ``wait(timeout_s)`` returns when a
    message is ready or after ``timeout_s`` of wall time (a wait set of its own, made once)."""

    def __init__(self, sub, context) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self.subscription = sub
        self._ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout_s: float) -> None:
        ws = self._ws
        ws.clear_entities()
        with self.subscription.handle:
            ws.add_subscription(self.subscription.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))


class ClockCatchUp:
    """Simulated time: take the /clock message that a sample (or the command answering it)
    overtook.

    The lockstep plant publishes /clock t_k before sample k, but the two come from different
    writers (the clock best effort, through rclpy's TimeSource), so on a loaded machine a node
    can be handed sample k, or the controller's command for it, while its clock still reads
    t_(k-1): the driver would advance its amplifiers by 0 and then 2 periods instead of 1 and 1,
    and two runs with one seed would differ. ``now_after(last_ns)`` returns the node time [ns]
    on simulated time (``use_sim_time``, followed when it is set), None on the system clock
    (nothing read: the caller reads the clock where it costs the loop nothing). When the time
    still equals ``last_ns`` (the time the node last acted at: in lockstep every sample comes at
    a new time), it first takes /clock messages from the node's TimeSource subscription, running
    its callback, until the time moves or ``timeout_s`` (default ``CLOCK_WAIT_S``) of wall time
    passed (a paused clock, or the same sample published again). ``waits`` and ``timeouts``
    count both outcomes for the diagnostics."""

    def __init__(self, node, timeout_s: Optional[float] = None) -> None:
        self._node = node
        self._timeout_s = float(CLOCK_WAIT_S if timeout_s is None else timeout_s)
        self._wait: Optional[SubscriptionWait] = None
        self.simulated = node.get_parameter("use_sim_time").value is True
        node.add_post_set_parameters_callback(self._on_parameters)
        self.waits = 0
        self.timeouts = 0

    def _on_parameters(self, params) -> None:
        for p in params:
            if p.name == "use_sim_time":
                self.simulated = p.value is True

    def _clock_wait(self) -> Optional[SubscriptionWait]:
        # looked up when needed: the TimeSource makes a new subscription when use_sim_time is
        # set again (and /clock may be remapped)
        name = self._node.resolve_topic_name("/clock")
        sub = next((s for s in self._node.subscriptions if s.topic_name == name), None)
        if sub is None:
            return None
        if self._wait is None or self._wait.subscription is not sub:
            self._wait = SubscriptionWait(sub, self._node.context)
        return self._wait

    def now_after(self, last_ns: Optional[int]) -> Optional[int]:
        if not self.simulated:
            return None
        clock = self._node.get_clock()
        now = clock.now().nanoseconds
        if now != last_ns:
            return now
        waiter = self._clock_wait()
        if waiter is None:
            return now
        self.waits += 1
        sub = waiter.subscription
        deadline = time.monotonic() + self._timeout_s
        while True:
            for msg, _ in take_all(sub):
                sub.callback(msg)
                now = clock.now().nanoseconds
                if now != last_ns:
                    return now
            left = deadline - time.monotonic()
            if left <= 0 or not self._node.context.ok():
                self.timeouts += 1
                return now
            waiter.wait(left)


#: Default of every node's ``realtime_priority`` (SCHED_FIFO; ros2_control's default too).
REALTIME_PRIORITY = 50


def declare_realtime_priority(node, simulated_time: bool) -> int:
    """Declare the node's read-only ``realtime_priority`` (see maglev_description.scheduling)
    and return the priority ``run_node`` is to apply; ValueError naming the value and range.
    On simulated time (lockstep: the plant's mode, use_sim_time for the others) it is 0: that
    loop has no deadlines and runs as fast as it can, so a real-time priority would only take
    the cores from every other process (and measured slower: 1120 against 1175 cycles/s)."""
    node.declare_parameter(scheduling.PARAMETER, REALTIME_PRIORITY, ParameterDescriptor(
        description=scheduling.DESCRIPTION + "; not applied on simulated time (lockstep)",
        read_only=True,
        additional_constraints=f"integer in [0, {scheduling.MAX_PRIORITY}]; start-up only",
        integer_range=[IntegerRange(from_value=0, to_value=scheduling.MAX_PRIORITY, step=1)]))
    priority = scheduling.check_priority(node.get_parameter(scheduling.PARAMETER).value)
    node.scheduling = ("normal scheduler (realtime_priority 0)" if priority == 0 else
                       "normal scheduler (realtime_priority is applied by the node's main)")
    if simulated_time and priority:
        node.scheduling = (f"normal scheduler: on simulated time (lockstep) realtime_priority "
                           f"{priority} is not applied")
        return 0
    return priority


def apply_realtime_priority(node, priority: int) -> str:
    """Put the node's process on SCHED_FIFO ``priority`` (0: no change); logs what is in
    effect (a warning naming the reason if the system refused) and keeps it in
    ``node.scheduling`` for the diagnostics."""
    ok = True
    if priority:
        ok, node.scheduling = scheduling.apply_priority(priority)
    (node.get_logger().info if ok else node.get_logger().warning)(
        f"scheduling: {node.scheduling}")
    return node.scheduling


def run_node(factory, args=None) -> int:
    """The Jazzy node skeleton: init, build the node, spin a SingleThreadedExecutor, and shut
    down quietly on Ctrl-C / SIGTERM (a callback racing the shutdown is not an error). A node
    that refuses its start-up parameters (ValueError) prints why and returns 1."""
    import gc
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from maglev_description.lean_executor import LeanExecutor

    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except (ValueError, ParameterException) as err:  # a refused start-up parameter
            print(f"{getattr(factory, '__name__', 'node')}: invalid parameter: {err}",
                  file=sys.stderr)
            return 1
        strip_event_handlers(node)
        apply_realtime_priority(node, node.realtime_priority)
        executor = LeanExecutor()
        executor.add_node(node)
        for callback, period_s in getattr(node, "periodic", ()):  # wall-clock loops of the node
            executor.add_periodic(callback, period_s)
        # Everything built so far (modules, node, tables) lives as long as the process: out of
        # the collector's sight, so that a full collection during the loop does not walk it
        gc.collect()
        gc.freeze()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise  # a real error; after shutdown began it is only the race
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
