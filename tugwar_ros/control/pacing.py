"""When the selector decides, and on which poses: the pacing of the closed loop, ROS-free.

The selector decides on the first poses of each 1/``control_rate`` slot of their stamps, with the
stamp as the time of the decision, so that its decisions are a function of the pose stream (a
replay of a recording decides as the live run did).  Around that rule:

* poses older than ``max_pose_age`` by the node's clock are *stale*: a selector that lags its
  clock (sim time run faster than it keeps up with) would command the field seconds late and learn
  motion under frequencies the field had not yet taken, so it skips them and decides on the newest;
* poses that go back in time (a simulator restart, a looping replay) restart the plan;
* unstamped poses (stamp 0) are timed on their arrival;
* the field amplitude counts as known for poses stamped at least one slot after the first field
  state, so the start is a function of the stamps, not of which topic's first message came first;
  poses to decide on before any field state arrived are *held* (up to ``FIELD_WAIT`` s of their
  stamps) and decided on once one does: the two topics reach the node in no fixed order (a replay
  had its poses stamped 0.108 s taken before the field state stamped 0.031 s published ahead of them),
  and deciding "no field yet" on them at once had made the first decisions a function of that order;
* after ``POSE_SILENCE`` s of the clock with no decision the field is rested: a command repeated
  for ever with no feedback had run motors millimetres off.

:class:`Pacing` keeps that state; the selector node only feeds it stamps and its clock.
"""

from __future__ import annotations

import enum
import math

FIELD_WAIT = 1.0  # s of pose stamps that poses wait for a first field state before they are decided on without
POSE_SILENCE = 2.0  # s of the node's clock without a decision after which the field is rested
NOT_ON_THIS_CLOCK = 60.0  # s: poses older than this by the node's clock are not stamped on it (a replay
#                           without /clock): max_pose_age does not apply to them


class Verdict(enum.Enum):
    """What to do with poses that arrived."""

    DECIDE = "decide"  # the first poses of a new slot: decide on them
    SAME_SLOT = "same slot"  # a slot already decided on
    STALE = "stale"  # older than max_pose_age: skip to the newest waiting poses
    HOLD = "hold"  # a new slot, but no field state has arrived: held (see Pacing.released)


class Pacing:
    """The selector's decision slots, stale poses and silence (see the module docstring).

    Times are seconds of the node's clock (``clock``) and of the poses' stamps (``stamp``), the
    same clock in a lab (sim time from /clock, or the system clock)."""

    def __init__(self, control_rate: float, max_pose_age: float):
        self.control_rate = float(control_rate)
        self.max_pose_age = float(max_pose_age)
        self.decision_time = self.decision_slot = None  # stamp (s) and slot of the poses decided on
        self.decision_on_arrival = False  # ... whose stamp is their arrival (they had none)
        self.last_decision_clock = None  # the clock at the last decision
        self.last_pose_arrival, self.pose_interval = None, 0.0  # the clock at the last poses; how often they come
        self.field_since = None  # stamp of the first field state with an amplitude (-inf: unstamped)
        self.stale_poses = 0  # poses older than max_pose_age, not decided on
        self.resting = False  # rested for want of fresh poses
        self.held = []  # (stamp, on_arrival, poses) of new slots waiting for a first field state, oldest first

    def set_control_rate(self, control_rate: float) -> None:
        self.control_rate = float(control_rate)
        self.decision_slot = None

    def poses_arrived(self, clock: float) -> None:
        """Any poses, even ones to ignore, arrived: how often they come sets the silence's patience."""
        if self.last_pose_arrival is not None and clock > self.last_pose_arrival:
            self.pose_interval = clock - self.last_pose_arrival
        self.last_pose_arrival = clock

    def went_back(self, stamp: float) -> float:
        """How far (s) poses stamped ``stamp`` go back before the last decision (0: they do not).
        Going back forgets the slot, and a field state stamped after them, so the plan restarts
        on them."""
        latest = self.held[-1][0] if self.held else self.decision_time
        if latest is None or stamp >= latest - 1e-9:
            return 0.0
        back = latest - stamp
        self.decision_slot = None
        self.held.clear()  # poses of the timeline left: no field state came for them, nothing to decide
        if self.field_since is not None and self.field_since > stamp:
            self.field_since = None  # a field stamped after these poses: known again from the next one
        return back

    def judge(self, stamp: float, clock: float, on_arrival: bool, poses=None) -> Verdict:
        """Decide on poses stamped ``stamp`` (their arrival when ``on_arrival``), skip them as stale,
        or not (their slot was decided on); on DECIDE they become the decision's poses.  Before any
        field state arrived a new slot's ``poses`` (what the node decides on) are held instead:
        :meth:`released` gives them back."""
        slot = math.floor(stamp * self.control_rate + 1e-6)
        if slot == self.decision_slot:
            return Verdict.SAME_SLOT
        if self.too_old(stamp, clock):
            self.stale_poses += 1
            return Verdict.STALE
        self.decision_slot = slot
        if self.field_since is None:
            self.held.append((stamp, on_arrival, poses))
            return Verdict.HOLD
        self.decision_time, self.decision_on_arrival = stamp, on_arrival
        return Verdict.DECIDE

    def released(self):
        """The held poses to decide on now, oldest first: all of them once a field state has arrived,
        else those ``FIELD_WAIT`` s of stamps older than the newest held (a lab without a field
        generator decides "no field" on them a little late).  Each becomes the decision's poses as
        it is yielded, so the node decides on it before taking the next."""
        while self.held and (self.field_since is not None or self.held[-1][0] - self.held[0][0] > FIELD_WAIT):
            stamp, self.decision_on_arrival, poses = self.held.pop(0)
            self.decision_time = stamp
            yield poses

    def passed_over(self, stamp: float, clock: float) -> None:
        """Poses stamped ``stamp`` were skipped for newer ones waiting behind them: counted as stale
        if they were (unstamped ones are not)."""
        self.stale_poses += int(stamp > 0 and self.too_old(stamp, clock))

    def too_old(self, stamp: float, clock: float) -> bool:
        """Older than ``max_pose_age`` by the clock (and not stamped on another clock)."""
        return 0 < self.max_pose_age < clock - stamp < NOT_ON_THIS_CLOCK

    def field_arrived(self, stamp: float) -> None:
        """A field state with an amplitude, stamped ``stamp`` (<= 0: unstamped)."""
        if self.field_since is None:
            self.field_since = stamp if stamp > 0 else -math.inf  # unstamped: known from its arrival on

    def field_known(self) -> bool:
        """A field state stamped at least one control slot before the poses decided on has arrived
        (unstamped poses or field states: one has arrived)."""
        if self.field_since is None:
            return False
        if self.decision_on_arrival or self.field_since == -math.inf:
            return True
        return self.field_since <= self.decision_time - 1.0 / self.control_rate + 1e-9

    def decided(self, clock: float) -> bool:
        """The planner decided at ``clock``; True if that ends a rest for want of poses."""
        self.last_decision_clock = clock
        ended, self.resting = self.resting, False
        return ended

    def patience(self) -> float:
        """Clock seconds without a decision before the field is rested (longer for slow cameras)."""
        return max(POSE_SILENCE, 3.0 / self.control_rate, 2.5 * self.pose_interval)

    def silent(self, clock: float, waiting: bool) -> float | None:
        """The seconds without a decision, if that is past :meth:`patience` (None otherwise, and
        while the planner waits for its first poses)."""
        if self.last_decision_clock is None or waiting:
            return None
        quiet = clock - self.last_decision_clock
        return quiet if quiet > self.patience() else None
