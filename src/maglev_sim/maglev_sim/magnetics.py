"""Forces between an air-core solenoid and a coaxial permanent magnet (paper section 2, 3.2).

Three models of the axial force per ampere f(s) on a magnet whose centre sits at axial offset s
from the coil centre (magnet polarised along +axis, positive current right-handed about +axis):

- ``eq4_field_t``: the on-axis field of a thick solenoid, Eq. 4 (corrected, erratum 9: the
  second term carries (l - 2z)); ``printed=True`` gives the formula as printed.
- ``layered_dipole_force_per_amp``: the paper's method (section 3.2): the magnet split into thin
  layers, each a dipole (Br/mu0) dV on the axis, F = m dBz/dz (Eq. 1-2).
- ``coaxial_force_per_amp``: the accurate model (docs/physics.md section 2): the magnet as its equivalent
  surface current K = Br/mu0 on the side face, the coil as loops over its winding cross-section,
  the loop-loop force in complete elliptic integrals; Gauss-Legendre quadrature.

``ForceTable`` tabulates f(s) once per coil type and gives f, f', f'' by a cubic spline. Near the
axis a curl- and divergence-free field gives, per ampere, the potential
Lambda(s, r) = F(s) - (r^2/4) f'(s) (F' = f), so the force per ampere is
(f - r^2 f''/4) along the axis and -(f'/2) r radially (Eq. 3; Earnshaw: K_r = -K_a/2), and by
reciprocity the back-EMF per unit velocity is the same vector (Eq. 13, A13-A19).
"""

from __future__ import annotations

import functools

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import ellipe, ellipk

from maglev_description.machine import DEFAULT, MU0, Coil, Machine, Magnet, Solenoid
from maglev_description.linear_model import ActuatorConstants


# --- Eq. 4: on-axis field of a thick solenoid ------------------------------------------------

def _eq4_term(u, D, d):
    return u * np.log((D + np.sqrt(D * D + u * u)) / (d + np.sqrt(d * d + u * u)))


def _eq4_term_du(u, D, d):
    sD, sd = np.sqrt(D * D + u * u), np.sqrt(d * d + u * u)
    return np.log((D + sD) / (d + sd)) + u * (u / (sD * (D + sD)) - u / (sd * (d + sd)))


def eq4_field_t(z_m, sol: Solenoid, current_a: float = 1.0, printed: bool = False):
    """On-axis field B_z [T] at axial position z [m] from the coil centre, Eq. 4.

    k = mu0 N i / (2 l (D - d)), u+- = l +- 2z; B = k [T(u+) + T(u-)], T(u) = u ln((D + sqrt(D^2
    + u^2)) / (d + sqrt(d^2 + u^2))). ``printed=True`` uses (l + 2z) as the factor of the second
    logarithm, as the paper prints it (erratum 9), which is 60 % low at z0.
    """
    z = np.asarray(z_m, dtype=float)
    D, d, l = sol.outer_diameter_m, sol.inner_diameter_m, sol.length_m
    k = MU0 * sol.turns * current_a / (2.0 * l * (D - d))
    up, um = l + 2.0 * z, l - 2.0 * z
    if printed:
        second = up * np.log((D + np.sqrt(D * D + um * um)) / (d + np.sqrt(d * d + um * um)))
    else:
        second = _eq4_term(um, D, d)
    return k * (_eq4_term(up, D, d) + second)


def eq4_field_gradient_t_per_m(z_m, sol: Solenoid, current_a: float = 1.0):
    """dB_z/dz [T/m] of the corrected Eq. 4 (analytic)."""
    z = np.asarray(z_m, dtype=float)
    D, d, l = sol.outer_diameter_m, sol.inner_diameter_m, sol.length_m
    k = MU0 * sol.turns * current_a / (2.0 * l * (D - d))
    return k * (2.0 * _eq4_term_du(l + 2.0 * z, D, d) - 2.0 * _eq4_term_du(l - 2.0 * z, D, d))


def biot_savart_axial_field_t(z_m, sol: Solenoid, current_a: float = 1.0,
                              n_radial: int = 200, n_axial: int = 400):
    """Reference on-axis field [T]: a midpoint sum of circular loops over the winding."""
    z = np.atleast_1d(np.asarray(z_m, dtype=float))
    r1, r2, l = sol.inner_diameter_m / 2, sol.outer_diameter_m / 2, sol.length_m
    r = r1 + (np.arange(n_radial) + 0.5) * (r2 - r1) / n_radial
    zc = -l / 2 + (np.arange(n_axial) + 0.5) * l / n_axial
    di = sol.turns * current_a / (n_radial * n_axial)
    rr, zz = np.meshgrid(r, zc, indexing="ij")
    dz = z[:, None, None] - zz[None]
    return (MU0 * di * rr ** 2 / (2.0 * (rr ** 2 + dz ** 2) ** 1.5)).sum(axis=(1, 2))


# --- Layered dipole (paper section 3.2) ------------------------------------------------------

def layered_dipole_force_per_amp(offset_m, sol: Solenoid, mag: Magnet, layers: int = 50):
    """Axial force per ampere [N/A] by the paper's layered dipole: sum of (Br/mu0) dV dBz/dz."""
    s = np.atleast_1d(np.asarray(offset_m, dtype=float))
    zl = -mag.length_m / 2 + (np.arange(layers) + 0.5) * mag.length_m / layers
    dm = mag.moment_am2 / layers
    return dm * eq4_field_gradient_t_per_m(s[:, None] + zl[None, :], sol).sum(axis=1)


# --- Coaxial loops (accurate model) ----------------------------------------------------------

def loop_loop_axial_force(a_m, b_m, dz_m):
    """Axial force [N] on loop b (radius b) at axial distance dz from loop a, 1 A in each, both
    right-handed about +axis. Parallel currents attract: the force is < 0 for dz > 0.

    F = dM/dz = -mu0 dz k / (4 sqrt(ab)) [(2 - k^2) E / (1 - k^2) - 2 K],
    k^2 = 4ab / ((a + b)^2 + dz^2), K, E complete elliptic integrals of parameter k^2.
    """
    a, b, dz = np.asarray(a_m), np.asarray(b_m), np.asarray(dz_m)
    m = 4.0 * a * b / ((a + b) ** 2 + dz ** 2)
    k = np.sqrt(m)
    return -MU0 * dz * k / (4.0 * np.sqrt(a * b)) * (
        (2.0 - m) * ellipe(m) / (1.0 - m) - 2.0 * ellipk(m))


@functools.lru_cache(maxsize=None)
def _leggauss(n: int) -> Tuple[np.ndarray, np.ndarray]:
    """numpy's n-point Gauss-Legendre rule on [-1, 1], computed once per n (its eigenvalue
    solve is most of a force evaluation's cost)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


def gauss_legendre(n: int, lo: float, hi: float, panels: int = 1
                   ) -> Tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of ``n``-point Gauss-Legendre on each of ``panels`` equal parts of
    [lo, hi]."""
    x, w = _leggauss(n)
    edges = np.linspace(lo, hi, panels + 1)
    half = np.diff(edges) / 2
    mid = (edges[:-1] + edges[1:]) / 2
    return ((mid[:, None] + half[:, None] * x[None]).ravel(),
            (half[:, None] * w[None]).ravel())


@dataclass(frozen=True)
class Quadrature:
    """Gauss-Legendre nodes of the coaxial model: coil radial x axial, magnet axial; panels split
    the coil length so that no node spacing is coarse next to the magnet."""

    coil_radial: int = 8
    coil_axial: int = 8
    coil_axial_panels: int = 8
    magnet_axial: int = 12


def coaxial_force_per_amp(offset_m, sol: Solenoid, mag: Magnet,
                          quad: Quadrature = Quadrature()):
    """Axial force per ampere [N/A] on a coaxial magnet at offset s [m] (magnet centre minus coil
    centre along the axis), magnet = surface current Br/mu0 on its side, coil = N turns spread
    uniformly over its winding cross-section."""
    s = np.atleast_1d(np.asarray(offset_m, dtype=float))
    rc, wr = gauss_legendre(quad.coil_radial, sol.inner_diameter_m / 2,
                            sol.outer_diameter_m / 2)
    zc, wz = gauss_legendre(quad.coil_axial, -sol.length_m / 2, sol.length_m / 2,
                            quad.coil_axial_panels)
    zm, wm = gauss_legendre(quad.magnet_axial, -mag.length_m / 2, mag.length_m / 2)
    j = sol.turns / ((sol.outer_diameter_m - sol.inner_diameter_m) / 2 * sol.length_m)  # A/m^2
    ksurf = mag.remanence_t / MU0  # A/m
    weight = (j * wr[:, None, None] * wz[None, :, None]) * (ksurf * wm[None, None, :])
    out = np.empty(s.shape)
    for n, sn in enumerate(s):
        dz = sn + zm[None, None, :] - zc[None, :, None]
        out[n] = (weight * loop_loop_axial_force(rc[:, None, None], mag.diameter_m / 2, dz)).sum()
    return out


# --- Tables ----------------------------------------------------------------------------------

MODELS = ("coaxial", "layered")


@dataclass(frozen=True)
class ForceTable:
    """f(s) [N/A] of one coil type on a uniform offset grid, with a cubic spline for f, f', f''."""

    offsets_m: np.ndarray
    force_per_amp: np.ndarray

    def __post_init__(self) -> None:
        s = np.asarray(self.offsets_m, dtype=float)
        if s.ndim != 1 or s.size < 8 or not np.all(np.diff(s) > 0):
            raise ValueError("offsets_m must be an increasing 1-D grid of >= 8 points")
        if not np.allclose(np.diff(s), s[1] - s[0], rtol=1e-9, atol=0):
            raise ValueError("offsets_m must be uniformly spaced")
        object.__setattr__(self, "_spline", CubicSpline(s, self.force_per_amp))

    @classmethod
    def build(cls, sol: Solenoid, mag: Magnet, model: str = "coaxial",
              span_m: float = 0.045, step_m: float = 2.5e-4) -> "ForceTable":
        if model not in MODELS:
            raise ValueError(f"model = {model!r} is invalid: allowed {MODELS}")
        s = np.linspace(-span_m, span_m, int(round(2 * span_m / step_m)) + 1)
        f = (coaxial_force_per_amp(s, sol, mag) if model == "coaxial"
             else layered_dipole_force_per_amp(s, sol, mag))
        return cls(s, f)

    def __call__(self, s_m, nu: int = 0):
        """f^(nu)(s): force per ampere [N/A] (nu = 0), its first or second derivative."""
        return self._spline(s_m, nu)

    @property
    def spline(self) -> CubicSpline:
        return self._spline


_TABLE_CACHE: Dict[tuple, ForceTable] = {}


def force_table(sol: Solenoid, mag: Magnet, model: str = "coaxial") -> ForceTable:
    """ForceTable for a solenoid/magnet pair, built once per process and parameter set."""
    key = (sol, mag, model)
    if key not in _TABLE_CACHE:
        _TABLE_CACHE[key] = ForceTable.build(sol, mag, model)
    return _TABLE_CACHE[key]


# --- Actuator constants at the nominal point (Eq. 7-12, Table 3) -----------------------------

@dataclass(frozen=True)
class Actuator:
    """Actuator constants of the field model at the hover trim, plus the trim current [A]."""

    constants: ActuatorConstants
    trim_current_a: float
    axial_stiffness_per_amp: float  # -df/ds of the levitating pair [N/(m A)]


def coil_force_per_amp(coil: Coil, table: ForceTable) -> float:
    """Force per ampere along n at q = 0 [N/A] (polarity x f(z0)); > 0 by construction."""
    return float(coil.polarity * table(coil.offset_m))


def hover_trim_current_a(machine: Machine = DEFAULT, model: str = "coaxial") -> float:
    """Current in each levitating coil that carries the weight at q = 0 [A]."""
    lev = [c for c in machine.coils if c.group == "levitating"]
    tab = force_table(machine.levitating_solenoid, machine.levitating_magnet, model)
    return machine.weight_n / sum(coil_force_per_amp(c, tab) for c in lev)


def actuator(machine: Machine = DEFAULT, model: str = "coaxial") -> Actuator:
    """K_iat, K_at, K_rl, K_iac, K_ias and back-EMF constants (K_b = K_i / R, reciprocity)."""
    by = {c.group: c for c in machine.coils}
    lev, cen, sta = by["levitating"], by["centering"], by["stabilizing"]
    tl = force_table(machine.levitating_solenoid, machine.levitating_magnet, model)
    tc = force_table(machine.centering_solenoid, machine.centering_magnet, model)
    i0 = hover_trim_current_a(machine, model)
    k_iat = coil_force_per_amp(lev, tl)
    slope = -lev.polarity * float(tl(lev.offset_m, 1))
    k_at = i0 * slope
    k_iac, k_ias = coil_force_per_amp(cen, tc), coil_force_per_amp(sta, tc)
    rl, rc = machine.levitating_solenoid.resistance_ohm, machine.centering_solenoid.resistance_ohm
    consts = ActuatorConstants(K_iat=k_iat, K_at=k_at, K_rl=k_at / 2.0, K_iac=k_iac,
                               K_ias=k_ias, K_bc=k_iac / rc, K_bs=k_ias / rc, K_bl=k_iat / rl)
    return Actuator(consts, i0, slope)

