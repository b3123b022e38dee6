"""The paper's design study as a search (``maglev design``; issue 33 item 4).

For a moving body of mass ``mass_kg`` without its four levitating magnets, the levitating
magnet's place in the solenoid's bore (``offset_m``, the paper's z0 = -15 mm; ``clearance_m``,
its radial clearance, the paper's 3 mm) and a current limit, search the levitating solenoid and
magnet for the paper's criteria (section 3.2): maximal force per ampere, maximal force per
magnet mass, minimal hover power; report the stiffness; keep the non-dominated candidates and
place the paper's design (Table 2) among them.

The model (every number from the project's functions, nothing written again):

- four levitating actuators share the weight: each carries (mass + 4 m_magnet) g / 4 at hover
  (the centering, stabilizing and position magnets are part of ``mass_kg``);
- the magnet is a bounded variable with D_m <= d - 2 clearance (the bore holds it with at least
  the clearance); its mass from ``design_study.magnet_mass_kg`` (NdFeB, 7.5 g/cm^3), its
  remanence the machine's levitating magnet's (1.15 T);
- the winding: N = fill (D - d)/2 l / wire_d^2, the fill the square fill of Table 2's own coil
  (``design_study.coil_table``: 960 x 0.5^2 / (7 x 40) = 0.857); the wire from a list of
  standard bare diameters (default the metric R20 series 0.25 ... 0.80 mm, the paper's 0.5 mm
  among them); the resistance at 20 C from ``design_study.coil_resistance_ohm``;
- the force per ampere F/A = |f(z0)| of ``magnetics.coaxial_force_per_amp`` (the winding's
  sense chosen to lift); the force per magnet mass = F/A / m_magnet [N/(kg A)] (the paper's F/m
  at 1 A; at any current the same order); the hover current i0 = (m g / 4) / (F/A), feasible
  if i0 <= the current limit (no control headroom reserved); the hover power 4 i0^2 R;
  optionally ``voltage_limit_v``: the coil must take the current limit, I_max R <= V;
- the stiffness of one actuator at hover (reported, not a criterion): axial
  k_z = i0 dF/ds (< 0 restoring), radial k_r = -k_z / 2 (Earnshaw; > 0 pushes off the axis).

The search: ``scipy.optimize.differential_evolution`` (fixed seeds) over the five continuous
sizes mapped from the unit cube onto the feasible box (d first, then D >= d + 2 mm, the magnet
within d - 2 clearance), the wire's index an integer variable; one run for the least hover
current (the feasibility check: none within the limit -> ``InfeasibleError``), one for each
criterion alone (the ideal point), then the augmented Tchebycheff scalarisation of the three
log criteria for the interior weights of a simplex lattice. The search counts N continuously
and uses the coarser ``SEARCH_QUADRATURE`` (and a 0.5 % margin on the limits) for a whole
population (``force_per_amp_turn``: ``coaxial_force_per_amp`` of a one-turn winding); each
run's best is
re-evaluated with N rounded and the default ``magnetics.Quadrature()``, the infeasible dropped,
and the non-dominated kept (criteria compared at 3 significant digits). Deterministic.

Without a voltage limit the wire is no real choice: at a given geometry the hover power does not
depend on the wire (P = W^2 rho D_mean / (A_window fill g^2), g the force per ampere-turn) while
F/A and F/m grow as 1/wire_d^2, so the thinnest wire wins; ``voltage_limit_v`` makes it one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from maglev_description.machine import DEFAULT, G0, Magnet, Solenoid
from maglev_experiments import design_study, paper
from maglev_sim import magnetics

MM = 1e-3
#: The levitating actuators that share the weight.
ACTUATORS = 4
#: The metric (IEC 60317, R20) bare copper diameters [m]: the paper's 0.5 mm is one.
DEFAULT_WIRES_M: Tuple[float, ...] = tuple(x * MM for x in (
    0.25, 0.28, 0.315, 0.355, 0.40, 0.45, 0.50, 0.56, 0.63, 0.71, 0.80))
#: Table 2's own square fill N wire_d^2 / window (0.857).
TABLE2_FILL: float = design_study.coil_table(
    DEFAULT.levitating_solenoid, design_study.PAPER_RESISTANCE_OHM["table2"])["square_fill"]
#: The least radial build (D - d) / 2 of a winding [m].
MIN_BUILD_M = 1e-3
#: The coarser quadrature of the search; the final candidates use ``magnetics.Quadrature()``.
SEARCH_QUADRATURE = magnetics.Quadrature(coil_radial=6, coil_axial=6, coil_axial_panels=6,
                                         magnet_axial=8)
#: The search keeps this margin below the current (and voltage) limit, so that rounding N and
#: the finer quadrature leave its candidates feasible.
SEARCH_MARGIN = 0.995
#: The step [m] of the axial stiffness's central difference.
STIFFNESS_STEP_M = 1e-4
#: Significant digits at which candidates are compared (and duplicates merged).
COMPARE_DIGITS = 3
#: The augmentation of the Tchebycheff scalarisation.
RHO = 1e-3
_PENALTY = 1e3


class InfeasibleError(Exception):
    """No design within the bounds meets the request; ``best``: the least hover current found
    (an ``evaluate`` dict) or None."""

    def __init__(self, text: str, best: Optional[Dict[str, Any]] = None) -> None:
        super().__init__(text)
        self.best = best


def _mm(v: float) -> str:
    return f"{v / MM:g} mm"


def _invalid(name: str, shown: str, allowed: str) -> None:
    raise ValueError(f"{name} = {shown} is invalid: {allowed}")


def _finite_number(v) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and math.isfinite(v))


@dataclass(frozen=True)
class Bounds:
    """The search's box [m]: (low, high) of the solenoid's outer and inner diameter and length,
    the magnet's diameter (also <= d - 2 clearance) and length."""

    outer_d_m: Tuple[float, float] = (0.010, 0.060)
    inner_d_m: Tuple[float, float] = (0.006, 0.040)
    length_m: Tuple[float, float] = (0.005, 0.080)
    magnet_d_m: Tuple[float, float] = (0.002, 0.040)
    magnet_length_m: Tuple[float, float] = (0.002, 0.030)

    #: the option of each bound (``maglev design``)
    NAMES = {"outer_d_m": "outer diameter D", "inner_d_m": "inner diameter d",
             "length_m": "coil length l", "magnet_d_m": "magnet diameter D_m",
             "magnet_length_m": "magnet length l_m"}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            lo_hi = getattr(self, f.name)
            name = self.NAMES[f.name]
            if not (isinstance(lo_hi, tuple) and len(lo_hi) == 2
                    and all(_finite_number(v) for v in lo_hi)):
                _invalid(f"{name} bounds", repr(lo_hi), "must be two finite lengths (low, high)")
            lo, hi = lo_hi
            if not 0 < lo <= hi < 1.0:
                _invalid(f"{name} bounds", f"{_mm(lo)} .. {_mm(hi)}",
                         "must be > 0 and < 1 m with low <= high")
        if self.inner_d_m[1] >= self.outer_d_m[1]:
            _invalid("inner diameter d bounds",
                     f"{_mm(self.inner_d_m[0])} .. {_mm(self.inner_d_m[1])}",
                     f"d must stay below D: the largest d must be < the largest D = "
                     f"{_mm(self.outer_d_m[1])}")
        if self.inner_d_m[0] + 2 * MIN_BUILD_M > self.outer_d_m[1]:
            _invalid("inner diameter d bounds",
                     f"{_mm(self.inner_d_m[0])} .. {_mm(self.inner_d_m[1])}",
                     f"d must stay below D: the least d + {2 * MIN_BUILD_M / MM:g} mm (the "
                     f"least winding) must be <= the largest D = {_mm(self.outer_d_m[1])}")

    def as_mm(self) -> Dict[str, List[float]]:
        return {f.name.replace("_m", "_mm"): [v / MM for v in getattr(self, f.name)]
                for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class DesignRequest:
    """``maglev design``'s request, SI; ValueError naming the value and the allowed range.

    ``popsize``, ``maxiter``: each differential-evolution run's budget; ``divisions``: the
    simplex lattice of the Tchebycheff weights (4: 12 interior weights, 16 runs in all);
    ``workers``: processes for the runs (1: in this process)."""

    mass_kg: float
    offset_m: float = -0.015
    clearance_m: float = 0.003
    current_limit_a: float = 2.0
    voltage_limit_v: Optional[float] = None
    wires_m: Tuple[float, ...] = DEFAULT_WIRES_M
    bounds: Bounds = field(default_factory=Bounds)
    fill: float = TABLE2_FILL
    remanence_t: float = DEFAULT.levitating_magnet.remanence_t
    popsize: int = 8
    maxiter: int = 40
    divisions: int = 4
    seed: int = 1995
    workers: int = 2

    def __post_init__(self) -> None:
        if not (_finite_number(self.mass_kg) and self.mass_kg > 0):
            _invalid("mass", f"{self.mass_kg!r} kg", "must be a finite mass > 0")
        if not _finite_number(self.offset_m):
            _invalid("offset", f"{self.offset_m!r} m", "must be a finite length")
        if not (_finite_number(self.current_limit_a) and self.current_limit_a > 0):
            _invalid("current limit", f"{self.current_limit_a!r} A", "must be a finite current > 0")
        if self.voltage_limit_v is not None and not (
                _finite_number(self.voltage_limit_v) and self.voltage_limit_v > 0):
            _invalid("voltage limit", f"{self.voltage_limit_v!r} V",
                     "must be a finite voltage > 0 (or none)")
        if not isinstance(self.bounds, Bounds):
            _invalid("bounds", repr(self.bounds), "must be a Bounds")
        b = self.bounds
        room = (b.inner_d_m[1] - b.magnet_d_m[0]) / 2
        if not _finite_number(self.clearance_m):
            _invalid("clearance", f"{self.clearance_m!r} m", "must be a finite length")
        if not 0 < self.clearance_m < room:
            _invalid("clearance", _mm(self.clearance_m),
                     f"must be > 0 and < {room / MM:g} mm (a bore of at most "
                     f"{_mm(b.inner_d_m[1])} must hold a magnet of at least "
                     f"{_mm(b.magnet_d_m[0])})")
        if max(b.inner_d_m[0], b.magnet_d_m[0] + 2 * self.clearance_m) \
                + 2 * MIN_BUILD_M > b.outer_d_m[1]:
            _invalid("clearance", _mm(self.clearance_m),
                     f"leaves no bore d >= D_m + 2 clearance below the largest D = "
                     f"{_mm(b.outer_d_m[1])} less the {2 * MIN_BUILD_M / MM:g} mm of winding")
        wires = self.wires_m
        if not (isinstance(wires, tuple) and wires
                and all(_finite_number(w) and 0 < w < 0.005 for w in wires)):
            _invalid("wires", ", ".join(_mm(w) if _finite_number(w) else repr(w)
                                        for w in (wires if isinstance(wires, tuple) else ())),
                     "must be one or more diameters in (0, 5) mm")
        if len(set(wires)) != len(wires):
            _invalid("wires", ", ".join(_mm(w) for w in wires), "must not repeat a diameter")
        if not (_finite_number(self.fill) and 0 < self.fill <= 1):
            _invalid("fill", repr(self.fill), "must be in (0, 1]")
        if not (_finite_number(self.remanence_t) and self.remanence_t > 0):
            _invalid("remanence", repr(self.remanence_t), "must be a finite number > 0 (T)")
        for name, lo in (("popsize", 4), ("maxiter", 1), ("divisions", 1), ("workers", 1)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                _invalid(name, repr(v), f"must be an integer >= {lo}")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool)):
            _invalid("seed", repr(self.seed), "must be an integer")

    @property
    def polarity(self) -> int:
        """The winding sense that lifts: the force on a magnet below the coil centre is upward
        for a positive current (``magnetics``' convention), above it downward."""
        return 1 if self.offset_m < 0 else -1

    def as_dict(self) -> Dict[str, Any]:
        return {"mass_kg": self.mass_kg, "offset_mm": self.offset_m / MM,
                "clearance_mm": self.clearance_m / MM, "current_limit_a": self.current_limit_a,
                "voltage_limit_v": self.voltage_limit_v,
                "wires_mm": [w / MM for w in self.wires_m], "bounds_mm": self.bounds.as_mm(),
                "fill": self.fill, "remanence_t": self.remanence_t,
                "min_build_mm": MIN_BUILD_M / MM, "actuators": ACTUATORS,
                "budget": {"popsize": self.popsize, "maxiter": self.maxiter,
                           "divisions": self.divisions, "seed": self.seed}}


@dataclass(frozen=True)
class Design:
    """One levitating actuator [m]: the solenoid (outer, inner diameter, length, bare wire;
    ``turns`` None: from the winding's cross-section) and the magnet (diameter, length)."""

    outer_d_m: float
    inner_d_m: float
    length_m: float
    wire_d_m: float
    magnet_d_m: float
    magnet_length_m: float
    turns: Optional[int] = None

    def __post_init__(self) -> None:
        for f in ("outer_d_m", "inner_d_m", "length_m", "wire_d_m", "magnet_d_m",
                  "magnet_length_m"):
            v = getattr(self, f)
            if not (_finite_number(v) and v > 0):
                _invalid(f, repr(v), "must be a finite length > 0")
        if self.inner_d_m >= self.outer_d_m:
            _invalid("inner_d_m", repr(self.inner_d_m), f"must be < outer_d_m = {self.outer_d_m}")
        if self.turns is not None and not (isinstance(self.turns, int) and self.turns > 0):
            _invalid("turns", repr(self.turns), "must be a positive integer or None")

    @property
    def window_m2(self) -> float:
        return (self.outer_d_m - self.inner_d_m) / 2 * self.length_m

    def winding_turns(self, fill: float) -> float:
        """N from the winding's cross-section (continuous)."""
        return fill * self.window_m2 / self.wire_d_m ** 2


def paper_design(machine=DEFAULT) -> Design:
    """Table 2: D 30, d 16, l 40 mm, N 960 of 0.5 mm wire; the magnet Ø10 x 10 mm."""
    s, m = machine.levitating_solenoid, machine.levitating_magnet
    return Design(s.outer_diameter_m, s.inner_diameter_m, s.length_m, s.wire_diameter_m,
                  m.diameter_m, m.length_m, s.turns)


def paper_request(**kw) -> DesignRequest:
    """The paper's request: the DEFAULT body (0.22 kg with its magnets) less its four levitating
    magnets, z0 = -15 mm, 3 mm clearance, 2 A."""
    mass = DEFAULT.body.mass_kg - ACTUATORS * design_study.magnet_mass_kg(DEFAULT.levitating_magnet)
    return DesignRequest(mass_kg=mass, **kw)


# --- the model ---------------------------------------------------------------------------------

def _per_turn(design: Design, request: DesignRequest, quad: magnetics.Quadrature,
              offsets: Sequence[float]) -> Tuple[np.ndarray, float, float]:
    """The lifting force per ampere-turn [N/A] at ``offsets`` (the winding's sense chosen to
    lift at the request's offset), the resistance of one turn [Ohm], the magnet's mass [kg]."""
    sol = Solenoid("design", design.outer_d_m, design.inner_d_m, design.length_m, 1, 1.0,
                   design.wire_d_m)
    mag = Magnet("design", design.magnet_d_m, design.magnet_length_m, request.remanence_t)
    f = request.polarity * magnetics.coaxial_force_per_amp(np.asarray(offsets, dtype=float),
                                                           sol, mag, quad)
    return f, design_study.coil_resistance_ohm(sol), design_study.magnet_mass_kg(mag)


def evaluate(design: Design, request: DesignRequest,
             quad: magnetics.Quadrature = magnetics.Quadrature()) -> Dict[str, Any]:
    """One actuator design under the request: the sizes [mm], N (given, or from the winding
    rounded), the criteria, the hover current, power and voltage, the stiffness of one actuator
    at hover, ``feasible`` and, if not, ``why``."""
    z0, h = request.offset_m, STIFFNESS_STEP_M
    f, r_turn, m_mag = _per_turn(design, request, quad, z0 + h * np.arange(-2, 3))
    n = design.turns if design.turns is not None else int(round(design.winding_turns(request.fill)))
    lift = n * f[2]  # N/A
    slope = n * (f[0] - 8 * f[1] + 8 * f[3] - f[4]) / (12 * h)  # dF/ds per ampere [N/(m A)]
    total = request.mass_kg + ACTUATORS * m_mag
    resistance = n * r_turn
    sol = Solenoid("design", design.outer_d_m, design.inner_d_m, design.length_m, max(n, 1),
                   max(resistance, 1e-12), design.wire_d_m)
    i0 = total * G0 / (ACTUATORS * lift) if lift > 0 else math.inf
    clearance = (design.inner_d_m - design.magnet_d_m) / 2
    why = []
    if n < 1:
        why.append("no whole turn fits the winding")
    if not lift > 0:
        why.append("no lifting force at the offset")
    elif i0 > request.current_limit_a:
        why.append(f"the hover current {i0:.4g} A exceeds the limit {request.current_limit_a:g} A")
    if clearance < request.clearance_m * (1 - 1e-9):
        why.append(f"the magnet's clearance {clearance / MM:.3g} mm is below "
                   f"{request.clearance_m / MM:g} mm")
    v_lim = request.current_limit_a * resistance
    if request.voltage_limit_v is not None and v_lim > request.voltage_limit_v:
        why.append(f"{request.current_limit_a:g} A needs {v_lim:.3g} V, above the limit "
                   f"{request.voltage_limit_v:g} V")
    out = {
        "outer_d_mm": design.outer_d_m / MM, "inner_d_mm": design.inner_d_m / MM,
        "length_mm": design.length_m / MM, "wire_d_mm": design.wire_d_m / MM, "turns": n,
        "magnet_d_mm": design.magnet_d_m / MM, "magnet_length_mm": design.magnet_length_m / MM,
        "clearance_mm": clearance / MM, "magnet_mass_g": m_mag * 1e3, "total_mass_kg": total,
        "force_per_amp_n_per_a": lift,
        "force_per_magnet_mass_n_per_kg_a": lift / m_mag,
        "hover_current_a": i0, "resistance_ohm": resistance,
        "hover_power_w": ACTUATORS * i0 * i0 * resistance,
        "hover_voltage_v": i0 * resistance, "voltage_at_limit_v": v_lim,
        "copper_mass_g": design_study.coil_table(sol, sol.resistance_ohm)["copper_mass_g"]
        if n >= 1 else 0.0,
        "axial_stiffness_per_amp_n_per_m_a": slope,
        "axial_stiffness_n_per_m": slope * i0, "radial_stiffness_n_per_m": -slope * i0 / 2,
        "feasible": not why,
    }
    if why:
        out["why"] = "; ".join(why)
    return out


CRITERIA = (("force_per_amp_n_per_a", +1), ("force_per_magnet_mass_n_per_kg_a", +1),
            ("hover_power_w", -1))


def _key(c: Dict[str, Any]) -> Tuple[float, ...]:
    """The criteria as maximised numbers at ``COMPARE_DIGITS`` significant digits."""
    return tuple(s * float(f"{c[k]:.{COMPARE_DIGITS - 1}e}") for k, s in CRITERIA)


def dominates(a: Dict[str, Any], b: Dict[str, Any]) -> bool:
    """Whether candidate ``a`` is at least as good as ``b`` on every criterion and better on
    one (at ``COMPARE_DIGITS`` significant digits)."""
    ka, kb = _key(a), _key(b)
    return all(x >= y for x, y in zip(ka, kb)) and any(x > y for x, y in zip(ka, kb))


def non_dominated(candidates: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """The candidates no other dominates, equal keys merged (the first kept), in order."""
    seen, out = set(), []
    for c in candidates:
        k = _key(c)
        if k in seen or any(dominates(o, c) for o in candidates):
            continue
        seen.add(k)
        out.append(c)
    return out


# --- the search --------------------------------------------------------------------------------

def _box(request: DesignRequest) -> Tuple[float, float]:
    b, c = request.bounds, request.clearance_m
    lo = max(b.inner_d_m[0], b.magnet_d_m[0] + 2 * c)
    hi = min(b.inner_d_m[1], b.outer_d_m[1] - 2 * MIN_BUILD_M)
    return lo, hi


def design_from_unit(x: Sequence[float], request: DesignRequest) -> Design:
    """The design of a point of the search space: five numbers in [0, 1] mapped onto the
    feasible box (d; D >= d + 2 MIN_BUILD; l; D_m <= d - 2 clearance; l_m) and, if there is more
    than one wire, the wire's index."""
    b = request.bounds

    def at(u, lo, hi):
        return lo + min(max(float(u), 0.0), 1.0) * (hi - lo)
    d = at(x[0], *_box(request))
    outer = at(x[1], max(b.outer_d_m[0], d + 2 * MIN_BUILD_M), b.outer_d_m[1])
    length = at(x[2], *b.length_m)
    dm = at(x[3], b.magnet_d_m[0], min(b.magnet_d_m[1], d - 2 * request.clearance_m))
    lm = at(x[4], *b.magnet_length_m)
    wire = request.wires_m[int(round(x[5])) if len(x) > 5 else 0]
    return Design(outer, d, length, wire, dm, lm)


def force_per_amp_turn(designs: Sequence[Design], offset_m: float, remanence_t: float,
                       quad: magnetics.Quadrature = SEARCH_QUADRATURE) -> np.ndarray:
    """The axial force per ampere-turn [N/A] of each design's winding on its magnet at
    ``offset_m``: ``magnetics.coaxial_force_per_amp`` of a one-turn winding."""
    return np.array([magnetics.coaxial_force_per_amp(
        offset_m, Solenoid("s", x.outer_d_m, x.inner_d_m, x.length_m, 1, 1.0, x.wire_d_m),
        Magnet("m", x.magnet_d_m, x.magnet_length_m, remanence_t), quad)[0] for x in designs])


def _search_values(X: np.ndarray, request: DesignRequest):
    """For each row of ``X`` (points of the search space): the log criteria (S, 3), ln i0, the
    violation of the current and of the voltage limit (ln of the excess, 0 within), with N
    continuous and ``SEARCH_QUADRATURE``; rows that lift nothing have NaN criteria."""
    designs = [design_from_unit(x, request) for x in X]
    f = request.polarity * force_per_amp_turn(designs, request.offset_m, request.remanence_t)
    n = np.array([x.winding_turns(request.fill) for x in designs])
    r_turn = np.array([design_study.coil_resistance_ohm(Solenoid(
        "s", x.outer_d_m, x.inner_d_m, x.length_m, 1, 1.0, x.wire_d_m)) for x in designs])
    m_mag = np.array([design_study.magnet_mass_kg(Magnet("m", x.magnet_d_m, x.magnet_length_m))
                      for x in designs])
    with np.errstate(divide="ignore", invalid="ignore"):
        lift = np.where(n * f > 0, n * f, np.nan)
        i0 = (request.mass_kg + ACTUATORS * m_mag) * G0 / (ACTUATORS * lift)
        resistance = n * r_turn
        power = ACTUATORS * i0 * i0 * resistance
        crit = np.stack([np.log(lift), np.log(lift / m_mag), -np.log(power)], axis=1)
        i_viol = np.maximum(0.0, np.log(i0 / (SEARCH_MARGIN * request.current_limit_a)))
        v_viol = np.zeros(len(designs))
        if request.voltage_limit_v is not None:
            v_viol = np.maximum(0.0, np.log(request.current_limit_a * resistance
                                            / (SEARCH_MARGIN * request.voltage_limit_v)))
    return crit, np.log(i0), i_viol, v_viol


_COUNT = [0]  # the points evaluated in this process's current run


def _objective(x, request: DesignRequest, mode: str, weights, ideal, span):
    """What differential evolution minimises (``x``: one point, or (dims, S) of them):
    ``hover``: ln i0 (the voltage limit a penalty); ``corner``: -c_k - RHO sum(c) for the
    criterion k = argmax(weights); ``tcheby``: the augmented Tchebycheff distance of the log
    criteria c from the ideal point, scaled by ``span``; the limits' violation a penalty."""
    x = np.asarray(x, dtype=float)
    X = x[None, :] if x.ndim == 1 else x.T
    _COUNT[0] += X.shape[0]
    crit, ln_i0, i_viol, v_viol = _search_values(X, request)
    if mode == "hover":
        val = ln_i0 + np.where(v_viol > 0, _PENALTY + v_viol, 0.0)
    else:
        if mode == "corner":
            val = -crit[:, int(np.argmax(weights))] - RHO * crit.sum(axis=1)
        else:
            gap = (np.asarray(ideal) - crit) / np.asarray(span)
            val = np.max(np.asarray(weights) * gap, axis=1) + RHO * gap.sum(axis=1)
        val = np.where((i_viol > 0) | (v_viol > 0), _PENALTY + i_viol + v_viol, val)
    val = np.where(np.isfinite(val), val, 2 * _PENALTY)
    return float(val[0]) if x.ndim == 1 else val


def _run(task) -> Dict[str, Any]:
    """One differential-evolution run: ``task`` = (request, mode, weights, ideal, span, seed)."""
    from scipy.optimize import differential_evolution
    request, mode, weights, ideal, span, seed = task
    _COUNT[0] = 0
    nw = len(request.wires_m)
    bounds = [(0.0, 1.0)] * 5 + ([(0.0, nw - 1.0)] if nw > 1 else [])
    integrality = [False] * 5 + ([True] if nw > 1 else [])
    res = differential_evolution(
        _objective, bounds, args=(request, mode, weights, ideal, span), popsize=request.popsize,
        maxiter=request.maxiter, tol=1e-3, rng=np.random.default_rng(seed), polish=True,
        integrality=integrality, vectorized=True, updating="deferred")
    x = [float(v) for v in res.x]
    crit = _search_values(np.array([x]), request)[0][0]
    return {"x": x, "value": float(res.fun), "nfev": _COUNT[0],
            "crit": [float(c) for c in crit] if np.all(np.isfinite(crit)) else None}


def _map(tasks, workers: int) -> List[Dict[str, Any]]:
    if workers <= 1 or len(tasks) <= 1:
        return [_run(t) for t in tasks]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx) as pool:
        return list(pool.map(_run, tasks))


def lattice(divisions: int) -> List[Tuple[float, float, float]]:
    """The weights (i, j, k) / divisions, i + j + k = divisions, without the three corners."""
    out = []
    for i in range(divisions, -1, -1):
        for j in range(divisions - i, -1, -1):
            k = divisions - i - j
            if max(i, j, k) < divisions:
                out.append((i / divisions, j / divisions, k / divisions))
    return out


_CORNERS = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
_CORNER_NAMES = ("max F/A", "max F/m", "min P")


def _describe(c: Dict[str, Any]) -> str:
    return (f"D {c['outer_d_mm']:.1f}, d {c['inner_d_mm']:.1f}, l {c['length_mm']:.1f} mm, "
            f"N {c['turns']} of {c['wire_d_mm']:g} mm wire, magnet Ø{c['magnet_d_mm']:.1f} x "
            f"{c['magnet_length_mm']:.1f} mm")


def search(request: DesignRequest) -> Dict[str, Any]:
    """The trade-off for ``request``: ``pareto`` (the non-dominated feasible candidates, by
    force per ampere, falling; each with ``run``, the scalarisation that found it), ``paper``
    (Table 2 evaluated alike, ``dominated_by``: indices into ``pareto``), ``runs``,
    ``evaluations``. InfeasibleError if no run finds a design within the limits."""
    mass_txt = f"{request.mass_kg:g} kg"
    if request.offset_m == 0:
        raise InfeasibleError(f"no design lifts a {mass_txt} body at offset 0: on the coil's "
                              "centre the axial force on the magnet is zero for any design")
    null = (0.0, 0.0, 0.0)
    first = [(request, "hover", null, null, null, request.seed)]
    first += [(request, "corner", w, null, null, request.seed + 1 + k)
              for k, w in enumerate(_CORNERS)]
    runs = _map(first, request.workers)
    names = ["least hover current"] + list(_CORNER_NAMES)
    limit_txt = f"{request.current_limit_a:g} A" + (
        f" and {request.voltage_limit_v:g} V" if request.voltage_limit_v is not None else "")
    evaluated = [evaluate(design_from_unit(r["x"], request), request) for r in runs]
    best = evaluated[0]
    feasible = [r for r, c in zip(runs, evaluated) if c["feasible"] and r["crit"] is not None]
    if not feasible:
        need = f"the best needs {best['hover_current_a']:.4g} A"
        if request.voltage_limit_v is not None and \
                best["voltage_at_limit_v"] > request.voltage_limit_v:
            need = (f"the best needs {best['voltage_at_limit_v']:.4g} V for "
                    f"{request.current_limit_a:g} A")
        raise InfeasibleError(
            f"no design within the bounds lifts a {mass_txt} body (plus its {ACTUATORS} "
            f"levitating magnets) at {limit_txt}: {need} ({_describe(best)})", best)
    # the ideal point: each criterion's best over the first runs; the span to their worst
    crit = np.array([r["crit"] for r in feasible])
    ideal = crit.max(axis=0) + 1e-6
    span = np.maximum(ideal - crit.min(axis=0), 1e-3)
    weights = lattice(request.divisions)
    second = [(request, "tcheby", w, tuple(ideal), tuple(span), request.seed + 4 + k)
              for k, w in enumerate(weights)]
    more = _map(second, request.workers)
    runs += more
    evaluated += [evaluate(design_from_unit(r["x"], request), request) for r in more]
    names += [f"w = ({w[0]:.2f}, {w[1]:.2f}, {w[2]:.2f})" for w in weights]
    candidates = []
    for name, c in zip(names, evaluated):
        c["run"] = name
        if c["feasible"]:
            candidates.append(c)
    pareto = sorted(non_dominated(candidates),
                    key=lambda c: (-c["force_per_amp_n_per_a"], c["hover_power_w"]))
    paper = evaluate(paper_design(), request)
    paper["dominated_by"] = [i for i, c in enumerate(pareto) if dominates(c, paper)]
    paper["dominates"] = [i for i, c in enumerate(pareto) if dominates(paper, c)]
    return {
        "request": request.as_dict(),
        "criteria": {"force_per_amp_n_per_a": "max", "force_per_magnet_mass_n_per_kg_a": "max",
                     "hover_power_w": "min"},
        "quadrature": {"search": dataclasses.asdict(SEARCH_QUADRATURE),
                       "final": dataclasses.asdict(magnetics.Quadrature())},
        "pareto": pareto, "paper": paper, "candidates": len(candidates),
        "runs": [{"run": n, "value": r["value"], "nfev": r["nfev"]} for n, r in zip(names, runs)],
        "evaluations": int(sum(r["nfev"] for r in runs)),
        "least_hover_current": best,
    }


def search_json(request: DesignRequest) -> Dict[str, Any]:
    """``search`` as plain JSON numbers (8 significant digits)."""
    return paper.plain(search(request), significant=8)


# --- the table -------------------------------------------------------------------------------

_COLUMNS = (("#", "", 3, None), ("D", "mm", 5, "outer_d_mm"), ("d", "mm", 5, "inner_d_mm"),
            ("l", "mm", 5, "length_mm"), ("wire", "mm", 5, "wire_d_mm"), ("N", "", 6, "turns"),
            ("D_m", "mm", 5, "magnet_d_mm"), ("l_m", "mm", 5, "magnet_length_mm"),
            ("F/A", "N/A", 6, "force_per_amp_n_per_a"),
            ("F/m", "N/kgA", 6, "force_per_magnet_mass_n_per_kg_a"),
            ("i0", "A", 6, "hover_current_a"), ("P", "W", 6, "hover_power_w"),
            ("R", "ohm", 7, "resistance_ohm"), ("k_z", "N/m", 7, "axial_stiffness_n_per_m"),
            ("k_r", "N/m", 6, "radial_stiffness_n_per_m"))


def _cell(v, width: int) -> str:
    if v is None:
        return f"{'-':>{width}s}"
    if isinstance(v, str):
        return f"{v:>{width}s}"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return f"{int(v):>{width}d}"
    v = float(v)
    if abs(v) >= 1000:
        return f"{v:>{width}.0f}"
    return f"{v:>{width}.{max(1, 3 - len(str(int(abs(v)))))}f}" if abs(v) >= 1 else \
        f"{v:>{width}.3f}"


def format_table(result: Dict[str, Any], rows: int = 16) -> str:
    """The trade-off as text: the request, the non-dominated candidates (at most ``rows``,
    spread over the set), the paper's design on the same columns and where it sits."""
    req, pareto, paper = result["request"], result["pareto"], result["paper"]
    lim = f"{req['current_limit_a']:g} A" + (
        f", {req['voltage_limit_v']:g} V" if req.get("voltage_limit_v") is not None else "")
    b = req["bounds_mm"]
    lines = [f"Design search: body {req['mass_kg']:.4g} kg without its {req['actuators']} "
             f"levitating magnets, offset {req['offset_mm']:g} mm, clearance "
             f"{req['clearance_mm']:g} mm, limit {lim}",
             "  bounds [mm]: " + ", ".join(
                 f"{n} {b[k][0]:g}-{b[k][1]:g}" for n, k in (
                     ("D", "outer_d_mm"), ("d", "inner_d_mm"), ("l", "length_mm"),
                     ("D_m", "magnet_d_mm"), ("l_m", "magnet_length_mm")))
             + f" (D_m <= d - 2 clearance); wires {', '.join(f'{w:g}' for w in req['wires_mm'])}"
               f" mm; fill {req['fill']:.3f}",
             f"  criteria: max F/A, max F/m (per ampere), min hover power P of the "
             f"{req['actuators']} coils (R at 20 C); k_z, k_r: one actuator at hover",
             f"  {len(pareto)} non-dominated of {result['candidates']} candidates "
             f"({len(result['runs'])} runs, {result['evaluations']} designs evaluated)"]
    shown = list(range(len(pareto)))
    if len(shown) > rows:  # spread over the set, the ends kept
        shown = sorted({int(round(k)) for k in np.linspace(0, len(pareto) - 1, rows)})
    lines.append(" ".join(_cell(n, w) for n, _, w, _ in _COLUMNS))
    lines.append(" ".join(_cell(u, w) for _, u, w, _ in _COLUMNS))
    for i in shown:
        c = pareto[i]
        lines.append(" ".join(_cell(i if k is None else c[k], w) for _, _, w, k in _COLUMNS))
    lines.append(" ".join(_cell("paper" if k is None else paper[k], w)
                          for _, _, w, k in _COLUMNS))
    if not paper["feasible"]:
        where = f"infeasible for this request ({paper['why']})"
    elif paper["dominated_by"]:
        where = ("dominated by #" + ", #".join(str(i) for i in paper["dominated_by"])
                 + f" ({len(paper['dominated_by'])} of {len(pareto)})")
    else:
        where = "on the front: no candidate dominates it"
    lines.append(f"  the paper's design (Table 2, N = {paper['turns']}): {where}")
    at = []
    for name, k, key in (("D", "outer_d_mm", "outer_d_mm"), ("d", "inner_d_mm", "inner_d_mm"),
                         ("l", "length_mm", "length_mm"), ("D_m", "magnet_d_mm", "magnet_d_mm"),
                         ("l_m", "magnet_length_mm", "magnet_length_mm")):
        lo, hi = b[k]
        tol = 1e-3 * (hi - lo)
        for v in (lo, hi):
            count = sum(1 for c in pareto if abs(c[key] - v) <= tol)
            if count:
                at.append(f"{name} = {v:g} mm ({count})")
    if at:
        lines.append(f"  at a bound (of {len(pareto)}): " + ", ".join(at))
    if (req.get("voltage_limit_v") is None and len(req["wires_mm"]) > 1
            and all(c["wire_d_mm"] == min(req["wires_mm"]) for c in pareto)):
        lines.append("  note: without --voltage-limit the thinnest wire always wins (the hover "
                     "power does not depend on the wire; F/A and F/m grow as 1/wire^2); "
                     "V at the limit: " + ", ".join(
                         f"#{i} {pareto[i]['voltage_at_limit_v']:.0f} V" for i in shown[:3]))
    return "\n".join(lines)
