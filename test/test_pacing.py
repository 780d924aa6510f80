"""The selector's pacing without ROS: decision slots on pose stamps, stale poses, time going back,
when the field counts as known, and the silence after which the field is rested."""

import math

import pytest

from tugwar_ros.control.pacing import FIELD_WAIT, NOT_ON_THIS_CLOCK, POSE_SILENCE, Pacing, Verdict


def _with_field(control_rate=20.0, max_pose_age=1.0):
    """A pacing that has heard an (unstamped) field state: poses are decided on, not held."""
    pacing = Pacing(control_rate=control_rate, max_pose_age=max_pose_age)
    pacing.field_arrived(0.0)
    return pacing


def test_the_first_poses_of_each_slot_of_their_stamps_are_decided_on():
    pacing = _with_field()
    stamps = [0.101, 0.120, 0.149, 0.150, 0.1999, 0.2, 0.37]  # slots 2, 2, 2, 3, 3, 4, 7
    verdicts = [pacing.judge(stamp, clock=stamp + 0.01, on_arrival=False) for stamp in stamps]
    assert verdicts == [Verdict.DECIDE, Verdict.SAME_SLOT, Verdict.SAME_SLOT, Verdict.DECIDE, Verdict.SAME_SLOT,
                        Verdict.DECIDE, Verdict.DECIDE]
    assert pacing.decision_time == 0.37 and pacing.decision_slot == 7 and pacing.stale_poses == 0
    pacing.set_control_rate(10.0)  # a new rate forgets the slot: the next poses are decided on
    assert pacing.judge(0.371, clock=0.38, on_arrival=False) is Verdict.DECIDE and pacing.decision_slot == 3


def test_poses_older_than_max_pose_age_by_the_clock_are_stale_unless_on_another_clock():
    pacing = _with_field()
    assert pacing.judge(10.0, clock=11.5, on_arrival=False) is Verdict.STALE
    assert pacing.stale_poses == 1 and pacing.decision_time is None  # not decided on
    assert pacing.judge(10.6, clock=11.5, on_arrival=False) is Verdict.DECIDE
    # stamped on another clock (a replay without /clock): max_pose_age does not apply
    assert pacing.judge(20.0, clock=20.0 + NOT_ON_THIS_CLOCK + 1.0, on_arrival=False) is Verdict.DECIDE
    pacing.passed_over(9.0, clock=11.5)  # skipped for newer ones behind it: stale, counted
    pacing.passed_over(11.2, clock=11.5)  # skipped but fresh: not stale
    pacing.passed_over(0.0, clock=11.5)  # unstamped: not stale
    assert pacing.stale_poses == 2
    off = _with_field(max_pose_age=0.0)  # 0: every pose is decided on
    assert off.judge(10.0, clock=50.0, on_arrival=False) is Verdict.DECIDE and off.stale_poses == 0


def test_poses_that_go_back_in_time_forget_the_slot_and_a_later_field_state():
    pacing = Pacing(control_rate=20.0, max_pose_age=1.0)
    pacing.field_arrived(5.0)
    assert pacing.judge(5.2, clock=5.2, on_arrival=False) is Verdict.DECIDE
    assert pacing.went_back(5.2) == 0.0 and pacing.went_back(5.3) == 0.0
    assert pacing.went_back(1.0) == pytest.approx(4.2)
    assert pacing.decision_slot is None and pacing.field_since is None  # stamped after these poses
    pacing.field_arrived(0.9)
    assert pacing.judge(1.0, clock=1.0, on_arrival=False) is Verdict.DECIDE and pacing.field_known()


def test_the_field_is_known_for_poses_stamped_a_slot_after_the_first_field_state():
    pacing = Pacing(control_rate=20.0, max_pose_age=1.0)
    assert not pacing.field_known()
    pacing.field_arrived(2.0)
    pacing.field_arrived(1.0)  # only the first counts
    assert pacing.field_since == 2.0
    pacing.judge(2.03, clock=2.03, on_arrival=False)
    assert not pacing.field_known()  # within the field state's own slot
    pacing.judge(2.05, clock=2.05, on_arrival=False)
    assert pacing.field_known()
    unstamped = Pacing(control_rate=20.0, max_pose_age=1.0)
    unstamped.field_arrived(0.0)  # unstamped: known from its arrival on
    unstamped.judge(0.001, clock=0.001, on_arrival=False)
    assert unstamped.field_since == -math.inf and unstamped.field_known()
    by_arrival = Pacing(control_rate=20.0, max_pose_age=1.0)
    by_arrival.field_arrived(3.0)
    by_arrival.judge(3.0, clock=3.0, on_arrival=True)  # unstamped poses: a field state has arrived
    assert by_arrival.field_known()


def test_the_field_is_rested_after_a_silence_longer_for_slow_poses():
    pacing = Pacing(control_rate=20.0, max_pose_age=1.0)
    assert pacing.silent(100.0, waiting=False) is None  # never decided: nothing to rest from
    assert not pacing.decided(10.0)
    assert pacing.silent(10.0 + POSE_SILENCE - 0.1, waiting=False) is None
    assert pacing.silent(10.0 + POSE_SILENCE + 0.1, waiting=False) == pytest.approx(POSE_SILENCE + 0.1)
    assert pacing.silent(10.0 + POSE_SILENCE + 0.1, waiting=True) is None  # waiting for its first poses
    for clock in (20.0, 22.0):  # poses every 2 s: patience of 2.5 intervals
        pacing.poses_arrived(clock)
    assert pacing.patience() == pytest.approx(5.0)
    assert pacing.silent(10.0 + 4.0, waiting=False) is None
    pacing.set_control_rate(0.5)  # a slow control rate: three of its slots
    assert pacing.patience() == pytest.approx(6.0)
    pacing.resting = True
    assert pacing.decided(30.0) and not pacing.resting and not pacing.decided(30.1)


def test_poses_before_any_field_state_are_held_and_decided_on_in_turn_once_one_arrives():
    """The topics reach the node in no fixed order: poses stamped after a field state may come
    first.  Held, they are decided on as if it had come first, so the decisions are a function of
    the stamps (a replay decides as the live run did)."""
    pacing = Pacing(control_rate=20.0, max_pose_age=1.0)
    stamps = [0.028, 0.068, 0.108, 0.120]  # slots 0, 1, 2, 2: the last is of a held slot
    verdicts = [pacing.judge(stamp, clock=stamp, on_arrival=False, poses=f"poses {stamp}") for stamp in stamps]
    assert verdicts == [Verdict.HOLD, Verdict.HOLD, Verdict.HOLD, Verdict.SAME_SLOT]
    assert list(pacing.released()) == [] and pacing.decision_time is None  # no field yet: still held
    pacing.field_arrived(0.0308)  # stamped before the last two poses, heard after them
    known = []
    for poses in pacing.released():  # each becomes the decision's as it is yielded
        known.append((poses, pacing.decision_time, pacing.field_known()))
    assert known == [("poses 0.028", 0.028, False), ("poses 0.068", 0.068, False), ("poses 0.108", 0.108, True)]
    assert pacing.held == [] and pacing.judge(0.16, clock=0.16, on_arrival=False) is Verdict.DECIDE


def test_without_a_field_state_held_poses_go_once_newer_ones_are_field_wait_on():
    """A lab without a field generator: decided on ("no field") a little late, never kept for good."""
    pacing = Pacing(control_rate=20.0, max_pose_age=0.0)
    stamps = [0.05 * k for k in range(1, 60)]  # 2.9 s of slots
    released = []
    for stamp in stamps:
        assert pacing.judge(stamp, clock=stamp, on_arrival=False, poses=stamp) is Verdict.HOLD
        released.extend((poses, pacing.decision_time) for poses in pacing.released())
        assert pacing.held[-1][0] - pacing.held[0][0] <= FIELD_WAIT + 1e-9  # bounded
    assert [poses for poses, _ in released] == stamps[:len(released)]  # in turn, each as its own decision
    assert all(poses == decided for poses, decided in released) and not pacing.field_known()
    assert stamps[len(released)] >= stamps[-1] - FIELD_WAIT - 1e-9
    assert pacing.went_back(1.0) > 0 and pacing.held == []  # a timeline left: its held poses are dropped
