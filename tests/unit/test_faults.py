"""Injected faults: Hall sensors (maglev_sim.hall_faults, the plant's ``fault.hall.*``) and amplifier
channels (maglev_driver.amplifier, the driver's ``fault.coil.*``). Each mode publishes what its
physical failure would: a stuck sensor repeats its last healthy output, a dead one sits at the
+ rail, a noisy one has ten times the chain's sigma, a jump adds 0.5 V; an open coil delivers
0 A, a stuck amplifier holds its current. A fault changes nothing else: the other sensors and
the chain's own noise draws are those of the run without it."""

import math

import numpy as np
import pytest

from maglev_description.machine import DEFAULT
from maglev_driver.amplifier import AmplifierConfig, SimulatedAmplifierBank
from maglev_sim import hall_faults

NAMES = DEFAULT.sensor_names
RAIL = DEFAULT.hall.rail_v
SIGMA = DEFAULT.hall.noise_sigma_v


def healthy_stream(n, seed=1):
    """Six sensors near 1 V with the chain's noise."""
    rng = np.random.default_rng(seed)
    return 1.0 + SIGMA * rng.standard_normal((n, len(NAMES)))


def run(f, stream):
    return np.array([f.publish(v) for v in stream])


def test_stuck_repeats_the_last_healthy_output_and_recovers():
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=0)
    v = healthy_stream(10)
    out = [f.publish(v[0]), f.publish(v[1])]
    f.set("z2", "stuck")
    out += [f.publish(v[k]) for k in range(2, 6)]
    f.set("z2", "none")
    out += [f.publish(v[k]) for k in range(6, 10)]
    out = np.array(out)
    assert (out[2:6, 1] == v[1, 1]).all()  # frozen at the sample before the fault
    assert (out[6:, 1] == v[6:, 1]).all()  # healthy again
    others = [0, 2, 3, 4, 5]
    assert (out[:, others] == v[:, others]).all()


def test_dead_sits_at_the_rail_and_jump_adds_half_a_volt():
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=0)
    f.set("x1", "dead")
    f.set("y2", "jump")
    v = healthy_stream(50)
    out = run(f, v)
    assert (out[:, 3] == RAIL).all()
    np.testing.assert_allclose(out[:, 5], v[:, 5] + 0.5, rtol=0, atol=1e-15)
    near_rail = np.full(len(NAMES), RAIL - 0.1)
    assert f.publish(near_rail)[5] == RAIL  # clipped at the rail as the amplifier is


def test_noisy_has_ten_times_the_chain_sigma():
    # independent Gaussian noises add in variance: on top of the chain's sigma the fault adds
    # sqrt(10^2 - 1) sigma, without it 10 sigma (the sampled checks below cannot tell 10.05
    # from 10 sigma; this can)
    assert hall_faults.extra_sigma(SIGMA, True) == pytest.approx(math.sqrt(99) * SIGMA,
                                                                 rel=1e-12)
    assert hall_faults.extra_sigma(SIGMA, False) == pytest.approx(10 * SIGMA, rel=1e-12)
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=3)
    f.set("z1", "noisy")
    v = healthy_stream(40000, seed=4)
    out = run(f, v)
    # the chain's noise (in v) and the fault's add: the output's noise about 1 V is 10 sigma
    s = np.std(out[:, 0] - 1.0)
    assert s == pytest.approx(10 * SIGMA, rel=0.02)
    # without the chain's noise the fault brings all of it
    g = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=3, chain_noise=False)
    g.set("z1", "noisy")
    out = run(g, np.ones((40000, len(NAMES))))
    assert np.std(out[:, 0] - 1.0) == pytest.approx(10 * SIGMA, rel=0.02)


def test_a_fault_leaves_the_other_sensors_and_the_seeded_draws_alone():
    """On the plant's own noisy samples: two plants of one seed, one of them published through
    a noisy z3. The other five sensors publish the same bits, the plants' noise streams stay
    in step (the fault draws from a generator of its own), and numpy's global one is
    untouched."""
    from maglev_sim.plant import Plant, PlantConfig

    p, q = Plant(config=PlantConfig(seed=5)), Plant(config=PlantConfig(seed=5))
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=5)
    f.set("z3", "noisy")
    state = np.random.get_state()[1].copy()
    healthy = np.array([p.hall_voltages() for _ in range(100)])
    faulted = np.array([f.publish(q.hall_voltages()) for _ in range(100)])
    others = [0, 1, 3, 4, 5]
    assert np.array_equal(healthy[:, others], faulted[:, others])
    assert not np.array_equal(healthy[:, 2], faulted[:, 2])
    assert np.array_equal(p.hall_voltages(), q.hall_voltages())  # the next draws alike
    assert np.array_equal(np.random.get_state()[1], state)
    v = healthy_stream(200)
    a = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=7)
    b = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=7)
    b.set("z3", "noisy")
    out_a, out_b = run(a, v), run(b, v)
    others = [0, 1, 3, 4, 5]
    assert (out_a[:, others] == out_b[:, others]).all()
    assert (out_a == v).all()
    c = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=7)
    c.set("z3", "noisy")
    assert (run(c, v) == out_b).all()  # the same seed, the same faulted samples


def test_bad_sensor_or_mode_names_what_is_allowed():
    f = hall_faults.HallFaults(NAMES, RAIL, SIGMA, seed=0)
    with pytest.raises(ValueError, match="sensor 'z9' is invalid: allowed one of"):
        f.set("z9", "dead")
    with pytest.raises(ValueError, match="fault mode 'broken' is invalid: allowed one of"):
        f.set("z1", "broken")
    assert f.describe() == "none"


def bank():
    b = SimulatedAmplifierBank(AmplifierConfig.from_machine(DEFAULT))
    b.open()
    b.enable()
    return b


def test_an_open_coil_delivers_nothing_and_a_stuck_channel_holds_its_current():
    b = bank()
    n = len(b.coil_names)
    cmd = np.full(n, 1.0)
    b.write(cmd)
    for _ in range(50):  # 50 ms: every channel settled at its 1 A command
        b.advance(1e-3)
    assert np.allclose(b.read(), 1.0, atol=1e-6)
    b.inject("G", "open")
    b.inject("A'", "stuck")
    b.write(np.full(n, -0.5))
    for _ in range(50):
        b.advance(1e-3)
    got = dict(zip(b.coil_names, b.read()))
    assert got["G"] == 0.0
    assert got["A'"] == pytest.approx(1.0, abs=1e-6)  # what it delivered when it stuck
    assert got["A"] == pytest.approx(-0.5, abs=1e-6)  # the others follow their commands
    assert b.injected() == "A' stuck, G open"
    b.inject("G", "none")
    b.inject("A'", "none")
    for _ in range(50):
        b.advance(1e-3)
    assert np.allclose(b.read(), -0.5, atol=1e-6)


def test_a_channel_fault_of_an_unknown_coil_or_mode_is_refused():
    b = bank()
    with pytest.raises(ValueError, match="coil 'K' is invalid"):
        b.inject("K", "open")
    with pytest.raises(ValueError, match="channel fault 'short' is invalid"):
        b.inject("A", "short")
