"""``maglev reproduce``: the figures of Table 3, Eq. 53-58 and Fig. 13 within the issue's bands."""

import json
import math
import subprocess
import sys

import pytest


DESIGN_DEFAULT = {  # docs/physics.md section 3
    "x": (0.0992, -532.727, 0.5636), "y": (0.1488, -532.727, 0.5636),
    "z": (1.2562, 1045.455, 3.2045), "roll": (0.5199, 407.898, 43.870),
    "pitch": (0.5199, 407.898, 43.870), "yaw": (0.0360, -412.997, 10.490)}
PRINTED = {  # Eq. 53-58 as printed
    "x": (0.0, -532.727, 0.564), "y": (-0.050, -532.727, 0.564), "z": (1.256, 1045.455, 3.205),
    "roll": (0.490, 407.898, 43.870), "pitch": (0.490, 407.898, 43.870),
    "yaw": (0.0399, -457.672, 11.625)}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """`maglev reproduce --json --figures DIR --report DIR2`, run once: (its JSON, DIR, DIR2)."""
    figures = tmp_path_factory.mktemp("figures")
    page_dir = figures / "report"
    out = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "reproduce", "--json",
                          "--figures", str(figures), "--report", str(page_dir)],
                         capture_output=True, text=True, check=True, timeout=240).stdout
    return json.loads(out), figures, page_dir


@pytest.fixture(scope="module")
def doc(reproduced):
    return reproduced[0]


def test_actuator_constants_within_table3_bands(doc):
    a = doc["actuator"]
    assert a["K_iat"] == pytest.approx(0.705, rel=0.05)
    assert a["K_iac"] == pytest.approx(0.124, rel=0.08)
    assert a["K_at"] == pytest.approx(57.5, rel=0.10)
    assert a["K_rl"] == pytest.approx(29.3, rel=0.10)
    assert a["trim_current_a"] == pytest.approx(0.77, abs=0.01)


@pytest.mark.parametrize("preset,table,rel", [("default", DESIGN_DEFAULT, 0.005),
                                              ("paper", PRINTED, 1e-12)])
def test_linear_model_within_half_a_percent_and_the_printed_one_exactly(doc, preset, table, rel):
    """The corrected model (docs/physics.md section 3) within 0.5 %; the ``paper`` preset is
    the printed Eq. 53-58, digit for digit."""
    for axis, values in table.items():
        got = doc["linear_model"][preset][axis]
        for key, want in zip(("a1", "a0", "b0"), values):
            assert got[key] == pytest.approx(want, rel=rel, abs=1e-12), (preset, axis, key)


def test_free_oscillation_of_the_nonlinear_plant_matches_fig13_bands(doc):
    fo = doc["free_oscillation"]
    assert 4.9 <= fo["z"]["freq_hz"] <= 5.4
    assert 0.012 <= fo["z"]["damping_ratio"] <= 0.03
    for axis in ("roll", "pitch"):
        assert 3.0 <= fo[axis]["freq_hz"] <= 3.4
        assert 0.008 <= fo[axis]["damping_ratio"] <= 0.02


def test_reproduce_json_command_prints_the_interface_schema(reproduced):
    """--json: the schema of docs/interface.md, with design_study; --figures DIR: one PNG per
    figure of the paper (and two more) in DIR; --report DIR: one page that shows each of them,
    the tables beside the paper's values and the twelve misprints."""
    doc, tmp_path, page_dir = reproduced
    ds = doc["design_study"]
    assert {"fig8", "fig9a", "fig10a", "table1", "table2", "fig11"} <= set(ds)
    assert ds["table1"]["paper_ohm"] == 4.7 and ds["table2"]["paper_ohm"] == 7.5
    assert len(ds["fig9a"]["l_m_mm"]) == len(ds["fig9a"]["peak_force_n"]) == 5
    f11 = ds["fig11"]
    assert f11["z0_mm"] == -15 and len(f11["radial_force_n"]) == len(f11["current_a"])
    assert all(len(row) == len(f11["offset_mm"]) for row in f11["radial_force_n"])
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    for fig in ("fig08", "fig09a", "fig09b", "fig10a", "fig10b", "fig11", "fig13", "fig15"):
        assert f"{fig}.png" in pngs
    assert len(pngs) >= 9 and all((tmp_path / p).stat().st_size > 10_000 for p in pngs)
    page = (page_dir / "README.md").read_text()
    for png in pngs:
        assert f"]({png})" in page and (page_dir / png).is_file(), png
    assert "0.705" in page and "5.20 Hz" in page and "4.7" in page  # the paper's own values
    for number in range(1, 13):
        assert f"\n| {number} | " in page, number
    assert set(doc["actuator"]) == {"K_iat", "K_at", "K_rl", "K_iac", "trim_current_a"}
    assert set(doc["linear_model"]) == {"default", "paper"}
    for preset in doc["linear_model"].values():
        assert set(preset) == set(DESIGN_DEFAULT)
    assert set(doc["free_oscillation"]) == {"z", "roll", "pitch"}
    assert set(doc["step_response"]) == set(DESIGN_DEFAULT)
    for m in doc["step_response"].values():
        assert {"step", "rise_ms", "settling_ms", "overshoot_pct", "precision",
                "precision_true"} <= set(m)


def test_reproduce_table_shows_the_papers_values_beside_ours(doc):
    """Each actuator constant's line carries the computed value and Table 3's; the linear
    model's yaw line the corrected a0 and the printed one; Fig. 13's measured 5.20 Hz."""
    out = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "reproduce"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    lines = out.splitlines()
    a = doc["actuator"]
    for key, digits, printed in (("K_iat", 4, "0.705"), ("K_at", 2, "57.5"),
                                 ("K_rl", 2, "29.3"), ("K_iac", 3, "0.124")):
        line = next(ln for ln in lines if ln.strip().startswith(key + " "))
        assert f"{a[key]:.{digits}f}" in line and printed in line.split()[-1], line
    yaw = next(ln for ln in lines if ln.startswith("  yaw ") and "|" in ln)
    assert f"{doc['linear_model']['default']['yaw']['a0']:.4f}" in yaw and "-457.6720" in yaw
    assert "5.20 Hz" in out
    # Table 1's coil: copper at 20 C (1.7241e-8 ohm m), 442 turns of 0.33 mm wire on a mean
    # diameter of (18 + 8) / 2 mm, beside the printed 4.7 ohm
    r = 1.7241e-8 * 442 * math.pi * 0.013 / (math.pi * (0.33e-3 / 2) ** 2)
    table1 = next(ln for ln in lines if ln.strip().startswith("Table 1 "))
    assert f"{r:.2f}" in table1.split() and "4.7" in table1.split(), table1
