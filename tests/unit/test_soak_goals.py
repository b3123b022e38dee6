"""maglev_tools.soak.passed: the soak's goals (the faults issue) judged from a report: every
goal met gives no miss, each goal broken alone gives exactly its own, named."""

import copy

import pytest

from maglev_tools import soak

MET = {"on_time_pct": 99.95, "watchdog_trips": 0, "relevitations_refused": 0,
       "rss_growth_mib_per_h": {"plant": 0.3, "controller": 4.9, "driver": None},
       "bag_opens": True}


def test_a_report_that_meets_every_goal_misses_none():
    assert soak.passed(MET) == []
    no_bag = copy.deepcopy(MET)
    del no_bag["bag_opens"]  # not recorded: no bag goal
    assert soak.passed(no_bag) == []


@pytest.mark.parametrize("change, words", [
    ({"on_time_pct": 99.89}, "on time 99.89 % (goal >= 99.9)"),
    ({"on_time_pct": None}, "on time None %"),
    ({"watchdog_trips": 1}, "1 watchdog trips (goal 0)"),
    ({"relevitations_refused": 2}, "2 re-levitations refused"),
    ({"rss_growth_mib_per_h": {"plant": 0.3, "controller": 5.1, "driver": 0.1}},
     "controller RSS grows 5.1 MiB/h (goal <= 5)"),
    ({"bag_opens": False}, "the bag does not open"),
])
def test_each_goal_broken_alone_is_the_one_miss_named(change, words):
    report = {**copy.deepcopy(MET), **change}
    missed = soak.passed(report)
    assert len(missed) == 1 and words in missed[0], missed
