"""`maglev faults --realtime`, process faults, with real node processes on wall time: a node
killed while the body holds is named by another node, the currents never exceed the limit, no
other node crashes, and once the harness has restarted it (and re-activated the driver)
`levitate` succeeds again without restarting anything else; at the end every node, restarted
ones too, exits 0 when stopped with SIGINT. A killed controller leaves the
driver's watchdog to ramp the currents to zero: the body drops (its touchdown speed is
reported, bounded by free fall from the levitation height, sqrt(2 g h))."""

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(600)

ROWS = ["controller killed", "driver killed", "plant killed"]
FREE_FALL_MM_S = math.sqrt(2 * 9.81 * 1.52e-3) * 1e3


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults_rt")
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "faults", "--realtime",
                        "--json", "--only", *ROWS, "-o", str(out)], capture_output=True,
                       text=True, timeout=550)
    result = json.loads(r.stdout)
    for row in result["faults"]:
        print(f"[measured] {row['name']}: named after {row['detection_ms']} ms by "
              f"{row['reaction'][:80]!r}; {row['landing']} at {row['impact_velocity_mm_s']} "
              "mm/s")
    return r, result


def test_every_process_fault_is_met_and_recovered(matrix):
    r, result = matrix
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert result["clock"] == "wall"
    rows = {row["name"]: row for row in result["faults"]}
    assert sorted(rows) == sorted(ROWS + ["stack stopped"])  # then every node exits cleanly
    for row in rows.values():
        assert row["detected"] and row["recovered"] and row["crashes"] == 0, row
        assert row["max_current_a"] <= 2.0 + 1e-9, row


def test_each_death_is_named_by_the_node_that_sees_it(matrix):
    _, result = matrix
    rows = {row["name"]: row for row in result["faults"]}
    assert rows["controller killed"]["reaction"].startswith("/maglev/driver")  # its watchdog
    assert "watchdog" in rows["controller killed"]["reaction"]
    # no samples: no commands; the driver's 20 ms watchdog or the controller's 50 ms stale check,
    # whichever sees it first
    assert rows["plant killed"]["reaction"].startswith(("/maglev/driver", "/maglev/controller"))
    assert rows["driver killed"]["reaction"].startswith("/maglev/controller")


def test_a_dead_controller_drops_the_body_no_faster_than_free_fall(matrix):
    _, result = matrix
    row = {r["name"]: r for r in result["faults"]}["controller killed"]
    assert row["landing"] == "dropped"
    assert 0 < row["impact_velocity_mm_s"] <= FREE_FALL_MM_S * 1.05
