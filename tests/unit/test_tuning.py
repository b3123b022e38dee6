"""Pole placement of the I-PD gains (maglev_control.tuning, docs/physics.md section 6), checked by an
independent method: the eigenvalues of the closed-loop state matrix built here from the block
diagram, not the characteristic polynomial that tuning.py solved to make the gains.

Loop, per axis: plant q'' + a1 q' + a0 q = b0 u; controller in the feedback path
C(s) = kp + ki/s + kd s/(tau s + 1) (the I-PD's set-point weights do not move the poles), r = 0.
States x = [q, q', xi, w]: xi the integral of the error e = r - q = -q, w the derivative filter's
state, tau w' = q - w (w = q/(tau s + 1)), so kd s/(tau s + 1) q = (kd/tau)(q - w) and
u = -kp q + ki xi - (kd/tau)(q - w).
"""

import itertools
import math

import numpy as np
import pytest

from maglev_control.controller import DEFAULT_GAINS, AxisGains
from maglev_control.tuning import pole_placement_gains
from maglev_description.machine import AXIS_NAMES
from maglev_description import linear_model

MODELS = linear_model.preset("default")
REFERENCE_POLES = (80.0, 80.0, 80.0, 400.0)  # docs/physics.md section 6: at -80 (x3), -400 rad/s
#: Coefficient error allowed for unrounded gains: float64 gets them to ~1e-15, eigvals adds its
#: backward error on a matrix with entries up to ~1e4; 1e-10 leaves room for any LAPACK. A
#: triple pole at -80 may then sit 0.09 rad/s off (cube-root sensitivity), the distinct ones
#: ~1e-7 rad/s: a 1 % misplaced pole (0.8 rad/s) is still far outside.
EXACT_REL = 1e-10


def closed_loop_matrix(model, gains):
    """The 4 x 4 state matrix of the loop in the module docstring."""
    a1, a0, b0 = model.a1, model.a0, model.b0
    kp, ki, kd, tau = gains.kp, gains.ki, gains.kd, gains.tau
    u = np.array([-kp - kd / tau, 0.0, ki, kd / tau])  # u = u . x
    return np.array([
        [0.0, 1.0, 0.0, 0.0],                          # q'  = q'
        [-a0, -a1, 0.0, 0.0],                          # q'' = -a0 q - a1 q' + b0 u
        [-1.0, 0.0, 0.0, 0.0],                         # xi' = e = -q
        [1.0 / tau, 0.0, 0.0, -1.0 / tau],             # w'  = (q - w) / tau
    ]) + np.outer([0.0, b0, 0.0, 0.0], u)


def eigenvalues(model, gains):
    return np.linalg.eigvals(closed_loop_matrix(model, gains))


def monic(roots):
    """Coefficients s^3 .. s^0 of prod (s - root), the leading 1 dropped."""
    return np.poly(roots).real[1:]


def root_radius(poles, rel):
    """Bound on how far the roots of P(s) = prod (s + p) move when every coefficient c_k of P
    changes by at most rel |c_k|: a root p of multiplicity m moves by r with
    |P^(m)(-p)| / m! r^m <= rel sum |c_k| p^k (first order in the perturbation)."""
    poles = np.asarray(poles, dtype=float)
    out = []
    for p in poles:
        m = int(np.sum(np.isclose(poles, p)))
        rest = np.prod([q - p for q in poles if not np.isclose(q, p)])
        bound = rel * np.polyval(np.abs(np.poly(-poles)), p)
        out.append((bound / abs(rest)) ** (1.0 / m))
    return np.array(out)


def assert_eigenvalues_at(eig, poles, radius):
    """Each requested pole -p has its own eigenvalue within radius (matched one to one)."""
    targets = -np.asarray(poles, dtype=float)
    best = min(itertools.permutations(range(4)),
               key=lambda perm: max(abs(eig[j] - targets[k]) / radius[k]
                                    for k, j in enumerate(perm)))
    for k, j in enumerate(best):
        assert abs(eig[j] - targets[k]) <= radius[k], (eig, poles, radius)


def test_the_state_matrix_is_the_loop_of_the_docstring():
    """Open loop (all gains ~0) the plant block keeps its own poles and the integrator and the
    filter theirs: the matrix is wired as stated."""
    mdl = MODELS["z"]
    tiny = AxisGains(kp=0.0, ki=0.0, kd=0.0, tau=1e-3)
    eig = np.sort_complex(eigenvalues(mdl, tiny))
    want = np.sort_complex(np.concatenate([mdl.poles, [0.0, -1e3]]))
    np.testing.assert_allclose(eig, want, atol=1e-9)


@pytest.mark.parametrize("axis", AXIS_NAMES)
@pytest.mark.parametrize("poles", [REFERENCE_POLES, (50.0, 50.0, 50.0, 250.0),
                                   (40.0, 90.0, 150.0, 600.0)],
                         ids=["80x3-400", "50x3-250", "40-90-150-600"])
def test_pole_placement_gains_put_the_closed_loop_eigenvalues_at_the_requested_poles(axis,
                                                                                       poles):
    mdl = MODELS[axis]
    gains = pole_placement_gains(mdl.a1, mdl.a0, mdl.b0, poles)
    eig = eigenvalues(mdl, gains)
    np.testing.assert_allclose(monic(eig), np.poly([-p for p in poles])[1:], rtol=1e-9)
    assert_eigenvalues_at(eig, poles, root_radius(poles, EXACT_REL))
    assert np.all(eig.real < 0)


def _rounding(value, digits=4):
    """Half a unit in the last of ``digits`` significant digits of ``value``, relative."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1) / abs(value)


def rounding_tolerance(gains):
    """Relative bound on the closed-loop coefficients' change from rounding ``gains`` to 4
    significant digits (see the reference-gains test)."""
    r = {f: _rounding(getattr(gains, f)) for f in ("kp", "ki", "kd", "tau")}
    return 2 * r["tau"] + max(r["kp"], r["ki"], r["kd"]) + 1e-6


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_reference_gains_place_the_poles_within_their_4_digit_rounding(axis):
    """DEFAULT_GAINS (docs/physics.md section 6) are the pole-placement gains rounded to 4 digits.

    Tolerance: a 4-digit value is within 5e-4 (relative) of the exact one. Each monic
    coefficient of the closed loop, c3 = 1/tau + a1, c2 = (a1 + tau a0 + b0 (kp tau + kd))/tau,
    c1 = (a0 + b0 (kp + ki tau))/tau, c0 = b0 ki/tau, is a sum of products of at most two
    gains with 1/tau, so it moves by at most the sum of three gains' rounding (tau's twice), to
    first order, ~1e-3. On the eigenvalues that is not a few %: the triple pole at -80 is
    sensitive as the cube root of the coefficient error, up to ~20 % (root_radius); the simple
    pole at -400 moves < 1 %. So the coefficients of the eigenvalues are compared at the
    rounding bound, the eigenvalues at the radius that bound implies. A 1 % error in a single
    pole changes c0 by 1 %, ten times the tolerance (test_the_check_tells_a_misplaced_pole).
    """
    mdl, gains = MODELS[axis], DEFAULT_GAINS[AXIS_NAMES.index(axis)]
    rel = rounding_tolerance(gains)
    assert 2e-4 < rel < 1.5e-3
    eig = eigenvalues(mdl, gains)
    want = np.poly([-p for p in REFERENCE_POLES])[1:]
    np.testing.assert_allclose(monic(eig), want, rtol=rel)
    radius = root_radius(REFERENCE_POLES, rel)
    assert radius[3] < 0.01 * 400 and radius[0] < 0.25 * 80
    assert_eigenvalues_at(eig, REFERENCE_POLES, radius)
    assert np.all(eig.real < 0)


@pytest.mark.parametrize("axis", ["x", "roll"])
def test_the_check_tells_a_misplaced_pole(axis):
    """The coefficient check of the reference gains, at the tolerance it uses, fails for
    gains that place one pole 1 % off (at -80.8 instead of -80): it is sharp enough to catch a
    wrong gain. (The root check beside it is coarse by nature: a triple pole moves as the cube
    root of the coefficients' error, so a 1 % shift hides within its radius; it guards only
    against gross errors.)"""
    mdl = MODELS[axis]
    off = pole_placement_gains(mdl.a1, mdl.a0, mdl.b0, (80.8, 80.0, 80.0, 400.0))
    want = np.poly([-p for p in REFERENCE_POLES])[1:]
    rel = rounding_tolerance(DEFAULT_GAINS[AXIS_NAMES.index(axis)])
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(monic(eigenvalues(mdl, off)), want, rtol=rel)
