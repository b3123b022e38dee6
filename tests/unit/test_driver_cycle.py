"""The driver node's cycle in compiled code (maglev_driver.driver_cycle) against the node's
Python path: the simulated bank's ``write``, ``advance`` and ``read``, the channel check, the
clip and the answer's encoder. The same answer bytes and the same state after every command;
what it does not handle (a hot coil, a channel found failed) handed back as its code, with the
rest of the cycle left to the caller."""

import numpy as np
import pytest

from maglev_driver import driver_cycle
from maglev_driver.amplifier import SimulatedAmplifierBank
from maglev_driver.channel_check import ChannelCheck
from maglev_ros import cdr

N = 14
LAYOUT = cdr.ArrayMessage("coil", N)
LIMIT = 2.0


def bank_and_check():
    bank = SimulatedAmplifierBank()
    bank.open()
    bank.enable()
    return bank, ChannelCheck(bank.coil_names)


def python_answer(bank, check, commands, dt):
    """The node's Python path for one command (driver_node: _write_and_advance,
    _check_channels, _publish)."""
    bank.write(commands)
    bank.advance(dt)
    out = bank.read()
    found = check.update(bank.command, out)
    lst = [0.0 if not np.isfinite(v) else float(v) for v in out]
    lst = [min(max(v, -LIMIT), LIMIT) for v in lst]
    return LAYOUT.encode(lst), found


def commands(n, seed=0):
    """Commands of a flight: steps and ramps within and beyond the bank's 2 A limit."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1.5, 1.5, N)
    out = []
    for k in range(n):
        c = base * np.sin(2 * np.pi * k / 200.0) + 0.05 * rng.standard_normal(N)
        if k % 97 == 0:
            c[k % N] = 2.6  # beyond the limit: clamped
        out.append(c)
    return out


def state(bank, check):
    return [a.copy() for a in bank.record[1:]] + [a.copy() for a in check.record]  # the arrays


def test_the_compiled_cycle_answers_what_the_python_path_answers_byte_for_byte():
    fast_bank, fast_check = bank_and_check()
    slow_bank, slow_check = bank_and_check()
    cycle = driver_cycle.CommandToAnswer(LAYOUT.head, LAYOUT.buffer(), N)
    limited, peak = 0, 0.0
    for k, c in enumerate(commands(600)):
        raw = LAYOUT.encode(c.tolist())
        cmd = cycle.read(raw, 5.0)
        np.testing.assert_array_equal(cmd, c)
        code = cycle.drive(fast_bank, fast_check, cmd, 1e-3, LIMIT)
        want, found = python_answer(slow_bank, slow_check, c, 1e-3)
        assert code == driver_cycle.ANSWERED and found == []
        assert cycle.answer_bytes() == want, k
        for x, y in zip(state(fast_bank, fast_check), state(slow_bank, slow_check)):
            np.testing.assert_array_equal(x, y)
        limited += bool(fast_bank.limited.any())
        peak = max(peak, float(np.abs(fast_bank.current).max()))
    assert limited > 0  # the clamp was exercised
    assert peak > 1.0  # currents that flow: a real test


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 5.0001, -7.0])
def test_a_command_value_beyond_the_reject_limit_or_not_finite_is_not_read(bad):
    cycle = driver_cycle.CommandToAnswer(LAYOUT.head, LAYOUT.buffer(), N)
    c = [0.1] * N
    c[5] = bad
    assert cycle.read(LAYOUT.encode(c), 5.0) is None
    assert cycle.read(cdr.ArrayMessage("coil", N - 1).encode([0.0] * (N - 1)), 5.0) is None


def test_a_channel_found_failed_is_handed_back_with_the_check_counted_and_nothing_latched():
    bank, check = bank_and_check()
    cycle = driver_cycle.CommandToAnswer(LAYOUT.head, LAYOUT.buffer(), N)
    c = np.full(N, 0.8)
    for _ in range(20):  # the currents settle on their commands
        assert cycle.drive(bank, check, c.copy(), 1e-3, LIMIT) == driver_cycle.ANSWERED
    bank.inject(bank.coil_names[4], "open")
    codes = [cycle.drive(bank, check, c.copy(), 1e-3, LIMIT) for _ in range(check.samples)]
    assert codes == [driver_cycle.ANSWERED] * (check.samples - 1) + [driver_cycle.CHANNEL_FAULT]
    assert not check.latched.any() and check.off[4] == check.samples
    assert check.latch_new(bank.command, bank.read()) == [(4, "open")]


def test_a_hot_coil_is_handed_back_after_the_bank_advanced():
    bank, check = bank_and_check()
    cycle = driver_cycle.CommandToAnswer(LAYOUT.head, LAYOUT.buffer(), N)
    bank.record.rise[7] = bank.consts.max_rise + 1.0  # beyond its limit: a coil too hot
    c = np.full(N, 1.0)
    assert cycle.drive(bank, check, c, 1e-3, LIMIT) == driver_cycle.OVER_TEMPERATURE
    assert cycle.info[driver_cycle.HOT] == 7
    assert (bank.current == 0.0).all()  # advance_bank switched every output off
    assert bank.driving  # the bank's own fault is the caller's to latch
    bank.over_temperature(7)
    assert not bank.driving


def test_a_non_finite_delivered_current_is_answered_as_zero_and_counted():
    bank, check = bank_and_check()
    cycle = driver_cycle.CommandToAnswer(LAYOUT.head, LAYOUT.buffer(), N)
    bank.record.current[3] = float("nan")  # outputs not driving: the current stays as it is
    code = driver_cycle.drive_and_answer(bank.record, False, np.zeros(N), 1e-3, check.record,
                                         LIMIT, cycle.delivered, cycle.answer, cycle.info)
    assert code == driver_cycle.ANSWERED
    assert cycle.info[driver_cycle.NONFINITE] == 1.0
    assert cycle.delivered[3] == 0.0 and np.isfinite(cycle.delivered).all()
    assert cycle.answer_bytes() == LAYOUT.encode(cycle.delivered.tolist())


def test_a_subclass_with_a_model_of_its_own_gets_no_record_and_so_no_compiled_step():
    class OwnWrite(SimulatedAmplifierBank):
        def write(self, commands_a):
            super().write(commands_a)

    class OwnRead(SimulatedAmplifierBank):
        def read(self):
            return super().read() * 0.5

    class Same(SimulatedAmplifierBank):
        pass

    assert OwnWrite().record is None and OwnRead().record is None
    assert Same().record is not None and SimulatedAmplifierBank().record is not None
