"""The Hall-sensor position chain (docs/physics.md section 5; paper section 5): gap -> volts -> gap.

The paper turns each Hall voltage into a distance through the position magnet's field curve and
claims +-1 um from +-10 mV of noise, i.e. 10 V/mm at the nominal gap, which implies an amplifier
stage. The default chain (``machine.HallChain``) reproduces that figure:

- position magnet on the body, NdFeB cylinder of 3 mm diameter x 3 mm, Br = 1.15 T; on-axis field
  at gap d (docs/physics.md section 5):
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

Layout (docs/physics.md section 5): magnets on the body at p (body frame, q = 0), s the unit vector
from magnet to sensor, g = d0 - s . dp. For small motions q = [x, y, z, roll, pitch, yaw],
dp = dt + theta x p, so dg = -[s^T, (p x s)^T] q (``gap_map``). The default 3-2-1 map has
condition number 35 in SI units (1.9 with the angle columns scaled by 50 mm); the resting pose
(z = -1.5 mm) gives 4.5 mm gaps and reads about -8.8 V on the three bottom (s = +z) sensors.
A sensor sees only the gap along its own axis (no lateral cross-talk; docs/physics.md section 5).

The chain's formulas are compiled functions over its constants (``HallK``): the plant, the
controller, the offline loop and the benchmark all call them. SI units; no rclpy.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np
from numba import njit

from maglev_description.machine import HallChain, HallSensor
from maglev_description.validation import fail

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

def _check_chain(chain: object, name: str = "chain") -> HallChain:
    if not isinstance(chain, HallChain):
        fail(name, chain, "must be a maglev_description.machine.HallChain")
    return chain


def _finite_array(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(name, value, "must be a real number or an array of real numbers")
    if not np.all(np.isfinite(arr)):
        fail(name, value, "must be finite (no NaN or inf)")
    return arr


def _positive_gaps(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(name, value, "must be a real number or an array of real numbers")
    if not np.all((arr > 0.0) & (arr < math.inf)):  # one pass; NaN fails both comparisons
        _finite_array(arr, name)
        fail(name, value, "gaps must be > 0 m (the on-axis formula holds outside the magnet)")
    return arr


def _check_sensors(sensors: object, name: str = "sensors") -> Tuple[HallSensor, ...]:
    if (not isinstance(sensors, (tuple, list)) or len(sensors) == 0
            or not all(isinstance(s, HallSensor) for s in sensors)):
        fail(name, sensors, "must be a non-empty tuple of maglev_description.machine.HallSensor")
    return tuple(sensors)


# --- the chain's formulas (compiled) ----------------------------------------------------------

#: The chain's constants as the compiled functions take them (``HallChainModel.consts``): the
#: nominal gap d0, r2 = R^2 of the position magnet, its length, k = G S Br / 2, off = G (null - u(d0)),
#: kr2 = k R^2; the amplified raw-output limits raw_lo, raw_hi and the output rail; the valid
#: voltages [v_min, v_max] and gaps [gap_min, gap_max]; Newton steps of the inverse; the table
#: of the curve (voltages increasing, and their gaps) for its initial guess.
HallK = namedtuple("HallK", ("d0", "r2", "length", "k", "off", "kr2", "raw_lo", "raw_hi",
                             "rail", "v_min", "v_max", "gap_min", "gap_max", "n_newton",
                             "v_nodes", "d_nodes"))


@njit(cache=True)
def _one_minus_cos(x, r2):
    """1 - x/sqrt(R^2 + x^2), written without cancellation for x > 0: R^2/(s (s + x))."""
    s = math.sqrt(r2 + x * x)
    return r2 / (s * (s + x))


@njit(cache=True)
def unclipped_voltage(k, off, r2, length, d):
    """The published voltage before any clip at gap d > 0 [m]: off + k [c(d) - c(d + L)]."""
    return off + k * (_one_minus_cos(d, r2) - _one_minus_cos(d + length, r2))


@njit(cache=True)
def voltage(hk, d, noise):
    """The published voltage [V] at gap d > 0 [m]: the raw Hall output's supply clip, the
    amplifier, ``noise`` [V] added, then the output rails."""
    v = unclipped_voltage(hk.k, hk.off, hk.r2, hk.length, d)
    v = min(max(v, hk.raw_lo), hk.raw_hi)
    v += noise
    return min(max(v, -hk.rail), hk.rail)


@njit(cache=True)
def gap(hk, v, n_newton):
    """The exact inverse for a valid voltage (v_min <= v <= v_max) [V] -> gap [m]: the table's
    linear interpolation, then ``n_newton`` Newton steps on the curve, each clamped to
    [gap_min, gap_max]. The Newton step in a form with few operations, a = (off - v)/(k R^2):
    (v_s - v)/v_s' = (a + c(d)/R^2 - c(d + L)/R^2) s0^3 s1^3 / (s0^3 - s1^3)."""
    vn, dn = hk.v_nodes, hk.d_nodes
    j = min(max(np.searchsorted(vn, v, side="right") - 1, 0), vn.shape[0] - 2)
    v0, v1 = vn[j], vn[j + 1]
    d = dn[j] + (dn[j + 1] - dn[j]) * ((v - v0) / (v1 - v0) if v1 != v0 else 0.0)
    r2, length = hk.r2, hk.length
    a = (hk.off - v) / hk.kr2
    for _ in range(n_newton):
        e = d + length
        q0 = d * d + r2
        q1 = e * e + r2
        s0 = math.sqrt(q0)
        s1 = math.sqrt(q1)
        c0 = s0 * (s0 + d)  # R^2 / c(d)
        c1 = s1 * (s1 + e)
        q0 *= s0  # s0^3
        q1 *= s1  # s1^3
        d = min(max(d - (a + (c1 - c0) / (c0 * c1)) * (q0 * q1) / (q0 - q1), hk.gap_min),
                hk.gap_max)
    return d


@njit(cache=True)
def invert(hk, volts, gaps, valid):
    """Gaps [m] and validity of the voltages ``volts`` [V] (into ``gaps`` and ``valid``; NaN
    where invalid: non-finite, at or beyond a saturation level, beyond the largest gap);
    returns whether all are valid."""
    ok = True
    for n in range(volts.shape[0]):
        v = volts[n]
        if hk.v_min <= v <= hk.v_max:  # NaN compares False
            gaps[n] = gap(hk, v, hk.n_newton)
            valid[n] = True
        else:
            gaps[n] = np.nan
            valid[n] = False
            ok = False
    return ok


@njit(cache=True)
def _unclipped_voltages(k, off, r2, length, d, out):
    for n in range(d.shape[0]):
        out[n] = unclipped_voltage(k, off, r2, length, d[n])


@njit(cache=True)
def _voltages(hk, d, noise, out):
    for n in range(d.shape[0]):
        out[n] = voltage(hk, d[n], noise[n])


@njit(cache=True)
def _gaps_n(hk, n_newton, v, out):
    for n in range(v.shape[0]):
        out[n] = gap(hk, v[n], n_newton)


@njit(cache=True)
def _field(br, r2, length, d, out):
    for n in range(d.shape[0]):
        out[n] = 0.5 * br * (_one_minus_cos(d[n], r2) - _one_minus_cos(d[n] + length, r2))


@njit(cache=True)
def _field_gradient(br, r2, length, d, out):
    for n in range(d.shape[0]):
        s0 = math.sqrt(r2 + d[n] * d[n])
        e = d[n] + length
        s1 = math.sqrt(r2 + e * e)
        out[n] = 0.5 * br * r2 * (1.0 / s1 ** 3 - 1.0 / s0 ** 3)


def _elementwise(fn, x: np.ndarray, *args) -> np.ndarray:
    """``fn(*args, x.ravel(), out)`` over any shape, as an array of x's shape (a 0-d one for a
    scalar: the caller's ``[()]`` makes it a float)."""
    flat = np.ascontiguousarray(x, dtype=float).ravel()
    out = np.empty(flat.shape)
    fn(*args, flat, out)
    return out.reshape(np.shape(x))


# --- the position magnet's field ---------------------------------------------------------------

def field_t(gap_m, chain: HallChain):
    """On-axis field B [T] of the position magnet at gap d [m] > 0 from its face (docs/physics.md
    section 5): B(d) = (Br/2) [(d + L)/sqrt(R^2 + (d + L)^2) - d/sqrt(R^2 + d^2)], evaluated as
    (Br/2) [c(d) - c(d + L)] with c(x) = 1 - x/sqrt(R^2 + x^2) (no cancellation at large gaps).
    Default chain: 43.54 mT at d0 = 3 mm. Elementwise over arrays."""
    chain = _check_chain(chain)
    d = _positive_gaps(gap_m, "gap_m")
    return _elementwise(_field, d, chain.magnet_remanence_t, (chain.magnet_diameter_m / 2) ** 2,
                        chain.magnet_length_m)[()]


def field_gradient_t_per_m(gap_m, chain: HallChain):
    """Analytic dB/dd [T/m] at gap d [m] > 0: (Br/2) R^2 [s(d + L)^-3 - s(d)^-3], s(x) =
    sqrt(R^2 + x^2). Default chain: -28.82 T/m at d0 = 3 mm. Elementwise over arrays."""
    chain = _check_chain(chain)
    d = _positive_gaps(gap_m, "gap_m")
    return _elementwise(_field_gradient, d, chain.magnet_remanence_t,
                        (chain.magnet_diameter_m / 2) ** 2, chain.magnet_length_m)[()]


# --- the chain: magnet + Hall sensor + amplifier -----------------------------------------------

@dataclass(frozen=True)
class HallChainModel:
    """Noise-free gap -> voltage curve of one sensor chain and its exact inverse (docs/physics.md
    section 5).

    Raw Hall output u(d) = clip(null + S B(d), 0, supply) [V]; published voltage
    v(d) = clip(G (u(d) - u(d0)), -rail, +rail) [V], 0 V at d0 with slope G S B'(d0)
    (-10.0 V/mm by default). v is strictly decreasing between its saturation levels.

    The inverse ``gap`` covers the voltages strictly inside the saturation levels (the output
    rails, or the amplified raw-output limits if those bind first) by ``rail_margin_v``, and no
    farther than ``max_gap_m`` (default 5 d0 = 15 mm: a reading beyond that means the magnet is
    missing, and the curve is too flat there to give a useful gap). Construction tabulates the
    curve (``table_size`` nodes uniform in gap) for the initial guess and verifies the round-trip
    error of a fixed count of Newton steps on a grid of worst-case voltages (midpoints between
    nodes); the count is the smallest one reaching 1e-13 m. ``consts`` holds what the compiled
    functions (``voltage``, ``gap``, ``invert``) take.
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
    consts: HallK = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = _check_chain(self.chain, "chain")
        d0 = c.nominal_gap_m
        max_gap = MAX_GAP_FACTOR * d0 if self.max_gap_m is None else self.max_gap_m
        if (not isinstance(max_gap, (int, float)) or not math.isfinite(max_gap)
                or max_gap <= d0):
            fail("max_gap_m", self.max_gap_m, f"must be a finite number > nominal gap {d0} m")
        if (not isinstance(self.rail_margin_v, (int, float))
                or not math.isfinite(self.rail_margin_v) or not 0 <= self.rail_margin_v < 1e-2):
            fail("rail_margin_v", self.rail_margin_v, "must be a finite number in [0, 0.01) V")
        if (isinstance(self.table_size, bool) or not isinstance(self.table_size, int)
                or self.table_size < 16):
            fail("table_size", self.table_size, "must be an integer >= 16")
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)

        r2 = (c.magnet_diameter_m / 2.0) ** 2
        length = c.magnet_length_m
        raw0 = c.null_v + c.sensitivity_v_per_t * float(field_t(d0, c))
        if not 0.0 < raw0 < c.supply_v:
            fail("chain", c, f"raw Hall output at the nominal gap ({raw0:.4g} V) must "
                  f"lie inside (0, supply_v = {c.supply_v}) V")
        gain = c.amplifier_gain
        k = gain * c.sensitivity_v_per_t * 0.5 * c.magnet_remanence_t
        off = gain * (c.null_v - raw0)
        raw_lo, raw_hi = gain * (0.0 - raw0), gain * (c.supply_v - raw0)
        put("nominal_raw_v", raw0)

        def curve(d):
            return _elementwise(_unclipped_voltages, np.asarray(d, dtype=float), k, off, r2,
                                length)

        top = min(c.rail_v, raw_hi)  # upper saturation of the output
        bottom = max(-c.rail_v, raw_lo)  # lower saturation (raw output at 0 V)
        # Valid iff v_min <= v <= v_max: a sample at or beyond (saturation -+ margin) is not.
        v_max = math.nextafter(top - self.rail_margin_v, -math.inf)
        v_min = max(math.nextafter(bottom + self.rail_margin_v, math.inf),
                    float(curve(max_gap)))
        # Lower end of the gap range: where the curve crosses v_max, or (if it never saturates
        # near contact) a tiny gap. Its limit at d -> 0+ is off + k (1 - c(L)).
        d_tiny = 1e-6 * d0
        if off + k * (1.0 - float(_one_minus_cos(length, r2))) < v_max:
            v_max = float(curve(d_tiny))
        if not v_min < 0.0 < v_max:
            fail("chain", c, f"no usable output range around the nominal gap "
                  f"(v_min = {v_min:.4g} V, v_max = {v_max:.4g} V)")
        d_lo = float(_bisect(curve, np.array([v_max]), d_tiny, d0)[0])
        d_hi = float(_bisect(curve, np.array([v_min]), d0, max_gap)[0])
        put("v_max", v_max)
        put("v_min", v_min)
        put("gap_min_m", d_lo)
        put("gap_max_m", d_hi)

        d_nodes = np.linspace(d_lo, d_hi, self.table_size)
        v_nodes = curve(d_nodes)
        # increasing abscissae for the search; v decreases with d
        v_inc, d_inc = v_nodes[::-1].copy(), d_nodes[::-1].copy()
        v_inc[0], v_inc[-1] = v_min, v_max  # exact ends (rounding) so clipping stays in-table

        def consts(n):
            return HallK(d0, r2, length, k, off, k * r2, raw_lo, raw_hi, float(c.rail_v), v_min,
                         v_max, d_lo, d_hi, n, v_inc, d_inc)

        # Choose the Newton count on the worst case: voltages half-way and a quarter of the way
        # between nodes, plus the ends; reference gaps by bisection to float resolution.
        dv = np.diff(v_inc)
        v_chk = np.concatenate([v_inc[:-1] + 0.5 * dv, v_inc[:-1] + 0.25 * dv,
                                v_inc[:-1] + 0.75 * dv, [v_min, v_max]])
        d_ref = _bisect(curve, v_chk, d_lo, d_hi)
        for n in range(0, _MAX_NEWTON + 1):
            hk = consts(n)
            if np.max(np.abs(_elementwise(_gaps_n, v_chk, hk, n) - d_ref)) <= INVERSE_TOL_M:
                break
        else:
            fail("chain", c, f"the inverse did not converge to {INVERSE_TOL_M} m in "
                  f"{_MAX_NEWTON} Newton steps (increase table_size)")
        put("newton_iterations", n)
        put("consts", hk)

    @property
    def _d_nodes(self) -> np.ndarray:
        """The table's gaps (a read-only view; the compiled functions take ``consts``, whose
        arrays stay writable so that a copy of the model compiles to the same code)."""
        view = self.consts.d_nodes.view()
        view.setflags(write=False)
        return view

    # -- public --

    def voltage(self, gap_m):
        """Noise-free published voltage [V] at gap d [m] (> 0), with the raw-output clip and
        the output rails. Elementwise over arrays."""
        d = _positive_gaps(gap_m, "gap_m")
        return _elementwise(_voltages_noise_free, d, self.consts)[()]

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
        flat = np.ascontiguousarray(v).ravel()
        g = np.empty(flat.shape)
        ok = np.empty(flat.shape, dtype=np.bool_)
        invert(self.consts, flat, g, ok)
        return g.reshape(v.shape)[()], ok.reshape(v.shape)[()]


@njit(cache=True)
def _voltages_noise_free(hk, d, out):
    for n in range(d.shape[0]):
        out[n] = voltage(hk, d[n], 0.0)


def _bisect(curve, v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Gaps where the unclipped (decreasing) curve equals v, to float resolution."""
    a = np.full(v.shape, lo)
    b = np.full(v.shape, hi)
    for _ in range(200):
        m = 0.5 * (a + b)
        if np.all((m == a) | (m == b)):  # a, b adjacent floats everywhere
            break
        above = curve(m) > v  # root lies to the right of m
        a = np.where(above, m, a)
        b = np.where(above, b, m)
    return 0.5 * (a + b)


# --- the six sensors -----------------------------------------------------------------------------

class HallArray:
    """The array of Hall chains (one shared ``HallChain``), with seeded output noise.

    ``measure`` returns the published voltages: noise-free curve, plus white Gaussian noise of
    sigma = ``chain.noise_sigma_v`` (3.33 mV, docs/physics.md s. 5) when ``noise`` is on, drawn from a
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
            fail("seed", seed, "must be None or an integer >= 0")
        if not isinstance(noise, (bool, np.bool_)):
            fail("noise", noise, "must be True or False")
        if model is None:
            model = HallChainModel(chain)
        elif not isinstance(model, HallChainModel) or model.chain != chain:
            fail("model", model, "must be None or a HallChainModel of the same chain")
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

    def noise_v(self) -> np.ndarray:
        """The next noise draw [V] for the n sensors (zeros when the noise is off): one row of
        the seeded stream, the one ``measure`` adds."""
        n = len(self._sensors)
        if self._noise and self._chain.noise_sigma_v > 0.0:
            return self._rng.normal(0.0, self._chain.noise_sigma_v, n)
        return np.zeros(n)

    def noise_rows(self, rows: int) -> np.ndarray:
        """The next ``rows`` noise draws, (rows, n): the same stream as ``rows`` calls of
        ``noise_v`` (the generator fills the array row after row)."""
        n = len(self._sensors)
        if self._noise and self._chain.noise_sigma_v > 0.0:
            return self._rng.normal(0.0, self._chain.noise_sigma_v, (rows, n))
        return np.zeros((rows, n))

    @property
    def generator(self) -> np.random.Generator:
        """The seeded generator of the noise stream."""
        return self._rng

    def measure(self, gaps_m) -> np.ndarray:
        """Published voltages [V], shape (n,), for the n sensors' gaps [m], shape (n,), > 0."""
        n = len(self._sensors)
        g = _positive_gaps(gaps_m, "gaps_m")
        if g.shape != (n,):
            fail("gaps_m", gaps_m, f"must be a real array of shape ({n},)")
        out = np.empty(n)
        _voltages(self._model.consts, np.ascontiguousarray(g), self.noise_v(), out)
        return out

    def gaps(self, voltages_v) -> Tuple[np.ndarray, np.ndarray]:
        """(gaps [m], valid) from published voltages [V]; see ``HallChainModel.gap``."""
        return self._model.gap(voltages_v)


# --- geometry: pose -> gaps ------------------------------------------------------------------

@njit(cache=True)
def sensor_gaps(px, py, pz, rot, body, directions, d0, out):
    """Gap of each sensor [m] (into out) for the body at position (px, py, pz) with rotation
    ``rot`` (row major, body -> base): g = d0 - s . (p + R b - b), b the sensor magnet on the
    body at q = 0 (``body``, (n, 3)), s the unit vector magnet -> sensor (``directions``)."""
    for j in range(body.shape[0]):
        bx, by, bz = body[j, 0], body[j, 1], body[j, 2]
        ax = rot[0] * bx + rot[1] * by + rot[2] * bz
        ay = rot[3] * bx + rot[4] * by + rot[5] * bz
        az = rot[6] * bx + rot[7] * by + rot[8] * bz
        dx, dy, dz = ax + px - bx, ay + py - by, az + pz - bz
        out[j] = d0 - (directions[j, 0] * dx + directions[j, 1] * dy + directions[j, 2] * dz)


#: A gap closed to below this (only possible far beyond the operating range, in the corners of
#: the stops) reads as this gap: the output is on its rail there anyway [m].
MIN_GAP_M = 1e-4


@njit(cache=True)
def sense(px, py, pz, rot, body, directions, hk, noise, gaps, volts):
    """What the sensors publish for the body at (px, py, pz) with rotation ``rot``: the gaps
    (``sensor_gaps``, at least MIN_GAP_M; into ``gaps``) through the chain ``hk`` with the noise
    row ``noise`` [V] added (into ``volts``)."""
    sensor_gaps(px, py, pz, rot, body, directions, hk.d0, gaps)
    for j in range(gaps.shape[0]):
        gaps[j] = max(gaps[j], MIN_GAP_M)
        volts[j] = voltage(hk, gaps[j], noise[j])


def gap_map(sensors: Sequence[HallSensor]) -> np.ndarray:
    """Small-motion map M, shape (n, 6): dg [m] = M q, q = [x, y, z, roll, pitch, yaw] [m, rad].

    Row i is -[s_i^T, (p_i x s_i)^T] (docs/physics.md s. 5), from g = d0 - s . (dt + theta x p).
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
        fail("q", q, "must be a real array of shape (6,)")
    chain = _check_chain(chain)
    return chain.nominal_gap_m + gap_map(sensors) @ qa
