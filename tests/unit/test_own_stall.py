"""maglev_ros.own_stall.OwnStall: a wake-up that comes more than the limit after the node's
previous one says the node itself did not run (nothing is judged then); the next one, right
after, says it ran. Explicit times."""

import math

import pytest

from maglev_ros.own_stall import OwnStall


def test_wake_ups_within_the_limit_ran_and_one_after_a_longer_gap_did_not():
    s = OwnStall(0.02)
    assert s.ran(0.0)  # the first
    assert s.ran(0.005) and s.ran(0.025)  # 20 ms exactly: within
    assert not s.ran(0.0451)  # 20.1 ms without running
    assert s.ran(0.0461)  # it has run since: judge again
    assert s.stalls == 1


@pytest.mark.parametrize("limit", [0.0, -1.0, math.inf, math.nan])
def test_a_bad_limit_is_refused_naming_it(limit):
    with pytest.raises(ValueError, match="limit_s = "):
        OwnStall(limit)
