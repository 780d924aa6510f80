"""``swimmer_simulator``: the fleet of multi-helical motors in the rotating field.

The physics is :mod:`tugwar_ros.model.fleet`: every motor's coupled phase dynamics, Eq (18), in
physical time, all motors in one (M, N) state array, classic RK4 with a fixed step ``max_step``,
driven by the field phase psi(t) and amplitude B(t) reconstructed from the ``field/state`` samples
(so the field generator drives the physics, not this node's clock); the state is integrated up to
the newest field sample.  A field older than ``field_timeout`` counts as no field (B = 0), with a
warning.  A physically impossible ``field/state`` (non-finite, amplitude beyond 0 .. 1 T, |F| beyond
1 kHz, stamped before the newest accepted one or ahead of this node's clock:
:func:`~tugwar_ros.model.fleet.field_state_problem`) is ignored with a throttled warning and
counted; integration goes on with the good samples.  ``swimmers/status``
(diagnostic_msgs/DiagnosticArray, 1 Hz of ROS time) reports the counts, the field's state and the
camera's frames.  Motors swim along the rotation axis.  Options from the lab file: a fabrication error per
motor (seeded) and thermal noise (Eq 46, seeded; needs the lab's physical units).

Camera: with a lab-file ``camera`` block, ``swimmers/poses`` are the camera's frames
(:mod:`tugwar_ros.model.camera`: exposed on the grid k / frame_rate, k >= 1, of this node's time, the
integration lands exactly on every exposure; Gaussian noise per axis, seeded from the lab's seed;
published ``latency`` after the exposure, stamped with the exposure time), and the truth goes to
``swimmers/true_poses`` at ``publish_rate``.  Per-motor topics and markers always show the truth.

Sim time: with ``use_sim_time`` true this node is the clock: it advances time by ``time_scale`` x
the wall time every 1 / ``clock_rate`` wall seconds and publishes ``/clock``; the other nodes follow.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Empty
from visualization_msgs.msg import Marker, MarkerArray

from tugwar_ros.fleets import lab_fleet
from tugwar_ros.io.lab_file import Lab, load_lab
from tugwar_ros.model.camera import TIME_TOLERANCE, Camera, Frame, camera_seed
from tugwar_ros.model.fleet import FIELD_STATE_REASONS, FieldHistory, field_state_problem
from tugwar_ros.nodes import parameters as params
from tugwar_ros.nodes.parameters import Spec
from tugwar_ros.nodes.stamps import stamp_of
from tugwar_ros.stamps import header_nanoseconds
from tugwar_ros.validation import Range

TWO_PI = 2.0 * math.pi
STATUS_PERIOD = 1.0  # s of ROS time between swimmers/status messages
MAX_STEPS_PER_CALL = 10_000  # RK4 steps integrated at once: bounds the field samples' arrays (~0.5 MB)
MAX_STEPS_PER_TICK = 5_000  # sim time: at most this many steps a tick (time_scale beyond it is not kept up)
TIME_SCALE = Range(0.01, 1000.0)  # sim seconds per wall second (`tugwar lab --time-scale` too)

SPECS = (
    Spec("lab_file", "", "lab YAML with the fleet (empty: the shipped config/lab.yaml)", read_only=True,
         constraint="a lab YAML path, or empty"),
    Spec("publish_rate", 50.0, "rate of swimmers/* topics, Hz (of ROS time: sim time when use_sim_time)",
         0.1, 1000.0),
    Spec("max_step", 0.004, "fixed RK4 step of the phase dynamics, s", 1e-5, 0.1),
    Spec("time_scale", 1.0, "with use_sim_time: sim seconds per wall second", TIME_SCALE.low, TIME_SCALE.high),
    Spec("clock_rate", 100.0, "wall-clock rate of the integration loop (and of /clock with use_sim_time), Hz",
         1.0, 5000.0),
    Spec("field_timeout", 1.0, "a field/state older than this counts as no field, s", 1e-3, 60.0),
    Spec("frame_id", "lab", "frame of every pose and marker", frame=True),
    Spec("per_motor_topics", True, "also publish swimmers/<name>/pose and swimmers/<name>/helices", read_only=True),
    Spec("publish_markers", True, "publish swimmers/markers (helices as line strips)"),
    Spec("marker_rate", 10.0, "rate of swimmers/markers, Hz (they go out with the poses: at most publish_rate)", 0.1,
         100.0),
)


def axis_quaternion(axis) -> Quaternion:
    """The rotation taking z to ``axis`` (a motor's body frame has z along its swimming axis)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    cross, dot = np.cross(z, axis), float(z @ axis)
    if dot < -1.0 + 1e-12:
        return Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)
    q = np.array([cross[0], cross[1], cross[2], 1.0 + dot])
    q /= np.linalg.norm(q)
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


class SwimmerSimulator(Node):
    """Integrates the fleet driven by ``field/state``; publishes poses, helices, markers, /clock."""

    def __init__(self, lab: Lab | None = None, **node_options):
        super().__init__("swimmer_simulator", **node_options)
        params.declare(self, SPECS)
        self.add_on_set_parameters_callback(params.validator(SPECS))
        self.add_post_set_parameters_callback(self._apply)
        self.config = params.values(self, SPECS)
        self.lab = lab if lab is not None else load_lab(self.config["lab_file"] or None)
        self.fleet = lab_fleet(self.lab)
        self.names = self.lab.names
        self.sim_time_mode = bool(self.get_parameter("use_sim_time").value)
        self.field = FieldHistory()
        self.field_stale = False
        self.rejected_field_messages = 0  # field/state messages ignored: malformed or physically impossible
        self.rejected_by_reason: dict[str, int] = {}
        self.last_status = -math.inf
        self.rejected_at_last_status = 0
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.sim_time_mode:
            self.origin_ns = 0
            self.clock_publisher = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=1))
        else:
            self.origin_ns = self.get_clock().now().nanoseconds
        self.now = 0.0  # s since origin: the clock (sim time, or ROS time minus origin)
        self.resets, self.last_reset_s = 0, None  # calls of the reset service; state time of the last
        self.state_time = 0.0  # s since origin: the time the fleet state is at
        self.last_wall = None
        self.last_publish = -math.inf
        self.last_markers = -math.inf
        self.last_field_time = None  # for the stale warning
        # a camera's frames come in bursts, all those a tick delivered: a deeper queue keeps them for a slow reader
        self.poses_publisher = self.create_publisher(PoseArray, "swimmers/poses",
                                                     10 if self.lab.camera is None else 100)
        self.camera = None  # with a camera: swimmers/poses are its frames, swimmers/true_poses the truth
        self.true_poses_publisher = None
        self.frames: list[Frame] = []  # delivered, to publish at the end of this tick
        if self.lab.camera is not None:
            # the first exposure at 1 / frame_rate: a frame stamped 0 would read as unstamped (ROS's zero time)
            spec = self.lab.camera
            self.camera = Camera(spec, seed=camera_seed(self.lab.seed), start=spec.frame_period)
            self.true_poses_publisher = self.create_publisher(PoseArray, "swimmers/true_poses", 10)
        self.markers_publisher = self.create_publisher(MarkerArray, "swimmers/markers", 10)
        self.status_publisher = self.create_publisher(DiagnosticArray, "swimmers/status", 10)
        self.pose_publishers, self.helix_publishers = [], []
        if self.config["per_motor_topics"]:
            for name in self.names:
                self.pose_publishers.append(self.create_publisher(PoseStamped, f"swimmers/{name}/pose", 10))
                self.helix_publishers.append(self.create_publisher(JointState, f"swimmers/{name}/helices", 10))
        self.create_subscription(JointState, "field/state", self.on_field, 20)
        self.create_service(Empty, "reset", self.on_reset)
        orientation = axis_quaternion(self.lab.rotation_axis)
        self.pose_array = PoseArray()
        self.pose_array.poses = [Pose(orientation=orientation) for _ in self.names]
        self.frame_array = PoseArray()  # reused for every camera frame
        self.frame_array.poses = [Pose(orientation=orientation) for _ in self.names]
        self.helix_names = [[f"{name}/helix_{k + 1}" for k in np.flatnonzero(self.fleet.mask[row])]
                            for row, name in enumerate(self.names)]
        self.motor_messages = []  # reused each publish: only stamps and numbers change
        for row in range(len(self.names)):
            pose, helices = PoseStamped(), JointState()
            helices.name = self.helix_names[row]
            self.motor_messages.append((pose, helices))
        self.set_frame(self.config["frame_id"])
        q = axis_quaternion(self.lab.rotation_axis)
        self.axis_rotation = np.array([q.x, q.y, q.z, q.w])
        self.timer = self.create_timer(1.0 / self.config["clock_rate"], self.tick, clock=self.steady)
        noise = f", thermal noise at {self.lab.temperature:g} K" if self.fleet.noise_factor is not None else ""
        if self.camera is not None:
            spec = self.camera.spec
            noise += (f"; camera {spec.frame_rate:g} fps, {spec.position_noise * 1e6:g} um noise, "
                      f"{spec.latency * 1e3:g} ms latency on swimmers/poses (truth on swimmers/true_poses)")
        errors = [m.fabrication_error for m in self.lab.fleet]
        self.get_logger().info(
            f"{len(self.names)} motors from {self.lab.path} ({', '.join(self.names[:6])}"
            f"{' ...' if len(self.names) > 6 else ''}); fabrication error up to {max(errors):g}{noise}; "
            f"step {self.config['max_step'] * 1e3:g} ms; "
            + (f"sim time x{self.config['time_scale']:g}, /clock at {self.config['clock_rate']:g} Hz"
               if self.sim_time_mode else "wall time"))

    def set_frame(self, frame: str) -> None:
        """Every message's frame_id (``frame_id`` may change at run time); the markers are rebuilt."""
        self.pose_array.header.frame_id = self.frame_array.header.frame_id = frame
        for pose, helices in self.motor_messages:
            pose.header.frame_id = helices.header.frame_id = frame
        self.marker_array = None  # built at the next markers publish

    def _apply(self, parameters) -> None:
        self.config = params.values(self, SPECS)
        if any(parameter.name == "frame_id" for parameter in parameters):
            self.set_frame(self.config["frame_id"])
        if any(parameter.name == "clock_rate" for parameter in parameters):
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.config["clock_rate"], self.tick, clock=self.steady)

    # inputs -------------------------------------------------------------------------------
    def on_field(self, message: JointState) -> None:
        try:
            index = list(message.name).index("field") if message.name else 0
            phase, omega = message.position[index], message.velocity[index]
            amplitude = message.effort[index]
        except (ValueError, IndexError):
            self._reject("malformed", "no 'field' position, velocity and effort")
            return
        t = (header_nanoseconds(message.header) - self.origin_ns) * 1e-9
        clock = self.now if self.sim_time_mode else (self.get_clock().now().nanoseconds - self.origin_ns) * 1e-9
        problem = field_state_problem(t, phase, omega, amplitude, self.field.last_time, clock)
        if problem is not None:
            self._reject(problem[0], f"phase {phase!r} rad, angular frequency {omega!r} rad/s, amplitude "
                                     f"{amplitude!r} T, stamp {t:.9g} s: {problem[1]}")
            return
        self.field.append(t, phase, omega, amplitude)

    def _reject(self, kind: str, why: str) -> None:
        self.rejected_field_messages += 1
        self.rejected_by_reason[kind] = self.rejected_by_reason.get(kind, 0) + 1
        self.get_logger().warning(f"ignored field/state with {why} ({self.rejected_field_messages} ignored so far)",
                                  throttle_duration_sec=2.0)

    def on_reset(self, request, response):
        phase, _ = self.field.evaluate(np.array([self.state_time]))  # psi where the fleet is integrated to
        self.fleet.reset(float(phase[0]))
        self.resets += 1
        self.last_reset_s = self.state_time
        self.get_logger().info("reset: every motor back at its start, each helix's moment along the field")
        return response

    # the loop -----------------------------------------------------------------------------
    def tick(self) -> None:
        if self.sim_time_mode:
            wall = time.monotonic()
            if self.last_wall is not None:
                # a stall slows sim time, never jumps it
                elapsed = min(wall - self.last_wall, 2.0 / self.config["clock_rate"])
                advance = self.config["time_scale"] * elapsed
                budget = MAX_STEPS_PER_TICK * self.config["max_step"]
                if advance > budget:  # sim time runs slower than asked rather than a tick never ending
                    self.get_logger().warning(
                        f"sim time runs slower than time_scale {self.config['time_scale']:g}: a tick integrates at "
                        f"most {MAX_STEPS_PER_TICK} steps of max_step {self.config['max_step']:g} s; raise max_step "
                        "or clock_rate, or lower time_scale", throttle_duration_sec=10.0)
                    advance = budget
                self.now += advance
            self.last_wall = wall
            self.clock_publisher.publish(ClockMsg(clock=stamp_of(self.now, self.origin_ns)))
        else:
            self.now = (self.get_clock().now().nanoseconds - self.origin_ns) * 1e-9
        span, started = self.now - self.state_time, time.monotonic()
        self.advance_to(self.now)
        if not self.sim_time_mode and span > 0.05 and time.monotonic() - started > span:
            self.get_logger().warning(
                f"the integration is slower than real time ({span:.3g} s took {time.monotonic() - started:.3g} s): "
                f"raise max_step ({self.config['max_step']:g} s) or run in sim time", throttle_duration_sec=10.0)
        if self.camera is not None:
            self.frames += self.camera.deliver(self.state_time)
            for frame in self.frames:
                self.publish_frame(frame)
            self.frames.clear()
        # never at sim time's first instant: a stamp of 0 is ROS's "unstamped", which the selector
        # times on arrival (and then saw the next poses go back in time); they come one step later
        stamped = self.origin_ns > 0 or self.state_time > 0  # sim time's origin is 0 ns
        if stamped and self.now - self.last_publish >= 1.0 / self.config["publish_rate"] - 1e-9:
            self.last_publish = self.now
            self.publish()
        if self.now - self.last_status >= STATUS_PERIOD - 1e-9:
            self.last_status = self.now
            self.publish_status()

    def advance_to(self, now: float) -> None:
        """Integrate up to the newest field sample; beyond it, and once it is stale, with no field."""
        latest = self.field.last_time
        stale = latest is None or now - latest > self.config["field_timeout"]
        if stale and not self.field_stale and now > self.config["field_timeout"]:
            what = "no field/state yet" if latest is None else f"no field/state for {now - latest:.3g} s"
            self.get_logger().warning(f"{what}: treating the field as off (no torque on the helices)")
            self.field_stale = True
        elif not stale and self.field_stale:
            self.get_logger().info("field/state is back")
            self.field_stale = False
        if latest is not None and latest > self.state_time:
            self._integrate(min(latest, now), with_field=True)
        if stale:
            self._integrate(now, with_field=False)
        self.field.forget_before(self.state_time)

    def _integrate(self, target: float, with_field: bool) -> None:
        """Advance the fleet to ``target`` (at most one step short), exposing every camera frame on the way."""
        if self.camera is not None:
            while self.camera.next_exposure <= target + TIME_TOLERANCE:
                self._steps(self.camera.next_exposure, with_field, land=True)
                self.frames += self.camera.observe(self.state_time, self.fleet.positions())
        self._steps(target, with_field)

    def _steps(self, target: float, with_field: bool, land: bool = False) -> None:
        """RK4 steps of ``max_step`` up to ``target``; with ``land``, equal steps of at most
        ``max_step`` that end exactly at ``target`` (a camera exposure)."""
        step = self.config["max_step"]
        span = target - self.state_time
        if land:
            steps = int(math.ceil(span / step - 1e-9))
            if steps <= 0:
                return
            step = span / steps
        else:
            steps = int(math.floor(span / step + 1e-9))
            if steps <= 0:
                return
        start = self.state_time
        for done in range(0, steps, MAX_STEPS_PER_CALL):  # in pieces: the arrays stay bounded
            count = min(MAX_STEPS_PER_CALL, steps - done)
            times = start + step * done + 0.5 * step * np.arange(2 * count + 1)
            if with_field:
                phase, amplitude = self.field.evaluate(times)
            else:
                phase, amplitude = np.zeros_like(times), np.zeros_like(times)
            self.fleet.advance(phase, amplitude, step)
        self.state_time = target if land else start + steps * step

    # outputs ------------------------------------------------------------------------------
    def publish(self) -> None:
        stamp = stamp_of(self.state_time, self.origin_ns)
        positions = self.fleet.positions().tolist()
        self.pose_array.header.stamp = stamp
        for pose, (x, y, z) in zip(self.pose_array.poses, positions):
            point = pose.position
            point.x, point.y, point.z = x, y, z
        truth = self.poses_publisher if self.true_poses_publisher is None else self.true_poses_publisher
        truth.publish(self.pose_array)
        if self.pose_publishers:
            angles = self.fleet.angle.tolist()
            rates = self.fleet.rate.tolist()
            for row, (pose, helices) in enumerate(self.motor_messages):
                pose.header.stamp = stamp
                pose.pose = self.pose_array.poses[row]
                self.pose_publishers[row].publish(pose)
                count = len(self.helix_names[row])
                helices.header.stamp = stamp
                helices.position = angles[row][:count]
                helices.velocity = rates[row][:count]
                self.helix_publishers[row].publish(helices)
        if self.config["publish_markers"] and self.state_time - self.last_markers >= 1.0 / self.config["marker_rate"]:
            self.last_markers = self.state_time
            self.markers_publisher.publish(self.markers(stamp))

    def publish_status(self) -> None:
        """swimmers/status: the field's state, ignored field/state messages by reason, camera frames."""
        status = DiagnosticStatus(name="swimmer_simulator", hardware_id="tugwar_lab")
        fresh = self.rejected_field_messages - self.rejected_at_last_status  # ignored since the last status
        self.rejected_at_last_status = self.rejected_field_messages
        status.level = DiagnosticStatus.WARN if self.field_stale or fresh else DiagnosticStatus.OK
        status.message = "no field" if self.field_stale else "field live"
        if fresh:
            status.message += f"; {fresh} field/state messages ignored in the last {STATUS_PERIOD:g} s"
        values = {"state_time_s": f"{self.state_time:.9g}", "field_stale": str(self.field_stale).lower(),
                  "rejected_field_states": str(self.rejected_field_messages)}
        for reason in (*FIELD_STATE_REASONS, "malformed"):
            values[f"rejected_{reason}"] = str(self.rejected_by_reason.get(reason, 0))
        values["rejected_field_nodes"] = str(self.fleet.rejected_field_nodes)
        values["held_motor_steps"] = str(self.fleet.held_motor_steps)
        values["resets"] = str(self.resets)  # the reset service's calls, the last at last_reset_s of state time
        values["last_reset_s"] = "" if self.last_reset_s is None else f"{self.last_reset_s:.9g}"
        if self.camera is not None:
            values["camera_frames_exposed"] = str(self.camera.exposed)
            values["camera_frames_delivered"] = str(self.camera.delivered)
        status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_of(self.state_time, self.origin_ns)
        self.status_publisher.publish(array)

    def publish_frame(self, frame: Frame) -> None:
        """One camera frame on swimmers/poses, stamped with its exposure time."""
        self.frame_array.header.stamp = stamp_of(frame.stamp, self.origin_ns)
        for pose, (x, y, z) in zip(self.frame_array.poses, frame.positions.tolist()):
            point = pose.position
            point.x, point.y, point.z = x, y, z
        self.poses_publisher.publish(self.frame_array)

    def _make_markers(self) -> MarkerArray:
        """One LINE_STRIP per real helix, its points fixed in the helix's own frame (z = swimming
        axis, lengths in m); each publish only moves and turns the marker's pose by Theta_i."""
        arrays, length = self.fleet.helix_arrays, self.lab.length_scale
        palette = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74)]
        array, rows, helices = MarkerArray(), [], []
        for row in range(self.fleet.count):
            offset = 0.0
            for k in np.flatnonzero(self.fleet.mask[row]):
                radius, turns = arrays.radius[row, k], arrays.turns[row, k]
                wavelength = TWO_PI * radius / math.tan(arrays.pitch_angle[row, k])
                s = np.linspace(0.0, turns, max(8, int(16 * turns)) + 1)
                turn = TWO_PI * s * arrays.chirality[row, k]
                local = length * np.stack([radius * np.cos(turn), radius * np.sin(turn), offset + wavelength * s], 1)
                offset += wavelength * turns
                marker = Marker()
                marker.header.frame_id = self.config["frame_id"]
                marker.ns, marker.id = self.names[row], int(k)
                marker.type, marker.action = Marker.LINE_STRIP, Marker.ADD
                marker.scale.x = 0.3 * length
                r, g, b = palette[row % len(palette)]
                marker.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
                marker.points = [Point(x=x, y=y, z=z) for x, y, z in local.tolist()]
                array.markers.append(marker)
                rows.append(row)
                helices.append(int(k))
        self.marker_rows, self.marker_helices = np.array(rows, dtype=int), np.array(helices, dtype=int)
        return array

    def markers(self, stamp) -> MarkerArray:
        """Each helix as a LINE_STRIP, turned by its angle Theta_i and moved with its motor."""
        if self.marker_array is None:
            self.marker_array = self._make_markers()
        rows, helices = self.marker_rows, self.marker_helices
        positions = self.fleet.positions()[rows]
        half = 0.5 * self.fleet.angle[rows, helices]
        a = self.axis_rotation  # (x, y, z, w): z -> swimming axis, then a turn by Theta about it
        turn = np.stack([np.zeros_like(half), np.zeros_like(half), np.sin(half), np.cos(half)], axis=1)
        x = a[3] * turn[:, 0] + a[0] * turn[:, 3] + a[1] * turn[:, 2] - a[2] * turn[:, 1]
        y = a[3] * turn[:, 1] - a[0] * turn[:, 2] + a[1] * turn[:, 3] + a[2] * turn[:, 0]
        z = a[3] * turn[:, 2] + a[0] * turn[:, 1] - a[1] * turn[:, 0] + a[2] * turn[:, 3]
        w = a[3] * turn[:, 3] - a[0] * turn[:, 0] - a[1] * turn[:, 1] - a[2] * turn[:, 2]
        for marker, (px, py, pz), qx, qy, qz, qw in zip(self.marker_array.markers, positions.tolist(), x.tolist(),
                                                        y.tolist(), z.tolist(), w.tolist()):
            marker.header.stamp = stamp
            pose = marker.pose
            pose.position.x, pose.position.y, pose.position.z = px, py, pz
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = qx, qy, qz, qw
        return self.marker_array


def main(args=None) -> int:
    from tugwar_ros.nodes.runtime import run_node

    return run_node(SwimmerSimulator, "swimmer_simulator", args)


if __name__ == "__main__":
    sys.exit(main())
