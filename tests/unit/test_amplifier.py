"""Tests of maglev_driver.amplifier: the amplifier-bank abstraction, its simulation, the registry.

Deterministic: the model time advances only through explicit ``advance(dt_s)`` calls.
"""

import dataclasses
import math

import numpy as np
import pytest

from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_driver import amplifier
from maglev_driver.amplifier import (
    AmplifierBank, AmplifierConfig, AmplifierHealth, AmplifierStateError,
    SimulatedAmplifierBank, backends, create, register)

N = len(COIL_NAMES)
G = COIL_NAMES.index("G")  # a levitating coil, 7.5 Ohm
A = COIL_NAMES.index("A")  # a centering coil, 4.7 Ohm
DT = 1e-3


HOT = AmplifierConfig(thermal_resistance_k_per_w=20.0)  # a poorly cooled coil: easy to overheat


def _enabled_bank(config=None):
    bank = SimulatedAmplifierBank(config)
    bank.open()
    bank.enable()
    return bank


def _settle(bank, steps=5):
    """5 ms at 1 kHz: any step up to 4 A is reached to < 1e-12 A (2 ms of slewing, then
    exp(-omega t) shrinks the rest by 3.5e-6 per millisecond)."""
    for _ in range(steps):
        bank.advance(DT)


def _one(channel, value, base=0.0):
    cmd = np.full(N, base)
    cmd[channel] = value
    return cmd


# --- configuration -------------------------------------------------------------------------------

def test_default_config_has_the_14_coils_with_the_machine_resistances_and_a_2_A_limit():
    c = AmplifierConfig()
    assert c.coil_names == COIL_NAMES and c.n_channels == 14
    expected = tuple(DEFAULT.solenoid(coil).resistance_ohm for coil in DEFAULT.coils)
    assert c.resistance_ohm == expected
    assert [c.resistance_ohm[COIL_NAMES.index(n)] for n in "ABCDEF"] == [4.7] * 6
    assert [c.resistance_ohm[COIL_NAMES.index(n)] for n in "GHIJ"] == [7.5] * 4
    assert c.current_limit_a == DEFAULT.current_limit_a == 2.0
    assert (c.bandwidth_hz, c.slew_rate_a_per_s, c.supply_voltage_v) == (2000.0, 2000.0, 24.0)
    assert (c.thermal_resistance_k_per_w, c.thermal_time_constant_s) == (8.0, 60.0)
    assert (c.ambient_temperature_c, c.max_temperature_c) == (25.0, 120.0)


def test_default_supply_headroom_does_not_bind_so_every_channel_is_limited_at_2_A():
    # 24 V / 7.5 Ohm = 3.2 A and 24 V / 4.7 Ohm = 5.1 A, both above 2 A.
    assert AmplifierConfig().channel_limit_a == (2.0,) * 14


def test_from_machine_takes_names_resistances_and_limit_from_the_machine():
    machine = dataclasses.replace(DEFAULT, current_limit_a=1.5)
    c = AmplifierConfig.from_machine(machine, bandwidth_hz=500.0)
    assert c.coil_names == machine.coil_names
    assert c.current_limit_a == 1.5 and c.bandwidth_hz == 500.0
    assert c.resistance_ohm == AmplifierConfig().resistance_ohm


@pytest.mark.parametrize("field, value", [
    ("current_limit_a", 0.0), ("current_limit_a", -2.0), ("current_limit_a", math.inf),
    ("bandwidth_hz", 0.0), ("bandwidth_hz", math.nan), ("slew_rate_a_per_s", -1.0),
    ("supply_voltage_v", 0.0), ("thermal_resistance_k_per_w", -20.0),
    ("thermal_time_constant_s", 0.0), ("ambient_temperature_c", -300.0),
    ("ambient_temperature_c", math.nan), ("max_temperature_c", 25.0),
    ("max_temperature_c", 20.0), ("cooldown_hysteresis_k", -1.0),
    ("cooldown_hysteresis_k", 95.0), ("current_limit_a", True), ("bandwidth_hz", "2000"),
])
def test_config_rejects_an_invalid_field_naming_the_field_and_the_value(field, value):
    with pytest.raises(ValueError, match=rf"amplifier\.{field} = ") as err:
        AmplifierConfig(**{field: value})
    assert repr(value) in str(err.value) and "invalid" in str(err.value)


@pytest.mark.parametrize("kwargs, field", [
    (dict(coil_names=()), "coil_names"),
    (dict(coil_names=list(COIL_NAMES)), "coil_names"),
    (dict(coil_names=("A", "A") + COIL_NAMES[2:]), "coil_names"),
    (dict(coil_names=("",) + COIL_NAMES[1:]), "coil_names"),
    (dict(resistance_ohm=(4.7,) * 13), "resistance_ohm"),
    (dict(resistance_ohm=(4.7,) * 13 + (0.0,)), "resistance_ohm"),
    (dict(resistance_ohm=(4.7,) * 13 + (math.inf,)), "resistance_ohm"),
    (dict(coil_names=("X", "Y")), "resistance_ohm"),  # default resistances have 14 entries
])
def test_config_rejects_invalid_channel_tuples_with_the_allowed_shape(kwargs, field):
    with pytest.raises(ValueError, match=rf"amplifier\.{field} = .* is invalid: must"):
        AmplifierConfig(**kwargs)


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        AmplifierConfig().current_limit_a = 5.0


def test_a_two_channel_config_gives_a_two_channel_bank():
    bank = _enabled_bank(AmplifierConfig(coil_names=("X", "Y"), resistance_ohm=(1.0, 2.0)))
    bank.write([1.0, -1.0])
    _settle(bank)
    np.testing.assert_allclose(bank.read(), [1.0, -1.0], atol=1e-12)
    with pytest.raises(ValueError, match="commands_a"):
        bank.write(np.zeros(14))


# --- state machine -------------------------------------------------------------------------------

def test_the_abstract_bank_cannot_be_instantiated():
    with pytest.raises(TypeError):
        AmplifierBank()  # type: ignore[abstract]


def test_a_new_bank_is_closed_and_reports_zero_current_at_ambient():
    bank = SimulatedAmplifierBank()
    h = bank.health()
    assert bank.state == h.state == "closed" and not h.enabled and h.fault == ""
    assert h.delivered_a == (0.0,) * N and h.limited == (False,) * N
    assert h.temperatures_c == (25.0,) * N


@pytest.mark.parametrize("call", [
    lambda b: b.write(np.zeros(N)), lambda b: b.read(), lambda b: b.enable(),
    lambda b: b.clear_fault()])
def test_calls_on_a_closed_bank_raise_a_state_error_saying_to_call_open_first(call):
    bank = SimulatedAmplifierBank()
    with pytest.raises(AmplifierStateError, match=r"closed: call open\(\) first"):
        call(bank)


def test_state_error_is_a_runtime_error():
    assert issubclass(AmplifierStateError, RuntimeError)


def test_opening_twice_raises_a_state_error_saying_to_call_close_first():
    bank = SimulatedAmplifierBank()
    bank.open()
    with pytest.raises(AmplifierStateError, match=r"call close\(\) first"):
        bank.open()
    bank.enable()
    with pytest.raises(AmplifierStateError, match=r"state 'enabled'.*call close\(\) first"):
        bank.open()


def test_write_before_enable_delivers_zero_and_enable_starts_from_zero():
    bank = SimulatedAmplifierBank()
    bank.open()
    assert bank.state == "open"
    bank.write(np.full(N, 1.0))
    for _ in range(10):
        bank.advance(DT)
    assert np.all(bank.read() == 0.0)
    assert bank.health().limited == (False,) * N
    bank.enable()
    bank.advance(DT)
    # The command written while disabled does not jump in when the outputs switch on.
    assert np.all(bank.read() == 0.0)
    bank.write(np.full(N, 1.0))
    _settle(bank)
    np.testing.assert_allclose(bank.read(), 1.0, atol=1e-12)


def test_enabled_bank_follows_commands_and_disable_drops_to_zero_at_once():
    bank = _enabled_bank()
    assert bank.state == "enabled" and bank.health().enabled and bank.health().ok
    cmd = np.linspace(-1.5, 1.5, N)
    bank.write(cmd)
    for _ in range(5):
        bank.advance(DT)
    np.testing.assert_allclose(bank.read(), cmd, atol=1e-12)
    bank.disable()
    assert bank.state == "open" and not bank.health().enabled
    assert np.all(bank.read() == 0.0)
    bank.advance(DT)
    assert np.all(bank.read() == 0.0)


def test_enable_is_idempotent_and_keeps_the_command():
    bank = _enabled_bank()
    bank.write(np.full(N, 0.5))
    _settle(bank)
    bank.enable()
    _settle(bank)
    np.testing.assert_allclose(bank.read(), 0.5, atol=1e-12)


def test_disable_and_close_are_safe_in_every_state():
    bank = SimulatedAmplifierBank()
    bank.disable()
    bank.close()
    assert bank.state == "closed"
    bank.open()
    bank.disable()
    assert bank.state == "open"
    bank.enable()
    bank.write(np.ones(N))
    bank.advance(DT)
    bank.close()
    assert bank.state == "closed" and bank.health().delivered_a == (0.0,) * N
    with pytest.raises(AmplifierStateError, match=r"open\(\) first"):
        bank.read()


def test_reopening_a_closed_bank_starts_disabled_at_zero():
    bank = _enabled_bank()
    bank.write(np.ones(N))
    bank.advance(DT)
    bank.close()
    bank.open()
    bank.advance(DT)
    assert bank.state == "open" and np.all(bank.read() == 0.0)


def test_context_manager_opens_and_closes():
    with SimulatedAmplifierBank() as bank:
        assert bank.state == "open"
    assert bank.state == "closed"


def test_read_returns_a_fresh_array():
    bank = _enabled_bank()
    bank.read()[:] = 5.0
    assert np.all(bank.read() == 0.0)


@pytest.mark.parametrize("dt", [-1e-3, math.nan, math.inf, "1e-3", None])
def test_advance_rejects_an_invalid_dt_naming_dt_s(dt):
    bank = _enabled_bank()
    with pytest.raises(ValueError, match=r"dt_s = .* must be a finite number >= 0"):
        bank.advance(dt)


def test_advance_by_zero_changes_nothing():
    bank = _enabled_bank()
    bank.write(np.ones(N))
    bank.advance(0.0)
    assert np.all(bank.read() == 0.0)


def test_base_class_advance_is_a_validating_no_op_for_hardware():
    class Hardware(SimulatedAmplifierBank):
        advance = AmplifierBank.advance

    bank = Hardware()
    bank.open()
    bank.enable()
    bank.write(np.ones(N))
    bank.advance(1.0)
    assert np.all(bank.read() == 0.0)  # nothing simulated: real time passes by itself
    with pytest.raises(ValueError, match="dt_s"):
        bank.advance(-1.0)


# --- clamping and command validation --------------------------------------------------------------

def test_huge_commands_are_clamped_at_plus_minus_2_A_and_flagged_limited():
    bank = _enabled_bank()
    cmd = np.zeros(N)
    cmd[0], cmd[1], cmd[G], cmd[A + 2] = 1e6, -1e6, 1e300, 1.999
    bank.write(cmd)
    for _ in range(10):
        bank.advance(DT)
    i = bank.read()
    assert i[0] == 2.0 and i[1] == -2.0 and i[G] == 2.0
    assert i[A + 2] == pytest.approx(1.999, abs=1e-12)
    limited = bank.health().limited
    assert [k for k in range(N) if limited[k]] == [0, 1, G]


def test_no_input_sequence_ever_delivers_more_than_the_limit():
    config = AmplifierConfig(max_temperature_c=1e6)  # no thermal trip in this test
    bank = _enabled_bank(config)
    rng = np.random.default_rng(1)
    worst = 0.0
    for k in range(3000):
        scale = 10.0 ** rng.uniform(-3, 8)
        bank.write(scale * rng.standard_normal(N))
        bank.advance(float(rng.choice([1e-6, 1e-4, 1e-3, 3e-2])))
        worst = max(worst, float(np.max(np.abs(bank.read()))))
    assert worst <= 2.0
    assert worst == 2.0  # and the limit is actually reached


@pytest.mark.parametrize("bad", [
    _one(G, math.nan, 0.5), _one(G, -math.inf, 0.5), _one(G, math.inf, 0.5),
    np.full(N - 1, 0.5), np.full(N + 1, 0.5), np.full((2, N), 0.5), [0.5] * 13 + ["x"],
    "fourteen", None, 0.5])
def test_bad_commands_raise_naming_commands_a_and_keep_the_last_good_command(bad):
    bank = _enabled_bank()
    good = _one(G, 1.2, 0.3)
    bank.write(good)
    bank.advance(DT)
    with pytest.raises(ValueError, match=r"commands_a = .* is invalid \(.*\): must be 14 finite"):
        bank.write(bad)
    if isinstance(bad, np.ndarray) and bad.shape == (N,):
        with pytest.raises(ValueError, match=rf"\(coil G is {float(bad[G])!r}\)"):
            bank.write(bad)
    for _ in range(5):
        bank.advance(DT)
    np.testing.assert_allclose(bank.read(), good, atol=1e-12)


def test_a_bad_command_keeps_the_last_good_limited_flags():
    bank = _enabled_bank()
    bank.write(_one(G, 1e6))
    with pytest.raises(ValueError):
        bank.write(_one(G, math.nan))
    assert bank.health().limited[G]


def test_write_copies_the_command():
    bank = _enabled_bank()
    cmd = np.full(N, 0.5)
    bank.write(cmd)
    cmd[:] = 1e6
    _settle(bank)
    np.testing.assert_allclose(bank.read(), 0.5, atol=1e-12)


def test_supply_headroom_clamps_the_levitating_coils_at_v_over_r():
    config = AmplifierConfig(supply_voltage_v=12.0)  # 12 / 7.5 = 1.6 A; 12 / 4.7 = 2.55 A
    assert config.channel_limit_a[G] == pytest.approx(1.6)
    assert config.channel_limit_a[A] == 2.0
    bank = _enabled_bank(config)
    bank.write(np.full(N, 1.8))
    for _ in range(5):
        bank.advance(DT)
    i = bank.read()
    assert i[G] == pytest.approx(1.6, abs=1e-12) and i[A] == pytest.approx(1.8, abs=1e-12)
    assert abs(i[G] * config.resistance_ohm[G]) <= 12.0 + 1e-12
    limited = bank.health().limited
    assert [COIL_NAMES[k] for k in range(N) if limited[k]] == ["G", "H", "I", "J"]


def test_limited_flags_are_false_while_the_outputs_are_off():
    bank = _enabled_bank()
    bank.write(np.full(N, 5.0))
    assert all(bank.health().limited)
    bank.disable()
    assert not any(bank.health().limited)


# --- current loop: slew rate and bandwidth --------------------------------------------------------

def test_large_step_is_slew_limited_at_2000_A_per_s():
    bank = _enabled_bank()
    bank.write(_one(G, 2.0))
    dt = 1e-5
    prev, rates = 0.0, []
    for _ in range(50):  # 0.5 ms, all on the ramp: it lasts until 2 A - S / omega = 1.84 A
        bank.advance(dt)
        now = bank.read()[G]
        rates.append((now - prev) / dt)
        prev = now
    np.testing.assert_allclose(rates, 2000.0, rtol=1e-9)
    assert prev == pytest.approx(1.0, rel=1e-9)  # 2000 A/s * 0.5 ms


def test_current_never_changes_faster_than_the_slew_rate():
    bank = _enabled_bank()
    rng = np.random.default_rng(2)
    dt = 1e-4
    prev = bank.read()
    for _ in range(500):
        if rng.random() < 0.1:
            bank.write(rng.uniform(-3, 3, N))
        bank.advance(dt)
        now = bank.read()
        assert np.max(np.abs(now - prev)) <= 2000.0 * dt * (1 + 1e-9)
        prev = now


def test_small_step_reaches_63_percent_after_one_time_constant():
    config = AmplifierConfig()
    tau = config.current_loop_time_constant_s
    assert tau == pytest.approx(1 / (2 * math.pi * 2000.0))
    step = 0.1  # below S / omega = 0.159 A: the slew limit does not act
    bank = _enabled_bank(config)
    bank.write(_one(A, step))
    bank.advance(tau)
    assert bank.read()[A] / step == pytest.approx(1 - math.exp(-1), rel=1e-12)  # 0.632
    # The same in 100 sub-steps: the discretisation is exact, not step-size dependent.
    fine = _enabled_bank(config)
    fine.write(_one(A, step))
    for _ in range(100):
        fine.advance(tau / 100)
    assert fine.read()[A] == pytest.approx(bank.read()[A], rel=1e-12)


def test_large_step_is_step_size_independent_across_the_ramp_and_the_tail():
    coarse, fine = _enabled_bank(), _enabled_bank()
    for b in (coarse, fine):
        b.write(_one(G, -2.0, 1.0))
    coarse.advance(1.3e-3)
    for _ in range(130):
        fine.advance(1e-5)
    np.testing.assert_allclose(fine.read(), coarse.read(), rtol=1e-10, atol=1e-13)


def test_a_constant_command_is_reached_at_1_kHz():
    bank = _enabled_bank()
    cmd = np.linspace(-2.0, 2.0, N)
    bank.write(cmd)
    for _ in range(5):  # a 4 A swing needs 2 ms at 2000 A/s
        bank.advance(DT)
    np.testing.assert_allclose(bank.read(), cmd, rtol=0, atol=1e-12)


# --- coil heating and the over-temperature fault --------------------------------------------------

def test_constant_current_heats_to_ambient_plus_i2_r_rth_with_time_constant_tau():
    # 0.6 A in a 7.5 Ohm coil: 2.7 W, 54 K above 25 degC at 20 K/W = 79 degC, below 120 degC.
    bank = _enabled_bank(HOT)
    bank.write(_one(G, 0.6))
    dt, tau = 0.01, 60.0
    for _ in range(round(tau / dt)):
        bank.advance(dt)
    rise = 0.6 ** 2 * 7.5 * 20.0
    t = bank.health().temperatures_c
    assert t[G] == pytest.approx(25.0 + rise * (1 - math.exp(-1)), abs=0.01)  # 63 % after tau
    assert t[A] == 25.0  # no current, no heat
    for _ in range(round(9 * tau / dt)):
        bank.advance(dt)
    t = bank.health().temperatures_c
    assert t[G] == pytest.approx(25.0 + rise, abs=0.01)  # 79 degC after 10 tau
    assert bank.health().fault == "" and bank.read()[G] == pytest.approx(0.6)


def test_heating_is_step_size_independent():
    coarse, fine = _enabled_bank(), _enabled_bank()
    for b in (coarse, fine):
        b.write(_one(G, 0.6))
        b.advance(DT)  # reach the current first
    coarse.advance(10.0)
    for _ in range(1000):
        fine.advance(0.01)
    assert coarse.temperatures_c[G] == pytest.approx(fine.temperatures_c[G], rel=1e-9)


def test_hover_current_heats_a_levitating_coil_well_below_the_trip():
    bank = _enabled_bank()
    bank.write(_one(G, 0.77))
    bank.advance(2400.0)  # 40 thermal time constants
    assert bank.temperatures_c[G] == pytest.approx(25.0 + 0.77 ** 2 * 7.5 * 8.0, rel=1e-6)
    assert bank.temperatures_c[G] < 70.0 and bank.health().ok


def test_disabled_coils_cool_back_to_ambient():
    bank = _enabled_bank()
    bank.write(_one(G, 0.6))
    for _ in range(600):
        bank.advance(0.1)
    hot = bank.temperatures_c[G] - 25.0
    bank.disable()
    bank.advance(60.0)
    assert bank.temperatures_c[G] - 25.0 == pytest.approx(hot * math.exp(-1), rel=1e-9)


def _overheat(bank):
    """2 A in coil G: 625 degC asymptote, passes 120 degC after 60 ln(600/505) = 10.3 s."""
    bank.write(_one(G, 2.0))
    for k in range(2000):
        bank.advance(0.01)
        if bank.health().fault:
            return k * 0.01
    raise AssertionError("no over-temperature fault")


def test_over_temperature_latches_a_fault_and_zeroes_all_outputs():
    bank = _enabled_bank(HOT)
    t_fault = _overheat(bank)
    assert t_fault == pytest.approx(60 * math.log(600 / 505), abs=0.02)
    h = bank.health()
    assert "over-temperature" in h.fault and "coil G" in h.fault and "120" in h.fault
    assert not h.enabled and not h.ok and h.state == "enabled"
    assert max(h.temperatures_c) > 120.0
    assert np.all(bank.read() == 0.0)
    # New commands are accepted but deliver nothing while the fault is latched.
    bank.write(np.full(N, 1.0))
    for _ in range(100):
        bank.advance(DT)
    assert np.all(bank.read() == 0.0)
    bank.disable()
    with pytest.raises(AmplifierStateError, match=r"fault is latched .* clear_fault\(\) first"):
        bank.enable()


def test_fault_can_only_be_cleared_once_cooled_then_restarts_from_zero():
    bank = _enabled_bank(HOT)
    _overheat(bank)
    with pytest.raises(AmplifierStateError, match=r"coil G .* not yet below 110\.0 degC"):
        bank.clear_fault()
    # Cooling from just above 120 to 110 degC with no current takes 60 ln(95/85) = 6.7 s.
    for _ in range(60):
        bank.advance(0.1)
    assert bank.temperatures_c[G] > 110.0
    with pytest.raises(AmplifierStateError, match=r"call advance\(\) .* first"):
        bank.clear_fault()
    for _ in range(20):
        bank.advance(0.1)
    assert bank.temperatures_c[G] < 110.0
    bank.clear_fault()
    h = bank.health()
    assert h.fault == "" and h.enabled
    bank.advance(DT)
    assert np.all(bank.read() == 0.0)  # the pre-fault command does not come back
    bank.write(_one(G, 0.5))
    _settle(bank)
    assert bank.read()[G] == pytest.approx(0.5)


def test_fault_survives_disable_and_reopen_until_cleared():
    bank = _enabled_bank(HOT)
    _overheat(bank)
    bank.close()
    bank.open()
    assert bank.health().fault
    with pytest.raises(AmplifierStateError, match="fault is latched"):
        bank.enable()
    bank.advance(60.0)
    bank.clear_fault()
    bank.enable()
    assert bank.health().ok


def test_clear_fault_without_a_fault_is_a_no_op():
    bank = _enabled_bank()
    bank.write(np.full(N, 0.5))
    _settle(bank)
    bank.clear_fault()
    assert bank.read()[0] == pytest.approx(0.5)


# --- health --------------------------------------------------------------------------------------

def test_health_is_a_frozen_snapshot_with_one_entry_per_channel():
    bank = _enabled_bank()
    bank.write(np.full(N, 0.25))
    _settle(bank)
    h = bank.health()
    assert isinstance(h, AmplifierHealth)
    for f in ("temperatures_c", "limited", "delivered_a"):
        v = getattr(h, f)
        assert isinstance(v, tuple) and len(v) == N
    assert all(type(x) is float for x in h.delivered_a)
    assert all(type(x) is bool for x in h.limited)
    bank.write(np.zeros(N))
    bank.advance(DT)
    assert h.delivered_a[0] == pytest.approx(0.25)  # the snapshot does not change
    with pytest.raises(dataclasses.FrozenInstanceError):
        h.fault = "x"


def test_health_validates_its_fields():
    with pytest.raises(ValueError, match=r"health\.state = 'on'"):
        AmplifierHealth("on", True, "", (25.0,), (False,), (0.0,))
    with pytest.raises(ValueError, match=r"health\.limited"):
        AmplifierHealth("open", False, "", (25.0,), (False, False), (0.0,))


# --- registry ------------------------------------------------------------------------------------

@pytest.fixture
def isolated_registry(monkeypatch):
    monkeypatch.setattr(amplifier, "_REGISTRY", dict(amplifier._REGISTRY))


def test_registry_creates_the_built_in_simulated_backend_closed_with_the_config():
    assert "simulated" in backends()
    config = AmplifierConfig(current_limit_a=1.0)
    bank = create("simulated", config)
    assert isinstance(bank, SimulatedAmplifierBank) and bank.config is config
    assert bank.state == "closed"
    assert create("simulated").config == AmplifierConfig()


def test_registry_rejects_an_unknown_name_listing_the_known_ones():
    with pytest.raises(ValueError, match=r"backend = 'ethercat' is invalid: must be a registered "
                                         r"backend; known backends are \(.*'simulated'.*\)"):
        create("ethercat")


def test_a_new_backend_is_registered_without_touching_anything_else(isolated_registry):
    class Loopback(SimulatedAmplifierBank):
        pass

    register("loopback", Loopback)
    assert backends() == ("loopback", "simulated")
    assert isinstance(create("loopback"), Loopback)


def test_register_refuses_duplicates_unless_replace_and_bad_arguments(isolated_registry):
    with pytest.raises(ValueError, match=r"name = 'simulated' .* already registered"):
        register("simulated", SimulatedAmplifierBank)
    register("simulated", SimulatedAmplifierBank, replace=True)
    with pytest.raises(ValueError, match=r"name = ''"):
        register("", SimulatedAmplifierBank)
    with pytest.raises(ValueError, match=r"factory = 42"):
        register("x", 42)


def test_create_refuses_a_factory_that_does_not_return_a_bank(isolated_registry):
    register("broken", lambda config: object())
    with pytest.raises(TypeError, match="must return an AmplifierBank"):
        create("broken")


def test_banks_reject_a_config_of_the_wrong_type():
    with pytest.raises(TypeError, match="AmplifierConfig"):
        SimulatedAmplifierBank({"current_limit_a": 2.0})
