"""What ``maglev view`` shows, as data: no ROS, no web server (view_link fills it, view_page
draws it).

``Inbox`` takes what the rclpy thread receives (thread-safe) and ``Model.apply`` moves it into
the page's state: the display samples of the last ``WINDOW_S`` of plant time, the newest pose,
currents and reference, the diagnostics, the faults the stack named, the link's state and the
replies to the page's requests. Units: plant time in s, lengths in m, angles in rad, currents in
A; the page's texts and plots in µm, µrad and A.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from maglev_description.machine import AXIS_NAMES, COIL_NAMES
from maglev_tools import units

#: The display topics' arrays: label and length (docs/interface.md, "Display topics").
PLANT_LABEL, PLANT_SIZE = "display_plant", 1 + 6 + len(COIL_NAMES)
CONTROLLER_LABEL, CONTROLLER_SIZE = "display_controller", 1 + 6 + 6
#: The plots' span of plant time [s].
WINDOW_S = 5.0
#: Display data older than this (wall time) make the page say the data stopped [s].
STALE_S = 2.0
#: The page shows lengths in µm and angles in µrad.
TO_MICRO = 1e6
UNITS = {a: ("µm" if units.kind_of(a) == "length" else "µrad") for a in AXIS_NAMES}
#: The diagnostic status of the controller, by its name relative to the namespace.
CONTROLLER_STATUS = "controller: control loop"
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


@dataclass(frozen=True)
class Request:
    """A request of the page to the stack: ``kind`` 'trigger' (std_srvs/Trigger service
    ``<node>/<name>``) or 'set' (parameter ``name`` of ``node`` to ``value``); ``what`` is how
    the reply names it."""

    kind: str
    node: str
    name: str
    value: object = None
    what: str = ""


@dataclass(frozen=True)
class Status:
    """One DiagnosticStatus: name, level (0 OK, 1 WARN, 2 ERROR, 3 STALE), message, values."""

    name: str
    level: int
    message: str
    values: Dict[str, str] = field(default_factory=dict)


def step_request(axis: str, text: str) -> Request:
    """The set-point of ``axis`` to ``text`` (a number with a unit, ``100um``, ``1mrad``; bare:
    SI) as a request; ValueError naming the text and the units allowed."""
    if axis not in AXIS_NAMES:
        raise ValueError(f"axis {axis!r} is not one of {', '.join(AXIS_NAMES)}")
    value = units.parse(text, units.kind_of(axis))
    return Request("set", "controller", f"setpoint.{axis}", value,
                   f"set-point {axis} = {value * TO_MICRO:g} {UNITS[axis]}")


def array(values: Sequence[float], label: str, want_label: str, size: int) -> Optional[np.ndarray]:
    """The values of a display array, or None if its label or length is not the one expected
    or a value is not finite (refused: drawn from nothing rather than from garbage)."""
    if label != want_label or len(values) != size:
        return None
    a = np.asarray(values, dtype=float)
    return a if np.all(np.isfinite(a)) else None


class Inbox:
    """What the rclpy thread hands to the page, behind a lock: ``put_*`` from that thread (and
    ``reply`` from any), ``take()`` from the page's."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._plant: List[np.ndarray] = []
        self._controller: List[np.ndarray] = []
        self._statuses: List[Status] = []
        self._replies: List[str] = []
        self._coils: Optional[frozenset] = None
        self._sensors: Optional[frozenset] = None
        self._link: Optional[Tuple[str, bool]] = None
        self.refused = 0  # display arrays refused (wrong label or length, not finite)

    def put_plant(self, label: str, values: Sequence[float]) -> None:
        self._put(self._plant, array(values, label, PLANT_LABEL, PLANT_SIZE))

    def put_controller(self, label: str, values: Sequence[float]) -> None:
        self._put(self._controller, array(values, label, CONTROLLER_LABEL, CONTROLLER_SIZE))

    def _put(self, rows: list, row: Optional[np.ndarray]) -> None:
        with self._lock:
            if row is None:
                self.refused += 1
            else:
                rows.append(row)

    def put_statuses(self, statuses: Sequence[Status]) -> None:
        with self._lock:
            self._statuses.extend(statuses)

    def put_faults(self, coils, sensors) -> None:
        with self._lock:
            self._coils, self._sensors = frozenset(coils), frozenset(sensors)

    def put_link(self, text: str, connected: bool) -> None:
        """The link's state: a connection (``text`` names the stack) or why there is none."""
        with self._lock:
            self._link = (text, connected)

    def reply(self, text: str) -> None:
        with self._lock:
            self._replies.append(text)

    def take(self) -> dict:
        """Everything put since the last take (keys: plant, controller, statuses, replies,
        faults (None: unchanged), link (None: unchanged))."""
        with self._lock:
            out = {"plant": self._plant, "controller": self._controller,
                   "statuses": self._statuses, "replies": self._replies,
                   "faults": None if self._coils is None else (self._coils, self._sensors),
                   "link": self._link}
            self._plant, self._controller, self._statuses, self._replies = [], [], [], []
            self._coils = self._sensors = self._link = None
        return out


class Model:
    """The page's state. ``apply(inbox.take(), now_s)`` with the wall (monotonic) time [s]."""

    def __init__(self, window_s: float = WINDOW_S) -> None:
        self.window_s = window_s
        self.plant = np.empty((0, PLANT_SIZE))
        self.controller = np.empty((0, CONTROLLER_SIZE))
        self.statuses: Dict[str, Status] = {}
        self.coils_failed: frozenset = frozenset()
        self.sensors_failed: frozenset = frozenset()
        self.link_text, self.connected = "no stack", False
        self.reply = ""
        self.last_data_s: Optional[float] = None  # wall time of the newest plant sample

    def apply(self, batch: dict, now_s: float) -> None:
        if batch["link"] is not None:
            text, connected = batch["link"]
            if (text, connected) != (self.link_text, self.connected):
                self.clear()  # another stack (or none): nothing of the last one stays
            self.link_text, self.connected = text, connected
        self.plant = self._extend(self.plant, batch["plant"])
        self.controller = self._extend(self.controller, batch["controller"])
        if batch["plant"]:
            self.last_data_s = now_s
        for s in batch["statuses"]:
            self.statuses[s.name] = s
        if batch["faults"] is not None:
            self.coils_failed, self.sensors_failed = batch["faults"]
        if batch["replies"]:
            self.reply = batch["replies"][-1]

    def clear(self) -> None:
        self.plant = np.empty((0, PLANT_SIZE))
        self.controller = np.empty((0, CONTROLLER_SIZE))
        self.statuses, self.last_data_s = {}, None
        self.coils_failed = self.sensors_failed = frozenset()

    def _extend(self, rows: np.ndarray, new: List[np.ndarray]) -> np.ndarray:
        """``rows`` and ``new`` within the window of the newest plant time; a time that goes
        back (the plant started again) starts the window afresh."""
        if not new:
            return rows
        add = np.vstack(new)
        if len(rows) and add[0, 0] < rows[-1, 0]:
            rows = rows[:0]
        rows = np.vstack([rows, add])
        back = np.nonzero(np.diff(rows[:, 0]) < 0)[0]
        if len(back):
            rows = rows[back[-1] + 1:]
        return rows[rows[:, 0] >= rows[-1, 0] - self.window_s]

    # -- what the page shows --

    @property
    def pose(self) -> Optional[np.ndarray]:
        """The newest true pose (x, y, z [m], roll, pitch, yaw [rad]), or None."""
        return self.plant[-1, 1:7] if len(self.plant) else None

    @property
    def currents(self) -> Optional[np.ndarray]:
        """The newest delivered coil currents [A] in coil order, or None."""
        return self.plant[-1, 7:] if len(self.plant) else None

    @property
    def reference(self) -> Optional[np.ndarray]:
        """The newest reference pose of the controller, or None."""
        return self.controller[-1, 7:13] if len(self.controller) else None

    def stack_text(self, now_s: float) -> str:
        """The link and whether display data come (with the newest plant time)."""
        if not self.connected:
            return self.link_text
        if self.last_data_s is None:
            return f"{self.link_text} · waiting for the display topics"
        if now_s - self.last_data_s > STALE_S:
            return (f"{self.link_text} · no display data for {now_s - self.last_data_s:.0f} s "
                    f"(plant time {self.plant[-1, 0]:.3f} s)")
        return f"{self.link_text} · plant time {self.plant[-1, 0]:.3f} s"

    def axis_text(self, axis: str) -> str:
        """The body's true displacement on ``axis``: ``z = -1500.0 µm`` (``z = –`` if none)."""
        pose = self.pose
        if pose is None:
            return f"{axis} = –"
        return f"{axis} = {pose[AXIS_NAMES.index(axis)] * TO_MICRO:.1f} {UNITS[axis]}"

    def controller_status(self) -> Optional[Status]:
        return next((s for n, s in self.statuses.items()
                     if n.endswith("/" + CONTROLLER_STATUS)), None)

    def mode_text(self) -> str:
        """The controller's mode and, if any, its fault and the sensors and coils it lost."""
        s = self.controller_status()
        if s is None:
            return "–"
        v = s.values
        out = v.get("mode", "?")
        extra = [f"{k.replace('_', ' ')}: {v[k]}" for k in ("fault", "faulty_sensors",
                                                             "lost_coils")
                 if v.get(k, "").strip() not in ("", "none", "None", "False", "false")]
        return out + (" (" + "; ".join(extra) + ")" if extra else "")

    def diagnostics_text(self) -> str:
        """One line per node's newest status: level, name, message (markdown)."""
        if not self.statuses:
            return "diagnostics: none yet"
        return "  \n".join(f"**{LEVELS.get(s.level, s.level)}** `{s.name}`: {s.message or '–'}"
                           for _, s in sorted(self.statuses.items()))

    def axis_series(self, axis: str) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(plant time [s], true value, reference at that time [µm | µrad]) over the window;
        the reference held from the controller's newest sample at or before each time (NaN
        before its first)."""
        i = AXIS_NAMES.index(axis)
        t = self.plant[:, 0]
        truth = self.plant[:, 1 + i] * TO_MICRO
        ref = np.full(len(t), math.nan)
        if len(self.controller):
            k = np.searchsorted(self.controller[:, 0], t, side="right") - 1
            ok = k >= 0
            ref[ok] = self.controller[k[ok], 7 + i] * TO_MICRO
        return t, truth, ref

    def current_series(self) -> Tuple[np.ndarray, ...]:
        """(plant time [s], then the 14 delivered currents [A] in coil order) over the window."""
        return (self.plant[:, 0],) + tuple(self.plant[:, 7 + k] for k in range(len(COIL_NAMES)))
