"""Scenario files (maglev_tools.scenario) and the runner's pure parts (maglev_tools.scenario_run):
a malformed file is refused with its line and the reason before anything runs; times and units
are read as the verbs read them; the expect verdict names the bound that failed; a wait_until
holds only after its band held for the whole ``for``; record spans choose what is written."""

import math

import pytest

from maglev_bringup.environment import scenario_path
from maglev_tools import scenario as sc
from maglev_tools import scenario_run as sr

GOOD = """\
scenario: short
events:
  - at: 0.1s
    levitate: {}
  - after: 0.5s
    step: {axis: z, value: 50um}
  - after: 200ms
    set: {node: driver, name: command_timeout_s, value: 0.05}
  - after: 0.1s
    wait_until: {axis: z, within: 2um, for: 50ms, timeout: 1s}
  - after: 0.3s
    record: stop
  - after: 0.1s
    record: start
  - after: 0.1s
    end: {}
expect:
  z:
    settling_ms: {max: 110}
  all:
    overshoot_pct: {min: 0, max: 2}
"""


def test_a_well_formed_file_gives_its_events_in_si_units():
    s = sc.parse(GOOD, "short.yaml")
    assert [e.kind for e in s.events] == ["levitate", "step", "set", "wait_until", "record",
                                          "record", "end"]
    assert s.events[0].at_s == 0.1 and s.events[1].after_s == 0.5
    assert s.events[1].value == 50e-6  # 50 um in m, exactly as the verbs read it
    assert s.events[2].after_s == 0.2 and s.events[2].value == 0.05
    w = s.events[3]
    assert (w.topic, w.axis, w.within, w.of, w.hold_s, w.timeout_s) == (
        "pose/truth", "z", 2e-6, None, 0.05, 1.0)
    assert [b.axis for b in s.expect] == ["z", "all"]
    # the timeline stops at the first wait_until whose time is not known yet
    assert [round(t, 9) for t, _ in s.timeline()] == [0.1, 0.6, 0.8, 0.9]
    # with the wait's time known, the rest counts from it
    t = [round(t, 9) for t, _ in s.timeline({3: 1.25})]
    assert t == [0.1, 0.6, 0.8, 0.9, 1.55, 1.65, 1.75]


def test_the_shipped_demo_is_well_formed_and_steps_every_axis_and_back():
    s = sc.load(scenario_path("demo.yaml"))
    steps = [(e.axis, e.value) for e in s.events if e.kind == "step"]
    assert [a for a, _ in steps] == [a for a in sc.AXES for _ in (0, 1)]
    assert all(v == 0.0 for _, v in steps[1::2]) and all(v > 0 for _, v in steps[0::2])
    assert s.events[0].kind == "levitate" and s.events[-1].kind == "end"


@pytest.mark.parametrize("text, line, words", [
    ("events: [", 1, "not YAML"),
    ("scenario: x\nevents:\n  - at: 1s\n    fly: {}\n", 4, "unknown key 'fly'"),
    ("events:\n  - levitate: {}\n  - after: 1s\n    end: {}\n", 2, "exactly one of 'at'"),
    ("events:\n  - at: 1s\n    step: {axis: w, value: 1um}\n  - after: 1s\n    end: {}\n", 3,
     "axis = 'w'"),
    ("events:\n  - at: 1s\n    step: {axis: z, value: 1mrad}\n  - after: 1s\n    end: {}\n",
     3, "'mrad' is not a unit of length"),
    ("events:\n  - at: -1s\n    levitate: {}\n  - after: 1s\n    end: {}\n", 2, ">= 0"),
    ("events:\n  - at: 1s\n    levitate: {}\n  - at: 0.5s\n    land: {}\n"
     "  - after: 1s\n    end: {}\n", 4, "before the previous event"),
    ("events:\n  - at: 1s\n    levitate: {}\n", 2, "the last event must be end"),
    ("events:\n  - at: 1s\n    end: {}\n  - after: 1s\n    end: {}\n", 2, "end must be the last"),
    ("events:\n  - at: 1s\n    set: {node: pump, name: a, value: 1}\n  - after: 1s\n"
     "    end: {}\n", 3, "node = 'pump'"),
    ("events:\n  - at: 1s\n    set: {node: plant, name: a, value: .nan}\n  - after: 1s\n"
     "    end: {}\n", 3, "value = nan is invalid: allowed a finite number"),
    ("events:\n  - at: 1s\n    set: {node: plant, name: a, value: [1, 2.5]}\n  - after: 1s\n"
     "    end: {}\n", 3, "value = [1, 2.5] is invalid"),  # one type per list, as nodes take
    ("events:\n  - at: 1s\n    set: {node: plant, name: 'a ', value: 1}\n  - after: 1s\n"
     "    end: {}\n", 3, "name = 'a ' is invalid"),
    ("events:\n  - at: 1s\n    wait_until: {axis: z, within: 1um}\n  - after: 1s\n"
     "    end: {}\n", 3, "needs 'timeout'"),
    ("events:\n  - at: 1s\n    record: start\n  - after: 1s\n    end: {}\n", 2,
     "already recording"),
    ("events:\n  - at: 1s\n    end: {}\nexpect:\n  z:\n    settle: {max: 1}\n", 6,
     "'settle' is not a metric"),
    ("events:\n  - at: 1s\n    end: {}\nexpect:\n  z:\n    rise_ms: {min: 9, max: 1}\n", 6,
     "min 9 > max 1"),
    ("events:\n  - at: 1s\n    end: {}\nexpect:\n  z:\n    rise_ms: {max: fast}\n", 6,
     "not a finite number"),
    ("events:\n  - at: 1s\n    end: {}\n  - at: 1s\n    end: {}\n", 2, "end must be the last"),
    ("scenario: x\nscenario: y\nevents: []\n", 2, "given twice"),
])
def test_a_malformed_file_is_refused_with_its_line_and_the_reason(text, line, words):
    with pytest.raises(sc.ScenarioError) as err:
        sc.parse(text, "bad.yaml")
    assert err.value.line == line, str(err.value)
    assert words in err.value.reason, str(err.value)
    assert str(err.value).startswith(f"bad.yaml:{line}: ")


def test_a_missing_file_is_refused_with_the_reason(tmp_path):
    with pytest.raises(sc.ScenarioError, match="cannot read it"):
        sc.load(tmp_path / "none.yaml")


def test_the_verdict_names_each_bound_that_fails_and_passes_when_all_hold():
    s = sc.parse(GOOD, "short.yaml")
    rows = [{"axis": "z", "t_s": 0.6, "settling_ms": 95.0, "overshoot_pct": 0.5},
            {"axis": "x", "t_s": 1.0, "settling_ms": 300.0, "overshoot_pct": 2.5}]
    failures = sc.check_bounds(s, rows)
    assert len(failures) == 1
    assert "expect.all.overshoot_pct" in failures[0] and "2.5 > max 2" in failures[0]
    assert "the x step at 1.000 s" in failures[0]
    rows[1]["overshoot_pct"] = 1.0
    assert sc.check_bounds(s, rows) == []
    # an axis with a bound and no step fails: the run did not show what it promised
    assert "no step of z" in sc.check_bounds(s, rows[1:])[0]


def test_times_land_on_the_plant_grid_and_node_events_carry_them():
    assert sr.on_grid(0.2, 1_000_000) == 200_000_000
    assert sr.on_grid(0.0004, 1_000_000) == 0 and sr.on_grid(0.0006, 1_000_000) == 1_000_000
    s = sc.parse(GOOD, "short.yaml")
    (lev,) = sr.node_events("run1", 0, s.events[0], 100_000_000)
    assert (lev.node, lev.kind, lev.t_ns) == ("controller", "levitate", 100_000_000)
    (step,) = sr.node_events("run1", 1, s.events[1], 600_000_000)
    assert (step.node, step.kind, step.name, step.value) == (
        "controller", "parameter", "setpoint.z", 50e-6)
    (par,) = sr.node_events("run1", 2, s.events[2], 800_000_000)
    assert (par.node, par.name, par.value) == ("driver", "command_timeout_s", 0.05)
    assert sr.node_events("run1", 3, s.events[3], 0) == []  # the runner's own


def test_a_wait_holds_only_once_the_band_held_for_the_whole_duration():
    h = sr.Hold(target=0.0, within=1.0, hold_ns=3)
    seq = [(0, 5.0), (1, 0.5), (2, 0.5), (3, 2.0), (4, 0.0), (5, -0.9), (6, 1.0), (7, 0.2)]
    got = [h.feed(t, v) for t, v in seq]
    # in the band from 4 on (3 broke the first run); held 3 ns at 7
    assert got == [None] * 7 + [7]
    assert sr.Hold(0.0, 1.0, 0).feed(9, math.nan) is None


def test_record_spans_choose_what_is_written():
    spans = sr.Spans()
    spans.set(300, False)
    spans.set(500, True)
    assert [spans.recording(t) for t in (0, 299, 300, 499, 500, 900)] == [
        True, True, False, False, True, True]


def test_during_a_wait_the_plant_never_passes_the_first_event_after_it():
    """Whatever sample completes the wait, the event after it (``gap`` after the sample that
    follows) is later than every horizon given before: it can still be placed exactly."""
    dt, gap = 10, 50
    values = [5.0, 3.0, 0.5, 0.2, 9.0, 0.1, 0.0, 0.3]
    judge = sr.Judge("truth", 0, 100, sr.Hold(0.0, 1.0, 20), gap, 10**6, dt)
    horizons = [judge.horizon(10**9)]
    got = None
    for k, v in enumerate(values):
        got = judge("truth", 100 + k * dt, [v])
        if got is not None:
            break
        assert judge("pose", 100 + k * dt, [0.0]) is None  # another topic is not judged
        horizons.append(judge.horizon(10**9))
    assert got == 100 + 7 * dt  # in the band from sample 5 on, held 20 ns at sample 7
    assert got + dt + gap > max(horizons)
    assert judge.horizon(120) == 120  # never past the runner's other limits


def _rate_run(rate, hz, t_end_s, look_s=0.002):
    """Feed a CountRate the count of a stream of ``hz`` messages/s from t = 0, read every
    ``look_s``; returns [(t, verdict)]."""
    out, t = [], 0.0
    while t <= t_end_s + 1e-12:
        out.append((t, rate.observe(t, int(hz * t))))
        t += look_s
    return out


def test_a_stream_counts_as_at_rate_once_a_whole_window_came_fast_enough():
    """1 kHz plant, 0.2-s window, slack 1.25: at rate means at least 800 messages/s over the
    last 0.2 s of readings; a stream at 850/s is, from the first reading 0.2 s after the first
    one, and never before; one at 750/s (or the 120/s of a loop whose links are not matched)
    never is."""
    fast = _rate_run(sr.CountRate(1e-3, 0.2, 1.25), 850, 1.0)
    assert not any(v for t, v in fast if t < 0.2 - 1e-9)
    assert all(v for t, v in fast if t >= 0.2 + 1e-9)
    for hz in (750, 120):
        assert not any(v for _, v in _rate_run(sr.CountRate(1e-3, 0.2, 1.25), hz, 1.0))


def test_a_stream_that_stops_or_starts_late_is_judged_on_the_last_window_only():
    """100/s for 0.5 s, then 1000/s, then stopped at 1.0 s, read every 2 ms: the last 0.2 s
    hold 100 (0.7 - t) + 1000 (t - 0.5) messages, the 160 of 800/s from t = 590 / 900 ≈ 0.656 s,
    until after the stop they hold 1000 (1.2 - t), fewer than 160 from t = 1.04 s."""
    rate = sr.CountRate(1e-3, 0.2, 1.25)
    t, n, verdicts = 0.0, 0.0, []
    while t < 1.5:
        verdicts.append((t, rate.observe(t, int(n + 1e-9))))
        n += 0.002 * (100 if t < 0.5 - 1e-9 else (1000 if t < 1.0 - 1e-9 else 0))
        t += 0.002
    assert not any(v for t, v in verdicts if t < 0.64)
    assert all(v for t, v in verdicts if 0.68 <= t < 1.0)
    assert not any(v for t, v in verdicts if t >= 1.06)


def test_a_count_rate_refuses_a_period_window_or_slack_that_is_not_positive():
    for kwargs in ({"period_s": 0.0}, {"window_s": float("nan")}, {"slack": -1.0}):
        args = {"period_s": 1e-3, "window_s": 0.2, "slack": 1.25, **kwargs}
        name = next(iter(kwargs))
        with pytest.raises(ValueError, match=name):
            sr.CountRate(**args)


def _plant_seconds(shares):
    """The plant's per-second reports at t = 1, 2, ... s: 1000 samples each, the given on-time
    shares [%] and 5 unanswered samples in each late second."""
    from maglev_tools import soak

    s = soak.Seconds()
    for k, pct in enumerate(shares, start=1):
        s.add(float(k), {"answered_samples": str(1000 if pct == 100 else 995),
                         "unanswered_samples": "0" if pct == 100 else "5",
                         "on_time_pct": f"{pct:.2f}"})
    return s


def test_the_loop_timing_of_a_run_is_over_the_reports_of_its_own_seconds():
    """A run from t = 2.5 s to 5.5 s: the reports at 4 and 5 s cover seconds inside it; those at
    1, 2 and 3 s (before or across its start) and at 6 s (after it) do not count."""
    s = _plant_seconds([50.0, 50.0, 50.0, 100.0, 90.0, 50.0])
    pct, unanswered = sr.loop_timing(s, 2.5, 5.5)
    assert pct == pytest.approx(95.0) and unanswered == 5
    assert sr.loop_timing(s, 10.0, 10.5) == (None, None)  # no report of that span


def _report(**kw):
    r = sr.Report("demo", "bags/x", False, failures=["expect.all.settling_ms: ..."], bounds=1)
    for k, v in kw.items():
        setattr(r, k, v)
    return r


def test_a_failed_real_time_run_on_a_late_loop_or_a_stealing_host_says_so():
    late = _report(loop_on_time_pct=97.5, loop_unanswered=12, host_steal_ms_per_s=3.0)
    # the host stole, but the loop held its deadline: not a late loop
    stolen = _report(loop_on_time_pct=99.95, loop_unanswered=0, host_steal_ms_per_s=40.0)
    held = _report(loop_on_time_pct=99.95, loop_unanswered=0, host_steal_ms_per_s=2.0)
    # no plant report came: the steal alone decides
    unseen = _report(host_steal_ms_per_s=40.0)
    assert sr.late_loop(late) and sr.late_loop(unseen)
    assert not sr.late_loop(stolen) and not sr.late_loop(held)
    assert "? % of the samples answered on time, ? unanswered" in sr.format_report(unseen)
    text = sr.format_report(late)
    assert "loop: 97.50 % of the samples answered on time, 12 unanswered" in text
    assert "the host's steal 3.0 ms/s" in text
    assert "the loop itself was late in this run" in text
    assert "the loop itself was late" not in sr.format_report(held)
    # lockstep: no loop line (the loop waits for every answer on plant time)
    lock = sr.Report("demo", "bags/x", True, bounds=1)
    assert "loop:" not in sr.format_report(lock)
    assert sr.late_loop(lock) is False


def test_expect_for_a_law_replaces_expect_when_the_controller_runs_it():
    text = GOOD + """expect_for:
  lqg:
    all:
      settling_ms: {max: 30}
"""
    s = sc.parse(text, "laws.yaml")
    assert s.law == "ipd" and [b.metric for b in s.bounds()] == ["settling_ms", "overshoot_pct"]
    fast = s.with_law("lqg")
    assert fast.law == "lqg" and [(b.axis, b.high) for b in fast.bounds()] == [("all", 30.0)]
    assert fast.parameters["controller"]["control_law"] == "lqg"
    assert "controller" not in s.parameters  # the original is unchanged
    rows = [{"axis": "z", "t_s": 0.6, "settling_ms": 40.0, "overshoot_pct": 0.5}]
    assert sc.check_bounds(s, rows) == []
    assert "40 > max 30" in sc.check_bounds(fast, rows)[0]
    with pytest.raises(ValueError, match="control_law = 'pid'"):
        s.with_law("pid")


@pytest.mark.parametrize("extra,words", [
    ("expect_for:\n  pid:\n    all:\n      settling_ms: {max: 30}\n", "not a control law"),
    ("parameters:\n  controller:\n    control_law: pid\n", "control_law = 'pid' is invalid"),
])
def test_an_unknown_law_is_refused_with_its_line(extra, words):
    with pytest.raises(sc.ScenarioError, match=words):
        sc.parse(GOOD + extra, "laws.yaml")


def test_the_shipped_demo_judges_the_model_based_law_by_its_targets():
    s = sc.load(scenario_path("demo.yaml")).with_law("lqg")
    bounds = {(b.axis, b.metric): b.high for b in s.bounds()}
    assert bounds[("all", "settling_ms")] == 30.0
    assert bounds[("z", "precision_true")] == 0.15 and bounds[("x", "overshoot_pct")] == 1.0
