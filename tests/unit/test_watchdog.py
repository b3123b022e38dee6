"""Tests of maglev_driver.watchdog: timeout, latched trip, linear ramp-down, re-arming, and
the driver's response to a trip (report once at the trip, latch once when the ramp is over).

Deterministic: every time is passed explicitly; no wall clock.
"""

import dataclasses
import math

import numpy as np
import pytest

from maglev_driver.watchdog import CommandWatchdog, TripResponse, WatchdogConfig

N = 14
MS = 1e-3
HELD = np.linspace(-2.0, 2.0, N)


def _tripped_at(t_trip=0.0205, held=HELD):
    """A watchdog fed at 0 with ``held`` passed through, tripped by timeout at ``t_trip``."""
    w = CommandWatchdog()
    w.feed(0.0)
    np.testing.assert_array_equal(w.apply(held, 0.0), held)
    assert w.check(t_trip)
    return w


# --- configuration -------------------------------------------------------------------------------

def test_default_config_is_a_20_ms_timeout_and_a_100_ms_ramp():
    c = WatchdogConfig()
    assert (c.timeout_s, c.ramp_down_s) == (0.020, 0.1)


@pytest.mark.parametrize("field, value", [
    ("timeout_s", 0.0), ("timeout_s", -0.02), ("timeout_s", math.inf), ("timeout_s", math.nan),
    ("ramp_down_s", -0.1), ("ramp_down_s", math.inf), ("ramp_down_s", "0.1"),
    ("timeout_s", None)])
def test_config_rejects_an_invalid_field_naming_it(field, value):
    with pytest.raises(ValueError, match=rf"watchdog\.{field} = .* is invalid: must be a finite"):
        WatchdogConfig(**{field: value})


def test_config_is_frozen_and_checked_by_the_watchdog():
    with pytest.raises(dataclasses.FrozenInstanceError):
        WatchdogConfig().timeout_s = 1.0
    with pytest.raises(TypeError, match="WatchdogConfig"):
        CommandWatchdog({"timeout_s": 0.02})


# --- healthy operation ---------------------------------------------------------------------------

def test_a_new_watchdog_is_idle_sends_zeros_and_never_times_out():
    w = CommandWatchdog()
    assert w.state == "idle" and not w.tripped and w.reason == "" and w.trip_time_s is None
    assert w.time_since_feed_s(0.0) == math.inf
    np.testing.assert_array_equal(w.apply(HELD, 0.0), np.zeros(N))
    assert not w.check(10.0)


def test_no_trip_while_fed_every_millisecond_and_commands_pass_through_unchanged():
    w = CommandWatchdog()
    rng = np.random.default_rng(0)
    for k in range(2000):
        t = k * MS
        w.feed(t)
        cmd = rng.uniform(-2, 2, N)
        out = w.apply(cmd, t)
        np.testing.assert_array_equal(out, cmd)
        assert not w.check(t + 0.5 * MS)
    assert w.state == "armed" and not w.tripped and w.reason == ""


def test_no_trip_just_below_the_timeout():
    w = CommandWatchdog()
    w.feed(0.0)
    assert not w.check(0.0199)
    assert w.time_since_feed_s(0.0199) == pytest.approx(0.0199)


def test_apply_returns_a_fresh_array():
    w = CommandWatchdog()
    w.feed(0.0)
    cmd = HELD.copy()
    out = w.apply(cmd, 0.0)
    out[:] = 0.0
    assert np.all(cmd == HELD)


# --- the trip ------------------------------------------------------------------------------------

def test_trips_after_20_ms_without_feed_with_a_reason():
    w = CommandWatchdog()
    for k in range(11):  # fed until 10 ms
        w.feed(k * MS)
        w.apply(HELD, k * MS)
    for k in range(11, 30):
        assert not w.check(k * MS), k  # 19 ms without feed at 29 ms
    assert w.check(30 * MS)  # exactly 20 ms without feed
    assert w.tripped and w.state == "tripped"
    assert w.trip_time_s == pytest.approx(0.030)
    assert "no valid command" in w.reason and "timeout_s = 0.02" in w.reason


def test_external_trip_keeps_the_first_reason():
    w = CommandWatchdog()
    w.feed(0.0)
    w.trip(0.001, "amplifier fault: over-temperature")
    w.trip(0.002, "something else")
    assert w.tripped and w.reason == "amplifier fault: over-temperature"
    assert w.trip_time_s == 0.001
    with pytest.raises(ValueError, match="reason"):
        w.trip(0.003, "")


def test_ramp_goes_linearly_from_the_held_currents_to_exactly_zero_within_100_ms():
    t_trip = 0.0205
    w = _tripped_at(t_trip)
    outs = []
    for k in range(0, 131):
        t = t_trip + k * MS
        out = w.apply(np.full(N, 1.5), t)  # what is asked for no longer matters
        outs.append(out)
        if k <= 100:
            np.testing.assert_allclose(out, HELD * (1 - k / 100), rtol=1e-9, atol=1e-12)
    outs = np.array(outs)
    np.testing.assert_array_equal(outs[0], HELD)  # continuous at the trip
    assert np.all(outs[100:] == 0.0)  # exactly zero from trip + ramp_down_s on
    mag = np.abs(outs)
    assert np.all(np.diff(mag, axis=0) <= 0.0)  # monotone towards zero, every channel
    assert np.all(outs * np.sign(HELD) >= 0.0)  # never crosses zero


def test_ramp_reaches_zero_with_accumulated_floating_point_times():
    w = CommandWatchdog()
    t = 0.0
    w.feed(t)
    w.apply(HELD, t)
    while not w.check(t):
        t += MS
    t_trip = t
    for _ in range(100):
        t += MS  # 0.1 s of accumulated 1 ms steps: not exactly t_trip + 0.1
    assert np.all(w.apply(HELD, t) == 0.0)
    assert t_trip == pytest.approx(0.020, abs=1e-12)


def test_zero_ramp_cuts_at_once():
    w = CommandWatchdog(WatchdogConfig(ramp_down_s=0.0))
    w.feed(0.0)
    w.apply(HELD, 0.0)
    assert np.all(w.apply(HELD, 0.025) == 0.0)


def test_trip_before_anything_passed_through_ramps_from_zero():
    w = CommandWatchdog()
    w.feed(0.0)
    w.trip(0.001, "amplifier fault: over-temperature")
    assert np.all(w.apply(HELD, 0.002) == 0.0)
    assert w.tripped


# --- a gap while nothing is energised (the body on its stops) -----------------------------------

def test_a_gap_in_a_stream_of_zero_commands_is_not_a_trip_and_the_next_command_arms_again():
    w = CommandWatchdog()
    for k in range(5):  # the controller streams zeros while the body rests on its stops
        w.feed(k * MS)
        np.testing.assert_array_equal(w.apply(np.zeros(N), k * MS), np.zeros(N))
    assert not w.check(0.004 + 0.050)  # a 50 ms gap (start-up, a busy machine)
    assert w.state == "idle" and not w.tripped and w.reason == ""
    assert w.zero_gaps == 1 and "0 A" in w.last_zero_gap and "0.0500 s" in w.last_zero_gap
    np.testing.assert_array_equal(w.apply(HELD, 0.055), np.zeros(N))  # outputs stay at zero
    w.feed(0.056)  # the stream comes back: supervised again, commands pass
    np.testing.assert_array_equal(w.apply(HELD, 0.056), HELD)
    assert w.state == "armed"
    assert w.check(0.076) and "no valid command" in w.reason  # now a current flows: a trip


def test_a_gap_before_anything_passed_through_is_not_a_trip():
    w = CommandWatchdog()
    w.feed(0.0)
    assert np.all(w.apply(HELD, 0.05) == 0.0)
    assert not w.tripped and w.state == "idle" and w.zero_gaps == 1


def test_a_gap_while_any_current_flows_trips_even_if_the_others_are_zero():
    w = CommandWatchdog()
    w.feed(0.0)
    one = np.zeros(N)
    one[10] = 1e-6  # a microampere in one coil is energised
    w.apply(one, 0.0)
    assert w.check(0.020) and w.zero_gaps == 0


def test_trip_stays_latched_when_feeding_resumes_until_rearm():
    w = _tripped_at(0.0205)
    for k in range(200):  # valid commands are back, every millisecond, for 0.2 s
        t = 0.03 + k * MS
        w.feed(t)
        out = w.apply(HELD, t)
        assert w.tripped and w.reason
    assert np.all(out == 0.0)
    assert w.time_since_feed_s(t) == 0.0
    w.rearm(0.3)
    assert not w.tripped and w.reason == "" and w.state == "idle" and w.trip_time_s is None
    assert np.all(w.apply(HELD, 0.3) == 0.0)  # nothing passes until a new valid command
    w.feed(0.301)
    np.testing.assert_array_equal(w.apply(HELD, 0.301), HELD)
    assert not w.check(0.320)
    assert w.check(0.321)  # supervised again


def test_rearm_does_not_start_a_timeout_by_itself():
    w = _tripped_at()
    w.rearm(1.0)
    assert not w.check(5.0)


def test_ramp_rejects_a_command_length_different_from_the_held_currents():
    w = _tripped_at()
    with pytest.raises(ValueError, match=r"commands_a = .* must have 14 entries"):
        w.apply(np.zeros(3), 0.03)


# --- argument validation -------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["feed", "check", "time_since_feed_s", "rearm", "apply"])
def test_a_time_earlier_than_the_last_one_raises_naming_t_s(method):
    w = CommandWatchdog()
    w.feed(1.0)
    call = (lambda t: w.apply(HELD, t)) if method == "apply" else getattr(w, method)
    call(1.0)  # equal times are fine
    with pytest.raises(ValueError, match=r"t_s = 0\.999 is invalid: must be >= the last time"):
        call(0.999)


@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf, "0.1", None])
@pytest.mark.parametrize("method", ["feed", "check", "time_since_feed_s", "rearm"])
def test_a_non_finite_time_raises_naming_t_s(method, t):
    w = CommandWatchdog()
    with pytest.raises(ValueError, match=r"t_s = .* is invalid: must be a finite time"):
        getattr(w, method)(t)


def test_a_rejected_time_does_not_move_the_clock():
    w = CommandWatchdog()
    w.feed(1.0)
    with pytest.raises(ValueError):
        w.check(math.nan)
    w.check(1.001)


@pytest.mark.parametrize("bad", [
    np.array([0.0, math.nan]), [math.inf], np.zeros((2, 3)), "x", None, [0.1, "a"]])
def test_apply_rejects_non_finite_or_malformed_commands_naming_commands_a(bad):
    w = CommandWatchdog()
    w.feed(0.0)
    with pytest.raises(ValueError, match=r"commands_a = .* is invalid"):
        w.apply(bad, 0.0)


# --- the driver's response to a trip -----------------------------------------------------------

def test_a_trip_is_reported_once_at_the_trip_and_latched_once_when_the_ramp_is_over():
    """Default config: trip at 20.5 ms, 100 ms ramp; the ramp ends at 120.5 ms (where apply
    first returns exact zeros)."""
    w = _tripped_at(0.0205)
    r = TripResponse()
    assert r.to_report(w) and not r.to_report(w)  # once
    assert not r.to_latch(w, 0.1204)  # still ramping: the outputs are not zero yet
    assert np.abs(w.apply(HELD, 0.1204)).max() > 0
    assert r.to_latch(w, 0.1205) and not r.to_latch(w, 0.2)  # the ramp is over, once
    np.testing.assert_array_equal(w.apply(HELD, 0.1205), np.zeros(N))
    r.reset()
    w.rearm(0.3)
    assert not r.to_report(w) and not r.to_latch(w, 1.0)  # re-armed: nothing to respond to


def test_an_untripped_watchdog_needs_no_response():
    w = CommandWatchdog()
    w.feed(0.0)
    w.apply(HELD, 0.0)
    r = TripResponse()
    assert not r.to_report(w) and not r.to_latch(w, 0.01)
    assert not w.ramp_over(0.01)
