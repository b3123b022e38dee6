"""Display topics: the machine drawn at about 30 Hz, beside the loop (docs/interface.md,
"Display topics").

A node with a loop calls ``due()`` once per cycle and, when it is true, ``publish(...)`` after
the cycle's own messages: one cycle in ``every`` (on the loop's time, so a lockstep run repeats
exactly). A MarkerArray built from message objects each time would cost far more than the
loop's own messages, so its CDR bytes are made once from a template (``MarkerTemplate``) and
each message only writes the markers' stamps, poses and colours into a copy. Shapes, colours and the magnification come from
``maglev_description.scene``.
"""

from __future__ import annotations

import functools
import struct
import time
from typing import Dict, List, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from maglev_description import scene, urdf
from maglev_description.machine import COIL_NAMES, DEFAULT, Machine
from maglev_ros import cdr, coil_fault_channel, contract, display_parameters

#: How long a coil named by the driver's fault report is drawn failed before the controller's
#: report must name it too (its status comes once a second) [s].
REPORT_HOLD_S = 2.5
LABEL_RGBA = (0.9, 0.9, 0.9, 1.0)
_MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
LEGEND_RGBA = (1.0, 1.0, 1.0, 1.0)


@functools.lru_cache(maxsize=1)
def _typestore():
    """rosbags' Jazzy typestore, made once per process (its codecs are generated)."""
    return get_typestore(Stores.ROS2_JAZZY)


def part_marker(part: scene.Part, ns: str, ident: int) -> Marker:
    """The marker of one of the scene's solids (its pose written per message)."""
    m = Marker()
    m.header.frame_id = contract.FRAME_ID
    m.ns, m.id, m.action = ns, ident, Marker.ADD
    m.type = Marker.CYLINDER if part.kind == "cylinder" else Marker.CUBE
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in part.size)
    m.pose.orientation.w = 1.0
    return m


def text_marker(ns: str, ident: int, text: str, height: float) -> Marker:
    """A text facing the viewer, ``height`` [m] tall."""
    m = Marker()
    m.header.frame_id = contract.FRAME_ID
    m.ns, m.id, m.action, m.type = ns, ident, Marker.ADD, Marker.TEXT_VIEW_FACING
    m.scale.z = float(height)
    m.pose.orientation.w = 1.0
    m.text = text
    return m


class MarkerTemplate:
    """The CDR bytes of a MarkerArray of ``markers``, of which each message rewrites every
    marker's stamp, pose (position [m], quaternion (w, x, y, z)) and colour (RGBA).

    The fields' places are found by serialising the array once with a distinct sentinel in
    each of them and finding each sentinel once in the bytes (rclpy's own serialiser lays them
    out, so any message type version is handled alike)."""

    def __init__(self, markers: Sequence[Marker]) -> None:
        n = self.size = len(markers)
        sec, nsec, f8, f4 = 0x3A5C0000, 0x2F1B0000, float(2 ** 40), float(2 ** 22)
        for i, m in enumerate(markers):
            m.header.stamp.sec, m.header.stamp.nanosec = sec + i, nsec + i
            p, o = m.pose.position, m.pose.orientation
            p.x, p.y, p.z, o.x, o.y, o.z, o.w = (f8 + 8 * i + k for k in range(7))
            m.color.r, m.color.g, m.color.b, m.color.a = (f4 + 4 * i + k for k in range(4))
        # rclpy leaves the CDR padding bytes unset: rosbags' encoder writes them as zeros, so
        # that the messages' bytes depend on their values only
        store = _typestore()
        raw = bytes(store.serialize_cdr(store.deserialize_cdr(
            serialize_message(MarkerArray(markers=list(markers))), _MARKER_ARRAY), _MARKER_ARRAY))

        def find(packed: bytes) -> int:
            at = raw.find(packed)
            if at < 0 or raw.find(packed, at + 1) >= 0 or at % 4:
                raise RuntimeError("MarkerTemplate: a sentinel is not found once, aligned")
            return at

        stamp = [find(struct.pack("<iI", sec + i, nsec + i)) for i in range(n)]
        pose = [find(struct.pack("<7d", *(f8 + 8 * i + k for k in range(7)))) for i in range(n)]
        colour = [find(struct.pack("<4f", *(f4 + 4 * i + k for k in range(4)))) for i in range(n)]
        if any((p - 4) % 8 for p in pose):
            raise RuntimeError("MarkerTemplate: a pose is not 8-aligned in the CDR body")
        self._bytes = np.frombuffer(raw, dtype=np.uint8).copy()
        self._stamp = (np.asarray(stamp)[:, None] // 4 + np.arange(2)).ravel()
        self._pose = ((np.asarray(pose)[:, None] - 4) // 8 + np.arange(7)).ravel()  # f8 from 4
        self._colour = (np.asarray(colour)[:, None] // 4 + np.arange(4)).ravel()
        self._n4 = len(raw) // 4
        self._n8 = (len(raw) - 4) // 8

    def write(self, stamp_ns: int, positions, quaternions, rgba) -> bytes:
        """The message's bytes: every marker stamped ``stamp_ns`` [ns], at ``positions`` (n, 3)
        with ``quaternions`` (n, 4; w, x, y, z), coloured ``rgba`` (n, 4)."""
        buf = self._bytes.copy()
        words = np.ndarray((self._n4,), dtype="<i4", buffer=buf)
        doubles = np.ndarray((self._n8,), dtype="<f8", buffer=buf, offset=4)
        floats = np.ndarray((self._n4,), dtype="<f4", buffer=buf)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        words[self._stamp] = np.tile((sec, nsec), self.size)
        q = np.asarray(quaternions, dtype=float)
        doubles[self._pose] = np.hstack([np.asarray(positions, float), q[:, 1:], q[:, :1]]).ravel()
        floats[self._colour] = np.asarray(rgba, dtype=np.float32).ravel()
        return buf.tobytes()


class FaultsSeen:
    """The coils and sensors the stack has named in a fault, as the display shows them: the
    controller's status (``lost_coils``, ``faulty_sensors``) and, until that status names
    them, the coils of the driver's latest fault report (times: monotonic s)."""

    def __init__(self) -> None:
        self.coils: frozenset = frozenset()
        self.sensors: frozenset = frozenset()
        self._reported: Dict[str, float] = {}
        self._status_coils: frozenset = frozenset()

    def coil_report(self, coils: Sequence[str], now_s: float) -> None:
        self._reported.update({c: now_s for c in coils})
        self._refresh(now_s)

    def controller_status(self, values: Dict[str, str], now_s: float) -> None:
        """The key-values of the controller's status (space-separated names)."""
        self._status_coils = frozenset(values.get("lost_coils", "").split())
        self.sensors = frozenset(values.get("faulty_sensors", "").split())
        self._refresh(now_s)

    def refresh(self, now_s: float) -> None:
        """Forget the driver's reports older than REPORT_HOLD_S (also with no status coming)."""
        self._refresh(now_s)

    def _refresh(self, now_s: float) -> None:
        self._reported = {c: t for c, t in self._reported.items() if now_s - t < REPORT_HOLD_S}
        self.coils = self._status_coils | frozenset(self._reported)


def message(raw: bytes, msg_type):
    """The message of ``raw``, or None for bytes that are not one."""
    try:
        return deserialize_message(raw, msg_type)
    except Exception:  # noqa: BLE001 -- the rmw's errors for bytes that are not the type
        return None


class _Body:
    """The rows of the body's parts for a pose: scene.place over the parts' fixed frames."""

    def __init__(self, parts: Sequence[scene.Part]) -> None:
        self.parts = tuple(parts)
        self.positions = np.array([p.position for p in parts])
        self.quaternions = np.array([p.quaternion for p in parts])
        self.rgba = np.array([p.rgba for p in parts], dtype=np.float32)

    def place(self, pose6, factor: float):
        return scene.place(pose6, factor, self.positions, self.quaternions)


class _Display:
    """What both nodes' displays share: the parameters, the cadence, the publishers."""

    def __init__(self, node, rate_hz: float, p: dict, markers_topic: str, numbers_topic: str,
                 label: str, size: int) -> None:
        self.node = node
        self.every = scene.display_every(rate_hz, p[display_parameters.RATE])
        self.enabled = bool(p[display_parameters.ENABLED])
        self.factor = float(p[display_parameters.MAGNIFICATION])
        self._count = 0
        self.markers_pub = node.create_publisher(MarkerArray, markers_topic, contract.DISPLAY_QOS)
        self.numbers_pub = node.create_publisher(Float64MultiArray, numbers_topic,
                                                 contract.DISPLAY_QOS)
        self._numbers = cdr.ArrayMessage(label, size)
        self.subscriptions: List = []
        self.template = self._template()

    def due(self) -> bool:
        """One call per loop cycle: True every ``every``-th cycle while enabled."""
        self._count += 1
        if self._count < self.every:
            return False
        self._count = 0
        return self.enabled

    def set(self, changes: Dict[str, object]) -> None:
        """Run-time changes of ``display.enabled`` / ``display.magnification`` (checked)."""
        self.enabled = bool(changes.get(display_parameters.ENABLED, self.enabled))
        factor = float(changes.get(display_parameters.MAGNIFICATION, self.factor))
        if factor != self.factor:
            self.factor = factor
            self.template = self._template()

    def _publish(self, stamp_ns: int, rows, numbers) -> None:
        self.markers_pub.publish(self.template.write(stamp_ns, *rows))
        self.numbers_pub.publish(self._numbers.encode(numbers))

    def _template(self) -> MarkerTemplate:
        raise NotImplementedError


class PlantDisplay(_Display):
    """``markers`` (the body at its true pose, the coils coloured by their delivered
    currents, the sensors, labels and a legend) and ``display/plant`` (t [s], the true pose,
    the 14 currents [A]). A coil or sensor is drawn failed as the stack reports it
    (``driver/coil_faults``, the controller's ``/diagnostics``), not from the plant's own
    injection. It also publishes the machine's URDF once, on ``robot_description`` (latched).
    """

    def __init__(self, node, rate_hz: float, p: dict, machine: Machine = DEFAULT) -> None:
        self.machine = machine
        self.description_pub = node.create_publisher(String, contract.ROBOT_DESCRIPTION,
                                                     contract.DESCRIPTION_QOS)
        self.description_pub.publish(String(data=urdf.urdf(machine)))
        self.coils = scene.coils(machine)
        self.sensors = scene.sensors(machine)
        self.body = _Body(scene.body(machine))
        self.faults = FaultsSeen()
        self._controller_status = f"{node.get_namespace().rstrip('/')}/controller: control loop"
        super().__init__(node, rate_hz, p, contract.MARKERS, contract.DISPLAY_PLANT,
                         "display_plant", 7 + len(COIL_NAMES))
        fixed = self.coils + self.sensors
        n_text = len(fixed) + 1
        self._fixed_pos = np.array([q.position for q in fixed])
        self._fixed_quat = np.array([q.quaternion for q in fixed])
        self._text_pos = np.vstack([self._label_positions(), [[0.0, 0.0, 0.075]]])
        self._text_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n_text, 1))
        self._text_rgba = np.array([LABEL_RGBA] * (n_text - 1) + [LEGEND_RGBA], np.float32)
        self._sensor_rgba = np.array([q.rgba for q in self.sensors], dtype=np.float32)
        # taken as bytes: a malformed message on either (a flood) is dropped here, not in rclpy
        self._status_cdr = cdr.cdr_string(self._controller_status)
        self.subscriptions = [
            node.create_subscription(String, contract.COIL_FAULTS, self._on_coil_faults,
                                     contract.EVENTS_QOS, raw=True),
            node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS,
                                     self._on_diagnostics, 10, raw=True)]

    def _label_positions(self) -> np.ndarray:
        """Each coil's and sensor's label, outward of its centre and a little above."""
        pos = np.array([q.position for q in self.coils + self.sensors])
        out = pos * np.array([1.0, 1.0, 0.0])
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        return pos + 0.014 * out / np.where(norm > 0, norm, 1.0) + [0.0, 0.0, 0.012]

    def _template(self) -> MarkerTemplate:
        ms = [part_marker(q, "coils", i) for i, q in enumerate(self.coils)]
        ms += [part_marker(q, "sensors", i) for i, q in enumerate(self.sensors)]
        ms += [part_marker(q, "body", i) for i, q in enumerate(self.body.parts)]
        names = [c.name for c in self.machine.coils] + list(self.machine.sensor_names)
        ms += [text_marker("labels", i, name, 0.006) for i, name in enumerate(names)]
        limit = self.machine.current_limit_a
        ms.append(text_marker("legend", 0, f"true pose, motion x{self.factor:g}; coil current: "
                              f"red +{limit:g} A, grey 0, blue -{limit:g} A; magenta: failed",
                              0.006))
        return MarkerTemplate(ms)

    def publish(self, stamp_ns: int, pose6, currents) -> None:
        """The display of the body at ``pose6`` with the coils' ``currents`` [A]."""
        self.faults.refresh(time.monotonic())
        body_pos, body_quat = self.body.place(pose6, self.factor)
        coil_rgba = scene.current_rgba(currents, self.machine.current_limit_a)
        failed = np.float32(scene.FAILED_RGBA)
        for i, c in enumerate(self.machine.coils):
            if c.name in self.faults.coils:
                coil_rgba[i] = failed
        sensor_rgba = self._sensor_rgba.copy()
        for i, name in enumerate(self.machine.sensor_names):
            if name in self.faults.sensors:
                sensor_rgba[i] = failed
        rows = (np.vstack([self._fixed_pos, body_pos, self._text_pos]),
                np.vstack([self._fixed_quat, body_quat, self._text_quat]),
                np.vstack([coil_rgba, sensor_rgba, self.body.rgba, self._text_rgba]))
        self._publish(stamp_ns, rows, [stamp_ns * 1e-9, *np.asarray(pose6, float).tolist(),
                                       *np.asarray(currents, float).tolist()])

    def _on_coil_faults(self, raw: bytes) -> None:
        msg = message(raw, String)
        try:
            report = coil_fault_channel.decode_report(msg.data, COIL_NAMES) if msg else None
        except ValueError:
            report = None  # the controller says what is wrong with a report
        if report is not None:
            self.faults.coil_report(report.coils, time.monotonic())

    def _on_diagnostics(self, raw: bytes) -> None:
        if self._status_cdr not in raw:  # not the controller's status: a byte search only
            return
        msg = message(raw, DiagnosticArray)
        for s in (msg.status if msg is not None else ()):
            if s.name == self._controller_status:
                self.faults.controller_status({kv.key: kv.value for kv in s.values},
                                              time.monotonic())


class ControllerDisplay(_Display):
    """``markers/estimate`` (the body at the law's estimate, the reference) and
    ``display/controller`` (t [s], the estimate, the reference)."""

    def __init__(self, node, rate_hz: float, p: dict, machine: Machine = DEFAULT) -> None:
        self.estimate = _Body(scene.body(machine, scene.BODY_RGBA["estimate"]))
        self.reference = _Body(scene.body(machine, scene.BODY_RGBA["reference"])[:1])
        super().__init__(node, rate_hz, p, contract.MARKERS_ESTIMATE, contract.DISPLAY_CONTROLLER,
                         "display_controller", 13)
        self._text = (np.array([[0.0, 0.0, 0.066]]), np.array([[1.0, 0.0, 0.0, 0.0]]),
                      np.array([LEGEND_RGBA], np.float32))

    def _template(self) -> MarkerTemplate:
        ms = [part_marker(q, "estimate", i) for i, q in enumerate(self.estimate.parts)]
        ms += [part_marker(q, "reference", i) for i, q in enumerate(self.reference.parts)]
        ms.append(text_marker("legend", 0, f"estimate (cyan), reference (yellow), motion "
                              f"x{self.factor:g}", 0.006))
        return MarkerTemplate(ms)

    def publish(self, stamp_ns: int, estimate6, reference6) -> None:
        est = self.estimate.place(estimate6, self.factor)
        ref = self.reference.place(reference6, self.factor)
        rows = (np.vstack([est[0], ref[0], self._text[0]]),
                np.vstack([est[1], ref[1], self._text[1]]),
                np.vstack([self.estimate.rgba, self.reference.rgba, self._text[2]]))
        self._publish(stamp_ns, rows, [stamp_ns * 1e-9, *np.asarray(estimate6, float).tolist(),
                                       *np.asarray(reference6, float).tolist()])
