"""maglev_control.lqg_design: the model-based law's filters and feedback, each checked by a
second, independent computation (a simulated run, a closed form, the physics), never by the
design's own formula."""

import dataclasses
import math

import numpy as np
import pytest

from maglev_control import lqg_design as D
from maglev_description.machine import AXIS_NAMES, DEFAULT

DT = 1e-3


@pytest.fixture(scope="module")
def design():
    return D.design(D.LqgConfig(), DT)


def test_default_model_is_the_coaxial_field_model_at_the_hover_trim():
    """The controller's default actuator constants are the plant's linearisation (the field
    model computed by maglev_sim, which the controller does not import)."""
    from maglev_sim import magnetics
    c = magnetics.actuator(DEFAULT, "coaxial").constants
    m = D.ModelConfig()
    assert m.K_iat == pytest.approx(c.K_iat, rel=1e-3)
    assert m.K_at == pytest.approx(c.K_at, rel=1e-3)
    assert m.K_iac == pytest.approx(c.K_iac, rel=1e-3)
    assert m.K_bl == pytest.approx(c.K_bl, rel=1e-3)
    assert m.K_bc == pytest.approx(c.K_bc, rel=1e-3)


def test_measurement_noise_of_x_is_one_sensor_through_the_chain_slope():
    """x is seen by x1 alone: its noise is the chain's 3.33 mV over the 10 V/mm slope at the
    nominal gap (docs/physics.md s. 5: +-10 mV at 3 sigma is +-1 um); y averages y1 and y2."""
    r = D.measurement_variance(DEFAULT)
    assert 3 * math.sqrt(r[0]) == pytest.approx(1.0e-6, rel=0.01)
    assert r[1] == pytest.approx(r[0] / 2, rel=1e-9)


def _simulate_filter(f, bd, r, noise, drift, gain, n, seed):
    """A long run of the steady-state filter's prior error under the process and measurement
    noise the filter assumes (the error does not depend on the state, so an unstable axis
    simulates as well): e <- F (e + L (n - e_q)) - w."""
    rng = np.random.default_rng(seed)
    b = np.array([bd[0], bd[1], 0.0, 0.0])
    e = np.zeros(4)
    errs = np.empty((n, 4))
    for k in range(n):
        errs[k] = e
        e = e + gain * (rng.normal(0.0, math.sqrt(r)) - e[0])
        w = b * rng.normal(0.0, noise / math.sqrt(DT))  # the period's mean of white noise
        w[3] += rng.normal(0.0, drift * math.sqrt(DT))
        e = f @ e - w
    return errs


@pytest.mark.parametrize("axis,which", [("x", D.MOVE), ("z", D.LOAD), ("yaw", D.MOVE)])
def test_filter_covariance_is_that_of_a_long_simulated_run(design, axis, which):
    """The Riccati solution against the empirical covariance of the prior error of the
    steady-state filter over 60000 simulated samples (within the estimate's spread)."""
    ax = design.axis(axis)
    j = AXIS_NAMES.index(axis)
    noise, drift = design.config.noise[j].filter(which)
    flt = ax.filters[which]
    errs = _simulate_filter(ax.f, ax.f[:, 2], ax.r, noise, drift, flt.gain, 60000, seed=3)
    emp = np.cov(errs[2000:].T)
    assert emp[0, 0] == pytest.approx(flt.prior[0, 0], rel=0.06)
    assert emp[1, 1] == pytest.approx(flt.prior[1, 1], rel=0.06)
    assert emp[3, 3] == pytest.approx(flt.prior[3, 3], rel=0.10)


def test_floor_is_the_unstable_modes_information_loss_in_closed_form(design):
    """With no process noise the unstable mode of an axis keeps a prior variance
    (a^2 - 1) R / h^2 in its modal coordinate (a = exp(lambda dt), h its weight in the
    position), the stable mode none: the filtered position variance follows. Compared with
    the design's Riccati floor; the issue's figures (x 0.21 um, y 0.15 um, yaw 4.0 urad) too."""
    for axis, want in (("x", 0.21e-6), ("y", 0.15e-6), ("yaw", 4.0e-6)):
        ax = design.axis(axis)
        ad, _ = ax.model.discretize(DT)
        lam, vec = np.linalg.eig(ad)
        u = int(np.argmax(np.abs(lam)))
        a = abs(lam[u])
        h = vec[0, u].real  # position = sum h_i z_i
        p_modal = (a * a - 1.0) * ax.r / h ** 2
        prior_q = h * h * p_modal
        post = prior_q * ax.r / (prior_q + ax.r)
        assert ax.floor_variance == pytest.approx(post, rel=1e-6)
        assert 3 * math.sqrt(post) == pytest.approx(want, rel=0.05)
    assert design.axis("z").floor_variance == 0.0


def test_feedback_is_optimal_for_its_cost(design):
    """The LQR gain minimises the quadratic cost sum(q^2 + rho u^2) of the closed loop from a
    start (summed here by simulating it): a perturbed gain costs more."""
    ax = design.axis("x")
    f, g = ax.f[:3, :3], ax.g[:3]
    rho = (ax.model.b0 / design.config.feedback_rad_s ** 2) ** 2
    k = ax.k[:3]
    start = np.array([1e-6, 1e-4, 0.0])

    def cost(kk):
        x, total = start.copy(), 0.0
        for _ in range(3000):
            u = -kk @ x
            total += x[0] ** 2 + rho * u * u
            x = f @ x + g * u
            if not np.all(np.isfinite(x)) or abs(x[0]) > 1.0:
                return math.inf
        return total

    base = cost(k)
    rng = np.random.default_rng(0)
    for _ in range(20):
        assert cost(k * (1 + 0.05 * rng.standard_normal(3))) >= base * (1 - 1e-9)


def test_a_constant_load_leaves_no_steady_error(design):
    """Integral action: the linear model of each axis with a constant disturbance effort in
    closed loop with its filter and feedback (simulated here, step by step) comes back to
    the set-point: the disturbance estimate cancels the load."""
    for j, axis in enumerate(AXIS_NAMES):
        ax = design.axes[j]
        f, g, k, lg = ax.f, ax.g, ax.k, ax.filters[D.HOLD].gain
        x = np.zeros(4)
        x[3] = 0.05  # the load [A of effort]
        xh = np.zeros(4)
        for _ in range(20000):
            xh = xh + lg * (x[0] - xh[0])
            c = -k @ xh
            x = f @ x + g * c
            xh = f @ xh + g * c
        assert abs(x[0]) < 1e-9 * (1 if j < 3 else 10), axis
        assert xh[3] == pytest.approx(0.05, rel=1e-3), axis


def test_parameters_round_trip_and_refusals_name_the_parameter():
    c = D.LqgConfig()
    flat = D.flat(c)
    assert D.with_parameters(c, flat) == c
    changed = D.with_parameters(c, {"lqg.z.hold_noise": 1e-6, "lqg.min_move_s": 0.03})
    assert changed.noise[2].hold_noise == 1e-6 and changed.min_move_s == 0.03
    assert changed.noise[0] == c.noise[0]
    for bad, says in (({"lqg.z.hold_drift": 0.0}, "lqg.z.hold_drift = 0.0"),
                      ({"lqg.current_fraction": 2.0}, "lqg.current_fraction = 2.0"),
                      ({"model.K_iat": -1.0}, "model.K_iat = -1.0"),
                      ({"lqg.q.x": 1.0}, "lqg.q.x is not")):
        with pytest.raises(ValueError, match=says.replace(".", r"\.")):
            D.with_parameters(c, bad)


def test_a_retune_of_one_axis_recomputes_only_that_axis(design):
    n = list(design.config.noise)
    n[2] = dataclasses.replace(n[2], hold_noise=2 * n[2].hold_noise)
    d2 = D.design(dataclasses.replace(design.config, noise=tuple(n)), DT)
    assert all(d2.axes[j] is design.axes[j] for j in (0, 1, 3, 4, 5))
    assert d2.axes[2] is not design.axes[2]


def test_design_arrays_are_read_only(design):
    with pytest.raises(ValueError):
        design.axes[0].k[0] = 1.0
