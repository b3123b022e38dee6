"""maglev_sim.lockstep.LockstepProtocol, the lockstep plant's side of the loop protocol, with
explicit wall times: it starts only once the loop is connected (and a horizon came), one answer
per sample, no sample beyond the horizon, an unanswered sample sent again once (only without
a horizon) and then its stall reported once."""

import pytest

from maglev_sim.lockstep import CLOCK, RESEND, STALL, START, LockstepProtocol, loop_links


def test_it_publishes_its_clock_until_the_loop_is_connected_then_starts_once():
    p = LockstepProtocol(0.5)
    assert p.watch(0.0, connected=False) == CLOCK
    assert p.watch(0.02, connected=True) == START
    assert p.started
    assert p.watch(0.04, connected=True) is None  # started: nothing to do without a sample


def test_with_a_horizon_it_starts_only_after_the_first_horizon():
    p = LockstepProtocol(0.5, horizon=True)
    assert p.watch(0.0, connected=True) == CLOCK  # no horizon yet (-1)
    assert not p.horizon(-1)  # not newer
    assert not p.horizon(0)  # newer, but not started: nothing to publish yet
    assert p.watch(0.02, connected=True) == START


def test_one_answer_per_sample_and_no_sample_beyond_the_horizon():
    p = LockstepProtocol(0.5, horizon=True)
    p.horizon(2_000_000)
    p.watch(0.0, True)
    assert p.may_sense(2_000_000) and not p.may_sense(2_000_001)
    assert not p.answer()  # no sample out: a message is no answer
    p.published(0.0)
    assert p.answer() and not p.answer()  # the first message answers, the second does not
    assert p.horizon(3_000_000) and p.may_sense(3_000_000)  # moved on while running: go on


def test_an_unanswered_sample_goes_out_again_once_then_its_stall_is_reported_once():
    p = LockstepProtocol(0.5)
    p.watch(0.0, True)
    p.published(1.0)
    assert p.watch(1.5, True) is None  # exactly stall_s: not yet
    assert p.watch(1.51, True) == RESEND
    assert p.watch(1.9, True) is None  # timed from the resend
    assert p.watch(2.02, True) == STALL and p.stalled
    assert p.watch(5.0, True) is None  # reported once
    assert p.answer() and not p.stalled
    p.published(6.0)
    assert p.watch(6.6, True) == RESEND  # a new sample may be sent again once more


def test_with_a_horizon_a_stall_is_reported_without_sending_again():
    p = LockstepProtocol(0.5, horizon=True)
    p.horizon(0)
    p.watch(0.0, True)
    p.published(0.0)
    assert p.watch(0.6, True) == STALL


def test_a_bad_stall_time_is_refused_naming_it():
    with pytest.raises(ValueError, match="lockstep_stall_s = 0"):
        LockstepProtocol(0)


# --- the start: the loop's links (lockstep.loop_links) -------------------------------------

CTRL, DRV, REC = "/maglev/controller", "/maglev/driver", "/rec/recorder"


def links(hall_readers=(CTRL, REC), hall_matched=2, command_writers=(CTRL,),
          command_readers=(DRV, REC), current_writers=(DRV,), currents_matched=1,
          truth_matched=1, truth_wanted=0):
    return loop_links(hall_readers, hall_matched, command_writers, command_readers,
                      current_writers, currents_matched, truth_matched, truth_wanted)


def test_the_loop_starts_when_controller_driver_and_every_reader_and_writer_are_matched():
    assert links() == (True, "")


def test_a_recorder_matched_before_the_controller_does_not_start_the_loop():
    """The failure this guards against: the plant's sample writer had matched one reader (the
    recorder's) and published sample 0, which the controller never got; with a horizon it is
    not sent again and the run stalls."""
    ok, why = links(hall_matched=1)
    assert not ok and "1 of the 2 readers of hall_voltages" in why
    ok, why = links(hall_readers=(REC,), hall_matched=1)
    assert not ok and "no node reads hall_voltages and writes coil_currents/command" in why


def test_the_driver_and_its_answer_must_be_there_and_matched():
    ok, why = links(current_writers=(), currents_matched=0)
    assert not ok and "no node reads coil_currents/command and writes coil_currents" in why
    ok, why = links(currents_matched=0)
    assert not ok and "0 of the 1 writers of coil_currents" in why


def test_the_probe_readers_of_the_true_pose_are_waited_for():
    ok, why = links(truth_matched=0, truth_wanted=1)
    assert not ok and "0 of 1 readers of pose/truth" in why
