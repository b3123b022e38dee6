"""The Hall-sensor position chain (DESIGN.md section 5; paper section 5): gap -> volts -> gap.

The paper turns each Hall voltage into a distance through the position magnet's field curve and
claims +-1 um from +-10 mV of noise, i.e. 10 V/mm at the nominal gap, which implies an amplifier
stage. The default chain (``machine.HallChain``) reproduces that figure:

- position magnet on the body, NdFeB cylinder of 3 mm diameter x 3 mm, Br = 1.15 T; on-axis field
  at gap d (DESIGN.md section 5):
  B(d) = (Br/2) [ (d + L)/sqrt(R^2 + (d + L)^2) - d/sqrt(R^2 + d^2) ] (L length, R radius);
  at d0 = 3 mm B = 43.54 mT, dB/dd = -28.82 T/m;
- linear Hall sensor 25 V/T (2.5 mV/G), null 2.5 V at a 5 V supply, raw output clipped to
  [0, supply]; the amplifier removes the raw output at d0 and multiplies by 13.88, so the
  published voltage is 0 V at d0 with slope -10.0 V/mm; output rails +-18 V (over +-1 mm of gap
  the output spans -6.8 ... +16.4 V);
- white Gaussian noise, sigma = 3.33 mV at the amplifier output, added before the rails clip;
- the curve is strongly nonlinear (slope x2.6 at d = 2 mm, x0.45 at d = 4 mm), so the controller
  inverts it exactly (``HallChainModel.gap``) instead of using the slope at d0.

With the default chain the raw sensor saturates (5 V) at d = 1.83 mm, where the amplifier output
would be 19.6 V, so the +18 V rail is what limits the small-gap side (d = 1.93 mm). The -18 V
rail is never reached: as d -> infinity the output tends to 13.88 (2.5 V - 3.5885 V) = -15.11 V.

Layout (DESIGN.md section 5): magnets on the body at p (body frame, q = 0), s the unit vector
from magnet to sensor, g = d0 - s . dp. For small motions q = [x, y, z, roll, pitch, yaw],
dp = dt + theta x p, so dg = -[s^T, (p x s)^T] q (``gap_map``). The default 3-2-1 map has
condition number 35 in SI units (1.9 with the angle columns scaled by 50 mm); the resting pose
(z = -1.5 mm) gives 4.5 mm gaps and reads about -8.8 V on the three bottom (s = +z) sensors.
A sensor sees only the gap along its own axis (no lateral cross-talk; DESIGN.md section 5).

Everything is numpy, SI units, vectorised over sensors; no rclpy.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

from maglev_description.machine import HallChain, HallSensor

__all__ = [
    "HallArray", "HallChainModel", "field_gradient_t_per_m", "field_t", "gap_map",
    "pose_to_gaps_small_angle",
]

#: Default margin [V]: a sample at or within this distance of a rail (or of another saturation
#: level) counts as saturated and is flagged invalid; 1 uV = 3e-4 sigma of the noise, about
#: 0.1 nm of gap at d0, and far above float rounding of an 18 V value (4e-15 V).
RAIL_MARGIN_V = 1e-6
#: Default largest gap the inverse covers, as a multiple of the nominal gap (15 mm by default;
#: the stops allow at most about 6.6 mm on the default layout).
MAX_GAP_FACTOR = 5.0
#: Round-trip tolerance the constructor verifies the inverse against [m] (the brief asks 1e-12).
INVERSE_TOL_M = 1e-13
_MAX_NEWTON = 8


# --- validation --------------------------------------------------------------------------------

def _fail(name: str, value: object, allowed: str) -> None:
    raise ValueError(f"{name} = {value!r} is invalid: {allowed}")


def _check_chain(chain: object, name: str = "chain") -> HallChain:
    if not isinstance(chain, HallChain):
        _fail(name, chain, "must be a maglev_description.machine.HallChain")
    return chain


def _finite_array(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, value, "must be a real number or an array of real numbers")
    if not np.all(np.isfinite(arr)):
        _fail(name, value, "must be finite (no NaN or inf)")
    return arr


def _positive_gaps(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, value, "must be a real number or an array of real numbers")
    if not np.all((arr > 0.0) & (arr < math.inf)):  # one pass; NaN fails both comparisons
        _finite_array(arr, name)
        _fail(name, value, "gaps must be > 0 m (the on-axis formula holds outside the magnet)")
    return arr


def _check_sensors(sensors: object, name: str = "sensors") -> Tuple[HallSensor, ...]:
    if (not isinstance(sensors, (tuple, list)) or len(sensors) == 0
            or not all(isinstance(s, HallSensor) for s in sensors)):
        _fail(name, sensors, "must be a non-empty tuple of maglev_description.machine.HallSensor")
    return tuple(sensors)


# --- the position magnet's field ---------------------------------------------------------------

def _one_minus_cos(x: np.ndarray, r2: float) -> Tuple[np.ndarray, np.ndarray]:
    """1 - x/sqrt(R^2 + x^2) written without cancellation for x > 0, and sqrt(R^2 + x^2)."""
    s = np.sqrt(r2 + x * x)
    return r2 / (s * (s + x)), s


def field_t(gap_m, chain: HallChain):
    """On-axis field B [T] of the position magnet at gap d [m] > 0 from its face (DESIGN.md s. 5).

    B(d) = (Br/2) [(d + L)/sqrt(R^2 + (d + L)^2) - d/sqrt(R^2 + d^2)], evaluated as
    (Br/2) [c(d) - c(d + L)] with c(x) = 1 - x/sqrt(R^2 + x^2) = R^2/(s (s + x)) (no cancellation
    at large gaps). Default chain: 43.54 mT at d0 = 3 mm. Elementwise over arrays.
    """
    chain = _check_chain(chain)
    d = _positive_gaps(gap_m, "gap_m")
    r2 = (chain.magnet_diameter_m / 2.0) ** 2
    c0, _ = _one_minus_cos(d, r2)
    c1, _ = _one_minus_cos(d + chain.magnet_length_m, r2)
    return (0.5 * chain.magnet_remanence_t * (c0 - c1))[()]


def field_gradient_t_per_m(gap_m, chain: HallChain):
    """Analytic dB/dd [T/m] at gap d [m] > 0: (Br/2) R^2 [s(d + L)^-3 - s(d)^-3], s(x) =
    sqrt(R^2 + x^2). Default chain: -28.82 T/m at d0 = 3 mm. Elementwise over arrays."""
    chain = _check_chain(chain)
    d = _positive_gaps(gap_m, "gap_m")
    r2 = (chain.magnet_diameter_m / 2.0) ** 2
    s0 = np.sqrt(r2 + d * d)
    s1 = np.sqrt(r2 + (d + chain.magnet_length_m) ** 2)
    return (0.5 * chain.magnet_remanence_t * r2 * (1.0 / s1 ** 3 - 1.0 / s0 ** 3))[()]


# --- the chain: magnet + Hall sensor + amplifier -----------------------------------------------

@dataclass(frozen=True)
class HallChainModel:
    """Noise-free gap -> voltage curve of one sensor chain and its exact inverse (DESIGN.md s. 5).

    Raw Hall output u(d) = clip(null + S B(d), 0, supply) [V]; published voltage
    v(d) = clip(G (u(d) - u(d0)), -rail, +rail) [V], 0 V at d0 with slope G S B'(d0)
    (-10.0 V/mm by default). v is strictly decreasing between its saturation levels.

    The inverse ``gap`` covers the voltages strictly inside the saturation levels (the output
    rails, or the amplified raw-output limits if those bind first) by ``rail_margin_v``, and no
    farther than ``max_gap_m`` (default 5 d0 = 15 mm: a reading beyond that means the magnet is
    missing, and the curve is too flat there to give a useful gap). Construction precomputes a
    table of the curve (``table_size`` nodes uniform in gap) for the initial guess and verifies
    the round-trip error of a fixed count of vectorised Newton steps on a grid of worst-case
    voltages (midpoints between nodes); the count is the smallest one reaching 1e-13 m.
    """

    chain: HallChain = field(default_factory=HallChain)
    max_gap_m: Optional[float] = None
    rail_margin_v: float = RAIL_MARGIN_V
    table_size: int = 4096

    # Derived (set in __post_init__); read-only arrays.
    nominal_raw_v: float = field(init=False, repr=False, compare=False)
    v_max: float = field(init=False, repr=False, compare=False)
    v_min: float = field(init=False, repr=False, compare=False)
    gap_min_m: float = field(init=False, repr=False, compare=False)
    gap_max_m: float = field(init=False, repr=False, compare=False)
    newton_iterations: int = field(init=False, repr=False, compare=False)
    _v_nodes: np.ndarray = field(init=False, repr=False, compare=False)
    _d_nodes: np.ndarray = field(init=False, repr=False, compare=False)
    _consts: Tuple[float, ...] = field(init=False, repr=False, compare=False)
    _raw_limits: Tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = _check_chain(self.chain, "chain")
        d0 = c.nominal_gap_m
        max_gap = MAX_GAP_FACTOR * d0 if self.max_gap_m is None else self.max_gap_m
        if (not isinstance(max_gap, (int, float)) or not math.isfinite(max_gap)
                or max_gap <= d0):
            _fail("max_gap_m", self.max_gap_m, f"must be a finite number > nominal gap {d0} m")
        if (not isinstance(self.rail_margin_v, (int, float))
                or not math.isfinite(self.rail_margin_v) or not 0 <= self.rail_margin_v < 1e-2):
            _fail("rail_margin_v", self.rail_margin_v, "must be a finite number in [0, 0.01) V")
        if (isinstance(self.table_size, bool) or not isinstance(self.table_size, int)
                or self.table_size < 16):
            _fail("table_size", self.table_size, "must be an integer >= 16")
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)

        r2 = (c.magnet_diameter_m / 2.0) ** 2
        length = c.magnet_length_m
        raw_unclipped = c.null_v + c.sensitivity_v_per_t * float(field_t(d0, c))
        if not 0.0 < raw_unclipped < c.supply_v:
            _fail("chain", c, f"raw Hall output at the nominal gap ({raw_unclipped:.4g} V) must "
                  f"lie inside (0, supply_v = {c.supply_v}) V")
        raw0 = raw_unclipped
        gain = c.amplifier_gain
        # v_s(d) = off + k [c(d) - c(d + L)], v_s'(d) = k R^2 [s(d+L)^-3 - s(d)^-3] (unclipped).
        k = gain * c.sensitivity_v_per_t * 0.5 * c.magnet_remanence_t
        off = gain * (c.null_v - raw0)
        put("_consts", (r2, length, k, off, k * r2))
        put("nominal_raw_v", raw0)
        put("_raw_limits", (gain * (0.0 - raw0), gain * (c.supply_v - raw0)))

        top = min(c.rail_v, gain * (c.supply_v - raw0))  # upper saturation of the output
        bottom = max(-c.rail_v, gain * (0.0 - raw0))  # lower saturation (raw output at 0 V)
        # Valid iff v_min <= v <= v_max: a sample at or beyond (saturation -+ margin) is not.
        v_max = math.nextafter(top - self.rail_margin_v, -math.inf)
        v_min = max(math.nextafter(bottom + self.rail_margin_v, math.inf),
                    float(self._v_smooth(np.array(max_gap))))
        # Lower end of the gap range: where v_s crosses v_max, or (if the curve never saturates
        # near contact) a tiny gap. The curve's limit at d -> 0+ is off + k (1 - c(L)).
        d_tiny = 1e-6 * d0
        if off + k * (1.0 - float(_one_minus_cos(np.array(length), r2)[0])) < v_max:
            v_max = float(self._v_smooth(np.array(d_tiny)))
        if not v_min < 0.0 < v_max:
            _fail("chain", c, f"no usable output range around the nominal gap "
                  f"(v_min = {v_min:.4g} V, v_max = {v_max:.4g} V)")
        d_lo = float(self._bisect(np.array([v_max]), d_tiny, d0)[0])
        d_hi = float(self._bisect(np.array([v_min]), d0, max_gap)[0])
        put("v_max", v_max)
        put("v_min", v_min)
        put("gap_min_m", d_lo)
        put("gap_max_m", d_hi)

        d_nodes = np.linspace(d_lo, d_hi, self.table_size)
        v_nodes = self._v_smooth(d_nodes)
        # np.interp needs increasing abscissae; v decreases with d.
        v_inc, d_inc = v_nodes[::-1].copy(), d_nodes[::-1].copy()
        v_inc[0], v_inc[-1] = v_min, v_max  # exact ends (rounding) so clipping stays in-table
        for a in (v_inc, d_inc):
            a.setflags(write=False)
        put("_v_nodes", v_inc)
        put("_d_nodes", d_inc)
        put("_v_list", v_inc.tolist())  # the same table as floats, for the scalar path
        put("_d_list", d_inc.tolist())

        # Choose the Newton count on the worst case: voltages half-way and a quarter of the way
        # between nodes, plus the ends; reference gaps by bisection to float resolution.
        dv = np.diff(v_inc)
        v_chk = np.concatenate([v_inc[:-1] + 0.5 * dv, v_inc[:-1] + 0.25 * dv,
                                v_inc[:-1] + 0.75 * dv, [v_min, v_max]])
        d_ref = self._bisect(v_chk, d_lo, d_hi)
        for n in range(0, _MAX_NEWTON + 1):
            put("newton_iterations", n)
            if np.max(np.abs(self._solve(v_chk) - d_ref)) <= INVERSE_TOL_M:
                break
        else:
            _fail("chain", c, f"the inverse did not converge to {INVERSE_TOL_M} m in "
                  f"{_MAX_NEWTON} Newton steps (increase table_size)")

    # -- internals (no validation; d > 0) --

    def _v_smooth(self, d: np.ndarray) -> np.ndarray:
        r2, length, k, off, _ = self._consts
        c0, _ = _one_minus_cos(d, r2)
        c1, _ = _one_minus_cos(d + length, r2)
        return off + k * (c0 - c1)

    def _bisect(self, v: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """Gaps where the unclipped curve equals v (decreasing curve), to float resolution."""
        a = np.full(v.shape, lo)
        b = np.full(v.shape, hi)
        for _ in range(200):
            m = 0.5 * (a + b)
            if np.all((m == a) | (m == b)):  # a, b adjacent floats everywhere
                break
            above = self._v_smooth(m) > v  # root lies to the right of m
            a = np.where(above, m, a)
            b = np.where(above, b, m)
        return 0.5 * (a + b)

    def _solve(self, v: np.ndarray) -> np.ndarray:
        """Inverse for in-range v: table guess (linear interpolation), then
        ``newton_iterations`` Newton steps on v_s(d) - v, clamped to [gap_min_m, gap_max_m]
        (the safeguard). Newton step in a form with few array operations, a = (off - v)/(k R^2):
        (v_s - v)/v_s' = (a + c(d)/R^2 - c(d + L)/R^2) s0^3 s1^3 / (s0^3 - s1^3).
        Non-finite or out-of-range v give a clamped or NaN d; the caller masks them."""
        r2, length, k, off, kr2 = self._consts
        d = np.interp(v, self._v_nodes, self._d_nodes)
        a = (off - v) / kr2
        lo, hi = self.gap_min_m, self.gap_max_m
        for _ in range(self.newton_iterations):
            e = d + length
            q0 = d * d + r2
            q1 = e * e + r2
            s0 = np.sqrt(q0)
            s1 = np.sqrt(q1)
            c0 = s0 * (s0 + d)  # R^2 / c(d)
            c1 = s1 * (s1 + e)
            q0 *= s0  # s0^3
            q1 *= s1  # s1^3
            step = (a + (c1 - c0) / (c0 * c1)) * (q0 * q1) / (q0 - q1)
            d = np.minimum(np.maximum(d - step, lo), hi)
        return d

    # -- scalar paths: the same formulas on Python floats (6 values per 1 kHz cycle are several
    #    times cheaper this way than through numpy's per-call overhead); tests check that they
    #    equal the array paths --

    def volts_list(self, gaps_m, noise=None) -> list:
        """``_volts`` for a short sequence of validated gaps (> 0) [m], as a list [V]."""
        r2, length, k, off, _ = self._consts
        lo, hi = self._raw_limits
        rail = self.chain.rail_v
        out = []
        for j, d in enumerate(gaps_m):
            s0 = math.sqrt(r2 + d * d)
            e = d + length
            s1 = math.sqrt(r2 + e * e)
            v = off + k * (r2 / (s0 * (s0 + d)) - r2 / (s1 * (s1 + e)))
            v = min(max(v, lo), hi)
            if noise is not None:
                v += noise[j]
            out.append(min(max(v, -rail), rail))
        return out

    def gap_list(self, voltages_v) -> Tuple[list, list]:
        """``gap`` for a short sequence of voltages [V]: (gaps [m] with NaN where invalid,
        valid flags); never raises on sample values."""
        r2, length, k, off, kr2 = self._consts
        vn, dn = self._v_list, self._d_list
        vmin, vmax = self.v_min, self.v_max
        lo, hi = self.gap_min_m, self.gap_max_m
        n_newton = self.newton_iterations
        gaps, valid = [], []
        for v in voltages_v:
            if not vmin <= v <= vmax:  # NaN compares False
                gaps.append(math.nan)
                valid.append(False)
                continue
            j = min(max(bisect.bisect_right(vn, v) - 1, 0), len(vn) - 2)
            v0, v1 = vn[j], vn[j + 1]
            d = dn[j] + (dn[j + 1] - dn[j]) * ((v - v0) / (v1 - v0) if v1 != v0 else 0.0)
            a = (off - v) / kr2
            for _ in range(n_newton):
                e = d + length
                q0 = d * d + r2
                q1 = e * e + r2
                s0 = math.sqrt(q0)
                s1 = math.sqrt(q1)
                c0 = s0 * (s0 + d)
                c1 = s1 * (s1 + e)
                q0 *= s0
                q1 *= s1
                d = min(max(d - (a + (c1 - c0) / (c0 * c1)) * (q0 * q1) / (q0 - q1), lo), hi)
            gaps.append(d)
            valid.append(True)
        return gaps, valid

    # -- public --

    def voltage(self, gap_m):
        """Noise-free published voltage [V] at gap d [m] (> 0), with the raw-output clip and
        the output rails. Elementwise over arrays."""
        d = _positive_gaps(gap_m, "gap_m")
        return self._volts(d, None)[()]

    def _volts(self, d: np.ndarray, noise) -> np.ndarray:
        """Published voltage for validated gaps: G (clip(u, 0, supply) - u0) + noise, clipped to
        the rails; the raw clip is applied as clip(v_s, G (0 - u0), G (supply - u0))."""
        c = self.chain
        raw_lo, raw_hi = self._raw_limits
        amp = np.minimum(np.maximum(self._v_smooth(d), raw_lo), raw_hi)
        if noise is not None:
            amp += noise
        return np.minimum(np.maximum(amp, -c.rail_v), c.rail_v)

    def voltage_slope_v_per_m(self, gap_m):
        """dv/dd [V/m] of the noise-free curve at gap d [m] (> 0): G S dB/dd, or 0 where the raw
        output or the amplifier output is saturated. Default: -1.000e4 V/m at d0."""
        d = _positive_gaps(gap_m, "gap_m")
        c = self.chain
        raw = c.null_v + c.sensitivity_v_per_t * field_t(d, c)
        amp = c.amplifier_gain * (raw - self.nominal_raw_v)
        live = (raw > 0.0) & (raw < c.supply_v) & (np.abs(amp) < c.rail_v)
        slope = c.amplifier_gain * c.sensitivity_v_per_t * field_gradient_t_per_m(d, c)
        return np.where(live, slope, 0.0)[()]

    def valid(self, voltage_v) -> np.ndarray:
        """True where a sample [V] can be inverted: v_min <= v <= v_max (so finite, more than
        ``rail_margin_v`` inside every saturation level, and within ``max_gap_m``)."""
        v = np.asarray(voltage_v, dtype=float)
        return ((v >= self.v_min) & (v <= self.v_max))[()]  # NaN compares False; inf is out

    def gap(self, voltage_v) -> Tuple[np.ndarray, np.ndarray]:
        """Exact inverse: (gap [m], valid) for published voltages [V], elementwise, same shape.

        Samples that are non-finite, at or beyond a saturation level (|v| >= rail - margin, or
        the amplified raw-output limit), or beyond ``max_gap_m`` are flagged invalid and get a
        NaN gap; this never raises on sample values (they are data). Round trip gap -> voltage ->
        gap within 1e-13 m over [gap_min_m, gap_max_m] (verified at construction).
        """
        v = np.asarray(voltage_v, dtype=float)
        ok = (v >= self.v_min) & (v <= self.v_max)  # NaN compares False; +-inf is out
        d = np.where(ok, self._solve(v), np.nan)  # invalid samples are solved, then masked
        return d[()], ok[()]


# --- the six sensors -----------------------------------------------------------------------------

class HallArray:
    """The array of Hall chains (one shared ``HallChain``), with seeded output noise.

    ``measure`` returns the published voltages: noise-free curve, plus white Gaussian noise of
    sigma = ``chain.noise_sigma_v`` (3.33 mV, DESIGN.md s. 5) when ``noise`` is on, drawn from a
    private ``numpy.random.Generator(PCG64(seed))``, added before the output rails clip. Two
    arrays with the same seed give identical sequences; ``seed=None`` seeds from the OS.
    """

    def __init__(self, sensors: Sequence[HallSensor], chain: HallChain = HallChain(),
                 seed: Optional[int] = None, noise: bool = True,
                 model: Optional[HallChainModel] = None) -> None:
        self._sensors = _check_sensors(sensors)
        chain = _check_chain(chain)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            _fail("seed", seed, "must be None or an integer >= 0")
        if not isinstance(noise, (bool, np.bool_)):
            _fail("noise", noise, "must be True or False")
        if model is None:
            model = HallChainModel(chain)
        elif not isinstance(model, HallChainModel) or model.chain != chain:
            _fail("model", model, "must be None or a HallChainModel of the same chain")
        self._chain = chain
        self._model = model
        self._seed = seed
        self._noise = bool(noise)
        self._rng = np.random.default_rng(seed)

    @property
    def sensors(self) -> Tuple[HallSensor, ...]:
        return self._sensors

    @property
    def names(self) -> Tuple[str, ...]:
        return tuple(s.name for s in self._sensors)

    @property
    def chain(self) -> HallChain:
        return self._chain

    @property
    def model(self) -> HallChainModel:
        return self._model

    @property
    def seed(self) -> Optional[int]:
        return self._seed

    @property
    def noise(self) -> bool:
        return self._noise

    def measure(self, gaps_m) -> np.ndarray:
        """Published voltages [V], shape (n,), for the n sensors' gaps [m], shape (n,), > 0."""
        n = len(self._sensors)
        g = _positive_gaps(gaps_m, "gaps_m")
        if g.shape != (n,):
            _fail("gaps_m", gaps_m, f"must be a real array of shape ({n},)")
        if self._noise and self._chain.noise_sigma_v > 0.0:
            eps = self._rng.normal(0.0, self._chain.noise_sigma_v, n)
        else:
            eps = None
        return self._model._volts(g, eps)

    def measure_list(self, gaps_m) -> list:
        """``measure`` for gaps already known to be n finite values > 0 (the simulator's own),
        on Python floats; the same noise stream as ``measure``."""
        n = len(self._sensors)
        if self._noise and self._chain.noise_sigma_v > 0.0:
            eps = self._rng.normal(0.0, self._chain.noise_sigma_v, n).tolist()
        else:
            eps = None
        return self._model.volts_list(gaps_m, eps)

    def gaps(self, voltages_v) -> Tuple[np.ndarray, np.ndarray]:
        """(gaps [m], valid) from published voltages [V]; see ``HallChainModel.gap``."""
        return self._model.gap(voltages_v)


# --- geometry: pose -> gaps ------------------------------------------------------------------

def gap_map(sensors: Sequence[HallSensor]) -> np.ndarray:
    """Small-motion map M, shape (n, 6): dg [m] = M q, q = [x, y, z, roll, pitch, yaw] [m, rad].

    Row i is -[s_i^T, (p_i x s_i)^T] (DESIGN.md s. 5), from g = d0 - s . (dt + theta x p).
    The default six sensors give cond(M) = 35; with the angle columns divided by 0.05 m (angles
    expressed as arc length at 50 mm) it is 1.9.
    """
    sensors = _check_sensors(sensors)
    p = np.array([s.magnet_body_m for s in sensors], dtype=float)
    s = np.array([s.direction for s in sensors], dtype=float)
    return -np.hstack([s, np.cross(p, s)])


def pose_to_gaps_small_angle(q, sensors: Sequence[HallSensor], chain: HallChain) -> np.ndarray:
    """Gaps [m], shape (n,), at pose q = [x, y, z, roll, pitch, yaw] [m, rad]: d0 + M q.

    First order in the angles; the default resting pose (z = -1.5 mm) gives 4.5 mm on the
    bottom sensors.
    """
    qa = _finite_array(q, "q")
    if qa.shape != (6,):
        _fail("q", q, "must be a real array of shape (6,)")
    chain = _check_chain(chain)
    return chain.nominal_gap_m + gap_map(sensors) @ qa
