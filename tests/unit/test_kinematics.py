"""maglev_description.kinematics, the project's one set of attitude kinematics (Z-Y-X Euler
angles, quaternions (w, x, y, z)), against scipy.spatial.transform.Rotation, an independent
implementation."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from maglev_description import kinematics as kin

ANGLES = [(0.01, -0.02, 0.03), (0.3, 0.2, -1.0), (-1.2, 0.7, 2.5), (0.0, 0.0, 0.0),
          (1e-9, -3e-9, 2e-9)]


def _scipy(roll, pitch, yaw):
    return Rotation.from_euler("ZYX", [yaw, pitch, roll])  # intrinsic z, then y', then x''


@pytest.mark.parametrize("rpy", ANGLES)
def test_rotation_from_rpy_is_scipys_intrinsic_zyx(rpy):
    np.testing.assert_allclose(kin.rotation_matrix_from_rpy(*rpy), _scipy(*rpy).as_matrix(),
                               atol=1e-15)


@pytest.mark.parametrize("rpy", ANGLES)
def test_quaternion_from_rpy_is_scipys_in_w_x_y_z_order(rpy):
    x, y, z, w = _scipy(*rpy).as_quat()  # scipy: scalar last
    q = kin.quaternion_from_rpy(*rpy)
    sign = 1.0 if q[0] * w >= 0 else -1.0  # q and -q are the same rotation
    np.testing.assert_allclose(q, sign * np.array([w, x, y, z]), atol=1e-15)


@pytest.mark.parametrize("rpy", ANGLES)
def test_euler_angles_round_trip_through_matrix_and_quaternion(rpy):
    q = kin.quaternion_from_rpy(*rpy)
    assert kin.rpy_from_quaternion(*q) == pytest.approx(rpy, abs=1e-14)
    assert kin.rpy_from_matrix(kin.rotation_matrix_from_quaternion(q)) == pytest.approx(
        rpy, abs=1e-14)
    np.testing.assert_allclose(kin.rotation_matrix_from_quaternion(q),
                               _scipy(*rpy).as_matrix(), atol=1e-15)


def test_rotvec_and_product_are_scipys():
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, rv = rng.normal(size=3), rng.normal(size=3) * 0.3
        qa = kin.quaternion_from_rpy(*a)
        qb = kin.quaternion_from_rotvec(*rv)
        x, y, z, w = Rotation.from_rotvec(rv).as_quat()
        np.testing.assert_allclose(qb, [w, x, y, z], atol=1e-15)
        prod = kin.quaternion_multiply(*qa, *qb)
        expect = (_scipy(*a) * Rotation.from_rotvec(rv)).as_matrix()
        np.testing.assert_allclose(kin.rotation_matrix_from_quaternion(prod), expect, atol=1e-14)
    # the series branch of a tiny rotation
    x, y, z, w = Rotation.from_rotvec([1e-10, -2e-10, 3e-10]).as_quat()
    np.testing.assert_allclose(kin.quaternion_from_rotvec(1e-10, -2e-10, 3e-10), [w, x, y, z],
                               atol=1e-20)


def test_derivatives_of_the_rotation_match_central_differences():
    rpy = (0.2, -0.3, 0.4)
    r = np.empty(9)
    trig = kin.rotation_from_rpy(*rpy, r)
    d = [np.empty(9) for _ in range(3)]
    kin.rotation_derivatives(r, *trig, *d)
    h = 1e-6
    for k in range(3):
        up, dn = list(rpy), list(rpy)
        up[k] += h
        dn[k] -= h
        num = (kin.rotation_matrix_from_rpy(*up) - kin.rotation_matrix_from_rpy(*dn)) / (2 * h)
        np.testing.assert_allclose(d[k].reshape(3, 3), num, atol=1e-9)


def test_small_angle_rotation_is_eq15():
    psi, phi, theta = 1e-4, -2e-4, 3e-4  # roll, pitch, yaw
    eq15 = np.array([[1, -theta, phi], [theta, 1, -psi], [-phi, psi, 1]])
    np.testing.assert_allclose(kin.rotation_matrix_from_rpy(psi, phi, theta), eq15, atol=1e-7)


def test_eq14_as_printed_is_not_a_rotation_matrix_craigs_is():
    """Erratum 10: row 1 of the printed Eq. 14 reads (c0 cp, c0 sp spsi, -s0 cp)."""
    psi, phi, th = 0.2, 0.3, 0.4
    c, s = math.cos, math.sin
    printed = np.array([
        [c(th) * c(phi), c(th) * s(phi) * s(psi), -s(th) * c(phi)],
        [s(th) * c(phi), s(th) * s(phi) * s(psi) + c(th) * c(psi),
         s(th) * s(phi) * c(psi) - c(th) * s(psi)],
        [-s(phi), c(phi) * s(psi), c(phi) * c(psi)]])
    assert not np.allclose(printed @ printed.T, np.eye(3), atol=1e-3)
    craig = kin.rotation_matrix_from_rpy(psi, phi, th)
    np.testing.assert_allclose(craig @ craig.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(craig[1:], printed[1:], atol=1e-14)  # rows 2, 3 agree
