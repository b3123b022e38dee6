"""Attitude kinematics and the integrator of maglev_sim.rigid_body."""

import math

import numpy as np
import pytest

from maglev_sim import rigid_body as rb


def test_quaternion_and_zyx_euler_round_trip():
    for rpy in [(0.01, -0.02, 0.03), (0.3, 0.2, -1.0), (-1.2, 0.7, 2.5)]:
        q = rb.quaternion_from_rpy(*rpy)
        assert rb.rpy_from_rotation(rb.rotation_from_quaternion(q)) == pytest.approx(rpy)
        np.testing.assert_allclose(rb.rotation_from_quaternion(q), rb.rotation_from_rpy(*rpy),
                                   atol=1e-15)


def test_rotation_is_rz_ry_rx_craig():
    r, p, y = 0.1, -0.2, 0.3
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rb.rotation_from_rpy(r, p, y), rz @ ry @ rx, atol=1e-15)


def test_small_angle_rotation_is_eq15():
    psi, phi, theta = 1e-4, -2e-4, 3e-4  # roll, pitch, yaw
    eq15 = np.array([[1, -theta, phi], [theta, 1, -psi], [-phi, psi, 1]])
    np.testing.assert_allclose(rb.rotation_from_rpy(psi, phi, theta), eq15, atol=1e-7)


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
    craig = rb.rotation_from_rpy(psi, phi, th)
    np.testing.assert_allclose(craig @ craig.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(craig[1:], printed[1:], atol=1e-14)  # rows 2, 3 agree


def test_torque_free_body_conserves_energy_and_angular_momentum():
    inertia = (4.58e-4, 4.70e-4, 4.61e-4)
    st = rb.RigidBodyState(omega_body_rad_s=[0.3, -0.2, 0.5])

    def momentum(s):
        l_body = np.multiply(inertia, s.omega_body_rad_s)
        return rb.rotation_from_quaternion(s.quaternion) @ l_body

    e0, l0 = st.kinetic_energy_j(0.22, inertia), momentum(st)
    for _ in range(2000):
        rb.step_dkd(st, 1e-3, 0.22, inertia, lambda s: ((0, 0, 0), (0, 0, 0)), lambda s: None)
    assert st.kinetic_energy_j(0.22, inertia) == pytest.approx(e0, rel=1e-5)
    np.testing.assert_allclose(momentum(st), l0, rtol=1e-4, atol=1e-12)
    assert math.sqrt(sum(c * c for c in st.quaternion)) == pytest.approx(1.0, abs=1e-14)


def test_integrator_is_second_order_on_a_harmonic_oscillator():
    k, m = 1000.0, 0.22
    errors = []
    for h in (2e-3, 1e-3):
        st = rb.RigidBodyState(position_m=[1e-5, 0.0, 0.0])
        n = int(round(0.2 / h))
        for _ in range(n):
            rb.step_dkd(st, h, m, (1, 1, 1), lambda s: ((-k * s.position_m[0], 0, 0), (0, 0, 0)),
                        lambda s: None)
        exact = 1e-5 * math.cos(math.sqrt(k / m) * 0.2)
        errors.append(abs(st.position_m[0] - exact))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)
