"""`maglev faults` in lockstep, with real node processes: a part of the matrix (one row of each
kind: a z and a lateral sensor, a lift and a centering coil, both coil modes, the flood, the
set-point, the lost clock; `maglev faults` plays every sensor and coil) on one stack. Every row
is detected, named at ERROR, within the current limit, lands under control or stays up, and
levitates again once the fault is cleared; the bounds are the faults issue's: touchdown at
<= 20 mm/s and <= 1/5 of the free-fall drop sqrt(2 g h) from the levitation height."""

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(600)

ROWS = ["hall z1 dead", "hall z2 jump", "hall x1 noisy", "hall y1 stuck", "coil B stuck",
        "coil E open", "coil G open", "malformed messages", "set-point beyond range",
        "/clock lost"]  # in the matrix's order
FREE_FALL_MM_S = math.sqrt(2 * 9.81 * 1.5e-3) * 1e3  # from 1.5 mm above the stops


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "faults", "--json",
                        "--only", *ROWS, "-o", str(out)], capture_output=True, text=True,
                       timeout=550)
    result = json.loads(r.stdout)
    for row in result["faults"]:
        print(f"[measured] {row['name']}: detected after {row['detection_ms']} ms, "
              f"{row['landing']}, on the stops after {row['touchdown_ms']} ms at "
              f"{row['impact_velocity_mm_s']} mm/s, "
              f"{row['max_lateral_um']} um lateral, {row['max_current_a']} A")
    return r, result


def test_the_matrix_exits_0_with_every_row_met(matrix):
    r, result = matrix
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert result["clock"] == "plant" and result["passed"]
    assert [row["name"] for row in result["faults"]] == ROWS


def test_every_fault_is_detected_within_bounds_and_recovered(matrix):
    _, result = matrix
    # the run's own uncontrolled drop from the levitation height lands at the free-fall
    # speed sqrt(2 g h) of the 1.5 mm to the stops (the contact spring takes a few %)
    assert result["drop_impact_velocity_mm_s"] == pytest.approx(FREE_FALL_MM_S, rel=0.05)
    for row in result["faults"]:
        assert row["detected"] and row["recovered"] and row["crashes"] == 0, row
        assert row["max_current_a"] <= 2.0 + 1e-9, row  # the controller's current limit
        assert row["landing"] in ("controlled", "levitated"), row
        if row["impact_velocity_mm_s"] is not None:
            assert row["impact_velocity_mm_s"] <= min(20.0, FREE_FALL_MM_S / 5), row


def test_sensor_faults_land_and_lost_coils_hold(matrix):
    _, result = matrix
    rows = {row["name"]: row for row in result["faults"]}
    for name in ROWS[:4]:  # a failed sensor: a controlled landing, never staying up blind
        assert rows[name]["landing"] == "controlled", rows[name]
    assert rows["hall z1 dead"]["detection_ms"] <= 1.0  # the first sample at the rail
    # the landing's length is the controller's fault_landing parameter for the sensor's
    # direction (0.5 s vertical, 0.15 s lateral: an unobserved lateral axis drifts off quickly):
    # on the stops after more than half of it (a descent, not a drop) and within it plus the
    # loop's lag behind the ramp (at most its settling time, 100 ms by Fig. 15) after detection
    for name, duration_ms in (("hall z1 dead", 500), ("hall z2 jump", 500),
                              ("hall x1 noisy", 150), ("hall y1 stuck", 150)):
        row = rows[name]
        landed_ms = row["touchdown_ms"] - row["detection_ms"]
        assert duration_ms / 2 < landed_ms <= duration_ms + 100, row
    assert rows["hall y1 stuck"]["detection_ms"] <= 11.0  # ten equal outputs in a row
    assert rows["hall y1 stuck"]["max_lateral_um"] < 200  # well inside the +-1 mm range
    for name in ("coil G open", "coil B stuck", "coil E open"):  # 13 coils hold the body
        assert rows[name]["landing"] == "levitated", rows[name]
    assert "13 coils left" in rows["coil G open"]["reaction"]
    assert "refused" in rows["set-point beyond range"]["reaction"]
    assert "/clock" in rows["/clock lost"]["reaction"]
