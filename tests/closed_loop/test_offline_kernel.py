"""The compiled twin of the offline loop (``offline_kernel``) against the Python modules it
mirrors: the same records, state and noise stream, cycle for cycle, and the Python code taking
over the cycles the twin does not cover."""

import numpy as np
import pytest

from maglev_sim.closed_loop import ClosedLoop
from maglev_control.controller import AxisGains, Mode
from maglev_sim.plant import PlantConfig

#: Rounding only: the twin writes every expression in the Python code's order (on the
#: development machine the two loops agree bit for bit).
TOL = {"rtol": 1e-9, "atol": 1e-15}


def _experiment(loop: ClosedLoop) -> ClosedLoop:
    loop.levitate(settle_s=0.2)
    loop.controller.set_setpoint({"x": 50e-6, "z": 100e-6, "roll": 1e-3})
    loop.run(0.15)
    loop.controller.set_gains("x", AxisGains(2.0e4, 5.0e5, 250.0, 1.6e-3))  # retune mid-run
    loop.controller.set_setpoint({"yaw": -1e-3})
    loop.run(0.1)
    loop.land()
    return loop


def _assert_same(a: ClosedLoop, b: ClosedLoop) -> None:
    ra, rb = a.record.arrays(), b.record.arrays()
    for key in ra:
        assert ra[key].shape == rb[key].shape, key
        np.testing.assert_allclose(ra[key], rb[key], err_msg=key, **TOL)
    assert a.record.mode == b.record.mode
    assert a.controller.mode == b.controller.mode
    sa, sb = a.plant.state, b.plant.state
    for field in ("position_m", "quaternion", "velocity_m_s", "omega_body_rad_s"):
        np.testing.assert_allclose(getattr(sa, field), getattr(sb, field), **TOL)
    assert a.plant.time_s == pytest.approx(b.plant.time_s, abs=1e-12)
    assert a.time_s == pytest.approx(b.time_s, abs=1e-12)
    for pa, pb in zip(a.controller.pids, b.controller.pids):
        np.testing.assert_allclose((pa.integral, pa.last_output, *pa.terms),
                                   (pb.integral, pb.last_output, *pb.terms), **TOL)
    np.testing.assert_allclose(a.amplifiers.read(), b.amplifiers.read(), **TOL)
    np.testing.assert_allclose(a.amplifiers.temperatures_c, b.amplifiers.temperatures_c, **TOL)
    assert a.amplifiers.health().limited == b.amplifiers.health().limited
    assert a.max_abs_delivered_a == pytest.approx(b.max_abs_delivered_a, rel=1e-9)
    # the Hall noise stream continues in step
    np.testing.assert_array_equal(a.plant.hall_voltages(), b.plant.hall_voltages())


def test_compiled_loop_reproduces_the_python_loop_through_levitation_steps_retune_and_landing():
    fast, slow = _experiment(ClosedLoop()), _experiment(ClosedLoop(compiled=False))
    assert fast.python_cycles == 1  # the first sample before levitate(); the rest compiled
    assert fast.compiled_cycles > 1000 and slow.compiled_cycles == 0
    assert fast.controller.mode == Mode.IDLE
    _assert_same(fast, slow)


def test_compiled_loop_reproduces_the_python_loop_with_current_drive_and_no_noise():
    config = PlantConfig(drive="current", noise=False)
    fast = _experiment(ClosedLoop(plant_config=config))
    slow = _experiment(ClosedLoop(plant_config=config, compiled=False))
    _assert_same(fast, slow)


def test_cycles_with_an_invalid_estimate_run_in_python_and_the_loop_matches():
    def shoved(loop: ClosedLoop) -> ClosedLoop:
        loop.levitate(settle_s=0.1)
        # the body thrown up to z = +1.4 mm: the bottom sensors' gaps close to 1.6 mm, beyond
        # their rail; the controller bridges, then releases, and the body falls back
        loop.plant.reset(pose=[0.0, 0.0, 1.4e-3, 0.0, 0.0, 0.0])
        loop.run(0.3)
        return loop

    fast, slow = shoved(ClosedLoop()), shoved(ClosedLoop(compiled=False))
    assert fast.python_cycles > 1 and fast.compiled_cycles > 100
    assert fast.controller.fault.startswith("no valid pose")
    _assert_same(fast, slow)


def test_a_run_with_a_callback_sees_every_cycle_in_python():
    loop = ClosedLoop()
    seen = []
    loop.run(0.01, until=lambda lp: seen.append(lp.time_s) and False)
    assert len(seen) == 10 and loop.compiled_cycles == 0


def test_compiled_must_be_a_bool():
    with pytest.raises(ValueError, match="compiled = 'yes' is invalid"):
        ClosedLoop(compiled="yes")


def test_a_patched_plant_step_is_run_not_bypassed_by_the_twin():
    loop = ClosedLoop()
    loop.levitate(settle_s=0.05)
    calls = []
    step = loop.plant.step
    loop.plant.step = lambda currents, dt: (calls.append(dt), step(currents, dt))
    loop.run(0.02)
    assert len(calls) == 20 and loop.python_cycles >= 20


def test_a_replaced_controller_gets_a_new_twin():
    from maglev_control.controller import Controller

    fast, slow = ClosedLoop(), ClosedLoop(compiled=False)
    for loop in (fast, slow):
        loop.levitate(settle_s=0.05)
        loop.controller = Controller(loop.controller.config)  # idle: the body falls back
        loop.run(0.1)
    assert fast.compiled_cycles > 0
    _assert_same(fast, slow)
