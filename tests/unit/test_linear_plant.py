"""The linear plant used by the plant node's ``model: linear | paper``."""

import numpy as np
import pytest

from maglev_description.matrices import distribution_matrix
from maglev_sim.linear_plant import LinearPlant


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_trim_holds_the_nominal_pose(preset):
    p = LinearPlant(preset=preset, noise=False)
    p.reset(np.zeros(6))
    for _ in range(100):
        p.step(p.trim_currents(), 1e-3)
    np.testing.assert_allclose(p.pose(), 0.0, atol=1e-15)
    assert p.trim_current_a == pytest.approx(0.765, abs=0.002)


def test_z_effort_gives_the_static_deflection_b0_over_a0():
    p = LinearPlant(noise=False, stops=False)
    p.reset(np.zeros(6))
    u = np.array([0, 0, 0.01, 0, 0, 0])
    for _ in range(2000):  # 20 s: the lightly damped mode (zeta 0.019) has decayed
        p.step(p.trim_currents() + distribution_matrix() @ u, 1e-2)
    m = p.models["z"]
    assert p.pose()[2] == pytest.approx(0.01 * m.b0 / m.a0, rel=1e-3)


def test_coils_off_the_body_falls_onto_the_stop_and_rests():
    p = LinearPlant(noise=False)
    p.reset(np.zeros(6))
    for _ in range(500):
        p.step(np.zeros(14), 1e-3)
    np.testing.assert_allclose(p.pose(), p.resting_pose(), atol=1e-12)


def test_resting_pose_reads_about_minus_8_8_v():
    p = LinearPlant(noise=False)
    assert np.all(np.abs(p.hall_voltages()[:3] + 8.8) < 0.1)


def test_linear_plant_refuses_bad_currents():
    p = LinearPlant()
    with pytest.raises(ValueError, match="currents_a"):
        p.step([np.nan] * 14, 1e-3)


def test_the_linear_plant_takes_the_disturbance_as_the_nonlinear_one_does():
    """A force along z on the hovering linear plant displaces it to F / (m a0) (the axis's
    stiffness), a torque about x to tau / (Ixx a0)."""
    from maglev_description.machine import DEFAULT
    p = LinearPlant(noise=False, stops=False)
    p.reset(np.zeros(6))
    p.set_disturbance((0.0, 0.0, -0.01), (1e-4, 0.0, 0.0))
    trim = p.trim_currents()
    for _ in range(4000):  # 40 s: the lightly damped modes have decayed
        p.step(trim, 1e-2)
    m = p.models
    assert p.pose()[2] == pytest.approx(-0.01 / DEFAULT.body.mass_kg / m["z"].a0, rel=1e-3)
    assert p.pose()[3] == pytest.approx(1e-4 / DEFAULT.body.ixx_kgm2 / m["roll"].a0, rel=1e-3)
