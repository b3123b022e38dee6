"""The linearised plant (Eq. 47-58) with the nonlinear plant's interface, for the plant node's
``model: linear | paper`` and for comparisons.

Each axis: q'' + a1 q' + a0 q = b0 u - g_q, u = A i the axis efforts of Eq. 59-64 and g_q the
weight on z only (so the hover needs u_z = g / b0, i.e. 0.765 A per levitating coil with Table
3's constants). Exact zero-order-hold discretisation per step. Stops: the coordinates are clamped
inelastically at +-1.5 mm and +-1.5 deg. Hall outputs as the nonlinear plant's.
"""

from __future__ import annotations

import math
from typing import Dict

import numpy as np

from maglev_description import hall as hall_chain
from maglev_description import kinematics
from maglev_description.hall import HallArray
from maglev_description.machine import AXIS_NAMES, DEFAULT, G0, Machine
from maglev_description.matrices import effort_matrix
from maglev_description import linear_model
from maglev_sim.plant import _currents, _vector


class LinearPlant:
    """Six decoupled second-order axes; ``preset`` "default" (Table 3) or "paper" (Eq. 53-58)."""

    def __init__(self, machine: Machine = DEFAULT, preset: str = "default", noise: bool = True,
                 seed: int = 0, stops: bool = True):
        self.machine = machine
        self.models: Dict[str, linear_model.AxisModel] = linear_model.preset(preset)
        self.preset = preset
        self.stops = stops
        self.hall = HallArray(machine.sensors, machine.hall, seed=seed, noise=noise)
        self._a = effort_matrix()
        self._bias = np.zeros(6)
        self._bias[2] = G0
        self._b0 = np.array([self.models[a].b0 for a in AXIS_NAMES])
        self.trim_current_a = G0 / self.models["z"].b0 / 4.0
        self._disc: Dict[float, tuple] = {}
        self._q = np.zeros(6)
        self._v = np.zeros(6)
        self._currents = np.zeros(len(machine.coils))
        #: the external disturbance (force [N], torque [N m], base frame), as the nonlinear
        #: plant's
        self.disturbance = np.zeros(6)
        body = machine.body
        self._inertia = np.array((body.mass_kg,) * 3 + body.inertia_diag)
        self.time_s = 0.0
        self.reset()

    def set_disturbance(self, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, 0.0)) -> None:
        """The external force [N] and torque [N m] from now on (``Plant.set_disturbance``):
        on each axis, its force over the mass or torque over the inertia."""
        f = _vector("disturbance.force", force_n, 3)
        t = _vector("disturbance.torque", torque_nm, 3)
        self.disturbance[:3] = f
        self.disturbance[3:] = t

    @property
    def n_coils(self) -> int:
        return len(self.machine.coils)

    def trim_currents(self) -> np.ndarray:
        return np.array(self.machine.trim_currents(self.trim_current_a))

    def resting_pose(self) -> np.ndarray:
        return np.array((0.0, 0.0, -self.machine.stops.translation_m, 0.0, 0.0, 0.0))

    def reset(self, pose=None, velocity=None) -> None:
        self._q = self.resting_pose() if pose is None else _vector("pose", pose, 6)
        self._v = np.zeros(6) if velocity is None else _vector("velocity", velocity, 6)
        self.time_s = 0.0
        self._currents = np.zeros(self.n_coils)

    def _discretised(self, dt: float):
        if dt not in self._disc:
            ad, bd = zip(*(self.models[a].discretize(dt) for a in AXIS_NAMES))
            self._disc[dt] = (np.array(ad), np.array([b[:, 0] for b in bd]))
        return self._disc[dt]

    def step(self, currents_a, dt_s: float) -> None:
        """Advance by dt_s [s] with the 14 currents [A] held."""
        i = _currents(currents_a, self.n_coils).copy()
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s = {dt_s!r} is invalid: must be a finite number > 0")
        ad, bd = self._discretised(float(dt_s))
        # Bd already carries b0: the weight and the disturbance as efforts
        u = self._a @ i + (self.disturbance / self._inertia - self._bias) / self._b0
        q = ad[:, 0, 0] * self._q + ad[:, 0, 1] * self._v + bd[:, 0] * u
        v = ad[:, 1, 0] * self._q + ad[:, 1, 1] * self._v + bd[:, 1] * u
        if self.stops:
            st = self.machine.stops
            lim = np.array([st.translation_m] * 3 + [st.rotation_rad] * 3)
            out = np.abs(q) > lim
            if np.any(out):
                q = np.clip(q, -lim, lim)
                v = np.where(out & (np.sign(v) == np.sign(q)), 0.0, v)
        self._q, self._v = q, v
        self._currents = i
        self.time_s += dt_s

    def pose(self) -> np.ndarray:
        return self._q.copy()

    def velocity(self) -> np.ndarray:
        return self._v.copy()

    @property
    def coil_currents_a(self) -> np.ndarray:
        return self._currents.copy()

    def _sensors(self):
        rot = np.empty(9)
        kinematics.rotation_from_rpy(*self._q[3:].tolist(), rot)
        m = self.machine
        return (*self._q[:3].tolist(), rot, np.array([s.magnet_body_m for s in m.sensors]),
                np.array([s.direction for s in m.sensors]))

    def sensor_gaps_m(self) -> np.ndarray:
        out = np.empty(len(self.machine.sensors))
        hall_chain.sensor_gaps(*self._sensors(), self.machine.hall.nominal_gap_m, out)
        return out

    def hall_voltages(self) -> np.ndarray:
        """The Hall outputs [V] at the present pose, as the nonlinear plant's (hall.sense)."""
        n = len(self.machine.sensors)
        volts = np.empty(n)
        hall_chain.sense(*self._sensors(), self.hall.model.consts, self.hall.noise_v(),
                         np.empty(n), volts)
        return volts
