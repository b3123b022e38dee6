"""`maglev demo --lockstep`: the main job end to end with real node processes. It exits 0, and
leaves a bag that the independent `rosbags` library opens and decodes, with every stack topic at
the control rate (one message per plant step), the step table and the PNG."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "demo", "--lockstep",
                        "--hold", "0.3", "-o", str(out)], capture_output=True, text=True,
                       timeout=500)
    assert r.returncode == 0, r.stdout + r.stderr
    (bag,) = [p for p in out.iterdir() if p.is_dir()]
    return r.stdout, bag


def test_demo_prints_the_step_table_beside_the_paper(demo):
    stdout, _ = demo
    assert "Step responses of the running stack" in stdout
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        assert sum(line.split()[:1] == [axis] for line in stdout.splitlines()) >= 2


def test_demo_steps_meet_the_fig15_targets_of_the_offline_loop(demo):
    _, bag = demo
    report = json.loads((bag / "demo.json").read_text())
    assert len(report["steps"]) == 12
    for row in report["steps"]:  # tests/closed_loop/test_step_response.py's targets
        assert row["settling_ms"] <= 110.0, row
        assert row["overshoot_pct"] <= 2.0, row
        assert 30.0 <= row["rise_ms"] <= 80.0, row


def test_demo_bag_opens_with_rosbags_and_every_stack_topic_is_at_control_rate(
        demo, cycle_counts):
    _, bag = demo
    counts, decoded, total = cycle_counts(bag)
    assert decoded == total
    truth = counts["/maglev/pose/truth"]
    assert truth > 4000  # 1 s lift-off + 12 holds of 0.3 s + landing, at 1 ms per step
    for topic, n in counts.items():  # one message per cycle on each: none lost
        assert abs(n - truth) <= 3, (topic, counts)


def test_demo_writes_the_png_next_to_the_bag(demo):
    _, bag = demo
    png = bag / f"{bag.name}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
