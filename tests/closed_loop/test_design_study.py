"""The paper's design study checked (docs/design-study.md): each claim of section 3.2 (Fig. 8-11)
as a property of the computed data, with its oracle named; Tables 1-2; the figures' JSON
(``maglev reproduce --json``'s ``design_study``) and PNGs."""

import csv
import json
import math
import pathlib

import numpy as np
import pytest

from maglev_description.machine import DEFAULT, Solenoid
from maglev_experiments import closed_loop, design_study, paper
from maglev_sim import magnetics, off_axis

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "coaxial_force.csv"


@pytest.fixture(scope="module")
def doc():
    """The JSON document, computed once (about 2.5 s)."""
    return design_study.design_study_json()


@pytest.fixture(scope="module")
def pngs(doc, tmp_path_factory):
    from maglev_tools import figures
    return figures.write_figures(tmp_path_factory.mktemp("figures"), doc)


def csv_force(kind, offset_mm):
    for r in csv.DictReader(DATA.open()):
        if r["coil_type"] == kind and float(r["offset_mm"]) == offset_mm:
            return float(r["force_per_amp_n_per_a"])
    raise KeyError((kind, offset_mm))


# --- the JSON -----------------------------------------------------------------------------------

def test_the_json_has_the_issues_keys_and_shapes(doc):
    json.dumps(doc, allow_nan=False)  # plain JSON, no NaN
    assert doc["fig8"]["sensitivity_D_over_d"] > 0
    for key, n in (("fig9a", 5), ("fig10a", 5)):
        assert len(doc[key]["l_m_mm"]) == len(doc[key]["peak_force_n"]) == n
    assert doc["fig9a"]["l_m_mm"] == [2, 4, 6, 8, 10]
    assert doc["fig10a"]["l_m_mm"] == [4, 6, 8, 10, 12]
    assert doc["table1"]["paper_ohm"] == 4.7 and doc["table2"]["paper_ohm"] == 7.5
    assert doc["table1"]["resistance_ohm"] > 0 and doc["table2"]["resistance_ohm"] > 0
    f11 = doc["fig11"]
    assert f11["coil"] == {"outer_d_mm": 30, "inner_d_mm": 16, "length_mm": 40, "turns": 960}
    assert f11["magnet"] == {"d_mm": 10, "length_mm": 10, "remanence_t": 1.15}
    assert f11["z0_mm"] == -15
    assert len(f11["radial_force_n"]) == len(f11["current_a"]) >= 3
    assert all(len(row) == len(f11["offset_mm"]) >= 8 for row in f11["radial_force_n"])
    assert 0 < f11["near_axis_valid_to_mm"] <= max(f11["offset_mm"])
    assert set(doc["fig15"]["axes"]) == {"x", "y", "z", "roll", "pitch", "yaw"}
    assert set(doc["fig13"]["axes"]) == {"z", "roll", "pitch"}


def test_at_least_nine_non_empty_pngs_are_written(pngs):
    names = {p.name for p in pngs}
    assert {"fig08.png", "fig09a.png", "fig09b.png", "fig10a.png", "fig10b.png", "fig11.png",
            "fig13.png", "fig15.png", "force_per_mass.png"} <= names
    assert len(pngs) >= 9
    for p in pngs:
        raw = p.read_bytes()
        assert raw[:8] == b"\x89PNG\r\n\x1a\n" and len(raw) > 10_000, p


def test_without_the_experiments_the_other_figures_still_come(tmp_path):
    from maglev_tools import figures
    small = design_study.design_study_json(experiments=False)
    assert "fig13" not in small and "fig15" not in small
    written = figures.write_figures(tmp_path, {k: small[k] for k in ("fig11", "fig9b")})
    assert [p.name for p in written] == ["fig09b.png", "fig11.png"]


# --- Fig. 8: D is the more sensitive design factor ---------------------------------------------

def _dipole_force_biot_savart(D, d, l=0.010, z=6.1e-3, N=400, m=0.0309, h=1e-5):
    """m dB_z/dz by a central difference of the loop sum over the winding (the oracle: no
    Eq. 4)."""
    sol = Solenoid("t", D, d, l, N, 1.0, 1e-4)
    b = magnetics.biot_savart_axial_field_t(np.array([z - h, z + h]), sol, 1.0, 60, 120)
    return m * (b[1] - b[0]) / (2 * h)


def test_fig8_D_is_the_more_sensitive_factor_than_d(doc):
    """|dlnF/dlnD| > |dlnF/dlnd| at the paper's D = 18, d = 8 mm (N = 400, 1 A, l = 10 mm,
    z = 6.1 mm); oracle: the same elasticities from a Biot-Savart loop sum, and the coaxial
    model with Table 1's magnet agreeing."""
    f8 = doc["fig8"]
    e = 1e-3
    F = _dipole_force_biot_savart
    eD = (math.log(abs(F(0.018 * (1 + e), 0.008)))
          - math.log(abs(F(0.018 * (1 - e), 0.008)))) / (2 * e)
    ed = (math.log(abs(F(0.018, 0.008 * (1 + e))))
          - math.log(abs(F(0.018, 0.008 * (1 - e))))) / (2 * e)
    assert abs(eD) / abs(ed) == pytest.approx(f8["sensitivity_D_over_d"], rel=0.01)
    assert f8["sensitivity_D_over_d"] > 1.3
    assert f8["sensitivity_D_over_d_coaxial"] > 1.3
    assert abs(F(0.018, 0.008)) == pytest.approx(f8["force_at_paper_point_dipole_n"], rel=1e-3)


def test_fig8_finding_the_claim_needs_the_length_held_not_the_winding_area(doc):
    """A finding, not the paper's: if the turns and the wire are held by keeping the winding's
    cross-section (l = l0 (D0 - d0) / (D - d)), d becomes the more sensitive factor; with l
    held the claim holds for offsets up to 10 mm and fails between about 10.25 and 12.5 mm."""
    f8 = doc["fig8"]
    assert f8["sensitivity_D_over_d_dipole_fixed_winding_area"] < 0.5
    sv = f8["sensitivity_vs_offset"]
    below = [z for z, r in zip(sv["offset_mm"], sv["ratio"]) if r < 1]
    assert below and 10.0 <= min(below) and max(below) <= 13.0
    assert all(r > 1 for z, r in zip(sv["offset_mm"], sv["ratio"]) if z <= 10.0)


# --- Fig. 9a, 10a: the force grows with l_m at a falling rate -----------------------------------

@pytest.mark.parametrize("fig", ["fig9a", "fig10a"])
@pytest.mark.parametrize("key", ["peak_force_n", "peak_force_n_layered", "nominal_force_n"])
def test_the_axial_force_grows_with_the_magnet_length_at_a_falling_rate(doc, fig, key):
    """Strictly increasing, with decreasing increments per equal step of l_m (concave)."""
    f = np.array(doc[fig][key])
    steps = np.diff(f)
    assert np.all(steps > 0)
    assert np.all(np.diff(steps) < 0)


def test_the_chosen_magnets_force_at_z0_matches_the_independent_curve(doc):
    """Oracle: tests/data/coaxial_force.csv (magnet as surface current against 20 x 80 / 20 x 40
    loops, cross-checked with magpylib), and the 3-D off-axis method on the axis."""
    f9, f10 = doc["fig9a"], doc["fig10a"]
    j9, j10 = f9["l_m_mm"].index(6), f10["l_m_mm"].index(10)
    assert f9["nominal_force_n"][j9] == pytest.approx(abs(csv_force("centering", 10.0)), rel=1e-3)
    assert f10["nominal_force_n"][j10] == pytest.approx(csv_force("levitating", -15.0), rel=1e-3)
    # the peak of the 12 mm levitating magnet by the 3-D computation on the axis
    mag = design_study._magnet(0.010, 0.012)
    _, fz = off_axis.magnet_force_per_amp(DEFAULT.levitating_solenoid, mag,
                                          -f10["peak_at_mm"][-1] * 1e-3, 0.0)
    assert float(fz) == pytest.approx(f10["peak_force_n"][-1], rel=1e-4)


# --- Fig. 9b, 10b: linear in the current --------------------------------------------------------

@pytest.mark.parametrize("fig,kind,z0", [("fig9b", "centering", 10.0),
                                         ("fig10b", "levitating", -15.0)])
def test_the_axial_force_is_linear_in_the_current(doc, fig, kind, z0):
    """An air-core coil: the force at z0 is the current times the force per ampere, through
    zero (least-squares line: intercept 0, residuals 0), for both models and along the whole
    curve; the slope is the independent curve's."""
    d = doc[fig]
    i = np.array(d["current_a"])
    for key in ("force_at_z0_n", "force_at_z0_n_layered"):
        f = np.array(d[key])
        slope, intercept = np.polyfit(i, f, 1)
        assert abs(intercept) < 1e-6 * abs(slope)
        np.testing.assert_allclose(f, slope * i, rtol=1e-6)
    curves = np.array(d["force_n"])
    np.testing.assert_allclose(curves / i[:, None], np.broadcast_to(curves[0] / i[0],
                                                                    curves.shape), rtol=1e-6,
                               atol=1e-12)
    assert np.polyfit(i, d["force_at_z0_n"], 1)[0] == pytest.approx(abs(csv_force(kind, z0)),
                                                                    rel=1e-3)


def test_the_nominal_gap_is_2_mm_at_z0_10_mm(doc):
    """Table 1's coil (l = 10 mm) and magnet (l_m = 6 mm): 10 - 10/2 - 6/2 = 2 mm between the
    magnet's face and the coil's end; the levitating magnet's lower face is level with its
    coil's lower end (-15 - 5 = -20 = -40/2)."""
    cen = next(c for c in DEFAULT.coils if c.group == "centering")
    lev = next(c for c in DEFAULT.coils if c.group == "levitating")
    sol, mag = DEFAULT.centering_solenoid, DEFAULT.centering_magnet
    assert abs(cen.offset_m) == pytest.approx(0.010)
    assert abs(cen.offset_m) - sol.length_m / 2 - mag.length_m / 2 == pytest.approx(0.002)
    j = doc["fig9a"]["l_m_mm"].index(6)
    assert doc["fig9a"]["nominal_distance_mm"][j] == pytest.approx(10.0)
    ls, lm = DEFAULT.levitating_solenoid, DEFAULT.levitating_magnet
    assert lev.offset_m - lm.length_m / 2 == pytest.approx(-ls.length_m / 2)


# --- Fig. 11: the radial force, in 3-D ---------------------------------------------------------

def test_the_radial_force_near_z0_is_linear_in_offset_and_current(doc):
    """From the 3-D off-axis computation (never the plant's -(f'/2) r): outward, F_r / r
    constant to 1 % up to 1 mm of offset, F_r / i constant; the small-offset slope is half the
    3-D axial stiffness (Earnshaw: k_r / k_z = -1/2)."""
    d = doc["fig11"]
    r = np.array(d["offset_mm"])
    fr = np.array(d["radial_force_n"])
    i = np.array(d["current_a"])
    assert np.all(fr[:, 1:] > 0)
    per_amp = fr / i[:, None]
    np.testing.assert_allclose(per_amp, np.broadcast_to(per_amp[0], per_amp.shape), rtol=1e-6)
    k = per_amp[0, 1:] / (r[1:] * 1e-3)  # N/(m A)
    small = r[1:] <= 1.0
    assert np.ptp(k[small]) / k[0] < 0.01
    assert np.all(np.diff(k) > 0)  # stiffening beyond: the cubic term
    assert d["earnshaw_ratio"] == pytest.approx(-0.5, abs=1e-4)
    assert k[0] == pytest.approx(d["radial_stiffness_per_amp_n_per_m"], rel=1e-3)
    assert d["radial_stiffness_per_amp_n_per_m"] == pytest.approx(
        -d["axial_stiffness_per_amp_n_per_m"] / 2, rel=1e-4)


def test_the_near_axis_expansion_holds_to_about_1_mm(doc):
    """The plant's -(f'/2) r against the 3-D force: within 1 % up to about 1.0 mm, 5 % up to
    about 2.3 mm; the expansion under-states the force (the next term of the series is
    destabilising too); the magnet reaches the bore at 3 mm."""
    d = doc["fig11"]
    assert 0.9 <= d["near_axis_valid_to_mm"] <= 1.2
    assert 2.0 <= d["near_axis_valid_to_mm_5pct"] <= 2.5
    near, fr = np.array(d["near_axis_radial_force_n"]), np.array(d["radial_force_n"])
    assert np.all(near[:, 1:] < fr[:, 1:])
    assert d["bore_contact_offset_mm"] == pytest.approx(3.0)


# --- force per magnet mass ----------------------------------------------------------------------

def test_finding_force_per_magnet_mass_does_not_single_out_6_or_10_mm(doc):
    """A finding: F/m falls monotonically with l_m for both magnets (the shortest magnet is
    the most efficient), so "force per magnet mass" alone cannot choose 6 or 10 mm. The
    choices sit near the knee where dF/dm has fallen to half of F/m (5.2 and 9.5 mm); the
    levitating coils' hover current, with the magnets' own mass in the body, is least at
    16.5 mm (0.70 A against 0.77 A at 10 mm)."""
    for fig, chosen, knee in (("fig9a", 6.0, 5.2), ("fig10a", 10.0, 9.5)):
        e = doc[fig]["efficiency"]
        assert e["force_per_mass_monotone_falling"] is True
        assert np.all(np.diff(e["force_per_mass_n_per_kg"]) < 0)
        assert np.all(np.diff(doc[fig]["force_per_mass_n_per_kg"]) < 0)
        assert e["best_force_per_mass_l_m_mm"] == min(e["l_m_mm"])
        assert e["knee_l_m_mm"] == pytest.approx(knee, abs=0.3)
        assert doc[fig]["chosen_l_m_mm"] == chosen
    e = doc["fig10a"]["efficiency"]
    assert 14.0 <= e["least_hover_current_l_m_mm"] <= 19.0
    j = e["l_m_mm"].index(10.0)
    assert e["hover_current_a"][j] == pytest.approx(0.768, abs=0.002)
    assert e["least_hover_current_a"] < 0.95 * e["hover_current_a"][j]


# --- Tables 1 and 2 -----------------------------------------------------------------------------

@pytest.mark.parametrize("key,turns,mean_d,wire,paper_ohm,ohm,temp_c,bare_mm", [
    ("table1", 442, 0.013, 0.33e-3, 4.7, 3.639, 94.2, 0.2904),
    ("table2", 960, 0.023, 0.50e-3, 7.5, 6.091, 78.9, 0.4506)])
def test_tables_resistance_against_the_print(doc, key, turns, mean_d, wire, paper_ohm, ohm,
                                             temp_c, bare_mm):
    """R = rho_Cu(20 C) N pi (D + d)/2 / (pi d_c^2 / 4), rho = 1.7241e-8 Ohm m (the oracle: the
    numbers typed here). A finding: the print is 29 % and 23 % above; it matches copper at
    94 C and 79 C, or a bare wire of 0.290 and 0.451 mm (the printed diameters read as the
    enamelled ones)."""
    t = doc[key]
    r = 1.7241e-8 * turns * math.pi * mean_d / (math.pi * wire ** 2 / 4)
    assert t["resistance_ohm"] == pytest.approx(r, rel=1e-6)
    assert t["resistance_ohm"] == pytest.approx(ohm, abs=0.002)
    assert t["paper_ohm"] == paper_ohm
    assert t["resistance_ohm"] < 0.85 * paper_ohm  # the mismatch
    assert t["matching_copper_temperature_c"] == pytest.approx(temp_c, abs=0.2)
    assert t["matching_bare_wire_d_mm"] == pytest.approx(bare_mm, abs=5e-4)
    r_hot = r * (1 + 0.00393 * (t["matching_copper_temperature_c"] - 20))
    assert r_hot == pytest.approx(paper_ohm, rel=1e-6)


def test_tables_masses_and_hover_power(doc):
    """NdFeB 7.5 g/cm^3: Ø4 x 6 mm 0.565 g, Ø10 x 10 mm 5.89 g, 29.2 g for the 14 (13 % of the
    body); copper 8.89 g/cm^3: 13.7 g and 121 g per coil; the hover power of the four
    levitating coils at the trim 0.768 A: 17.7 W with the printed 7.5 Ohm, 14.4 W with the
    computed 6.09 Ohm, 24.3 W at the printed 0.9 A."""
    assert doc["table1"]["magnet_mass_g"] == pytest.approx(7.5 * math.pi * 0.2 ** 2 * 0.6,
                                                           rel=1e-6)
    assert doc["table2"]["magnet_mass_g"] == pytest.approx(7.5 * math.pi * 0.5 ** 2 * 1.0,
                                                           rel=1e-6)
    t = doc["tables"]
    assert t["magnets_total_g"] == pytest.approx(29.22, abs=0.01)
    assert doc["table1"]["copper_mass_g"] == pytest.approx(13.73, abs=0.01)
    assert doc["table2"]["copper_mass_g"] == pytest.approx(121.08, abs=0.01)
    h = t["hover"]
    trim = magnetics.hover_trim_current_a(DEFAULT)
    assert h["trim_current_a"] == pytest.approx(trim, rel=1e-6)
    assert h["power_w"] == pytest.approx(4 * trim ** 2 * 7.5, rel=1e-6)
    assert h["power_w"] == pytest.approx(17.70, abs=0.01)
    assert h["power_w_computed_resistance"] == pytest.approx(14.37, abs=0.01)
    assert h["power_w_at_paper_current"] == pytest.approx(24.3, abs=1e-6)


# --- Fig. 13, 15: the experiments, reused -------------------------------------------------------

def test_fig13_is_the_reproduce_experiment_with_its_series(doc):
    """The identified frequency is ``paper.free_oscillation``'s (the same experiment); the
    coaxial model is within 3 % of the measured 5.20 Hz, the layered dipole 10 % below."""
    z = doc["fig13"]["axes"]["z"]
    ref = paper.free_oscillation("z")
    assert z["freq_hz"] == pytest.approx(ref["freq_hz"], rel=1e-5)
    assert z["freq_hz"] == pytest.approx(5.20, rel=0.03)
    assert z["freq_hz_layered"] == pytest.approx(0.9 * 5.20, rel=0.02)
    assert z["value"][0] == pytest.approx(10.0, rel=0.01)  # 10 um, released
    assert len(z["t_s"]) == len(z["value"]) == len(z["value_layered"])


def test_fig15_matches_the_papers_figures_and_reproduce(doc):
    """The I-PD settles in about the paper's 100 ms (<= 110 ms, the project's bound), within
    +-1.2 um on x, y, z; the model-based law in <= 30 ms; the I-PD's x step is
    ``closed_loop.step_response``'s (reproduce's Fig. 15 row)."""
    f = doc["fig15"]
    for axis, row in f["axes"].items():
        assert 80.0 <= row["ipd"]["settling_ms"] <= 110.0, axis
        assert row["lqg"]["settling_ms"] <= 30.0, axis
        if row["unit"] == "um":
            assert row["ipd"]["precision"] <= 1.2, axis
        assert row["ipd"]["t_ms"][0] < 0 < row["ipd"]["t_ms"][-1]
    ref = closed_loop.step_response("x")
    assert f["axes"]["x"]["ipd"]["settling_ms"] == pytest.approx(ref["settling_ms"], abs=1e-3)
