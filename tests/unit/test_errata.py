"""The paper's misprints 4, 6, 8 and 11 (docs/physics.md section 7, "The paper's misprints"),
each stated as a property of the project's model that would be false if the printed version were
the physics. The others are tested where their numbers live:

- 1  Eq. 53 prints X' for X: tests/unit/test_linear_model.py::
     test_erratum1_printed_x_has_no_damping_but_physical_x_does
- 2  Eq. 48/54 y damping sign: tests/unit/test_linear_model.py::
     test_erratum2_printed_y_damping_has_the_wrong_sign
- 3  Eq. 56/57 damping 0.490: tests/unit/test_linear_model.py::
     test_erratum3_printed_roll_damping_0_490_is_the_levitating_term_only,
     test_erratum3_paper_damping_ratio_0_013_matches_full_damping_not_0_490
- 4  Eq. 50/56 and 51/57 both print phi: here, test_erratum4_*
- 5  Eq. 58 with Izz = 4.16e-4: tests/unit/test_linear_model.py::
     test_erratum5_printed_yaw_row_is_table3_formula_with_izz_4_16e_4,
     test_erratum5_printed_yaw_row_is_1_108_times_table3_izz_row,
     test_erratum5_paper_machine_changes_only_yaw
- 6  Eq. 51 prints i_C + i_C' for i_D - i_D': here, test_erratum6_*
- 7  Eq. 68-71 print i_theta: tests/unit/test_allocation.py::
     test_printed_eq68_71_leave_one_tilt_uncontrolled
- 8  Eq. 49 prints delta i_C for delta i_G; Eq. 25-34 lack the angle rates: here, test_erratum8_*
- 9  Eq. 4 prints (l + 2z): tests/unit/test_magnetics.py::
     test_eq4_as_printed_is_60_percent_low_at_the_levitating_offset
- 10 Eq. 14 row 1: tests/unit/test_kinematics.py::
     test_eq14_as_printed_is_not_a_rotation_matrix_craigs_is
- 11 Table 3's N/m, Fig. 8's A/m: here, test_erratum11_*
- 12 K_bc, i0, N: tests/unit/test_magnetics.py::
     test_back_emf_constants_follow_reciprocity_not_table3,
     test_hover_needs_0_765_a_with_table3_force_not_the_papers_0_9_a,
     test_text_turn_count_n1000_scales_the_force_as_the_design_table_says

Expected values are computed here by hand from the coil table (docs/physics.md section 1: magnet
positions, axes) and Table 3, not read back from the module under test.
"""

import math

import numpy as np
import pytest

from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT, MU0
from maglev_description import linear_model
from maglev_sim import magnetics
from maglev_sim.plant import Plant, PlantConfig

try:
    from maglev_description.matrices import distribution_matrix, effort_matrix
except ImportError:  # before the matrices moved out of maglev_description.machine
    from maglev_description.machine import distribution_matrix, effort_matrix

ROLL, PITCH = AXIS_NAMES.index("roll"), AXIS_NAMES.index("pitch")
FX, FY, FZ, TX, TY, TZ = range(6)  # columns of Plant.force_per_amp()
GEO = DEFAULT.geometry
A_, C_, E_ = GEO.a_m, GEO.c_m, GEO.e_m


def _pattern(**coeffs):
    """A 14-vector over COIL_NAMES; keyword X_ is coil X' (Python names have no prime)."""
    v = np.zeros(len(COIL_NAMES))
    for name, value in coeffs.items():
        v[COIL_NAMES.index(name.replace("_", "'"))] = value
    return v


def _coil(name):
    return next(c for c in DEFAULT.coils if c.name == name)


@pytest.fixture(scope="module")
def plant():
    p = Plant(config=PlantConfig(noise=False))
    p.reset(np.zeros(6))
    return p


@pytest.fixture(scope="module")
def per_amp(plant):
    """(14, 6) force [N/A] and torque about the CoM [N m/A] of each coil at q = 0."""
    plant.reset(np.zeros(6))
    return plant.force_per_amp()


@pytest.fixture(scope="module")
def k_iac(per_amp):
    """The plant's centering force per ampere (coil B along x) [N/A]."""
    return per_amp[COIL_NAMES.index("B"), FX]


@pytest.fixture(scope="module")
def k_iat(per_amp):
    """The plant's levitating force per ampere (coil G along z) [N/A]."""
    return per_amp[COIL_NAMES.index("G"), FZ]


# --- erratum 4: Eq. 50/56 and 51/57 are about two different axes (roll psi, pitch phi) ----------

def test_erratum4_roll_and_pitch_rows_of_the_effort_matrix_are_distinct_and_orthogonal():
    a = effort_matrix()
    roll, pitch = a[ROLL], a[PITCH]
    assert np.count_nonzero(roll) == np.count_nonzero(pitch) == 4
    assert not np.allclose(roll, pitch) and not np.allclose(roll, -pitch)
    assert roll @ pitch == 0.0  # orthogonal: two independent efforts, not one angle twice
    assert np.linalg.matrix_rank(np.vstack([roll, pitch])) == 2


def test_erratum4_roll_effort_torques_about_x_only_and_pitch_effort_about_y_only(per_amp):
    """Physical wrench per unit effort = (force/torque per ampere of the 14 coils) . D."""
    w = per_amp.T @ distribution_matrix()  # (6 wrench components, 6 efforts)
    roll, pitch = w[:, ROLL], w[:, PITCH]
    scale = np.abs(w[TX:TZ + 1, ROLL:PITCH + 1]).max()
    assert scale > 0.01  # c K_iat = 0.0285 x 0.70 = 0.020 N m/A
    np.testing.assert_allclose(np.delete(roll, TX), 0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(np.delete(pitch, TY), 0.0, atol=1e-9 * scale)
    assert roll[TX] > 0.5 * scale and pitch[TY] > 0.5 * scale
    # rank argument: the two tilt efforts command two independent torques. Reading both
    # Eq. 56 and 57 as equations in phi would give both efforts one and the same axis: the
    # literal model's input map (rows psi, phi; columns u_roll, u_pitch) has rank 1 and psi
    # (roll) appears in no equation at all, so it would be left uncontrolled.
    assert np.linalg.matrix_rank(w[TX:TY + 1, ROLL:PITCH + 1], tol=1e-6 * scale) == 2


def test_erratum4_printed_eq50_is_the_torque_about_x_and_eq51_the_torque_about_y(per_amp, k_iat,
                                                                                 k_iac):
    """Right-hand sides as printed (Eq. 51 with erratum 6 applied): Eq. 50's coil pattern is the
    plant's torque about x, Eq. 51's about y; neither pattern fits the other axis, so the two
    equations are about two different angles."""
    eq50 = C_ * k_iat * _pattern(G=1, H=-1, I=-1, J=1) + \
        E_ * k_iac * _pattern(A=-1, A_=1, C=-1, C_=1)
    eq51 = C_ * k_iat * _pattern(G=-1, H=-1, I=1, J=1) + \
        E_ * k_iac * _pattern(B=1, B_=-1, D=1, D_=-1)
    np.testing.assert_allclose(per_amp[:, TX], eq50, atol=1e-12)
    np.testing.assert_allclose(per_amp[:, TY], eq51, atol=1e-12)
    assert abs(eq50 @ eq51) < 1e-12 * (eq50 @ eq50)  # orthogonal, not the same axis


def test_erratum4_a_roll_effort_turns_the_body_about_x_and_leaves_pitch_alone(plant):
    """Dynamics: from the hover trim at q = 0, 10 ms of roll effort only rolls the body."""
    plant.reset(np.zeros(6))
    cmd = plant.trim_currents() + distribution_matrix() @ np.array([0, 0, 0, 0.1, 0, 0])
    for _ in range(10):
        plant.step(cmd, 1e-3)
    pose = plant.pose()
    plant.reset(np.zeros(6))
    # 0.5 (c K_iat 0.1 A / Ixx) t^2 = 0.5 x 4.4 rad/s^2 x (10 ms)^2 = 2.2e-4 rad
    assert pose[ROLL] == pytest.approx(2.2e-4, rel=0.1)
    assert abs(pose[PITCH]) < 1e-3 * pose[ROLL]


# --- erratum 6: Eq. 51's centering term is i_B - i_B' + i_D - i_D', not + i_C + i_C' -------------

def _pitch_lever(name):
    """(r x n)_y = r_z n_x - r_x n_z [m] for the coil's magnet at r with force direction n, from
    the coil table: B, B' at (+a, 0, +-e) and D, D' at (-a, 0, +-e) along +x; C, C' at
    (0, -a, +-e) along +y."""
    table = {"B": ((A_, 0, E_), (1, 0, 0)), "B'": ((A_, 0, -E_), (1, 0, 0)),
             "D": ((-A_, 0, E_), (1, 0, 0)), "D'": ((-A_, 0, -E_), (1, 0, 0)),
             "C": ((0, -A_, E_), (0, 1, 0)), "C'": ((0, -A_, -E_), (0, 1, 0))}
    (rx, _, rz), (nx, _, nz) = table[name]
    return rz * nx - rx * nz


def test_erratum6_the_coil_table_is_the_machine_of_the_model():
    for name in ("B", "B'", "D", "D'", "C", "C'"):
        coil = _coil(name)
        sx, sy = {"B": (1, 0), "D": (-1, 0), "C": (0, -1)}[name[0]]
        sz = 1 if "'" not in name else -1
        assert coil.magnet_body_m == pytest.approx((sx * A_, sy * A_, sz * E_), abs=1e-15)
        assert coil.axis == ((1.0, 0.0, 0.0) if name[0] in "BD" else (0.0, 1.0, 0.0))


def test_erratum6_c_and_c_prime_make_no_x_force_and_no_pitch_torque_b_and_d_do(per_amp, k_iac):
    for name in ("C", "C'"):
        k = COIL_NAMES.index(name)
        assert _pitch_lever(name) == 0.0
        assert per_amp[k, FX] == pytest.approx(0.0, abs=1e-12)
        assert per_amp[k, TY] == pytest.approx(0.0, abs=1e-12)
        assert per_amp[k, FY] == pytest.approx(k_iac, rel=1e-9)  # they push along y instead
    for name, lever in (("B", E_), ("B'", -E_), ("D", E_), ("D'", -E_)):
        k = COIL_NAMES.index(name)
        assert _pitch_lever(name) == pytest.approx(lever, abs=1e-15)
        assert per_amp[k, FX] == pytest.approx(k_iac, rel=1e-9)
        # the +-e lever arm of the pair about y: B - B' and D - D' each make 2 e K_iac
        assert per_amp[k, TY] == pytest.approx(lever * k_iac, rel=1e-9)
    assert k_iac == pytest.approx(0.129, rel=0.01)


def test_erratum6_pitch_torque_is_the_meant_combination_not_the_printed_one(per_amp, k_iac):
    meant = E_ * k_iac * _pattern(B=1, B_=-1, D=1, D_=-1)
    printed = E_ * k_iac * _pattern(B=1, B_=-1, C=1, C_=1)
    centering = [COIL_NAMES.index(n) for n in ("A", "A'", "B", "B'", "C", "C'", "D", "D'")]
    plant_ty = np.zeros(len(COIL_NAMES))
    plant_ty[centering] = per_amp[centering, TY]
    np.testing.assert_allclose(plant_ty, meant, atol=1e-12)
    rng = np.random.default_rng(6)
    for _ in range(20):
        i = rng.normal(0.0, 0.5, len(COIL_NAMES))
        assert plant_ty @ i == pytest.approx(meant @ i, abs=1e-12)
    # currents that tell the two apart: 1 A in C and C' (a y push) would pitch the body by
    # the printed Eq. 51 (2 e K_iac); in the machine it does not. +-1 A in D, D' does.
    assert plant_ty @ _pattern(C=1, C_=1) == pytest.approx(0.0, abs=1e-12)
    assert not np.allclose(plant_ty, printed, atol=0.1 * E_ * k_iac)
    assert plant_ty @ _pattern(D=1, D_=-1) == pytest.approx(2 * E_ * k_iac, rel=1e-9)


# --- erratum 8: Eq. 49's delta i_C is delta i_G; the back-EMF needs the angle rates -------------

def test_erratum8_z_force_comes_from_g_h_i_j_not_from_c(per_amp, k_iat):
    assert per_amp[COIL_NAMES.index("C"), FZ] == pytest.approx(0.0, abs=1e-12)
    assert per_amp[COIL_NAMES.index("G"), FZ] == pytest.approx(0.70, abs=0.01)  # K_iat
    meant = k_iat * _pattern(G=1, H=1, I=1, J=1)
    printed = k_iat * _pattern(C=1, H=1, I=1, J=1)
    np.testing.assert_allclose(per_amp[:, FZ], meant, atol=1e-12)
    assert not np.allclose(per_amp[:, FZ], printed, atol=0.1)


def test_erratum8_linear_roll_damping_is_the_angle_rate_back_emf_of_table3():
    """(4 c^2 K_iat K_bl + 4 e^2 K_iac K_bc) / Ixx by hand from Table 3 = 0.5199 1/s. Each term is
    the back-EMF of a magnet moving at (lever arm) x (angle rate): c psi' for the levitating
    magnets, e psi' for the centering ones. Eq. 25-34 as printed, K_b (Y' - e psi), would subtract
    K_b e psi [A s/m x m = A s] from a current [A]: dimensionally no current, and no rate, so no
    damping; the translational rates X', Y', Z' are zero in a pure roll."""
    by_hand = (4 * 0.0285 ** 2 * 0.705 * 0.098 + 4 * 0.025 ** 2 * 0.124 * 0.044) / 4.58e-4
    model = linear_model.preset("default")
    assert model["roll"].a1 == pytest.approx(by_hand, rel=1e-6)
    assert model["pitch"].a1 == pytest.approx(by_hand, rel=1e-6)


def _rate_change(drive, velocity, dt=1e-4):
    """Change of the six velocities over one step dt from q = 0, hover trim, under ``drive``."""
    p = Plant(config=PlantConfig(noise=False, drive=drive))
    p.reset(np.zeros(6), velocity)
    p.step(p.trim_currents(), dt)
    return p.velocity() - np.asarray(velocity, dtype=float)


def test_erratum8_the_plant_damps_a_pure_roll_rate_by_its_back_emf():
    """Voltage drive (back-EMF) minus ideal current drive: the roll deceleration is
    (4 c^2 K_iat K_bl + 4 e^2 K_iac K_bc) / Ixx times the rate, with the plant's own constants
    (K_b = K_i / R); zero without the angle-rate terms (a pure roll moves no centre of mass)."""
    w, dt = 0.1, 1e-4
    vel = np.array([0.0, 0.0, 0.0, w, 0.0, 0.0])
    extra = _rate_change("voltage", vel, dt) - _rate_change("current", vel, dt)
    measured = -extra[3] / (w * dt)
    k = magnetics.actuator(DEFAULT).constants
    expected = (4 * C_ ** 2 * k.K_iat * k.K_bl + 4 * E_ ** 2 * k.K_iac * k.K_bc) \
        / DEFAULT.body.ixx_kgm2
    assert expected == pytest.approx(0.486, abs=0.002)
    assert measured == pytest.approx(expected, rel=2e-3)
    # the two terms: the levitating one alone would be 4 % short, so both are there
    assert measured > 1.02 * 4 * C_ ** 2 * k.K_iat * k.K_bl / DEFAULT.body.ixx_kgm2
    np.testing.assert_allclose(np.delete(extra, 3), 0.0, atol=1e-3 * abs(extra[3]))


def test_erratum8_translational_rates_alone_give_no_roll_or_pitch_damping():
    """The reading without angle rates: the back-EMF of X', Y', Z' puts no torque on the body
    (the levitating and centering pairs cancel), so the tilt damping would be zero."""
    extra = _rate_change("voltage", [1e-3, 1e-3, 1e-3, 0, 0, 0]) \
        - _rate_change("current", [1e-3, 1e-3, 1e-3, 0, 0, 0])
    assert np.abs(extra[:3]).min() > 0  # the translations themselves are damped
    # a torque of the size of those forces on the e lever arm would change the tilt rates by
    # |dv| / e (~5e-6 rad/s here); what is left (~1e-12) is the second-order pose change
    np.testing.assert_allclose(extra[3:5], 0.0, atol=1e-4 * np.abs(extra[:3]).max() / E_)


# --- erratum 11: K_i* are forces per ampere (N/A), m_z is a moment (A m^2) -----------------------

def test_erratum11_k_iat_is_a_force_per_ampere_at_zero_displacement(plant):
    lev = _coil("G")
    table = magnetics.force_table(DEFAULT.levitating_solenoid, DEFAULT.levitating_magnet)
    k_iat = magnetics.coil_force_per_amp(lev, table)
    assert k_iat * 1.0 == pytest.approx(0.70, abs=0.01)  # 1 A -> 0.70 N
    # at q = 0 there is no displacement, yet 1 A in G gives 0.70 N: a current constant, not a
    # stiffness (a stiffness times zero displacement is zero force)
    plant.reset(np.zeros(6))
    fz = plant.force_per_amp()[COIL_NAMES.index("G"), FZ]
    assert fz * 1.0 == pytest.approx(k_iat, rel=1e-6)
    # four coils carry the 2.16 N weight at 0.77 A each. Read as 0.705 N/m, over the whole
    # +-1 mm range they would give 4 x 0.705 x 1e-3 = 2.8 mN: three orders short.
    weight = DEFAULT.weight_n
    assert weight == pytest.approx(2.16, abs=0.01)
    assert weight / (4 * k_iat) == pytest.approx(0.768, abs=0.005)
    assert magnetics.hover_trim_current_a(DEFAULT) == pytest.approx(weight / (4 * k_iat))


def test_erratum11_magnet_moment_is_br_v_over_mu0_in_a_m2():
    by_hand = 1.15 / (4 * math.pi * 1e-7) * math.pi * 0.005 ** 2 * 0.01  # Br V / mu0
    mag = DEFAULT.levitating_magnet
    assert mag.moment_am2 == pytest.approx(by_hand, rel=1e-12)
    magnetisation = 1.15 / MU0  # A/m
    assert mag.moment_am2 / mag.volume_m3 == pytest.approx(magnetisation, rel=1e-12)
    # Eq. 2, F = m dB/dz: a moment [A m^2] times a gradient [T/m] is a force [N] (T = N/(A m)).
    # The single-dipole force per amp at z0 agrees with both force models within 3 %; a
    # magnetisation in its place (A/m) would give a force density and 1e6 times the number.
    grad = float(magnetics.eq4_field_gradient_t_per_m(-0.015, DEFAULT.levitating_solenoid))
    dipole = mag.moment_am2 * grad
    assert dipole == pytest.approx(0.70, rel=0.03)
    assert dipole == pytest.approx(
        magnetics.coaxial_force_per_amp(-0.015, DEFAULT.levitating_solenoid, mag)[0], rel=0.03)
    # Fig. 8's m_z = 0.0309: as A m^2 a magnet of 34 mm^3, the size of the machine's 75 mm^3
    # centering magnet; as a magnetisation in A/m, 3e-8 of NdFeB's
    volume_mm3 = 0.0309 / magnetisation * 1e9
    assert 0.1 < volume_mm3 / (DEFAULT.centering_magnet.volume_m3 * 1e9) < 10


def test_the_misprint_table_of_physics_md_is_the_one_the_report_prints():
    """docs/physics.md section 7's table is maglev_experiments.misprints' (one source; the
    report of ``maglev reproduce --report`` prints it), between its markers."""
    import pathlib
    import re

    from maglev_experiments import misprints
    text = (pathlib.Path(__file__).resolve().parents[2] / "docs" / "physics.md").read_text()
    block = re.search(r"<!-- misprints:begin[^>]*-->\n(.*?)\n<!-- misprints:end -->", text, re.S)
    assert block is not None and block.group(1) == misprints.markdown_table()
    assert [m.number for m in misprints.MISPRINTS] == list(range(1, 13))
