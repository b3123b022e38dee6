"""Eq. 59-71 allocation and its saturation policy."""

import numpy as np
import pytest

from maglev_control.allocation import Allocator, distribution_without
from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_description.matrices import distribution_matrix, effort_matrix
from maglev_sim.plant import Plant


def test_effort_matrix_times_distribution_is_identity():
    np.testing.assert_allclose(effort_matrix() @ distribution_matrix(), np.eye(6), atol=1e-15)


def test_identity_holds_with_either_reading_of_the_y_row():
    """Eq. 60 leaves the E/F terms out of the y row; D cancels them, so A D = I either way."""
    a = effort_matrix()
    a[1, COIL_NAMES.index("E")] = a[1, COIL_NAMES.index("F")] = 0.0
    np.testing.assert_allclose(a @ distribution_matrix(), np.eye(6), atol=1e-15)
    np.testing.assert_allclose(np.linalg.pinv(a), distribution_matrix(), atol=1e-12)


def test_group_equalities_of_eq65_to_67():
    d = distribution_matrix()
    i = d @ np.array([0.4, -0.8, 1.2, 0.1, -0.2, 0.3])
    n = {c: i[k] for k, c in enumerate(COIL_NAMES)}
    assert n["B"] == n["B'"] == n["D"] == n["D'"] == pytest.approx(0.1)  # Eq. 65
    assert n["A"] == n["A'"] == n["C"] == n["C'"] == pytest.approx(-0.2)  # Eq. 66
    assert n["E"] == n["F"] == pytest.approx(0.15)  # Eq. 67
    assert n["G"] == pytest.approx((1.2 + 0.1 + 0.2) / 4)  # Eq. 68-71, erratum 7
    assert n["H"] == pytest.approx((1.2 - 0.1 + 0.2) / 4)
    assert n["I"] == pytest.approx((1.2 - 0.1 - 0.2) / 4)
    assert n["J"] == pytest.approx((1.2 + 0.1 - 0.2) / 4)


def test_printed_eq68_71_leave_one_tilt_uncontrolled_the_corrected_ones_do_not():
    """Erratum 7: read literally (i_theta, the yaw effort, in place of the second tilt effort),
    the four levitating coils cannot make z, roll and pitch independently (rank 2); the
    product's distribution feeds u_pitch to them and its z/roll/pitch block is the identity."""
    printed = np.zeros((4, 6))
    for row, (sr, sy) in enumerate([(1, -1), (-1, -1), (-1, 1), (1, 1)]):
        printed[row, 2], printed[row, 3], printed[row, 5] = 0.25, 0.25 * sr, 0.25 * sy
    lev = effort_matrix()[2:5, 10:]  # z, roll, pitch rows of the levitating coils G..J
    assert np.linalg.matrix_rank(lev @ printed[:, 2:5]) < 3
    used = distribution_matrix()[10:, :]
    assert np.all(used[:, 4] != 0)
    np.testing.assert_allclose(lev @ used[:, 2:5], np.eye(3), atol=1e-15)


def test_physical_wrench_per_effort_is_diagonal():
    """(force/torque of the 14 coils from the plant's field model) . D is diagonal: each effort
    makes its own axis's force or torque only; the numbers are the field model's at the
    resting pose (Table 3's constants give 0.124, 0.705, 0.0201 and 0.00484, within 4 %)."""
    p = Plant()
    p.reset(np.zeros(6))
    w = p.force_per_amp().T @ distribution_matrix()
    diag = np.diag(w)
    np.testing.assert_allclose(w - np.diag(diag), 0.0, atol=1e-12)
    np.testing.assert_allclose(diag, [0.129, 0.129, 0.7022, 0.0200, 0.0200, 0.00503], rtol=0.01)


def test_unsaturated_allocation_is_d_times_u():
    alloc = Allocator(2.0).allocate([0.5, -0.3, 3.07, 0.1, -0.05, 0.2])
    np.testing.assert_allclose(alloc.currents_a,
                               distribution_matrix() @ [0.5, -0.3, 3.07, 0.1, -0.05, 0.2])
    assert not alloc.saturated and alloc.tilt_scale == 1.0


def test_lateral_saturation_limits_only_that_axis():
    alloc = Allocator(2.0).allocate([20.0, 0.3, 3.07, 0.0, 0.0, -9.0])
    assert alloc.limited_axes() == ("x", "yaw")
    np.testing.assert_allclose(alloc.efforts_a, [8.0, 0.3, 3.07, 0.0, 0.0, -4.0])
    assert np.abs(alloc.currents_a).max() == pytest.approx(2.0)


def test_levitation_first_then_tilt_scaled_keeping_its_direction():
    alloc = Allocator(2.0).allocate([0, 0, 6.0, 3.0, 1.5, 0])
    assert alloc.efforts_a[2] == 6.0  # z keeps its effort
    assert alloc.efforts_a[3] / alloc.efforts_a[4] == pytest.approx(2.0)
    assert 0 < alloc.tilt_scale < 1
    assert np.abs(alloc.currents_a).max() == pytest.approx(2.0)
    assert alloc.limited_axes() == ("roll", "pitch")


def test_no_current_beyond_the_limit_for_any_effort():
    rng = np.random.default_rng(1)
    alloc = Allocator(2.0)
    for _ in range(500):
        u = rng.normal(0, 10, 6)
        assert np.abs(alloc.allocate(u).currents_a).max() <= 2.0 + 1e-12


@pytest.mark.parametrize("bad", [[np.nan] * 6, [0.0] * 5, [np.inf, 0, 0, 0, 0, 0]])
def test_allocation_refuses_bad_efforts(bad):
    with pytest.raises(ValueError, match="efforts_a"):
        Allocator().allocate(bad)


def test_allocator_refuses_bad_limit():
    with pytest.raises(ValueError, match="current_limit_a"):
        Allocator(-1.0)


def test_the_allocator_limits_to_the_default_machines_two_amperes():
    """The amplifiers give 2 A (Table 3); an allocator made without a limit uses the default
    machine's."""
    assert DEFAULT.current_limit_a == 2.0
    assert Allocator().current_limit_a == 2.0


# --- without a coil ------------------------------------------------------------------------

def test_without_a_coil_the_others_give_every_axis_exactly_its_effort():
    for lost in (["G"], ["B"], ["E"], ["A'"], ["D", "C"]):
        d = distribution_without(lost)
        a = effort_matrix().copy()
        gone = [COIL_NAMES.index(c) for c in lost]
        a[:, gone] = 0.0
        np.testing.assert_allclose(a @ d, np.eye(6), atol=1e-12)
        assert (d[gone] == 0).all()


def test_losing_g_leaves_the_weight_to_h_and_j():
    """By hand from Eq. 59-64 without G: z: H + I + J = W, roll: -H - I + J = 0, pitch:
    -H + I + J = 0 give I = 0 and H = J = W / 2; W = 4 i0 = 3.072 A (i0 = 0.768 A)."""
    alloc = Allocator(2.0, lost=["G"])
    got = alloc.allocate([0, 0, 4 * 0.768, 0, 0, 0]).currents_a
    expect = dict.fromkeys(COIL_NAMES, 0.0)
    expect.update(H=1.536, J=1.536)
    np.testing.assert_allclose(got, [expect[c] for c in COIL_NAMES], atol=1e-12)


def test_without_a_coil_saturation_keeps_z_first_and_the_other_directions():
    alloc = Allocator(2.0, lost=["G"])
    want = np.array([1.0, -0.5, 3.0, 1.5, -1.2, 0.2])
    out = alloc.allocate(want)
    assert np.abs(out.currents_a).max() <= 2.0 + 1e-12
    assert out.efforts_a[2] == want[2]  # the weight keeps its effort
    rest = [0, 1, 3, 4, 5]
    s = out.efforts_a[rest] / want[rest]
    assert np.allclose(s, s[0]) and 0 < s[0] < 1  # one common factor
    np.testing.assert_allclose(alloc.D @ out.efforts_a, out.currents_a, atol=1e-12)


def test_coils_whose_loss_leaves_an_axis_without_authority_are_refused():
    with pytest.raises(ValueError, match="cannot act on all six axes"):
        Allocator(2.0, lost=["G", "H", "I", "J"])
    with pytest.raises(ValueError, match="coil 'K' is invalid"):
        Allocator(2.0, lost=["K"])
