"""Field and force models of maglev_sim.magnetics against independent computations."""

import csv
import dataclasses
import pathlib

import numpy as np
import pytest
from scipy.special import ellipe, ellipk

from maglev_description.machine import DEFAULT, MU0, PAPER
from maglev_sim import magnetics as mg

LEV_SOL, LEV_MAG = DEFAULT.levitating_solenoid, DEFAULT.levitating_magnet
CEN_SOL, CEN_MAG = DEFAULT.centering_solenoid, DEFAULT.centering_magnet
DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "coaxial_force.csv"


def reference_curve(coil_type):
    with DATA.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["coil_type"] == coil_type]
    return (np.array([float(r["offset_mm"]) for r in rows]) * 1e-3,
            np.array([float(r["force_per_amp_n_per_a"]) for r in rows]))


@pytest.mark.parametrize("sol", [LEV_SOL, CEN_SOL], ids=["levitating", "centering"])
def test_eq4_equals_numerical_biot_savart_sum_on_axis(sol):
    z = np.linspace(-0.04, 0.04, 17)
    np.testing.assert_allclose(mg.eq4_field_t(z, sol), mg.biot_savart_axial_field_t(z, sol),
                               rtol=2e-4)


def test_eq4_as_printed_is_60_percent_low_at_the_levitating_offset():
    """Erratum 9: the printed second term carries (l + 2z); (l - 2z) is meant."""
    ratio = mg.eq4_field_t(-0.015, LEV_SOL, printed=True) / mg.eq4_field_t(-0.015, LEV_SOL)
    assert ratio == pytest.approx(0.40, abs=0.01)
    z = np.array([-0.015])
    assert not np.allclose(mg.eq4_field_t(z, LEV_SOL, printed=True),
                           mg.biot_savart_axial_field_t(z, LEV_SOL), rtol=0.1)


@pytest.mark.parametrize("sol", [LEV_SOL, CEN_SOL], ids=["levitating", "centering"])
def test_eq4_gradient_is_the_derivative_of_eq4(sol):
    z, h = np.linspace(-0.03, 0.03, 13), 1e-7
    fd = (mg.eq4_field_t(z + h, sol) - mg.eq4_field_t(z - h, sol)) / (2 * h)
    np.testing.assert_allclose(mg.eq4_field_gradient_t_per_m(z, sol), fd, rtol=1e-6, atol=1e-9)


def mutual_inductance(a, b, dz):
    m = 4 * a * b / ((a + b) ** 2 + dz ** 2)
    k = np.sqrt(m)
    return MU0 * np.sqrt(a * b) * ((2 / k - k) * ellipk(m) - 2 / k * ellipe(m))


def test_loop_loop_force_is_the_gradient_of_mutual_inductance_and_attracts():
    a, b, h = 0.01, 0.005, 1e-8
    for dz in (-0.02, -0.003, 0.001, 0.012):
        fd = (mutual_inductance(a, b, dz + h) - mutual_inductance(a, b, dz - h)) / (2 * h)
        assert mg.loop_loop_axial_force(a, b, dz) == pytest.approx(fd, rel=1e-5)
        assert np.sign(mg.loop_loop_axial_force(a, b, dz)) == -np.sign(dz)


@pytest.mark.parametrize("coil_type,sol,mag", [("levitating", LEV_SOL, LEV_MAG),
                                               ("centering", CEN_SOL, CEN_MAG)])
def test_coaxial_force_matches_the_independent_reference_curve(coil_type, sol, mag):
    s, ref = reference_curve(coil_type)
    f = mg.coaxial_force_per_amp(s, sol, mag)
    np.testing.assert_allclose(f, ref, atol=5e-4 * np.abs(ref).max())


def test_coaxial_table_interpolates_the_model_between_grid_points():
    tab = mg.force_table(LEV_SOL, LEV_MAG)
    s = np.linspace(-0.02, -0.01, 23) + 1.1e-4
    np.testing.assert_allclose(tab(s), mg.coaxial_force_per_amp(s, LEV_SOL, LEV_MAG),
                               atol=1e-6)
    h = 1e-6
    fd = (mg.coaxial_force_per_amp(s + h, LEV_SOL, LEV_MAG)
          - mg.coaxial_force_per_amp(s - h, LEV_SOL, LEV_MAG)) / (2 * h)
    np.testing.assert_allclose(tab(s, 1), fd, rtol=1e-3)


def test_coaxial_and_layered_nominal_values_match_design_table():
    """docs/physics.md section 2: 0.702 / 0.129 (coaxial), 0.686 / 0.131 (layered), N = 960."""
    assert mg.coaxial_force_per_amp(-0.015, LEV_SOL, LEV_MAG)[0] == pytest.approx(0.7023, 1e-3)
    assert mg.coaxial_force_per_amp(-0.010, CEN_SOL, CEN_MAG)[0] == pytest.approx(0.1290, 1e-3)
    assert mg.layered_dipole_force_per_amp(-0.015, LEV_SOL, LEV_MAG)[0] == pytest.approx(
        0.686, abs=1e-3)
    assert mg.layered_dipole_force_per_amp(-0.010, CEN_SOL, CEN_MAG)[0] == pytest.approx(
        0.131, abs=1e-3)


def test_text_turn_count_n1000_scales_the_force_as_the_design_table_says():
    """Erratum 12: the text's N = 1000 against Table 2's 12 x 80 = 960."""
    sol = PAPER.levitating_solenoid
    assert sol.turns == 1000
    assert mg.coaxial_force_per_amp(-0.015, sol, LEV_MAG)[0] == pytest.approx(0.732, abs=1e-3)
    assert mg.layered_dipole_force_per_amp(-0.015, sol, LEV_MAG)[0] == pytest.approx(
        0.714, abs=1e-3)
    act = mg.actuator(PAPER)
    assert act.axial_stiffness_per_amp == pytest.approx(75.0, abs=0.3)


def test_actuator_constants_at_the_hover_trim_meet_table3():
    act = mg.actuator(DEFAULT)
    c = act.constants
    assert c.K_iat == pytest.approx(0.705, rel=0.05)
    assert c.K_iac == pytest.approx(0.124, rel=0.08)
    assert c.K_ias == pytest.approx(0.124, rel=0.08)
    assert c.K_at == pytest.approx(57.5, rel=0.10)
    assert c.K_rl == pytest.approx(29.3, rel=0.10)
    assert act.trim_current_a == pytest.approx(0.768, abs=0.005)
    assert act.axial_stiffness_per_amp == pytest.approx(72.0, abs=0.2)
    # docs/physics.md section 2 "accurate coaxial model" column
    assert c.K_at == pytest.approx(55.3, abs=0.1)
    assert c.K_rl == pytest.approx(27.6, abs=0.1)


def test_layered_dipole_actuator_matches_its_design_column():
    act = mg.actuator(DEFAULT, "layered")
    assert act.trim_current_a == pytest.approx(0.786, abs=0.002)
    assert act.constants.K_at == pytest.approx(47.3, abs=0.2)
    assert act.constants.K_rl == pytest.approx(23.7, abs=0.1)
    assert act.axial_stiffness_per_amp == pytest.approx(60.2, abs=0.2)


def test_hover_needs_table3s_0_765_a_not_the_papers_0_9_a():
    """Erratum 12: four coils of Table 3's 0.705 N/A carry the weight at 0.765 A; the field
    model's trim is within 1 % of that. The paper's i0 = 0.9 A would carry 17 % more than the
    body weighs."""
    i0 = mg.hover_trim_current_a(DEFAULT)
    assert i0 == pytest.approx(DEFAULT.weight_n / (4 * 0.705), rel=0.01)
    assert 4 * 0.705 * 0.9 > 1.15 * DEFAULT.weight_n
    assert 0.9 > 1.15 * i0


def _flux_linkage_rate(sol, mag, s0):
    """d(psi)/ds [Wb/m]: the magnet's flux through every turn of the winding, differentiated in
    the magnet's axial offset s from the coil's centre. The magnet is its equivalent current
    sheet (rings of radius R_m carrying M dz, M = m / V), each linking each turn by the
    loop-loop mutual inductance above. A second method: the flux through the turns, not the
    force on the magnet (reciprocity makes the two one number)."""
    x, w = np.polynomial.legendre.leggauss(16)
    ri, ro, length = sol.inner_diameter_m / 2, sol.outer_diameter_m / 2, sol.length_m
    a, wa = (ri + ro) / 2 + (ro - ri) / 2 * x, w * (ro - ri) / 2
    zc, wz = length / 2 * x, w * length / 2
    density = sol.turns / ((ro - ri) * length)  # turns per m^2 of winding section
    xm, wm = np.polynomial.legendre.leggauss(64)
    zm, wzm = mag.length_m / 2 * xm, wm * mag.length_m / 2
    sheet = mag.moment_am2 / mag.volume_m3  # A/m

    def psi(s):
        d = s + zm[:, None, None] - zc[None, None, :]
        return (density * wa[None, :, None] * wz[None, None, :] * sheet * wzm[:, None, None]
                * mutual_inductance(a[None, :, None], mag.diameter_m / 2, d)).sum()

    h = 1e-6
    return abs(psi(s0 + h) - psi(s0 - h)) / (2 * h)


@pytest.mark.parametrize("sol, mag, s0, key", [(LEV_SOL, LEV_MAG, -0.015, "K_bl"),
                                               (CEN_SOL, CEN_MAG, -0.010, "K_bc")],
                         ids=["levitating", "centering"])
def test_back_emf_constants_are_the_flux_linkage_rate_over_r(sol, mag, s0, key):
    """K_b = (d psi / ds) / R [A s/m]: the current a magnet moving at 1 m/s induces in the
    shorted coil at the hover offset, from the flux through the turns."""
    c = mg.actuator(DEFAULT).constants
    assert getattr(c, key) == pytest.approx(_flux_linkage_rate(sol, mag, s0)
                                            / sol.resistance_ohm, rel=1e-3)


def test_table3s_centering_back_emf_is_not_the_machines():
    """Erratum 12: Table 3's 0.044 A s/m for the centering coils is 60 % off the machine's."""
    c = mg.actuator(DEFAULT).constants
    assert abs(0.044 - c.K_bc) / c.K_bc > 0.5


def loop_radial_field(a, r, z):
    """B_r [T] per ampere of a loop of radius a at (r, z), complete elliptic integrals."""
    q = (a + r) ** 2 + z ** 2
    m = 4 * a * r / q
    return MU0 / (2 * np.pi * r) * z / np.sqrt(q) * (
        -ellipk(m) + (a * a + r * r + z * z) / ((a - r) ** 2 + z * z) * ellipe(m))


def test_radial_stiffness_is_minus_half_the_axial_earnshaw():
    """Off-axis field of the loops (independent of the near-axis expansion): the radial force
    on the layered dipole per unit offset is -1/2 of the axial stiffness (Eq. 3, Earnshaw)."""
    sol, mag, s0, r = LEV_SOL, LEV_MAG, -0.015, 2e-4
    rc, wr = mg.gauss_legendre(8, sol.inner_diameter_m / 2, sol.outer_diameter_m / 2)
    zc, wz = mg.gauss_legendre(8, -sol.length_m / 2, sol.length_m / 2, 8)
    j = sol.turns / ((sol.outer_diameter_m - sol.inner_diameter_m) / 2 * sol.length_m)
    layers = 50
    zl = -mag.length_m / 2 + (np.arange(layers) + 0.5) * mag.length_m / layers
    dm = mag.moment_am2 / layers

    def br(z):
        zz = z[:, None, None] - zc[None, None, :]
        return (j * wr[None, :, None] * wz[None, None, :]
                * loop_radial_field(rc[None, :, None], r, zz)).sum(axis=(1, 2))

    h = 1e-6
    f_r = dm * ((br(s0 + zl + h) - br(s0 + zl - h)) / (2 * h)).sum()  # F_r = m dB_r/dz
    k_r = f_r / r
    k_a = (mg.layered_dipole_force_per_amp(s0 + h, sol, mag)[0]
           - mg.layered_dipole_force_per_amp(s0 - h, sol, mag)[0]) / (2 * h)
    assert k_a < 0 < k_r  # axially restoring, radially destabilizing
    assert k_r == pytest.approx(-k_a / 2, rel=0.01)


def test_force_table_rejects_unknown_model_and_bad_grid():
    with pytest.raises(ValueError, match="model"):
        mg.ForceTable.build(LEV_SOL, LEV_MAG, "magic")
    with pytest.raises(ValueError, match="offsets_m"):
        mg.ForceTable(np.array([0.0, 1.0, 0.5, 2, 3, 4, 5, 6]), np.zeros(8))


def test_force_table_is_cached_per_parameter_set():
    assert mg.force_table(LEV_SOL, LEV_MAG) is mg.force_table(LEV_SOL, LEV_MAG)
    other = dataclasses.replace(LEV_SOL, turns=961)
    assert mg.force_table(other, LEV_MAG) is not mg.force_table(LEV_SOL, LEV_MAG)
