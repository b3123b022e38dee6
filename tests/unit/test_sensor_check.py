"""Hall-sensor fault detection (maglev_control.sensor_check) and the degraded estimate that
lets the body land (Controller.substitute). Each fault is found from what the one sensor shows,
within the time its statistics need; a healthy, noisy sensor on a moving body is never flagged;
the substitute for a failed sensor is the output it would have had, wherever the motions it
alone could see follow the reference."""

import numpy as np
import pytest

from maglev_control.controller import Controller
from maglev_control.sensor_check import SensorCheck
from maglev_description.machine import DEFAULT
from maglev_sim import hall_faults
from maglev_sim.plant import Plant, PlantConfig

NAMES = DEFAULT.sensor_names
RAIL = DEFAULT.hall.rail_v
SIGMA = DEFAULT.hall.noise_sigma_v


def flight(n, seed=0):
    """n samples of six sensors on a body that moves as in the demo: a 100 um step (10 V/mm)
    with a 50 ms smooth transition every 250 ms, plus the chain's noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    phase = (t % 0.5) / 0.05
    s = np.clip(phase, 0, 1)
    smooth = s ** 3 * (10 - 15 * s + 6 * s ** 2)
    up = ((t // 0.5) % 2 == 0)
    x = np.where(up, smooth, 1 - smooth) * 100e-6
    base = np.outer(x * 1e4, np.ones(len(NAMES))) * np.array([1, -1, 0.5, 1, -0.7, 0.3])
    return base + SIGMA * rng.standard_normal((n, len(NAMES)))


def detect(stream, flying=True, start=0, **kw):
    """(sample, sensor, kind) of every fault found, from sample ``start`` on."""
    chk = SensorCheck(NAMES, RAIL, 1e-6, SIGMA, **kw)
    out = []
    for k, v in enumerate(stream):
        for i, kind in chk.update(np.ascontiguousarray(v), flying):
            out.append((k - start, i, kind))
    return out, chk


def inject(stream, sensor, mode, at, seed=5):
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=seed)
    out = []
    for k, v in enumerate(stream):
        if k == at:
            f.set(NAMES[sensor], mode)
        out.append(f.publish(v))
    return np.array(out)


def test_a_healthy_noisy_sensor_on_a_moving_body_is_never_flagged():
    found, _ = detect(flight(60000))  # a minute of flight, 360000 samples of six sensors
    assert found == []


@pytest.mark.parametrize("mode, kind, within", [
    ("dead", "rail", 0),     # the first faulty sample is at the rail
    ("jump", "jump", 0),     # 0.5 V in one period: twice the threshold
    ("stuck", "stuck", 9),   # 10 equal outputs: the held one and 9 repeats
    ("noisy", "noisy", 20),  # the mean square over ~32 samples passes 16x its healthy value
])
def test_each_fault_is_found_on_its_own_sensor_within_what_its_statistic_needs(
        mode, kind, within):
    at = 3000
    stream = inject(flight(4000), 4, mode, at)
    found, chk = detect(stream, start=at)
    assert found, mode
    k, i, got = found[0]
    assert (i, got) == (4, kind)
    assert 0 <= k <= within, found[:3]
    assert {f[1] for f in found} == {4}  # no other sensor
    assert "y1" in chk.describe(4)


def test_the_noise_and_jump_checks_wait_for_the_body_to_fly():
    stream = inject(flight(2000), 0, "jump", 1000)
    assert detect(stream, flying=False)[0] == []  # on the stops: a landing's impact is no jump
    stuck = inject(flight(2000), 0, "stuck", 1000)
    assert detect(stuck, flying=False)[0][0][1:] == (0, "stuck")  # stuck shows at rest too


def test_without_the_chains_noise_nothing_is_called_stuck_or_noisy():
    still = np.zeros((200, len(NAMES)))
    chk = SensorCheck(NAMES, RAIL, 1e-6, 0.0)
    assert all(chk.update(v, True) == [] for v in still)


def test_a_fault_is_latched_until_cleared():
    chk = SensorCheck(NAMES, RAIL, 1e-6, SIGMA)
    v = np.zeros(len(NAMES))
    v[2] = RAIL
    assert chk.update(v, True) == [(2, "rail")]
    assert chk.update(v, True) == []  # found again, but not new
    assert list(chk.faulty) == [2]
    chk.clear()
    assert chk.update(v, True) == [(2, "rail")]


@pytest.mark.parametrize("failed", [[0], [3], [4, 5]])
def test_the_substitute_is_the_output_the_failed_sensor_would_have(failed):
    """A body that moved in translation only (the map is exact there) with its reference at
    the same place: whatever the failed sensors publish, the substitutes are their true
    outputs."""
    c = Controller()
    q = np.array([30e-6, -20e-6, -100e-6, 0, 0, 0])
    plant = Plant(config=PlantConfig(noise=False))
    plant.reset(pose=q)
    true = plant.hall_voltages()  # what the simulated sensors publish there
    c.state.reference[:] = q
    c.fail_sensors(failed)
    bad = true.copy()
    bad[failed] = [17.9, -3.0][: len(failed)] if len(failed) == 2 else 17.9
    got = c.substitute(bad)
    np.testing.assert_allclose(got, true, rtol=0, atol=1e-9)  # 1e-9 V = 0.1 nm
    assert (got[[k for k in range(6) if k not in failed]] == bad[
        [k for k in range(6) if k not in failed]]).all()


def test_the_healthy_sensors_keep_their_say():
    """z1 failed, the body 50 um below its reference and tilted: the pose the loops get
    reproduces every healthy sensor's output (what they measure is what the loops act on), and
    it errs from the truth only by the part of the offset from the reference that they cannot
    see (no more than the offset)."""
    c = Controller()
    q = np.array([10e-6, -5e-6, -150e-6, 2e-4, -1e-4, 0.0])
    ref = np.array([0, 0, -100e-6, 0, 0, 0])
    c.state.reference[:] = ref
    c.fail_sensors([0])
    healthy = c.estimator.voltages_from_pose(q)
    est = c.estimator.estimate(c.substitute(healthy))
    assert est.ok
    again = c.estimator.voltages_from_pose(est.pose)
    np.testing.assert_allclose(again[1:], healthy[1:], rtol=0, atol=2e-5)  # 2 nm of gap
    assert np.linalg.norm((est.pose - q)[:3]) <= np.linalg.norm((ref - q)[:3])


def test_a_substitute_without_a_pose_is_no_sample_not_an_error():
    c = Controller()
    c.fail_sensors([0])
    v = c.estimator.voltages_from_pose(np.zeros(6))
    v[3] = RAIL  # another sensor dead as well: nothing to estimate from
    assert np.isnan(c.substitute(v)[0])
