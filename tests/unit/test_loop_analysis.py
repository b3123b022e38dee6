"""maglev_control.loop_analysis: margins against a closed form and against a second method
(the closed loop's eigenvalues under a gain change), the noise response against a simulated
run."""

import math

import numpy as np
import pytest

from maglev_control import loop_analysis as A
from maglev_control import lqg_design as D
from maglev_control.controller import DEFAULT_GAINS
from maglev_description.machine import AXIS_NAMES

DT = 1e-3


@pytest.fixture(scope="module")
def design():
    return D.design(D.LqgConfig(), DT)


def _integrator_loop(k):
    """P(z) = k / (z - 1), C = -1: L = k / (z - 1)."""
    plant = (np.array([[1.0]]), np.array([[1.0]]), np.array([[k]]), np.zeros((1, 1)))
    comp = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([[-1.0]]))
    return plant, comp


def test_margins_of_a_sampled_integrator_in_closed_form():
    """|L(e^jw)| = k / (2 sin(w/2)) = 1 at w_c = 2 asin(k/2), where arg L = -(pi + w_c)/2:
    PM = 90 deg - w_c/2; the phase is -180 deg at the Nyquist frequency, |L| = k/2 there:
    GM = 20 log10(2/k); no lower margin (a stable plant, no integrator in C)."""
    k = 0.3
    m = A.margins(*_integrator_loop(k), 1.0)
    wc = 2 * math.asin(k / 2)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert m.phase_deg == pytest.approx(90.0 - math.degrees(wc) / 2, abs=1e-4)
    assert m.upper_db == pytest.approx(20 * math.log10(2 / k), abs=1e-3)
    assert m.lower_db == math.inf


def _loops(design):
    for j, axis in enumerate(AXIS_NAMES):
        for which in (D.HOLD, D.MOVE, D.LOAD):
            yield f"lqg {D.FILTERS[which]} {axis}", A.lqg_loop(design, j, which)
        g = DEFAULT_GAINS[j]
        yield f"ipd {axis}", (A.plant(design.axes[j].model, DT, design.amp),
                              A.ipd_compensator(g.kp, g.ki, g.kd, g.tau, DT))


def test_gain_margins_agree_with_the_closed_loop_eigenvalues_under_a_gain_change(design):
    """The gain margins from the frequency response and the largest and smallest gain at the
    plant input that keep every closed-loop eigenvalue inside the unit circle agree."""
    for name, (p, c) in _loops(design):
        m = A.margins(p, c, DT)
        lo, hi = A.gain_interval(p, c)
        assert 20 * math.log10(hi) == pytest.approx(m.upper_db, abs=0.02), name
        if m.lower_db == math.inf:
            assert lo == 0.0, name
        else:
            assert -20 * math.log10(lo) == pytest.approx(m.lower_db, abs=0.02), name


def test_the_paper_ipd_has_the_documented_31_degrees(design):
    """docs/physics.md s. 6.4: the I-PD sampled at 1 kHz with one sample of delay keeps about
    31 deg of phase margin (x)."""
    p = A.plant(design.axes[0].model, DT, design.amp)
    g = DEFAULT_GAINS[0]
    assert A.margins(p, A.ipd_compensator(g.kp, g.ki, g.kd, g.tau, DT), DT).phase_deg \
        == pytest.approx(31.0, abs=1.0)


def test_an_unstable_loop_has_no_margins():
    p, c = _integrator_loop(3.0)  # |k| > 2: the closed-loop pole 1 - k is outside
    with pytest.raises(ValueError, match="unstable"):
        A.margins(p, c, 1.0)


def test_noise_response_is_the_variance_of_a_simulated_run(design):
    """The Lyapunov solution against 200000 samples of the linear loop (the sampled model, the
    hold filter, the feedback) driven by white measurement noise."""
    j = 2
    p, c = A.lqg_loop(design, j, D.HOLD)
    ap, bp, cp, _ = p
    ac, bc, cc, dc = c
    r = design.axes[j].r
    var, _ = A.noise_response(p, c, r)
    rng = np.random.default_rng(1)
    xp, xc = np.zeros(ap.shape[0]), np.zeros(ac.shape[0])
    q = np.empty(200000)
    for k in range(q.size):
        y = cp @ xp + rng.normal(0.0, math.sqrt(r))
        u = cc @ xc + dc @ y
        q[k] = xp[0]
        xp = ap @ xp + bp @ u
        xc = ac @ xc + bc @ y
    assert np.var(q[5000:]) == pytest.approx(var, rel=0.05)


def test_an_extra_sample_of_delay_costs_phase(design):
    """At the crossover w_c one more period of delay costs w_c dt of phase: a delay leaves
    |L| alone (z^-1 on the unit circle), so the crossover stays where it was."""
    j = 0
    axis = design.axes[j]
    c = A.lqg_compensator(axis, D.HOLD)[0]
    m1 = A.margins(A.plant(axis.model, DT, design.amp, 1), c, DT)
    m2 = A.margins(A.plant(axis.model, DT, design.amp, 2), c, DT)
    assert m2.crossover_rad_s == pytest.approx(m1.crossover_rad_s, rel=1e-9)
    assert m1.phase_deg - m2.phase_deg == pytest.approx(
        math.degrees(m1.crossover_rad_s * DT), rel=1e-6)
