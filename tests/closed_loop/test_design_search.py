"""``maglev design`` (issue 33 item 4): the design search for the paper's request, its candidates
re-computed independently (the coaxial force with the default quadrature, the resistance as
rho L / A, the 3-D stiffness), the paper's design at its known hover current, the exits 1 and 2,
determinism."""

import contextlib
import io
import itertools
import json
import math

import pytest

from maglev_description.machine import DEFAULT, G0, Magnet, Solenoid
from maglev_experiments import design_search as ds, paper
from maglev_sim import magnetics, off_axis
from maglev_tools import cli, design_verb

MM = 1e-3
RHO_CU = 1.7241e-8  # annealed copper at 20 C [Ohm m]
NDFEB = 7500.0  # kg/m^3
#: the paper's body without its four Ø10 x 10 mm levitating magnets [kg]
PAPER_MASS = 0.22 - 4 * NDFEB * math.pi * 0.005 ** 2 * 0.010
#: Table 2's winding: 960 turns of 0.5 mm in (30 - 16)/2 x 40 mm
FILL = 960 * 0.5 ** 2 / (7.0 * 40.0)
SMALL = dict(popsize=5, maxiter=12, divisions=2, workers=1)


def crit(c):
    return (c["force_per_amp_n_per_a"], c["force_per_magnet_mass_n_per_kg_a"],
            -c["hover_power_w"])


def better_or_equal_everywhere_and_better_once(a, b):
    ka, kb = crit(a), crit(b)
    return all(x >= y for x, y in zip(ka, kb)) and any(x > y for x, y in zip(ka, kb))


class parser:
    """`maglev design ARGS` parsed as the command parses it (maglev_tools.cli: a negative
    quantity with a unit after an option, "--offset -15mm", is that option's value)."""

    @staticmethod
    def parse_args(argv):
        return cli.build_parser().parse_args(cli.join_negative_values(["design", *argv]))


@pytest.fixture(scope="module")
def verb(tmp_path_factory):
    """The issue's example, `maglev design --mass M --offset -15mm --clearance 3mm
    --current-limit 2` with --json and --plot, run once (the default budget, one process):
    (exit code, its JSON, the plot's path)."""
    png = tmp_path_factory.mktemp("design") / "tradeoff.png"
    args = parser().parse_args(["--mass", f"{PAPER_MASS!r}kg", "--offset", "-15mm",
                                "--clearance", "3mm", "--current-limit", "2", "--workers", "1",
                                "--json", "--plot", str(png)])
    out, found = io.StringIO(), []
    search = ds.search

    def kept(request):  # the verb's own search, its result kept unrounded for the checks
        found.append(search(request))
        return found[-1]

    patch = pytest.MonkeyPatch()
    patch.setattr(ds, "search", kept)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            code = design_verb.run(args)
    finally:
        patch.undo()
    return code, json.loads(out.getvalue()), png, found[0]


@pytest.fixture(scope="module")
def full(verb):
    """The search's result for the paper's request (the one the verb printed), unrounded."""
    return verb[3]


def test_the_paper_request_is_the_paper_body_less_its_magnets():
    assert ds.paper_request().mass_kg == pytest.approx(PAPER_MASS, rel=1e-12)
    assert PAPER_MASS == pytest.approx(0.19644, abs=1e-5)


def test_the_pareto_set_is_non_empty_feasible_and_mutually_non_dominated(full):
    pareto = full["pareto"]
    assert 3 <= len(pareto) <= 16
    for a, b in itertools.permutations(pareto, 2):
        assert not better_or_equal_everywhere_and_better_once(a, b), (a["run"], b["run"])
    b = ds.Bounds()
    for c in pareto:
        assert c["feasible"] and c["hover_current_a"] <= 2.0
        assert c["clearance_mm"] >= 3.0 - 1e-9
        assert c["magnet_d_mm"] <= c["inner_d_mm"] - 6.0 + 1e-9
        for key, (lo, hi) in (("outer_d_mm", b.outer_d_m), ("inner_d_mm", b.inner_d_m),
                              ("length_mm", b.length_m), ("magnet_d_mm", b.magnet_d_m),
                              ("magnet_length_mm", b.magnet_length_m)):
            assert lo / MM - 1e-9 <= c[key] <= hi / MM + 1e-9, key
        assert c["wire_d_mm"] * MM in ds.DEFAULT_WIRES_M
    # sorted by force per ampere, falling; the extremes of the three criteria are in it
    fa = [c["force_per_amp_n_per_a"] for c in pareto]
    assert fa == sorted(fa, reverse=True)
    runs = {c["run"] for c in pareto}
    assert {"max F/m", "min P"} <= runs


def test_each_member_recomputed_independently(full):
    """N from Table 2's fill, the force from coaxial_force_per_amp (default quadrature), the
    resistance as rho L / A, the magnet's mass, the hover current and power."""
    for c in full["pareto"]:
        D, d, l = c["outer_d_mm"] * MM, c["inner_d_mm"] * MM, c["length_mm"] * MM
        dw, Dm, lm = c["wire_d_mm"] * MM, c["magnet_d_mm"] * MM, c["magnet_length_mm"] * MM
        n = round(FILL * (D - d) / 2 * l / dw ** 2)
        assert c["turns"] == n
        sol = Solenoid("t", D, d, l, n, 1.0, dw)
        mag = Magnet("t", Dm, lm)
        f = float(magnetics.coaxial_force_per_amp(-0.015, sol, mag)[0])
        assert c["force_per_amp_n_per_a"] == pytest.approx(f, rel=1e-9)
        r = RHO_CU * n * math.pi * (D + d) / 2 / (math.pi * dw ** 2 / 4)
        assert c["resistance_ohm"] == pytest.approx(r, rel=1e-12)
        m = NDFEB * math.pi * (Dm / 2) ** 2 * lm
        assert c["force_per_magnet_mass_n_per_kg_a"] == pytest.approx(f / m, rel=1e-9)
        i0 = (PAPER_MASS + 4 * m) * G0 / (4 * f)
        assert c["hover_current_a"] == pytest.approx(i0, rel=1e-9)
        assert c["hover_power_w"] == pytest.approx(4 * i0 * i0 * r, rel=1e-9)
        assert c["radial_stiffness_n_per_m"] == pytest.approx(-c["axial_stiffness_n_per_m"] / 2)


def test_the_stiffness_of_one_member_against_the_3d_computation(full):
    c = max(full["pareto"], key=lambda c: abs(c["axial_stiffness_per_amp_n_per_m_a"]))
    sol = Solenoid("t", c["outer_d_mm"] * MM, c["inner_d_mm"] * MM, c["length_mm"] * MM,
                   c["turns"], 1.0, c["wire_d_mm"] * MM)
    mag = Magnet("t", c["magnet_d_mm"] * MM, c["magnet_length_mm"] * MM)
    k_z = off_axis.axial_stiffness_per_amp(sol, mag, -0.015)
    k_r = off_axis.radial_stiffness_per_amp(sol, mag, -0.015)
    i0 = c["hover_current_a"]
    assert c["axial_stiffness_n_per_m"] == pytest.approx(k_z * i0, rel=1e-2)
    assert c["radial_stiffness_n_per_m"] == pytest.approx(k_r * i0, rel=1e-2)


def test_the_paper_design_evaluates_to_its_known_hover_current(full):
    paper = full["paper"]
    assert paper["turns"] == 960 and paper["total_mass_kg"] == pytest.approx(0.22, rel=1e-12)
    assert paper["hover_current_a"] == pytest.approx(magnetics.hover_trim_current_a(DEFAULT),
                                                     rel=1e-9)
    assert paper["hover_current_a"] == pytest.approx(0.768, abs=1e-3)
    assert paper["resistance_ohm"] == pytest.approx(
        RHO_CU * 960 * math.pi * 0.023 / (math.pi * 0.5e-3 ** 2 / 4), rel=1e-12)  # 6.09 ohm
    assert paper["hover_power_w"] == pytest.approx(14.37, abs=0.01)
    # the axial stiffness per ampere against the 3-D computation (Fig. 11: -71.95 N/(m A))
    k_z = off_axis.axial_stiffness_per_amp(DEFAULT.levitating_solenoid,
                                           DEFAULT.levitating_magnet, -0.015)
    assert paper["axial_stiffness_per_amp_n_per_m_a"] == pytest.approx(k_z, rel=1e-3)
    # placed on the trade-off: the candidates said to dominate it do, by the test's comparison
    dom = paper["dominated_by"]
    pareto = full["pareto"]
    assert dom == [i for i, c in enumerate(pareto)
                   if better_or_equal_everywhere_and_better_once(c, paper)]
    assert dom and not paper["dominates"]
    text = ds.format_table(full)
    assert "paper" in text and "dominated by #" in text


def test_the_search_is_deterministic_in_and_across_processes():
    a = ds.search_json(ds.DesignRequest(mass_kg=PAPER_MASS, **SMALL))
    b = ds.search_json(ds.DesignRequest(mass_kg=PAPER_MASS, **SMALL))
    c = ds.search_json(ds.DesignRequest(mass_kg=PAPER_MASS, **dict(SMALL, workers=2)))
    assert a == b == c
    json.dumps(a, allow_nan=False)


def test_the_verb_prints_the_issues_example_and_its_json(verb):
    """`maglev design --mass M --offset -15mm --clearance 3mm --current-limit 2`: exit 0, the
    request as given (the offset's sign and units read), its JSON the search's result, the
    plot written."""
    code, doc, png, found = verb
    assert code == 0 and doc == paper.plain(found, significant=8)
    req = doc["request"]
    assert req["mass_kg"] == pytest.approx(PAPER_MASS, rel=1e-7)
    assert (req["offset_mm"], req["clearance_mm"], req["current_limit_a"]) == (-15, 3, 2)
    assert png.stat().st_size > 10000
    assert "non-dominated" in ds.format_table(doc)


def test_an_impossible_mass_exits_1_with_the_reason(capsys):
    args = parser().parse_args(["--mass", "60kg", "--offset", "-15mm", "--clearance", "3mm",
                                "--current-limit", "2", "--workers", "1"])
    assert design_verb.run(args) == 1
    err = capsys.readouterr().err
    assert "no design within the bounds lifts a 60 kg body" in err
    assert "at 2 A: the best needs" in err
    with pytest.raises(ds.InfeasibleError, match="best needs"):
        ds.search(ds.DesignRequest(mass_kg=60.0, **SMALL))


@pytest.mark.parametrize("argv, named", [
    (["--mass", "-1kg"], "mass = -1.0 kg"),
    (["--mass", "0g"], "mass = 0.0 kg"),
    (["--mass", "nan"], "'nan'"),
    (["--current-limit", "inf"], "'inf'"),
    (["--offset", "1e999mm"], "offset = inf m"),
    (["--clearance", "-3mm"], "clearance = -3 mm"),
    (["--clearance", "20mm"], "clearance = 20 mm"),
    (["--magnet-length", "0mm:30mm"], "magnet length l_m bounds = 0 mm .. 30 mm"),
    (["--outer-d", "10mm:-60mm"], "outer diameter D bounds"),
    (["--inner-d", "6mm:70mm"], "d must stay below D"),
    (["--inner-d", "61mm:62mm"], "d must stay below D"),
    (["--wires", "0.25,-0.5mm"], "-0.5 mm"),
    (["--offset", "-15furlong"], "furlong"),
])
def test_a_malformed_request_exits_2_naming_the_value(argv, named, capsys):
    assert design_verb.run(parser().parse_args(argv)) == 2
    err = capsys.readouterr().err
    assert named in err and "invalid" in err


def test_the_request_validates_itself():
    with pytest.raises(ValueError, match="clearance = 25 mm is invalid: must be > 0 and < 19"):
        ds.DesignRequest(mass_kg=0.2, clearance_m=0.025)
    with pytest.raises(ValueError, match="inner_d_m"):
        ds.Design(0.016, 0.030, 0.04, 5e-4, 0.01, 0.01)
    assert parser().parse_args(["--offset", "-15mm"]).offset == "-15mm"
