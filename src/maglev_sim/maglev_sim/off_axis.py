"""The force on a laterally offset magnet in a solenoid's field, in 3-D (docs/design-study.md).

``maglev_sim.magnetics`` computes the force on a magnet on the coil axis and extends it off the
axis by the near-axis expansion (force per ampere -(f'/2) r radially, docs/physics.md section
2.4). This module computes the off-axis force without that expansion, as a second, independent
method:

- ``loop_field``: the field of one circular current loop at any point, B_rho and B_z in closed
  form with the complete elliptic integrals K and E (scipy.special.ellipk / ellipe, parameter
  m = k^2);
- the winding is circular loops over its cross-section (Gauss-Legendre in radius and length,
  N turns spread uniformly), ``solenoid_field``;
- the axially magnetised cylinder is its equivalent surface current, K = Br / mu0 [A/m] around
  its side face: loops of the magnet's radius, Gauss-Legendre along its length;
- the force on each magnet loop, whose axis is parallel to the coil's but offset sideways by r,
  is the Lorentz force I dl x B integrated numerically around its circumference (trapezoidal
  rule in the angle: spectrally accurate for a periodic integrand), ``loop_loop_force``,
  ``magnet_force_per_amp``.

Conventions (as ``magnetics``): the coil axis is +z, a positive current is right-handed about
+z, the magnet is polarised along +z, ``axial_offset_m`` s is the magnet centre minus the coil
centre along the axis, ``radial_offset_m`` r >= 0 is the magnet axis's distance from the coil
axis (the offset is taken along +x). The radial force is positive outward (away from the coil
axis). SI units: m, A, T, N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np
from scipy.special import ellipe, ellipk

from maglev_description.machine import MU0, Magnet, Solenoid
from maglev_sim.magnetics import gauss_legendre


def loop_field(radius_m, rho_m, z_m) -> Tuple[np.ndarray, np.ndarray]:
    """Field [T per A] of a circular loop of radius a [m] in the plane z = 0, centred on the z
    axis, 1 A right-handed about +z, at cylindrical radius rho [m] and height z [m] (broadcast):
    returns (B_rho, B_z).

    alpha^2 = a^2 + rho^2 + z^2 - 2 a rho, beta^2 = a^2 + rho^2 + z^2 + 2 a rho,
    m = 1 - alpha^2 / beta^2, C = mu0 / pi:
    B_rho = C z / (2 alpha^2 beta rho) [(a^2 + rho^2 + z^2) E(m) - alpha^2 K(m)],
    B_z = C / (2 alpha^2 beta) [(a^2 - rho^2 - z^2) E(m) + alpha^2 K(m)].
    On the axis (rho = 0) B_rho = 0. Singular on the wire itself (alpha = 0).
    """
    a = np.asarray(radius_m, dtype=float)
    rho = np.asarray(rho_m, dtype=float)
    z = np.asarray(z_m, dtype=float)
    s2 = a * a + rho * rho + z * z
    alpha2 = s2 - 2.0 * a * rho
    beta2 = s2 + 2.0 * a * rho
    beta = np.sqrt(beta2)
    m = 1.0 - alpha2 / beta2
    K, E = ellipk(m), ellipe(m)
    c = MU0 / np.pi
    bz = c / (2.0 * alpha2 * beta) * ((a * a - rho * rho - z * z) * E + alpha2 * K)
    on_axis = rho == 0.0
    safe_rho = np.where(on_axis, 1.0, rho)
    brho = np.where(on_axis, 0.0,
                    c * z / (2.0 * alpha2 * beta * safe_rho) * (s2 * E - alpha2 * K))
    return brho, bz


def _trapezoid_half(n_phi: int) -> Tuple[np.ndarray, np.ndarray]:
    """Angles in [0, pi] and weights of the full-period trapezoidal rule with ``n_phi`` (even)
    points over [0, 2 pi), folded onto [0, pi] for an integrand even in the angle."""
    if n_phi < 4 or n_phi % 2:
        raise ValueError(f"n_phi = {n_phi!r} is invalid: an even number >= 4")
    j = np.arange(n_phi // 2 + 1)
    phi = 2.0 * np.pi * j / n_phi
    w = np.full(j.shape, 2.0 * (2.0 * np.pi / n_phi))
    w[0] = w[-1] = 2.0 * np.pi / n_phi
    return phi, w


def _force_on_loops(field, b_m, z_rel, offset_m: float, n_phi: int):
    """(F_x, F_z) [N per A of the loops] on loops of radius b whose centres sit at (offset, 0,
    z_rel[...]) relative to the source, 1 A each right-handed about +z; ``field(rho, z)`` gives
    the source's (B_rho, B_z)."""
    phi, w = _trapezoid_half(n_phi)
    cph, sph = np.cos(phi), np.sin(phi)
    px = offset_m + b_m * cph
    py = b_m * sph
    rho = np.hypot(px, py)
    # rho_hat . u_hat, u_hat = (cos phi, sin phi): the loop's own outward unit vector
    radial_dot = np.where(rho > 0.0, (offset_m * cph + b_m) / np.where(rho > 0, rho, 1.0), 1.0)
    z = np.asarray(z_rel, dtype=float)[..., None]
    brho, bz = field(rho, z)
    # I dl x B, dl = b (-sin phi, cos phi, 0) dphi: x component b B_z cos phi, z component
    # -b B_rho (rho_hat . u_hat); the y component vanishes by the mirror symmetry y -> -y
    fx = b_m * (bz * cph * w).sum(axis=-1)
    fz = -b_m * (brho * radial_dot * w).sum(axis=-1)
    return fx, fz


def loop_loop_force(source_radius_m: float, target_radius_m: float, dz_m: float,
                    offset_m: float = 0.0, n_phi: int = 128) -> Tuple[float, float]:
    """Force [N] on a target loop (radius b, centre at (offset, 0, dz)) from a source loop
    (radius a, centred at the origin), both in planes normal to z, 1 A in each, right-handed
    about +z: returns (F_x, F_z); F_x > 0 pushes the target away from the source's axis.
    Parallel currents attract: F_z < 0 for dz > 0."""
    fx, fz = _force_on_loops(lambda rho, z: loop_field(source_radius_m, rho, z),
                             target_radius_m, np.asarray(dz_m, dtype=float), float(offset_m),
                             n_phi)
    return float(fx), float(fz)


@dataclass(frozen=True)
class OffAxisQuadrature:
    """Nodes of the 3-D computation: the coil's cross-section (Gauss-Legendre, radial x axial,
    the radius and the length split into panels), the magnet's length (Gauss-Legendre) and its
    circumference (trapezoidal, even)."""

    coil_radial: int = 6
    coil_radial_panels: int = 2
    coil_axial: int = 8
    coil_axial_panels: int = 8
    magnet_axial: int = 12
    n_phi: int = 64


def solenoid_field(sol: Solenoid, rho_m, z_m, current_a: float = 1.0,
                   quad: OffAxisQuadrature = OffAxisQuadrature()):
    """Field (B_rho, B_z) [T] of the solenoid (centred at the origin, axis +z) at cylindrical
    (rho, z) [m] (broadcast), its N turns spread uniformly over the winding's cross-section."""
    rc, wr = gauss_legendre(quad.coil_radial, sol.inner_diameter_m / 2,
                            sol.outer_diameter_m / 2, quad.coil_radial_panels)
    zc, wz = gauss_legendre(quad.coil_axial, -sol.length_m / 2, sol.length_m / 2,
                            quad.coil_axial_panels)
    j = sol.turns * current_a / ((sol.outer_diameter_m - sol.inner_diameter_m) / 2
                                 * sol.length_m)  # A/m^2
    rho = np.asarray(rho_m, dtype=float)[..., None, None]
    z = np.asarray(z_m, dtype=float)[..., None, None]
    br, bz = loop_field(rc[:, None], rho, z - zc[None, :])
    wgt = j * wr[:, None] * wz[None, :]
    return (br * wgt).sum(axis=(-2, -1)), (bz * wgt).sum(axis=(-2, -1))


def magnet_force_per_amp(sol: Solenoid, mag: Magnet, axial_offset_m, radial_offset_m=0.0,
                         quad: OffAxisQuadrature = OffAxisQuadrature()
                         ) -> Tuple[np.ndarray, np.ndarray]:
    """Force per ampere [N/A] on the magnet (its surface current Br/mu0) at axial offset s [m]
    and radial offset r >= 0 [m] from the coil (module docstring), computed in 3-D: returns
    (radial, axial), radial positive outward. ``axial_offset_m`` and ``radial_offset_m``
    broadcast against each other."""
    s, r = np.broadcast_arrays(np.asarray(axial_offset_m, dtype=float),
                               np.asarray(radial_offset_m, dtype=float))
    if np.any(r < 0):
        raise ValueError("radial_offset_m must be >= 0")
    rc, wr = gauss_legendre(quad.coil_radial, sol.inner_diameter_m / 2,
                            sol.outer_diameter_m / 2, quad.coil_radial_panels)
    zc, wz = gauss_legendre(quad.coil_axial, -sol.length_m / 2, sol.length_m / 2,
                            quad.coil_axial_panels)
    zm, wm = gauss_legendre(quad.magnet_axial, -mag.length_m / 2, mag.length_m / 2)
    j = sol.turns / ((sol.outer_diameter_m - sol.inner_diameter_m) / 2 * sol.length_m)  # A/m^2
    ksurf = mag.remanence_t / MU0  # A/m
    coil_w = (j * wr[:, None] * wz[None, :])[:, :, None, None]  # (coil r, coil z, 1, 1)
    fr = np.empty(s.shape)
    fz = np.empty(s.shape)
    for idx in np.ndindex(s.shape):
        dz = s[idx] + zm[None, None, :] - zc[None, :, None]  # (1, coil z, magnet z)

        def field(rho, z, _a=rc[:, None, None, None]):
            br, bz = loop_field(_a, rho, z)
            return br * coil_w, bz * coil_w

        fx, fzz = _force_on_loops(field, mag.diameter_m / 2, dz, float(r[idx]), quad.n_phi)
        # fx, fzz: (coil r, coil z, magnet z); weight by the magnet's sheet current
        fr[idx] = ksurf * (fx.sum(axis=(0, 1)) * wm).sum()
        fz[idx] = ksurf * (fzz.sum(axis=(0, 1)) * wm).sum()
    return fr, fz


def radial_stiffness_per_amp(sol: Solenoid, mag: Magnet, axial_offset_m: float,
                             step_m: float = 1e-4,
                             quad: OffAxisQuadrature = OffAxisQuadrature()) -> float:
    """dF_r/dr at r = 0 [N/(m A)] from the 3-D computation (F_r is odd in r: F_r(h) / h with
    the cubic term removed by Richardson extrapolation from h and 2h)."""
    fr, _ = magnet_force_per_amp(sol, mag, axial_offset_m, np.array([step_m, 2 * step_m]), quad)
    k1, k2 = fr[0] / step_m, fr[1] / (2 * step_m)
    return float((4.0 * k1 - k2) / 3.0)


def axial_stiffness_per_amp(sol: Solenoid, mag: Magnet, axial_offset_m: float,
                            step_m: float = 1e-4,
                            quad: OffAxisQuadrature = OffAxisQuadrature()) -> float:
    """dF_z/ds on the axis [N/(m A)] from the 3-D computation (fourth-order central
    difference)."""
    h = step_m
    s = axial_offset_m + np.array([-2 * h, -h, h, 2 * h])
    _, fz = magnet_force_per_amp(sol, mag, s, 0.0, quad)
    return float((fz[0] - 8 * fz[1] + 8 * fz[2] - fz[3]) / (12 * h))
