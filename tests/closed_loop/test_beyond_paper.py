"""The model-based law's targets in the offline loop (the nonlinear plant, the paper's Hall
noise, one sample of delay, +-2 A; seeded, so every figure repeats): settling, overshoot,
precision of the true pose and of the estimate, saturation, the payload, the robustness cases,
the margins, and the design's prediction against a long measured hold. The expected values
are the issue's targets and the physics (the estimation floor's closed form is in
tests/unit/test_lqg_design.py); the margins are checked by a second method, a sine injected at
the plant input of the nonlinear loop."""

import math

import numpy as np
import pytest

from maglev_experiments import beyond_paper as B
from maglev_description.machine import AXIS_NAMES

#: The issue's targets of the precision of the true pose (um, urad).
PRECISION_TRUE = {"x": 0.30, "y": 0.22, "z": 0.15, "roll": 4.0, "pitch": 4.0, "yaw": 6.0}


@pytest.fixture(scope="module")
def table():
    return B.step_table(B.LAW)


@pytest.fixture(scope="module")
def ipd():
    return B.step_table("ipd")


def test_every_axis_settles_within_30_ms_three_times_faster_than_the_ipd(table, ipd):
    for a in AXIS_NAMES:
        assert table[a]["settling_ms"] <= 30.0, a
        assert ipd[a]["settling_ms"] >= 3.0 * table[a]["settling_ms"], a


def test_overshoot_is_within_1_percent(table):
    for a in AXIS_NAMES:
        assert table[a]["overshoot_pct"] <= 1.0, a


def test_precision_of_the_true_pose_and_of_the_estimate_meet_the_targets(table, ipd):
    for a in AXIS_NAMES:
        r = table[a]
        assert r["precision_true"] <= PRECISION_TRUE[a], a
        assert r["precision_true"] < ipd[a]["precision_true"], a  # quieter than the paper's
        assert r["estimate_error"] <= (0.3 if a in ("x", "y", "z") else 8.0), a


def test_precision_is_within_1_5_times_the_floor_where_the_floor_binds(table):
    for a in ("x", "y", "yaw"):
        assert table[a]["floor"] > 0.0, a
        assert table[a]["precision_true"] <= 1.5 * table[a]["floor"], a
    for a in ("z", "roll", "pitch"):
        assert table[a]["floor"] == 0.0, a


def test_no_cycle_saturates_and_no_coil_nears_the_limit(table):
    for a in AXIS_NAMES:
        assert table[a]["saturated_cycles"] == 0, a
        assert table[a]["peak_current_a"] < 2.0, a


def test_the_limit_of_each_move_is_below_the_settling(table):
    for a in AXIS_NAMES:
        assert 1.0 < table[a]["limit_ms"] < table[a]["settling_ms"], a


def test_a_10_g_payload_is_back_within_1_um_in_50_ms_and_faster_than_the_ipd():
    law, ipd = B.payload(B.LAW), B.payload("ipd")
    assert law["recovery_ms"] <= 50.0
    assert law["recovery_ms"] < ipd["recovery_ms"]
    assert law["peak_deviation_um"] < ipd["peak_deviation_um"]


def test_the_designs_precision_agrees_with_a_5_s_hold_within_20_percent():
    for a, row in B.predicted(hold_s=5.0).items():
        assert row["measured_precision_true"] == pytest.approx(row["precision_true"],
                                                               rel=0.20), a


def test_every_perturbed_plant_stays_stable_and_settles_within_60_ms():
    r = B.robustness()
    assert r["cases"] == 11
    assert r["all_stable"], [row for row in r["rows"] if not row["stable"]]
    assert r["worst_settling_ms"] <= 60.0, r["worst_case"]


def test_margins_of_the_law_meet_the_targets_and_the_ipds_are_reported():
    law, ipd = B.model_margins(B.LAW), B.model_margins("ipd")
    for a in AXIS_NAMES:
        assert law[a]["phase_deg"] >= 35.0, a
        assert law[a]["gain_db"] >= 6.0, a  # two-sided on x, y, yaw
        for f in ("move", "load"):  # the quick filters keep margins too
            assert law[a][f"{f}_phase_deg"] >= 35.0 and law[a][f"{f}_gain_db"] >= 6.0, (a, f)
        assert 30.0 <= ipd[a]["phase_deg"] <= 35.0, a  # docs/physics.md s. 6.4: about 31 deg
    for a in ("x", "y", "yaw"):  # open-loop unstable: a lower margin exists
        assert math.isfinite(law[a]["lower_db"]), a


@pytest.mark.parametrize("law,axis", [("lqg", "x"), ("lqg", "z"), ("lqg", "yaw"),
                                      ("ipd", "x"), ("ipd", "roll")])
def test_a_sine_sweep_on_the_nonlinear_loop_finds_the_models_margins(law, axis):
    """Within 1 dB and 5 deg (the issue's bound; they agree far closer)."""
    model = B.model_margins(law)[axis]
    swept = B.sweep_margins(law, axis)
    assert swept["phase_deg"] == pytest.approx(model["phase_deg"], abs=5.0)
    for key in ("upper_db", "lower_db"):
        if math.isinf(model[key]):
            assert math.isinf(swept[key])
        else:
            assert swept[key] == pytest.approx(model[key], abs=1.0), key
    if math.isinf(model["lower_db"]):
        # no lower margin: measured on the nonlinear loop, below the crossover (|L| > 1) L
        # never comes near the negative real axis (the sweep's own search is the model's)
        for w in np.geomspace(10.0, 0.9 * model["crossover_rad_s"], 4):
            lw = B.sweep_response(law, axis, w)
            assert abs(lw) > 1.0 and abs(math.degrees(np.angle(lw))) < 160.0, (w, lw)
