"""maglev_control.supervision.LoopRate: at rate when the last N samples came within 1.5
periods each on average, with the reason when not; explicit times, no clock."""

import pytest

from maglev_control.supervision import LoopRate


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
    assert r.why_not(0.5) != ""  # no sample for half a second: the mean interval grows


def test_the_bound_is_one_and_a_half_periods_on_average():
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
