"""The 3-D off-axis force (``maglev_sim.off_axis``) against independent checks: the loop field
against a numerical Biot-Savart line integral; on the axis, the coaxial model (mutual
inductance of loop pairs, ``magnetics``) and the independently computed curve of
tests/data/coaxial_force.csv; far apart, the dipole-dipole force; Newton's third law between
loops of different radii; the mirror symmetry z -> -z; near the axis, the expansion -(f'/2) r
and Earnshaw's k_r = -k_z / 2; the quadrature's convergence."""

import csv
import math
import pathlib

import numpy as np
import pytest

from maglev_description.machine import DEFAULT, MU0
from maglev_sim import magnetics, off_axis

LEV_SOL, LEV_MAG = DEFAULT.levitating_solenoid, DEFAULT.levitating_magnet
CEN_SOL, CEN_MAG = DEFAULT.centering_solenoid, DEFAULT.centering_magnet
DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "coaxial_force.csv"


def biot_savart_loop(a, point, n=20000):
    """B [T] of a loop of radius a in z = 0, 1 A right-handed about +z, at ``point``: the
    midpoint sum of mu0/(4 pi) dl x R / |R|^3 (the oracle)."""
    phi = (np.arange(n) + 0.5) * 2 * math.pi / n
    src = np.stack([a * np.cos(phi), a * np.sin(phi), np.zeros(n)], axis=1)
    dl = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1) * a * 2 * math.pi / n
    rr = np.asarray(point) - src
    return MU0 / (4 * math.pi) * (np.cross(dl, rr) / np.linalg.norm(rr, axis=1)[:, None] ** 3
                                  ).sum(axis=0)


@pytest.mark.parametrize("point", [(0.004, 0.0, 0.003), (0.012, 0.0, -0.007),
                                   (0.0099, 0.0, 0.0004), (0.0, 0.0, 0.005), (0.03, 0.0, 0.02)])
def test_loop_field_equals_numerical_biot_savart(point):
    a = 0.01
    br, bz = off_axis.loop_field(a, point[0], point[2])
    ref = biot_savart_loop(a, point)
    assert float(bz) == pytest.approx(ref[2], rel=1e-6, abs=1e-12)
    assert float(br) == pytest.approx(ref[0], rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("sol,mag,offsets", [
    (LEV_SOL, LEV_MAG, (-0.030, -0.015, -0.005, 0.010)),
    (CEN_SOL, CEN_MAG, (-0.010, 0.006, 0.010, 0.020))])
def test_on_the_axis_the_axial_force_equals_the_coaxial_model(sol, mag, offsets):
    """The Lorentz force on the surface current in the loop field (off_axis) and the derivative
    of the loop pairs' mutual inductance (magnetics): two formulas, one force; no radial force
    on the axis."""
    fr, fz = off_axis.magnet_force_per_amp(sol, mag, np.array(offsets), 0.0)
    ref = magnetics.coaxial_force_per_amp(np.array(offsets), sol, mag)
    np.testing.assert_allclose(fz, ref, rtol=1e-6)
    np.testing.assert_allclose(fr, 0.0, atol=1e-12)


def test_on_the_axis_the_axial_force_matches_the_independent_curve():
    """tests/data/coaxial_force.csv (computed outside the project, cross-checked with
    magpylib) to 0.1 %."""
    rows = list(csv.DictReader(DATA.open()))
    for kind, sol, mag in (("levitating", LEV_SOL, LEV_MAG), ("centering", CEN_SOL, CEN_MAG)):
        pick = [r for r in rows if r["coil_type"] == kind
                and abs(float(r["offset_mm"])) in (5.0, 10.0, 15.0, 20.0)]
        assert pick
        s = np.array([float(r["offset_mm"]) * 1e-3 for r in pick])
        want = np.array([float(r["force_per_amp_n_per_a"]) for r in pick])
        _, fz = off_axis.magnet_force_per_amp(sol, mag, s, 0.0)
        np.testing.assert_allclose(fz, want, rtol=1e-3, atol=2e-5)


@pytest.mark.parametrize("dz,offset", [(0.05, 0.0), (0.04, 0.03), (0.01, 0.06), (0.0, 0.05)])
def test_far_apart_two_loops_are_two_dipoles(dz, offset):
    """Small loops far apart: F = 3 mu0 m1 m2 / (4 pi R^4) [2 c z + (1 - 5 c^2) R_hat],
    c = cos of the angle of R from the axis (both moments along +z)."""
    a = b = 5e-4
    m1 = m2 = math.pi * a * a
    fx, fz = off_axis.loop_loop_force(a, b, dz, offset)
    R = math.hypot(offset, dz)
    c = dz / R
    k = 3 * MU0 * m1 * m2 / (4 * math.pi * R ** 4)
    assert fx == pytest.approx(k * (1 - 5 * c * c) * offset / R, rel=1e-3, abs=1e-3 * k)
    assert fz == pytest.approx(k * (2 * c + (1 - 5 * c * c) * c), rel=1e-3, abs=1e-3 * k)


@pytest.mark.parametrize("a,b,dz,offset", [(0.01, 0.004, 0.006, 0.003),
                                           (0.008, 0.005, -0.01, 0.002),
                                           (0.003, 0.012, 0.004, 0.005)])
def test_newtons_third_law_between_loops_of_different_radii(a, b, dz, offset):
    """The force on b from a is minus the force on a from b. Seen from b, a sits at (-r, -dz);
    turned half a turn about z that is (r, -dz) with the x force reversed: so the x forces are
    equal and the z forces opposite (each integral runs around a different circle)."""
    fx, fz = off_axis.loop_loop_force(a, b, dz, offset)
    gx, gz = off_axis.loop_loop_force(b, a, -dz, offset)
    assert gx == pytest.approx(fx, rel=1e-9, abs=1e-15)
    assert gz == pytest.approx(-fz, rel=1e-9, abs=1e-15)


def test_mirror_symmetry_and_the_sign_of_the_radial_force():
    """Mirrored through the coil's mid-plane the axial force reverses and the radial stays; at
    z0 = -15 mm a positive current pulls the magnet up and pushes it outward (x, y unstable)."""
    r = np.array([0.5e-3, 1.5e-3])
    fr1, fz1 = off_axis.magnet_force_per_amp(LEV_SOL, LEV_MAG, -0.015, r)
    fr2, fz2 = off_axis.magnet_force_per_amp(LEV_SOL, LEV_MAG, 0.015, r)
    np.testing.assert_allclose(fr2, fr1, rtol=1e-10)
    np.testing.assert_allclose(fz2, -fz1, rtol=1e-10)
    assert np.all(fr1 > 0) and np.all(fz1 > 0)


def test_near_the_axis_the_radial_force_is_the_expansion_and_earnshaw_holds():
    """F_r / r -> -f'/2 as r -> 0 (f' from the coaxial model by a central difference, not the
    plant's table), and the 3-D stiffnesses on the axis obey k_r = -k_z / 2 (div F = 0)."""
    h = 1e-5
    f = magnetics.coaxial_force_per_amp(np.array([-0.015 - h, -0.015 + h]), LEV_SOL, LEV_MAG)
    slope = (f[1] - f[0]) / (2 * h)
    k_r = off_axis.radial_stiffness_per_amp(LEV_SOL, LEV_MAG, -0.015)
    k_z = off_axis.axial_stiffness_per_amp(LEV_SOL, LEV_MAG, -0.015)
    assert k_r == pytest.approx(-slope / 2, rel=1e-5)
    assert k_z == pytest.approx(slope, rel=1e-5)
    assert k_r / k_z == pytest.approx(-0.5, abs=1e-5)
    # the centering magnet outside its coil, likewise
    k_r = off_axis.radial_stiffness_per_amp(CEN_SOL, CEN_MAG, 0.010)
    k_z = off_axis.axial_stiffness_per_amp(CEN_SOL, CEN_MAG, 0.010)
    assert k_r / k_z == pytest.approx(-0.5, abs=1e-5)


def test_the_quadrature_has_converged_within_the_figures_range():
    fine = off_axis.OffAxisQuadrature(coil_radial=10, coil_radial_panels=4, coil_axial=10,
                                      coil_axial_panels=12, magnet_axial=16, n_phi=128)
    r = np.array([1.0e-3, 2.0e-3])
    fr, fz = off_axis.magnet_force_per_amp(LEV_SOL, LEV_MAG, -0.015, r)
    gr, gz = off_axis.magnet_force_per_amp(LEV_SOL, LEV_MAG, -0.015, r, fine)
    np.testing.assert_allclose(fr, gr, rtol=5e-4)
    np.testing.assert_allclose(fz, gz, rtol=1e-6)


def test_invalid_inputs_are_refused():
    with pytest.raises(ValueError):
        off_axis.magnet_force_per_amp(LEV_SOL, LEV_MAG, -0.015, -1e-3)
    with pytest.raises(ValueError):
        off_axis.loop_loop_force(0.01, 0.01, 0.01, 0.0, n_phi=7)
