"""maglev_control.supervision, pure state machines with explicit times (no clock):
LoopRate (at rate when the median interval of the last N samples is within 1.5 periods, so one
stall of the host does not refuse but a loop slow at every sample does, with the reason), DriverState (the driver's lifecycle state from polls and events: an event is
newer than the answer to a request sent before it; a missing answer is a guess, never a reason
to release), StaleStream (stale when no usable sample came within the timeout; a check after
the process itself did not run judges nothing once)."""

import pytest

from maglev_control.supervision import DriverState, LoopRate, StaleStream


def test_too_few_samples_are_not_yet_a_rate():
    r = LoopRate(1e-3, window=5)
    for k in range(4):
        r.sample(k * 1e-3)
    assert "4 of the 5 cycles" in r.why_not(4e-3)
    r.sample(4e-3)
    assert r.why_not(5e-3) == ""


def test_samples_at_the_period_are_at_rate_and_far_apart_are_not():
    r = LoopRate(1e-3, window=10)
    for k in range(10):
        r.sample(k * 1e-3)
    assert r.why_not(10e-3) == ""
    slow = LoopRate(1e-3, window=10)
    for k in range(10):
        slow.sample(k * 20e-3)
    why = slow.why_not(200e-3)
    assert why.startswith("the loop does not run at its rate") and "every 20.0 ms" in why


def test_a_loop_that_stopped_is_not_at_rate():
    r = LoopRate(1e-3, window=10)
    for k in range(10):
        r.sample(k * 1e-3)
    assert r.why_not(0.5) != ""  # no sample for half a second: the interval grows


def test_one_stall_of_the_host_is_at_rate_answers_that_time_out_are_not():
    """A 60 ms stall among 100 samples at the period raises the mean to 1.6 periods but not
    the median; a loop that loses two answers in three to a 5 ms answer timeout has a median
    interval of 5 ms and is refused."""
    stall = LoopRate(1e-3, window=100)
    times = [k * 1e-3 for k in range(50)] + [0.049 + 0.060 + k * 1e-3 for k in range(50)]
    for t in times:
        stall.sample(t)
    assert (times[-1] - times[0]) / 99 > 1.5e-3  # the mean would refuse it
    assert stall.why_not(times[-1] + 0.5e-3) == ""
    lost = LoopRate(1e-3, window=100)
    t = 0.0
    for k in range(100):
        lost.sample(t)
        t += 1e-3 if k % 3 == 0 else 5e-3
    why = lost.why_not(t)
    assert why.startswith("the loop does not run at its rate") and "every 5.0 ms" in why


def test_the_bound_is_one_and_a_half_periods_of_median_interval():
    r = LoopRate(1e-3, window=10)
    for k in range(10):
        r.sample(k * 1.4e-3)
    assert r.why_not(14e-3) == ""
    r = LoopRate(1e-3, window=10)
    for k in range(10):
        r.sample(k * 1.6e-3)
    assert r.why_not(16e-3) != ""


@pytest.mark.parametrize("period, window", [(0.0, 10), (-1.0, 10), (float("nan"), 10),
                                            (1e-3, 0), (1e-3, 2.5)])
def test_bad_arguments_are_refused_naming_them(period, window):
    with pytest.raises(ValueError, match="is invalid"):
        LoopRate(period, window)


# --- DriverState ---------------------------------------------------------------------------

def test_the_driver_state_is_unknown_until_an_answer_and_the_answer_is_definite():
    d = DriverState("/maglev/driver", answer_timeout_s=1.0)
    assert d.label == "unknown" and not d.definite and not d.releases()
    token = d.poll(0.0, service_ready=True)
    assert token is not None
    assert d.poll(0.25, service_ready=True) is None  # in flight, not late: wait for it
    d.answered(token, "inactive")
    assert (d.label, d.definite, d.releases()) == ("inactive", True, True)
    token = d.poll(0.5, service_ready=True)
    d.answered(token, "active")
    assert d.active and not d.releases()


def test_no_service_means_the_driver_does_not_run_and_obliges_a_release():
    d = DriverState("/ns/driver")
    assert d.poll(0.0, service_ready=False) is None
    assert d.label == "not running (no /ns/driver/get_state service)"
    assert d.definite and d.releases()


def test_a_late_answer_is_given_up_as_unknown_which_never_releases():
    d = DriverState("/ns/driver", answer_timeout_s=1.0)
    d.answered(d.poll(0.0, True), "active")
    first = d.poll(1.0, True)
    assert d.poll(1.99, True) is None  # 0.99 s: not late yet
    second = d.poll(2.0, True)  # 1.0 s without an answer: given up, a new request
    assert second is not None and second != first
    assert d.label == "unknown (no answer from /ns/driver/get_state)"
    assert not d.definite and not d.releases()
    d.answered(first, "inactive")  # the given-up request's answer comes after all: dropped
    assert not d.definite
    d.answered(second, "active")
    assert d.active and d.definite


def test_a_transition_event_is_newer_than_the_answer_to_a_request_sent_before_it():
    d = DriverState("/ns/driver")
    token = d.poll(0.0, True)
    d.transition("inactive")  # the driver deactivated itself after the request left
    d.answered(token, "active")  # the answer describes the time before the event
    assert (d.label, d.definite) == ("inactive", True)
    assert d.poll(0.25, True) is not None  # the request is done: the next poll asks again


def test_an_answer_without_a_state_ends_the_request_and_changes_nothing():
    d = DriverState("/ns/driver")
    token = d.poll(0.0, True)
    d.answered(token, None)
    assert d.label == "unknown" and d.poll(0.25, True) is not None


def test_a_bad_answer_timeout_is_refused_naming_it():
    with pytest.raises(ValueError, match="answer_timeout_s = 0"):
        DriverState("/ns/driver", answer_timeout_s=0)


# --- StaleStream ---------------------------------------------------------------------------

def test_a_stream_is_stale_once_no_usable_sample_came_for_longer_than_the_timeout():
    s = StaleStream(0.05)
    assert s.check(0.00, None) == "stale sensor stream: no usable Hall sample received"
    assert s.check(0.01, 0.05) is None  # exactly the timeout: still fresh
    assert s.check(0.02, 0.0501) == "stale sensor stream: no usable Hall sample for 50 ms"
    assert s.check(0.03, 0.2) == "stale sensor stream: no usable Hall sample for 200 ms"


def test_a_check_after_the_process_itself_did_not_run_judges_nothing_once():
    """On the system clock: when the check comes more than the timeout after the previous one
    (the process was stopped or starved), the samples that came meanwhile still wait in its
    queue; the next check judges."""
    s = StaleStream(0.05)
    assert s.check(0.0, 0.001) is None
    assert s.check(1.0, 1.0) is None  # a second without running: no verdict
    assert s.check(1.01, 1.01) is not None  # it ran, and still no sample: stale
    # on simulated time wall-clock gaps say nothing about the node's own running
    sim = StaleStream(0.05)
    sim.check(0.0, 0.001, own_gap_counts=False)
    assert sim.check(1.0, 1.0, own_gap_counts=False) is not None


def test_the_timeout_may_change_between_checks():
    s = StaleStream(0.05)
    s.timeout_s = 0.2
    assert s.check(0.0, 0.1) is None


def test_a_bad_stale_timeout_is_refused_naming_it():
    with pytest.raises(ValueError, match="stale_timeout_s = nan"):
        StaleStream(float("nan"))
