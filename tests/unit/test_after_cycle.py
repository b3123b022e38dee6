"""diagnostics.AfterCycle: a periodic report waits for the end of the next control cycle while
the loop runs (so it never delays a queued sample) and runs at its timer when the loop is idle."""

import time

from maglev_ros.diagnostics import AfterCycle


def test_a_report_due_while_the_loop_runs_waits_for_the_end_of_the_next_cycle():
    runs = []
    report = AfterCycle(lambda: runs.append(time.monotonic()), idle_s=10.0)
    report.cycle_done()  # the loop runs
    report.timer()
    assert runs == [] and report.due
    report.cycle_done()
    assert len(runs) == 1 and not report.due
    report.cycle_done()
    assert len(runs) == 1  # once per timer tick


def test_without_cycles_the_timer_runs_the_report_itself():
    runs = []
    report = AfterCycle(lambda: runs.append(1), idle_s=0.0)
    report.timer()  # no cycle ever
    assert runs == [1]
    report.cycle_done()
    time.sleep(0.001)
    report.timer()  # the last cycle is older than idle_s
    assert runs == [1, 1] and not report.due


def test_a_report_still_due_at_the_next_tick_runs_then():
    runs = []
    report = AfterCycle(lambda: runs.append(1), idle_s=10.0)
    report.cycle_done()
    report.timer()  # due; then the loop stops (no cycle_done) ...
    report.timer()  # ... and the next tick reports instead of skipping a period
    assert runs == [1] and not report.due
