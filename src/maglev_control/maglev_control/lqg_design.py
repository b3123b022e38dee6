"""The model-based law's design: per axis a discrete model with the loop's delay, a steady-state
Kalman filter and a state-feedback gain, computed from the parameters (docs/physics.md s. 6.5).

Per axis j (decoupled by Eq. 65-71), q'' + a1 q' + a0 q = b0 (u + d): the corrected Eq. 47-52
(``maglev_description.linear_model``) with the actuator constants of ``ModelConfig``, u the axis
effort about the hover trim [A], d an unknown effort-equivalent disturbance (a load, the model's
error) [A]. Sampled at dt with the loop's timing: the command computed from sample k acts from
sample k + 1 through the amplifiers' first-order current loop (bandwidth f, a = exp(-2 pi f dt)).
The state at sample k is x = [q, v, i, d]: position, velocity, the effort acting over the next
period (already commanded), the disturbance:

    [q, v]_{k+1} = Ad [q, v]_k + Bd (i_k + d_k)     (exact zero-order hold of the axis model)
    i_{k+1} = a i_k + (1 - a) c_k                   (c_k: the effort applied at sample k)
    d_{k+1} = d_k + w_d,   y_k = q_k + n_k

The process noise is an effort noise white over each period (``noise`` [A/sqrt(Hz)], entering
as the input does) and the disturbance's random walk (``drift`` [A/sqrt(s)]); the measurement
noise n is the pose solve's, from the Hall chain's sigma through the chain's slope and the
sensors' map (``measurement_variance``). ``scipy.linalg.solve_discrete_are`` gives the
steady-state prior covariance P and the filter gain L = P H' / (H P H' + R).

Three noise levels per axis make three filters, each for what the measurements must be
explained by: *hold* believes the model (the sensors' noise is averaged over many samples: the
quiet pose); *move*, while the reference moves, expects the model's error in proportion to the
motion, mostly a white effort noise (it follows quick, passing deviations); *load*, when the
innovations show a surprise while holding (a payload, a touch), expects a disturbance that
steps and stays, mostly the random walk (its estimate settles on the new force). The law's
filter propagates its covariance: under the move or load noise while that filter is on and for
a dwell after (entering it, the covariance is raised to that filter's steady state at once);
under the hold noise otherwise, so that its gains decay to the hold filter's as the
measurements accumulate (``maglev_control.lqg``). The steady states, and so the loop's margins
and noise in each, are these DARE solutions.

The feedback is LQR on [q, v, w = i + d] with the cost q^2 + (b0 u / omega^2)^2 (omega
``feedback_rad_s``: for a double integrator it puts the closed-loop poles on a Butterworth
circle of that radius); the disturbance estimate is cancelled (integral action: no
steady-state error under a constant load). The command gain on x - x_ref is
[Kq, Kv, Kw, Kw + 1].

The estimation floor (``floor``): the filtered error of a Kalman filter with no process noise
at all. On an open-loop-unstable axis it is not zero (information about the unstable mode
decays as fast as the mode grows): no law holds the true pose closer than this on average.

numpy and scipy only; no rclpy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np
import scipy.linalg

from maglev_description import linear_model
from maglev_description.hall import HallChainModel, gap_map
from maglev_description.linear_model import ActuatorConstants, AxisModel
from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_description.validation import check, fail, is_number

HOLD, MOVE, LOAD = 0, 1, 2
FILTERS = ("hold", "move", "load")


def _positive(name: str, value: object, low_open: bool = True) -> float:
    ok = is_number(value) and math.isfinite(value) and (value > 0 if low_open else value >= 0)
    check(ok, name, value, "must be a finite number " + ("> 0" if low_open else ">= 0"))
    return float(value)


@dataclass(frozen=True)
class ModelConfig:
    """The controller's model of the machine: the linearised actuator constants at the hover
    trim (docs/physics.md s. 2.7) and the amplifiers' bandwidth.

    K_iat, K_iac: force per ampere of a levitating / centering (and stabilizing) coil [N/A];
    K_at: the levitating coils' axial stiffness at the trim [N/m] (their radial stiffness is
    K_at / 2, Earnshaw); K_bl, K_bc: back-EMF constants [A s/m] (0 for current drive).
    Defaults: the accurate coaxial field model at the trim (``maglev_sim.magnetics.actuator``
    computes them; a test checks these against it)."""

    K_iat: float = 0.7022
    K_at: float = 55.26
    K_iac: float = 0.12895
    K_bl: float = 0.09363
    K_bc: float = 0.02744
    amplifier_bandwidth_hz: float = 2000.0

    def __post_init__(self) -> None:
        for f in ("K_iat", "K_iac", "amplifier_bandwidth_hz"):
            object.__setattr__(self, f, _positive(f"model.{f}", getattr(self, f)))
        for f in ("K_at", "K_bl", "K_bc"):
            object.__setattr__(self, f, _positive(f"model.{f}", getattr(self, f), False))

    def constants(self) -> ActuatorConstants:
        return ActuatorConstants(K_iat=self.K_iat, K_at=self.K_at, K_rl=self.K_at / 2.0,
                                 K_iac=self.K_iac, K_ias=self.K_iac, K_bc=self.K_bc,
                                 K_bs=self.K_bc, K_bl=self.K_bl)

    def axis_models(self, machine: Machine = DEFAULT) -> Dict[str, AxisModel]:
        """Eq. 47-52 with these constants and ``machine``'s mass, inertia and geometry."""
        return linear_model.coefficients(self.constants(), machine)


@dataclass(frozen=True)
class AxisNoise:
    """The process noise of one axis's three filters: a white effort noise [A/sqrt(Hz)] and
    the disturbance's random walk [A/sqrt(s)], for hold, move and load."""

    hold_noise: float
    hold_drift: float
    move_noise: float
    move_drift: float
    load_noise: float
    load_drift: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _positive(f.name, getattr(self, f.name), False))
        for f in ("hold_drift", "move_drift", "load_drift"):
            check(getattr(self, f) > 0, f, getattr(self, f), "must be > 0 (the disturbance "
                  "must stay observable to the filter)")

    def filter(self, which: int) -> Tuple[float, float]:
        """(noise, drift) of filter ``which`` (HOLD, MOVE, LOAD)."""
        name = FILTERS[which]
        return getattr(self, f"{name}_noise"), getattr(self, f"{name}_drift")


#: Per axis x, y, z, roll, pitch, yaw (docs/physics.md s. 6.5 says how they were chosen).
DEFAULT_NOISE: Tuple[AxisNoise, ...] = (
    AxisNoise(6.0e-6, 3.9e-4, 1.1e-3, 1.7e-2, 2.2e-4, 3.4e-2),  # x
    AxisNoise(4.1e-6, 2.8e-4, 8.0e-4, 1.2e-2, 1.6e-4, 2.4e-2),  # y
    AxisNoise(1.9e-7, 5.4e-5, 1.25e-4, 1.8e-3, 2.5e-5, 3.6e-3),  # z
    AxisNoise(1.6e-6, 5.2e-5, 3.05e-4, 4.4e-3, 6.1e-5, 8.8e-3),  # roll
    AxisNoise(3.0e-6, 1.0e-4, 2.1e-4, 3.05e-3, 4.2e-5, 6.1e-3),  # pitch
    AxisNoise(3.1e-6, 1.8e-4, 1.2e-3, 1.8e-2, 2.4e-4, 3.6e-2),  # yaw
)


@dataclass(frozen=True)
class LqgConfig:
    """The law's parameters (docs/interface.md, controller ``lqg.*``).

    feedback_rad_s: the LQR's weight as a bandwidth [rad/s]; dwell_s: how long the move or
    load filter stays on after the reference stopped or the innovations came back [s];
    innovation_bound: the bound on the innovations' exponentially weighted mean of
    nu^2 / S (S the filter's innovation variance; 1 on average when the model holds) beyond
    which the axis runs the load filter; innovation_window_s: that mean's time constant [s];
    innovation_warn_s: innovations beyond the bound this long make a WARN [s];
    min_move_s, current_fraction: a set-point move lasts at least min_move_s and long enough
    that its feedforward needs at most this fraction of the axis's effort headroom."""

    model: ModelConfig = field(default_factory=ModelConfig)
    noise: Tuple[AxisNoise, ...] = DEFAULT_NOISE
    feedback_rad_s: float = 2000.0
    dwell_s: float = 0.05
    innovation_bound: float = 9.0
    innovation_window_s: float = 0.005
    innovation_warn_s: float = 0.25
    min_move_s: float = 0.02
    current_fraction: float = 0.5

    def __post_init__(self) -> None:
        check(isinstance(self.model, ModelConfig), "model", self.model, "must be a ModelConfig")
        check(isinstance(self.noise, tuple) and len(self.noise) == 6
              and all(isinstance(n, AxisNoise) for n in self.noise), "noise", self.noise,
              "must be 6 AxisNoise in the order x, y, z, roll, pitch, yaw")
        for f in ("feedback_rad_s", "dwell_s", "innovation_bound", "innovation_window_s",
                  "innovation_warn_s", "min_move_s"):
            object.__setattr__(self, f, _positive(f, getattr(self, f)))
        v = self.current_fraction
        check(is_number(v) and 0 < v <= 1, "current_fraction", v, "allowed (0, 1]")


#: The law's parameters by node parameter name (``lqg.*``, ``model.*``): what each is and its
#: unit.
NOISE_FIELDS = {f"{w}_{kind}": f"{what} of the {w} filter" for w in FILTERS
                for kind, what in (("noise", "white effort noise"),
                                   ("drift", "random walk of the disturbance"))}
NOISE_UNITS = {f: "A/sqrt(Hz)" if f.endswith("noise") else "A/sqrt(s)" for f in NOISE_FIELDS}
GLOBAL_FIELDS = {
    "feedback_rad_s": ("the state feedback's LQR weight as a bandwidth", "rad/s"),
    "dwell_s": ("how long the move or load filter stays on after the reference stopped or "
                "the innovations came back", "s"),
    "innovation_bound": ("the innovations' mean of nu^2/S beyond which an axis runs the load "
                         "filter (1 on average when the model holds)", ""),
    "innovation_window_s": ("time constant of that mean", "s"),
    "innovation_warn_s": ("innovations beyond the bound this long make a WARN", "s"),
    "min_move_s": ("the shortest set-point move", "s"),
    "current_fraction": ("a move's feedforward takes at most this fraction of the axis's "
                         "effort headroom", ""),
}
MODEL_FIELDS = {
    "K_iat": ("force per ampere of a levitating coil", "N/A"),
    "K_at": ("axial stiffness of a levitating coil at the hover trim", "N/m"),
    "K_iac": ("force per ampere of a centering or stabilizing coil", "N/A"),
    "K_bl": ("back-EMF constant of a levitating coil (0: current drive)", "A s/m"),
    "K_bc": ("back-EMF constant of a centering or stabilizing coil (0: current drive)", "A s/m"),
    "amplifier_bandwidth_hz": ("the amplifiers' current-loop bandwidth", "Hz"),
}


def flat(config: "LqgConfig") -> Dict[str, float]:
    """``config`` as node parameters: ``lqg.<axis>.<noise field>``, ``lqg.<field>``,
    ``model.<field>``."""
    out: Dict[str, float] = {}
    for j, axis in enumerate(AXIS_NAMES):
        for f in NOISE_FIELDS:
            out[f"lqg.{axis}.{f}"] = float(getattr(config.noise[j], f))
    for f in GLOBAL_FIELDS:
        out[f"lqg.{f}"] = float(getattr(config, f))
    for f in MODEL_FIELDS:
        out[f"model.{f}"] = float(getattr(config.model, f))
    return out


def with_parameters(config: "LqgConfig", changes: Dict[str, float]) -> "LqgConfig":
    """``config`` with node parameters ``changes`` (names as ``flat`` gives them) applied;
    ValueError naming the parameter and what is allowed (nothing is changed)."""
    noise = [dict(dataclasses.asdict(n)) for n in config.noise]
    glob: Dict[str, float] = {}
    model: Dict[str, float] = {}
    for name, v in changes.items():
        parts = name.split(".")
        if len(parts) == 3 and parts[0] == "lqg" and parts[1] in AXIS_NAMES \
                and parts[2] in NOISE_FIELDS:
            noise[AXIS_NAMES.index(parts[1])][parts[2]] = v
        elif len(parts) == 2 and parts[0] == "lqg" and parts[1] in GLOBAL_FIELDS:
            glob[parts[1]] = v
        elif len(parts) == 2 and parts[0] == "model" and parts[1] in MODEL_FIELDS:
            model[parts[1]] = v
        else:
            raise ValueError(f"{name} is not a parameter of the model-based law")
    try:
        axes = tuple(AxisNoise(**n) for n in noise)
    except ValueError as err:
        axis = next(a for a, n in zip(AXIS_NAMES, noise) if _noise_refused(n))
        raise ValueError(f"lqg.{axis}.{err}") from None
    try:
        return dataclasses.replace(config, noise=axes, model=dataclasses.replace(
            config.model, **model), **glob)
    except ValueError as err:
        text = str(err)
        prefix = "" if text.startswith("model.") else "lqg."
        raise ValueError(prefix + text) from None


def _noise_refused(fields: Dict[str, float]) -> bool:
    try:
        AxisNoise(**fields)
    except ValueError:
        return True
    return False


@functools.lru_cache(maxsize=8)
def measurement_variance(machine: Machine = DEFAULT) -> np.ndarray:
    """Per axis, the variance of the pose solve's error from the Hall noise [m^2, rad^2]: the
    noise sigma through the chain's slope at the nominal gap and the inverse of the sensors'
    small-motion map (the diagonal of sigma_g^2 (M' M)^-1). Read only (cached per machine)."""
    chain = HallChainModel(machine.hall)
    slope = abs(float(chain.voltage_slope_v_per_m(machine.hall.nominal_gap_m)))
    sigma_g = machine.hall.noise_sigma_v / slope
    m = gap_map(machine.sensors)
    out = sigma_g ** 2 * np.diag(np.linalg.inv(m.T @ m))
    out.flags.writeable = False
    return out


def amplifier_pole(config: ModelConfig, dt: float) -> float:
    """a = exp(-2 pi f dt): the amplifiers' current loop over one period."""
    return math.exp(-2.0 * math.pi * config.amplifier_bandwidth_hz * dt)


def plant_matrices(model: AxisModel, dt: float, amp: float) -> Tuple[np.ndarray, np.ndarray]:
    """F (4 x 4), G (4,) of the sampled axis with the delay, the amplifier and the
    disturbance (module docstring)."""
    ad, bd = model.discretize(dt)
    f = np.zeros((4, 4))
    f[:2, :2] = ad
    f[:2, 2] = bd[:, 0]
    f[:2, 3] = bd[:, 0]
    f[2, 2] = amp
    f[3, 3] = 1.0
    g = np.array([0.0, 0.0, 1.0 - amp, 0.0])
    return f, g


H = np.array([[1.0, 0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Filter:
    """A steady-state Kalman filter: gain L (4,), prior covariance P (4 x 4), innovation
    variance S, and the process noise Q (4 x 4, per period) it is the steady state of."""

    gain: np.ndarray
    prior: np.ndarray
    innovation_variance: float
    process_noise: np.ndarray

    @property
    def posterior(self) -> np.ndarray:
        """The filtered covariance P - L H P."""
        return self.prior - np.outer(self.gain, H @ self.prior)


def kalman(f: np.ndarray, bd: np.ndarray, r: float, noise: float, drift: float,
           dt: float) -> Filter:
    """The steady-state filter of the model (f; bd the input's column of f) for a white effort
    noise ``noise`` [A/sqrt(Hz)] and a disturbance random walk ``drift`` [A/sqrt(s)]."""
    q = np.zeros((4, 4))
    b = np.array([bd[0], bd[1], 0.0, 0.0])
    q += (noise * noise / dt) * np.outer(b, b)  # per period: variance S / dt of the mean
    q[3, 3] += drift * drift * dt
    p = scipy.linalg.solve_discrete_are(f.T, H.T, q, np.array([[r]]))
    p = 0.5 * (p + p.T)
    s = float((H @ p @ H.T)[0, 0] + r)
    return Filter((p @ H.T)[:, 0] / s, p, s, q)


def feedback(f: np.ndarray, g: np.ndarray, b0: float, omega: float) -> np.ndarray:
    """The LQR command gain on x - x_ref, [Kq, Kv, Kw, Kw + 1] (module docstring)."""
    fc, gc = f[:3, :3], g[:3].reshape(3, 1)
    rho = (b0 / omega ** 2) ** 2
    s = scipy.linalg.solve_discrete_are(fc, gc, np.diag([1.0, 0.0, 0.0]), np.array([[rho]]))
    k = np.linalg.solve(rho + gc.T @ s @ gc, gc.T @ s @ fc)[0]
    return np.array([k[0], k[1], k[2], k[2] + 1.0])


def floor_variance(model: AxisModel, dt: float, r: float) -> float:
    """The estimation floor's variance: the filtered position error of a Kalman filter with no
    process noise on [q, v] (0 on a stable axis)."""
    ad, _ = model.discretize(dt)
    if np.max(np.abs(np.linalg.eigvals(ad))) < 1.0:
        return 0.0
    h = H[:, :2]
    p = scipy.linalg.solve_discrete_are(ad.T, h.T, np.zeros((2, 2)), np.array([[r]]))
    return float(p[0, 0] - p[0, 0] ** 2 / (p[0, 0] + r))


@dataclass(frozen=True)
class AxisDesign:
    """One axis at the period dt: its model, F, G, the measurement variance R, the feedback
    gain K and the three filters (hold, move, load). Its arrays are read only (designs are
    cached)."""

    model: AxisModel
    dt: float
    f: np.ndarray
    g: np.ndarray
    r: float
    k: np.ndarray
    filters: Tuple[Filter, Filter, Filter]

    def __post_init__(self) -> None:
        for a in (self.f, self.g, self.k) + tuple(
                x for flt in self.filters for x in (flt.gain, flt.prior, flt.process_noise)):
            a.flags.writeable = False

    @property
    def floor_variance(self) -> float:
        """The estimation floor's variance (``floor_variance``) of this axis."""
        return floor_variance(self.model, self.dt, self.r)


@functools.lru_cache(maxsize=64)
def axis_design(model: AxisModel, dt: float, amp: float, r: float, noise: AxisNoise,
                omega: float) -> AxisDesign:
    """One axis's design (cached: a retune recomputes only the axes whose inputs changed)."""
    f, g = plant_matrices(model, dt, amp)
    filters = tuple(kalman(f, f[:, 2], r, *noise.filter(w), dt) for w in (HOLD, MOVE, LOAD))
    return AxisDesign(model, dt, f, g, r, feedback(f, g, model.b0, omega), filters)


@dataclass(frozen=True)
class Design:
    """The six axes' designs and the configuration they come from."""

    config: LqgConfig
    dt: float
    amp: float
    axes: Tuple[AxisDesign, ...]

    def axis(self, name: str) -> AxisDesign:
        return self.axes[AXIS_NAMES.index(name)]


def design(config: LqgConfig = LqgConfig(), dt: float = 1e-3, machine: Machine = DEFAULT,
           variance: Optional[np.ndarray] = None) -> Design:
    """The law's gains from ``config`` at the period dt [s] for ``machine`` (its mass, inertia,
    geometry, sensors and Hall chain); ``variance`` overrides the measurement variances."""
    if not (is_number(dt) and math.isfinite(dt) and dt > 0):
        fail("dt", dt, "must be a finite number > 0 [s]")
    models = config.model.axis_models(machine)
    r_all = measurement_variance(machine) if variance is None else np.asarray(variance, float)
    amp = amplifier_pole(config.model, dt)
    axes = tuple(axis_design(models[name], float(dt), amp, float(r_all[j]), config.noise[j],
                             config.feedback_rad_s) for j, name in enumerate(AXIS_NAMES))
    return Design(config, float(dt), amp, axes)
