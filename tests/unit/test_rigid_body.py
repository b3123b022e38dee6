"""The integrator of maglev_sim.rigid_body: the drift and kick that plant.step composes into a
drift-kick-drift step conserve a torque-free body's energy and angular momentum and are second
order on a harmonic oscillator."""

import math

import numpy as np
import pytest

from maglev_description import kinematics
from maglev_sim import rigid_body as rb


def _dkd(x, h, mass, inertia, force):
    """One drift-kick-drift step with the wrench ``force(x)`` at the mid-step state, as
    maglev_sim.plant.step composes it."""
    rb.drift(x, 0.5 * h)
    rb.kick(x, h, mass, inertia, force(x))
    rb.drift(x, 0.5 * h)


def test_the_state_layout_holds_pose_and_velocities():
    x = rb.state([1e-4, -2e-4, 3e-4, 0.01, -0.02, 0.03], [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(x[rb.POSITION], [1e-4, -2e-4, 3e-4])
    np.testing.assert_allclose(x[rb.QUATERNION], kinematics.quaternion_from_rpy(0.01, -0.02,
                                                                                0.03))
    np.testing.assert_array_equal(x[rb.VELOCITY], [1, 2, 3])
    np.testing.assert_array_equal(x[rb.OMEGA], [4, 5, 6])
    out = np.empty(6)
    rb.pose(x, np.empty(9), out)
    np.testing.assert_allclose(out, [1e-4, -2e-4, 3e-4, 0.01, -0.02, 0.03], atol=1e-15)


def test_torque_free_body_conserves_energy_and_angular_momentum():
    inertia = np.array([4.58e-4, 4.70e-4, 4.61e-4])
    x = rb.state(velocity=[0, 0, 0, 0.3, -0.2, 0.5])

    def momentum(x):
        return kinematics.rotation_matrix_from_quaternion(x[3:7]) @ (inertia * x[10:13])

    e0, l0 = rb.kinetic_energy(x, 0.22, inertia), momentum(x)
    for _ in range(2000):
        _dkd(x, 1e-3, 0.22, inertia, lambda x: np.zeros(6))
    assert rb.kinetic_energy(x, 0.22, inertia) == pytest.approx(e0, rel=1e-5)
    np.testing.assert_allclose(momentum(x), l0, rtol=1e-4, atol=1e-12)
    assert np.linalg.norm(x[3:7]) == pytest.approx(1.0, abs=1e-14)


def test_integrator_is_second_order_on_a_harmonic_oscillator():
    k, m = 1000.0, 0.22
    errors = []
    for h in (2e-3, 1e-3):
        x = rb.state([1e-5, 0, 0, 0, 0, 0])
        for _ in range(int(round(0.2 / h))):
            _dkd(x, h, m, np.ones(3), lambda x: np.array([-k * x[0], 0, 0, 0, 0, 0]))
        exact = 1e-5 * math.cos(math.sqrt(k / m) * 0.2)
        errors.append(abs(x[0] - exact))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)
