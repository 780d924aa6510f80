"""``selector``: band-based selective control of a fleet, in closed loop on ``swimmers/poses``.

From each motor's design it computes the velocity table U_n(F) over the lab's frequency range,
both senses of rotation (``velocity_profile``, decoupled or coupled model, at the field amplitude
``field/state`` reports), and per motor its selectivity

    S_n(F) = |U_n(F)| / max_{m != n} |U_m(F)|

and operating band (where S_n >= ``min_selectivity``).  It brings the motors to their goals one at
a time: for the selected motor it picks the frequency (and sense) that moves it toward its goal
with the largest selectivity (capped at ``selectivity_target``; among near-equals, the fastest
that does not exceed |distance| / ``approach_time``), re-decides at ``control_rate`` from the
measured poses (on the first ``swimmers/poses`` of each 1/``control_rate`` slot of their stamps, so
its decisions are a function of the pose stream: a replayed recording drives it as the live run
did), stops it within ``goal_tolerance``, rests the field (below every band, where a balanced tug-of-war motor does not move) for ``settle_time``, corrects a motor that settled off its
goal (at most ``max_corrections`` times: when the field stops, a slipping helix re-locks and moves
its motor by up to R |A_j| pi, the position resolution of frequency control), then moves on.  After
a pass over the fleet, motors pushed out of tolerance by the others' moves are visited again
(``max_passes``).
Feedback, not dead reckoning: the model only ranks frequencies; progress is measured.

Publishes ``field/frequency_command`` (std_msgs/Float64, Hz) and ``selector/status``
(diagnostic_msgs/DiagnosticArray).  Goals: the lab file, the ``goals`` parameter, or
``swimmers/<name>/goal`` (geometry_msgs/PointStamped).  Service ``selector/restart``
(std_srvs/Trigger) starts the plan over.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from tugwar_ros.io.lab_file import Lab, load_lab
from tugwar_ros.model import MODELS, motor_coefficients
from tugwar_ros.selection import (DEFAULT_FREQUENCY_RESOLUTION, DEFAULT_MAX_FREQUENCY, DEFAULT_MIN_SELECTIVITY,
                                  Decision, candidate_mask, choose_frequency,
                                  operating_band, rest_frequency, robust_table, run_around, selectivity_text,
                                  velocity_table)
from tugwar_ros.nodes import parameters as params
from tugwar_ros.nodes.parameters import Spec


SETTLE_EXTENSIONS = 4  # a settling motor is judged after at most this many settle_time

SPECS = (
    Spec("lab_file", "", "lab YAML with the fleet and goals (empty: the shipped config/lab.yaml)", read_only=True,
         constraint="a lab YAML path, or empty"),
    Spec("model", "decoupled", "model of the velocity tables", choices=MODELS),
    Spec("max_frequency", DEFAULT_MAX_FREQUENCY, "largest frequency magnitude the selector commands (table range), Hz", 0.1, 1000.0),
    Spec("frequency_resolution", DEFAULT_FREQUENCY_RESOLUTION, "spacing of the velocity table, Hz", 1e-4, 10.0),
    Spec("goal_tolerance", 2.0e-6, "a motor within this distance of its goal is there, m", 1e-9, 1.0),
    Spec("stop_fraction", 0.25, "stop a move once the error is below this fraction of goal_tolerance", 0.05, 1.0),
    Spec("max_corrections", 3, "corrections of one motor after it settled off its goal, before moving on", 0, 100),
    Spec("control_rate", 20.0, "decisions per second (of the poses' stamps), Hz", 0.1, 1000.0),
    Spec("approach_time", 2.0, "near a goal the speed is capped at distance / approach_time, s", 0.01, 1e4),
    Spec("min_speed", 2.0e-7, "slowest predicted speed worth commanding, m/s", 0.0, 1.0),
    Spec("selectivity_target", 50.0, "selectivity above which frequencies count as equally clean", 1.0, 1e9),
    Spec("min_selectivity", DEFAULT_MIN_SELECTIVITY, "a motor's operating band: where its selectivity is at least "
         "this", 1.0, 1e9),
    Spec("rest_frequency", -1.0, "field frequency between moves, Hz; < 0: automatic (below every band, or 0)",
         -1.0, 1000.0),
    Spec("settle_time", 0.5, "rest between moves before checking the goal again, s", 0.0, 60.0),
    Spec("robustness", 0.05, "trust the model only to +- this fraction of the frequency (fabrication error)",
         0.0, 0.5),
    Spec("progress_window", 1.5, "a move that makes less than progress_fraction of its predicted progress "
         "in this time gets its frequency blocked, s", 0.05, 600.0),
    Spec("progress_fraction", 0.25, "see progress_window", 0.0, 1.0),
    Spec("max_passes", 3, "passes over the fleet to fix motors the others' moves displaced", 1, 100),
    Spec("goals", [0.0], "goals, x y z per motor in fleet order, m; [0.0]: the lab file's goals",
         constraint="3 finite numbers per motor, or [0.0]"),
    Spec("autostart", True, "start moving as soon as poses and field arrive"),
)


class Selector(Node):
    """Brings each motor of the fleet to its goal in turn, by frequency choice and pose feedback."""

    def __init__(self, lab: Lab | None = None, **node_options):
        super().__init__("selector", **node_options)
        params.declare(self, SPECS)
        self.add_on_set_parameters_callback(params.validator(SPECS, self._check))
        self.add_post_set_parameters_callback(self._apply)
        self.config = params.values(self, SPECS)
        self.lab = lab if lab is not None else load_lab(self.config["lab_file"] or None)
        self.names = self.lab.names
        self.axis = self.lab.rotation_axis
        problem = self._check({"goals": self.config["goals"]})
        if problem:
            from tugwar_ros.errors import TugwarInputError

            raise TugwarInputError(f"selector: parameter {problem}")
        self.goals = self._goals_from_parameter(self.config["goals"])
        self.positions = None
        self.amplitude = None
        self.table = None
        self.rejected_poses = 0
        self.decision_time = None  # the stamp of the poses the current decision is made on, s
        self.decision_slot = None  # floor(decision_time * control_rate)
        self.last_publish = -math.inf  # ROS time of the last command, s
        self.command_publisher = self.create_publisher(Float64, "field/frequency_command", 10)
        self.status_publisher = self.create_publisher(DiagnosticArray, "selector/status", 10)
        self.create_subscription(PoseArray, "swimmers/poses", self.on_poses, 10)
        self.create_subscription(JointState, "field/state", self.on_field, 10)
        for row, name in enumerate(self.names):
            self.create_subscription(PointStamped, f"swimmers/{name}/goal",
                                     lambda message, row=row: self.on_goal(row, message), 10)
        self.create_service(Trigger, "selector/restart", self.on_restart)
        self.warn_about_stopping_kicks()
        self.restart()
        self.ensure_table()  # at the lab's reference field, before spinning (the coupled model takes seconds)
        self.timer = self.create_timer(1.0 / self.config["control_rate"], self.heartbeat)

    # parameters ---------------------------------------------------------------------------
    def _check(self, changed: dict) -> str | None:
        if "goals" in changed:
            goals = list(changed["goals"])
            if not all(isinstance(v, float) and math.isfinite(v) for v in goals):
                return f"goals = {goals!r}: allowed: finite numbers (m)"
            if goals != [0.0] and hasattr(self, "names") and len(goals) != 3 * len(self.names):
                return (f"goals has {len(goals)} numbers; allowed: [0.0] (the lab file's goals) or "
                        f"3 per motor = {3 * len(self.names)}")
        return None

    def _apply(self, parameters) -> None:
        names = {parameter.name for parameter in parameters}
        self.config = params.values(self, SPECS)
        if names & {"model", "max_frequency", "frequency_resolution", "robustness"}:
            self.table = None  # rebuilt at the next decision
            self.region = None
        if "goals" in names:
            self.goals = self._goals_from_parameter(self.config["goals"])
            self.restart()
        if "control_rate" in names:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.config["control_rate"], self.heartbeat)
            self.decision_slot = None

    def _goals_from_parameter(self, goals) -> np.ndarray:
        goals = list(goals)
        if goals == [0.0]:
            return self.lab.goals()
        return self._onto_lines(np.asarray(goals, dtype=float).reshape(-1, 3))

    def _onto_lines(self, goals: np.ndarray) -> np.ndarray:
        """Goals projected onto each motor's swimming line (start + s axis): motors swim only along it."""
        start = self.lab.positions()
        return start + ((goals - start) @ self.axis)[:, None] * self.axis

    def warn_about_stopping_kicks(self) -> None:
        """Tug-of-war motors move by slipping; when the field stops, a slipping helix re-locks to
        the nearest lock phase, so (with sum_j A_j = 0, Eq 23) the motor settles on a lattice of
        spacing 2 pi R |A_j|: up to R |A_j| pi from where it was, the position resolution of
        frequency control.  Say so when the tolerance leaves no room for it."""
        coefficients = motor_coefficients(self.lab.motors)
        kick = self.lab.length_scale * math.pi * np.abs(coefficients.propulsion).max(axis=1)
        room = (1.0 - self.config["stop_fraction"]) * self.config["goal_tolerance"]
        worst = int(np.argmax(kick))
        if kick[worst] > room:
            self.get_logger().info(
                f"goal_tolerance {self.config['goal_tolerance'] * 1e6:g} um leaves {room * 1e6:.2f} um for the "
                f"re-locking kick when a move stops, up to {kick[worst] * 1e6:.2f} um for '{self.names[worst]}' "
                "(R |A_j| pi): expect corrections")

    # inputs -------------------------------------------------------------------------------
    def on_poses(self, message: PoseArray) -> None:
        if len(message.poses) != len(self.names):
            self.rejected_poses += 1
            self.get_logger().warning(f"ignored swimmers/poses with {len(message.poses)} poses; the fleet has "
                                      f"{len(self.names)}", throttle_duration_sec=2.0)
            return
        positions = np.array([(p.position.x, p.position.y, p.position.z) for p in message.poses])
        if not np.all(np.isfinite(positions)):
            self.rejected_poses += 1
            self.get_logger().warning("ignored swimmers/poses with non-finite positions", throttle_duration_sec=2.0)
            return
        self.positions = positions
        stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
        if stamp <= 0:  # unstamped: timed on arrival
            stamp = self.clock_seconds()
        if self.decision_time is not None and stamp < self.decision_time - 1e-9:
            self.get_logger().warning(f"swimmers/poses went back in time by {self.decision_time - stamp:.3g} s "
                                      "(a simulator restart, a replay looping): plan restarted")
            self.restart()
            self.decision_slot = None
        slot = math.floor(stamp * self.config["control_rate"] + 1e-6)
        if slot != self.decision_slot:  # the first poses of this control slot: decide on them
            self.decision_slot, self.decision_time = slot, stamp
            self.tick()

    def on_field(self, message: JointState) -> None:
        if message.effort and math.isfinite(message.effort[0]) and message.effort[0] > 0:
            self.amplitude = float(message.effort[0])

    def on_goal(self, row: int, message: PointStamped) -> None:
        goal = np.array([message.point.x, message.point.y, message.point.z])
        if not np.all(np.isfinite(goal)):
            self.get_logger().warning(f"ignored goal for '{self.names[row]}': not finite")
            return
        goals = self.goals.copy()
        goals[row] = goal
        goals = self._onto_lines(goals)
        if np.linalg.norm(goals[row] - goal) > self.config["goal_tolerance"]:
            self.get_logger().warning(f"goal for '{self.names[row]}' is off its swimming line; using its projection")
        self.goals = goals
        self.get_logger().info(f"new goal for '{self.names[row]}': z = {goals[row] @ self.axis * 1e6:.2f} um")
        self.restart()

    def on_restart(self, request, response):
        self.restart()
        response.success, response.message = True, "plan restarted from the first motor"
        return response

    def restart(self) -> None:
        self.mode = "waiting"
        self.selected = 0
        self.passes = 1
        self.reached = np.zeros(len(self.names), dtype=bool)
        self.reached_time = np.full(len(self.names), math.nan)
        self.corrections = 0
        self.mode_since = None
        self.decision = None
        self.command = 0.0
        self.region = None  # the band and sense of the current move (a mask over the table)
        self.region_sign = 0.0
        self.region_motor = None
        self.progress_start = None
        if getattr(self, "table", None) is not None:
            self.blocked = np.zeros(self.table.velocity.shape, dtype=bool)

    # decisions ----------------------------------------------------------------------------
    def clock_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def now(self) -> float:
        """The time a decision is made at: the stamp of the poses it is made on."""
        return self.decision_time if self.decision_time is not None else self.clock_seconds()

    def heartbeat(self) -> None:
        """At ``control_rate`` of ROS time: follow the field amplitude, and repeat the command when
        no poses arrived to decide on (rest before the first poses), so the field generator's
        ``command_timeout`` interlock only trips when the selector itself is gone."""
        self.ensure_table()
        if 0.0 <= self.clock_seconds() - self.last_publish < 1.5 / self.config["control_rate"]:
            return
        if self.positions is None:
            self.command = self.rest
        self.publish()

    def ensure_table(self) -> None:
        amplitude = self.amplitude if self.amplitude is not None else self.lab.reference_field
        if self.table is None or abs(amplitude - self.table.amplitude) > 0.01 * self.table.amplitude:
            c = self.config
            self.model_table = velocity_table(self.lab, amplitude, c["max_frequency"], c["frequency_resolution"],
                                              c["model"])
            self.table = robust_table(self.model_table, c["robustness"])
            self.blocked = np.zeros(self.table.velocity.shape, dtype=bool)
            self.region = None
            self.rest = (rest_frequency(self.table) if c["rest_frequency"] < 0
                         else min(c["rest_frequency"], c["max_frequency"]))
            bands = []
            for row, name in enumerate(self.names):
                low, high, best = operating_band(self.model_table, row, c["min_selectivity"])
                bands.append(f"{name} {low:.2f}-{high:.2f} Hz (best selectivity {selectivity_text(best)})")
            self.get_logger().info(f"{c['model']} velocity tables at {amplitude * 1e3:g} mT; bands: "
                                   + "; ".join(bands) + f"; rest at {self.rest:g} Hz")

    def errors(self) -> np.ndarray:
        """Signed distance to goal along the axis, m, per motor."""
        return (self.goals - self.positions) @ self.axis

    def set_mode(self, mode: str) -> None:
        self.mode = mode
        self.mode_since = self.now()
        if mode == "moving":  # a new move: its progress is measured from here
            self.decision = None
            self.progress_start = None
        if mode == "settling":
            self.settle_started, self.settle_position = self.mode_since, None

    def still_settling(self, error: float, tolerance: float) -> bool:
        """True while the selected motor is still moving after its move stopped.

        When the field drops to the rest frequency the slipping helix re-locks and kicks its motor
        (up to R |A_j| pi) for a while; judging the goal before that is over claims a position the
        motor then leaves.  The settling time restarts while the motor moved more than 1 % of the
        tolerance since the last check, for at most ``SETTLE_EXTENSIONS`` settling times (thermal
        noise never stops)."""
        moved = self.settle_position is not None and abs(error - self.settle_position) > 0.01 * tolerance
        self.settle_position = error
        if moved and self.now() - self.settle_started < SETTLE_EXTENSIONS * self.config["settle_time"]:
            self.mode_since = self.now()
            return True
        return False

    def tick(self) -> None:
        if self.positions is None or (self.amplitude is None and self.mode == "waiting"):
            self.command = self.rest
            self.publish()
            return
        self.ensure_table()
        c = self.config
        error = self.errors()
        tolerance = c["goal_tolerance"]
        if self.mode == "waiting":
            if not c["autostart"]:
                self.command = self.rest
                self.publish()
                return
            self.selected = self.next_motor(error, start=0)
            self.set_mode("done" if self.selected is None else "moving")
            if self.selected is None:
                self.get_logger().info("every motor is at its goal already")
        if self.mode == "moving":
            e = error[self.selected]
            if abs(e) <= c["stop_fraction"] * tolerance:
                self.reached[self.selected] = True
                self.reached_time[self.selected] = self.now()
                self.get_logger().info(f"'{self.names[self.selected]}' reached its goal ({abs(e) * 1e6:.2f} um off); "
                                       f"resting the field at {self.rest:g} Hz")
                self.command = self.rest
                self.set_mode("settling")
            else:
                decision = self.decide(e)
                if decision is None:
                    self.get_logger().error(f"'{self.names[self.selected]}' cannot move "
                                            f"{'forward' if e > 0 else 'backward'} below {c['max_frequency']:g} Hz; skipping it")
                    self.reached[self.selected] = True
                    self.set_mode("settling")
                    self.command = self.rest
                else:
                    self.log_decision(decision, e)
                    self.decision = decision
                    self.command = decision.frequency
        elif self.mode == "settling":
            self.command = self.rest
            moving = self.still_settling(error[self.selected], tolerance)
            if not moving and self.now() - self.mode_since >= c["settle_time"]:
                off = abs(error[self.selected])
                if off > tolerance and self.corrections < c["max_corrections"]:
                    self.corrections += 1
                    self.get_logger().info(f"'{self.names[self.selected]}' settled {off * 1e6:.2f} um from its goal; "
                                           f"correction {self.corrections} of {c['max_corrections']}")
                    self.set_mode("moving")
                else:
                    if off > tolerance:
                        self.get_logger().warning(
                            f"'{self.names[self.selected]}' still {off * 1e6:.2f} um from its goal after "
                            f"{c['max_corrections']} corrections; moving on (a later pass returns to it)")
                    self.corrections = 0
                    following = self.next_motor(error, start=self.selected + 1)
                    if following is None:
                        self.get_logger().info(f"every motor within {tolerance * 1e6:g} um of its goal: done")
                        self.set_mode("done")
                    elif following == "passes":
                        self.get_logger().warning(f"gave up after {c['max_passes']} passes; "
                                                  "some motors are out of tolerance")
                        self.set_mode("done")
                    else:
                        self.selected = following
                        self.set_mode("moving")
        elif self.mode == "done":
            self.command = self.rest
        self.publish()

    def decide(self, error: float) -> Decision | None:
        """This tick's frequency for the selected motor.

        A move keeps to one band and sense (the contiguous run of good frequencies around the most
        selective one), chosen afresh when a move starts or the error changes sign (overshoot);
        within it the speed follows |error| / approach_time.  Jumping between bands would sweep
        the field through the other motors' bands.
        """
        c = self.config
        sign = math.copysign(1.0, error)
        self.check_progress(error)
        allowed = ~self.blocked[self.selected]
        if self.region is None or self.region_sign != sign or self.region_motor != self.selected:
            best = choose_frequency(self.table, self.selected, error, math.inf,
                                    selectivity_target=c["selectivity_target"], min_speed=c["min_speed"],
                                    region=allowed)
            if best is None:
                return None
            mask = candidate_mask(self.table, self.selected, error, c["min_speed"]) & allowed
            self.region, self.region_sign, self.region_motor = run_around(mask, best.index), sign, self.selected
            self.decision = None  # a new move: no previous frequency to stay near
            self.progress_start = None
        cap = max(abs(error) / c["approach_time"], c["min_speed"])
        previous = self.decision.frequency if self.decision is not None else None
        return choose_frequency(self.table, self.selected, error, cap, selectivity_target=c["selectivity_target"],
                                min_speed=c["min_speed"], min_selectivity=c["min_selectivity"], region=self.region,
                                previous=previous)

    def check_progress(self, error: float) -> None:
        """Feedback on the model: a frequency that does not move the motor as predicted is blocked.

        Every ``progress_window`` s of a move, the measured progress toward the goal is compared
        with the predicted |U| x time; below ``progress_fraction`` of it, the commanded frequency
        (both senses, +- ``robustness``) is blocked for this motor and the band chosen again.
        """
        c, now = self.config, self.now()
        decision = self.decision
        if decision is None or self.mode != "moving":
            self.progress_start = None
            return
        drifted = self.progress_start is not None and abs(decision.frequency - self.progress_start[2]) > (
            c["robustness"] * abs(self.progress_start[2]) + c["frequency_resolution"])
        if self.progress_start is None or drifted:  # a new frequency: measure afresh
            self.progress_start = (now, abs(error), decision.frequency)
            return
        started, distance, _ = self.progress_start
        elapsed = now - started
        if elapsed < c["progress_window"]:
            return
        predicted = abs(decision.velocity) * elapsed
        progress = distance - abs(error)
        self.progress_start = (now, abs(error), decision.frequency)
        if progress >= c["progress_fraction"] * min(predicted, distance):
            return
        frequency = abs(decision.frequency)
        width = max(c["robustness"] * frequency, 2 * c["frequency_resolution"])
        self.blocked[self.selected] |= np.abs(np.abs(self.table.frequencies) - frequency) <= width
        self.region = None
        self.get_logger().warning(
            f"'{self.names[self.selected]}' moved {progress * 1e6:+.2f} um toward its goal in {elapsed:.2g} s at "
            f"{decision.frequency:+.2f} Hz; the model predicted {predicted * 1e6:.2f} um: avoiding "
            f"|F| = {frequency - width:.2f}..{frequency + width:.2f} Hz for it")

    def next_motor(self, error: np.ndarray, start: int):
        """The next motor (cyclic from ``start``) out of tolerance; a wrap-around starts a new pass."""
        count = len(self.names)
        out = np.abs(error) > self.config["goal_tolerance"]
        for offset in range(count):
            row = (start + offset) % count
            if out[row]:
                if start + offset >= count and self.mode != "waiting":
                    self.passes += 1
                    if self.passes > self.config["max_passes"]:
                        return "passes"
                    self.get_logger().info(f"pass {self.passes}: '{self.names[row]}' was pushed "
                                           f"{abs(error[row]) * 1e6:.2f} um off its goal")
                return row
        return None

    def log_decision(self, decision: Decision, error: float) -> None:
        previous = self.decision
        if (previous is not None and self.mode == "moving" and abs(previous.frequency - decision.frequency) < 0.25
                and getattr(self, "_logged_motor", None) == self.selected):
            return
        self._logged_motor = self.selected
        self.get_logger().info(
            f"'{self.names[self.selected]}' {error * 1e6:+.2f} um from goal -> {decision.frequency:+.2f} Hz: "
            f"predicted {decision.velocity * 1e6:+.3f} um/s, others <= {decision.others * 1e6:.3f} um/s "
            f"(selectivity {selectivity_text(decision.selectivity)})")

    def publish(self) -> None:
        self.command_publisher.publish(Float64(data=float(self.command)))
        now = self.get_clock().now()
        self.last_publish = now.nanoseconds * 1e-9
        array = DiagnosticArray()
        array.header.stamp = now.to_msg()
        summary = DiagnosticStatus(name="selector", hardware_id="tugwar_lab")
        selected = self.names[self.selected] if self.mode in ("moving", "settling") else ""
        summary.level = DiagnosticStatus.OK if self.mode != "waiting" else DiagnosticStatus.WARN
        summary.message = f"{self.mode} {selected}".strip()
        decision = self.decision if self.mode == "moving" else None
        summary.values = [
            KeyValue(key="mode", value=self.mode),
            KeyValue(key="selected", value=selected),
            KeyValue(key="frequency_command_hz", value=f"{self.command:.6g}"),
            KeyValue(key="selectivity", value=f"{decision.selectivity:.6g}" if decision else ""),
            KeyValue(key="predicted_velocity_m_s", value=f"{decision.velocity:.6g}" if decision else ""),
            KeyValue(key="pass", value=str(self.passes)),
        ]
        array.status.append(summary)
        if self.positions is not None:
            distance = np.linalg.norm(self.goals - self.positions, axis=1)
            for row, name in enumerate(self.names):
                status = DiagnosticStatus(name=f"selector/{name}", hardware_id=name)
                inside = distance[row] <= self.config["goal_tolerance"]
                status.level = DiagnosticStatus.OK if inside else DiagnosticStatus.WARN
                status.message = "at goal" if inside else "away from goal"
                status.values = [KeyValue(key="distance_to_goal_m", value=f"{distance[row]:.6g}"),
                                 KeyValue(key="reached", value=str(bool(self.reached[row])).lower()),
                                 KeyValue(key="reached_time_s", value=f"{self.reached_time[row]:.6g}")]
                array.status.append(status)
        self.status_publisher.publish(array)


def main(args=None) -> int:
    return params.run(lambda: Selector(), "selector", args)


if __name__ == "__main__":
    sys.exit(main())
