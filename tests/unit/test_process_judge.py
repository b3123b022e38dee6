"""How `maglev faults --realtime` judges a process-fault row from its bag (maglev_tools.
process_fault_rows.judge): what the other nodes name at ERROR counts for the row only until the row
recovered. The next row's fault follows at once: a 10 ms stop recovers as soon as the watch
ends, and the 50 ms stop after it trips the driver (as it must) 1.6-1.9 s after the 10 ms
stop began, inside the second that /diagnostics is still read after the watch; counted for the
10 ms row, that trip failed it in about half of the full matrices."""

import numpy as np

from maglev_tools import fault_verdict, process_fault_rows
from maglev_tools.process_fault_rows import COMMAND_TIMEOUT_S, WATCH_S, ProcessCase

T0 = 1000.0  # the wall time the row's fault was injected [s]
REST_Z = -1.5e-3
TRIP = ("/maglev/driver", 2, "watchdog tripped: no valid command for 0.0205 s", {})


def levitated(diag):
    """A body held at z = 0 for 3 s from T0 - 0.5 s, commands of 0.8 A, and ``diag``."""
    t = T0 - 0.5 + np.arange(3000) * 1e-3
    truth = np.column_stack([t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)])
    return fault_verdict.Data(truth, truth.copy(), t, np.full(t.size, 0.8), np.full(t.size, 0.8),
                       [(T0 + dt,) + d for dt, d in diag], [], lockstep=False)


def judge(case, diag, recovered_after_s):
    return process_fault_rows.judge(case, levitated(diag), T0, T0 + recovered_after_s, "", [],
                                REST_Z, 2.0, 0.17, stopped_s=case.stop_s)


STALL = ProcessCase("controller stopped 10 ms", "controller", 0.01)


def test_the_stall_row_passes_when_the_trip_is_the_next_rows():
    assert STALL.stop_s < COMMAND_TIMEOUT_S
    recovered = WATCH_S + 0.1  # settled at once: the next fault follows now
    row = judge(STALL, [(recovered + 0.2, TRIP)], recovered)
    assert row.passed, row.failures
    assert row.reaction.startswith("shorter than the driver's command timeout: nothing changes")
    assert row.landing == "levitated" and row.recovered


def test_a_trip_before_the_row_recovered_fails_the_stall_row():
    for when in (0.03, WATCH_S + 0.05):  # during the watch, and in the grace after it
        row = judge(STALL, [(when, TRIP)], WATCH_S + 0.1)
        assert not row.passed
        assert row.failures[0].startswith("a stall shorter than the command timeout: watchdog")


def test_a_slow_recovery_still_reads_only_one_second_past_the_watch():
    late = WATCH_S + process_fault_rows.DIAG_GRACE_S + 0.2
    assert judge(STALL, [(late, TRIP)], late + 5.0).passed


def test_a_kill_is_detected_from_what_the_others_name_and_when():
    kill = ProcessCase("controller killed", "controller")
    row = judge(kill, [(0.021, TRIP)], WATCH_S + 3.0)
    assert row.detected and row.detection_ms == 21.0
    assert row.reaction.startswith("/maglev/driver: watchdog tripped")
    # named only after the row had recovered: not this row's detection
    row = judge(kill, [(WATCH_S + 0.5, TRIP)], WATCH_S + 0.2)
    assert row.failures == ["no other node named it at ERROR in /diagnostics"]


def test_a_node_that_crashes_while_it_stops_fails_the_stack_row():
    row = process_fault_rows.shutdown_row({"plant": 0, "controller": 0, "driver": 0})
    assert row.passed and row.crashes == 0
    row = process_fault_rows.shutdown_row({"plant": 0, "controller": 0, "driver": -11})
    assert not row.passed and row.crashes == 1
    assert row.failures == ["the driver node ended by SIGSEGV when stopped with SIGINT"]
