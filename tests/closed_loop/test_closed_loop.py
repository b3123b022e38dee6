"""The offline loop's compiled driver (``run_cycles``) against its cycle-by-cycle driver
(``ClosedLoop.cycle``, ``compiled=False``): both call the same plant, controller and amplifier
functions, so the records, state and noise stream agree cycle for cycle, through levitation,
steps, a retune, landing, unusable estimates and a release; and the numerics run as plain
Python (NUMBA_DISABLE_JIT=1) with the same results."""

import json
import os
import subprocess
import sys


import numpy as np
import pytest

from maglev_experiments.closed_loop import ClosedLoop
from maglev_control.controller import AxisGains, ControllerConfig, Mode
from maglev_sim.plant import PlantConfig

#: The same functions on the same data: bit for bit (a tolerance of rounding, in case a
#: compiled loop ever contracts differently from the per-call functions).
TOL = {"rtol": 1e-12, "atol": 1e-18}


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
    np.testing.assert_allclose(a.controller.state.kf_cov, b.controller.state.kf_cov, **TOL)
    ra, rb = a.record.arrays(), b.record.arrays()
    for key in ra:
        assert ra[key].shape == rb[key].shape, key
        np.testing.assert_allclose(ra[key], rb[key], err_msg=key, **TOL)
    assert a.record.mode == b.record.mode
    assert a.controller.mode == b.controller.mode
    np.testing.assert_allclose(a.plant.x, b.plant.x, **TOL)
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


@pytest.mark.parametrize("law", ["ipd", "lqg"])
def test_compiled_loop_reproduces_the_cycle_by_cycle_loop_through_levitation_steps_and_landing(
        law):
    cfg = ControllerConfig(law=law)
    fast = _experiment(ClosedLoop(controller_config=cfg))
    slow = _experiment(ClosedLoop(controller_config=cfg, compiled=False))
    assert fast.python_cycles == 1  # the first sample before levitate(); the rest compiled
    assert fast.compiled_cycles > 1000 and slow.compiled_cycles == 0
    assert fast.controller.mode == Mode.IDLE
    _assert_same(fast, slow)


def test_compiled_loop_reproduces_the_cycle_by_cycle_loop_with_current_drive_and_no_noise():
    config = PlantConfig(drive="current", noise=False)
    fast = _experiment(ClosedLoop(plant_config=config))
    slow = _experiment(ClosedLoop(plant_config=config, compiled=False))
    _assert_same(fast, slow)


def test_unusable_estimates_and_the_release_they_cause_match_in_both_loops():
    def shoved(loop: ClosedLoop) -> ClosedLoop:
        loop.levitate(settle_s=0.1)
        # the body thrown up to z = +1.4 mm: the bottom sensors' gaps close to 1.6 mm, beyond
        # their rail; the controller bridges, then releases, and the body falls back
        loop.plant.reset(pose=[0.0, 0.0, 1.4e-3, 0.0, 0.0, 0.0])
        loop.run(0.3)
        return loop

    fast, slow = shoved(ClosedLoop()), shoved(ClosedLoop(compiled=False))
    assert fast.compiled_cycles > 100
    assert fast.controller.fault.startswith("no valid pose")
    assert fast.controller.fault == slow.controller.fault
    _assert_same(fast, slow)


def test_a_run_with_a_callback_sees_every_cycle_in_python():
    loop = ClosedLoop()
    seen = []
    loop.run(0.01, until=lambda lp: seen.append(lp.time_s) and False)
    assert len(seen) == 10 and loop.compiled_cycles == 0


def test_compiled_must_be_a_bool():
    with pytest.raises(ValueError, match="compiled = 'yes' is invalid"):
        ClosedLoop(compiled="yes")


def test_a_patched_plant_step_is_run_not_bypassed_by_the_compiled_loop():
    loop = ClosedLoop()
    loop.levitate(settle_s=0.05)
    calls = []
    step = loop.plant.step
    loop.plant.step = lambda currents, dt: (calls.append(dt), step(currents, dt))
    loop.run(0.02)
    assert len(calls) == 20 and loop.python_cycles >= 20


def test_a_replaced_controller_is_the_one_the_loop_runs():
    from maglev_control.controller import Controller

    fast, slow = ClosedLoop(), ClosedLoop(compiled=False)
    for loop in (fast, slow):
        loop.levitate(settle_s=0.05)
        loop.controller = Controller(loop.controller.config)  # idle: the body falls back
        loop.run(0.1)
    assert fast.compiled_cycles > 0
    _assert_same(fast, slow)


PLAIN_PYTHON_RUN = """
import json, sys
import numpy as np
from maglev_experiments.closed_loop import ClosedLoop
from maglev_control.controller import ControllerConfig
loop = ClosedLoop(controller_config=ControllerConfig(law=sys.argv[1]))
loop.levitate(settle_s=0.05)
loop.controller.set_setpoint({"z": 50e-6, "yaw": 1e-3})
loop.run(0.05)
print(json.dumps({"x": loop.plant.x.tolist(), "t": loop.time_s,
                  "currents": loop.record.command_a[-1].tolist(), "mode": loop.controller.mode.value,
                  "jit": __import__("numba").config.DISABLE_JIT}))
"""


@pytest.mark.parametrize("law", ["ipd", "lqg"])
def test_the_numerics_run_as_plain_python_with_the_compiled_results(law):
    """NUMBA_DISABLE_JIT=1: every compiled function runs as the Python it is written in (the
    readable reference a debugger can step through); the same experiment gives the same state."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", PLAIN_PYTHON_RUN, law], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    plain = json.loads(out.stdout)
    assert plain["jit"] == 1
    loop = ClosedLoop(controller_config=ControllerConfig(law=law))
    loop.levitate(settle_s=0.05)
    loop.controller.set_setpoint({"z": 50e-6, "yaw": 1e-3})
    loop.run(0.05)
    assert plain["mode"] == loop.controller.mode.value == "holding"
    assert plain["t"] == pytest.approx(loop.time_s, abs=1e-12)
    np.testing.assert_allclose(plain["x"], loop.plant.x, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(plain["currents"], loop.record.command_a[-1], rtol=1e-9,
                               atol=1e-12)
