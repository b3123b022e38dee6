"""The host's steal (maglev_tools.host) read from /proc/stat's text, and the soak's per-second
and per-minute figures beside it."""

import pytest

from maglev_tools import host, soak

# /proc/stat of a two-CPU VM: user nice system idle iowait irq softirq steal guest guest_nice
STAT = """cpu  6279358 707 1241490 6899766 15074 0 215925 19774 0 0
cpu0 3139679 353 620745 3449883 7537 0 107962 9000 0 0
cpu1 3139679 354 620745 3449883 7537 0 107963 10774 0 0
intr 1 2 3
"""


def test_the_steal_is_the_eighth_value_of_the_aggregate_cpu_line_in_ticks():
    assert host.steal_s(STAT, 100.0) == pytest.approx(197.74)  # 19774 ticks at USER_HZ 100
    assert host.steal_s(STAT, 250.0) == pytest.approx(79.096)


def test_a_kernel_without_the_steal_field_or_a_cpu_line_gives_none():
    assert host.steal_s("cpu  1 2 3 4 5 6 7\n", 100.0) is None
    assert host.steal_s("intr 1 2 3\n", 100.0) is None


def test_this_machine_has_a_steal_reading():
    """/proc/stat here carries the steal field (a presence check: the benchmark relies on it)."""
    a = host.read_steal_s()
    b = host.read_steal_s()
    assert a is not None and b is not None and b >= a >= 0.0


def test_the_steal_per_interval_is_the_difference_in_ms_and_none_where_a_reading_is():
    assert host.steal_ms_per_interval([1.0, 1.02, 1.02, None, 1.5]) == [20.0, 0.0, None, None]
    assert host.steal_ms_per_interval([2.0]) == []


def test_the_quiet_seconds_are_those_with_less_steal_than_one_tick():
    per_s = [(99.0, 0.0), (100.0, 9.9), (50.0, 10.0), (20.0, 250.0), (70.0, None)]
    pct, n = host.share_by_steal(per_s)
    assert n == 2 and pct == pytest.approx(99.5)
    assert host.share_by_steal([(50.0, 30.0)]) == (None, 0)


def test_the_soak_reports_the_steal_of_its_worst_minute_and_the_share_of_its_quiet_seconds():
    s = soak.Seconds()
    for k in range(180):  # the host stole 100 ms of every second of the second minute
        bad = 60 <= k < 120
        s.add(float(k), {"answered_samples": "1000", "unanswered_samples": "0",
                         "on_time_pct": "90.00" if bad else "100.00"},
              steal_ms=100.0 if bad else 0.0)
    assert s.worst_minute() == pytest.approx(90.0)
    assert s.worst_minute_span() == (60.0, 120.0)
    assert s.steal_ms_per_s(*s.worst_minute_span()) == pytest.approx(100.0)
    assert s.steal_ms_per_s() == pytest.approx(100.0 / 3)
    assert host.share_by_steal(s.per_second()) == (pytest.approx(100.0), 120)


def test_a_soak_shorter_than_a_minute_is_its_own_worst_minute():
    s = soak.Seconds()
    for k in range(30):
        s.add(float(k), {"answered_samples": "1000", "unanswered_samples": "0",
                         "on_time_pct": "99.00"})
    assert s.worst_minute() == pytest.approx(99.0)
    assert s.steal_ms_per_s() is None  # no steal was read
