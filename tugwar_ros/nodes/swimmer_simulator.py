"""``swimmer_simulator``: the fleet of multi-helical motors in the rotating field.

Every motor's coupled phase dynamics, Eq (18), in physical time

    dTheta/dt = Omega_B G sin(psi(t) - Theta),    Omega_B = Omega B(t) / B_ref    (Eq 15),

with ``tugwar_ros.model.coupled.helix_rates`` as the right-hand side, all motors in one (M, N)
state array, classic RK4 with a fixed step ``max_step``.  The field phase psi(t) and amplitude B(t)
are reconstructed from the ``field/state`` samples (cubic Hermite through each sample's phase and
angular frequency), so the physics is driven by the field generator, not by this node's clock; the
state is integrated up to the newest field sample.  A field older than ``field_timeout`` counts as
no field (B = 0), with a warning.  Each motor swims along the rotation axis by
z = R sum_j A_j Theta_j (Eq 23 integrated; A from Eq 24 of its own, possibly fabricated, helices).

Options from the lab file: a fabrication error per motor (``fabricate``, the Monte Carlo's
protocol, seeded) and thermal noise: with ``temperature`` > 0 and physical units, Gaussian
increments of (z, Theta_1..N) with the covariance of ``brownian_covariance`` (Eq 46) are added each
step (Euler-Maruyama for the noise, seeded).

Sim time: with ``use_sim_time`` true this node is the clock: it advances time by ``time_scale`` x
the wall time every 1 / ``clock_rate`` wall seconds and publishes ``/clock``; the other nodes follow.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Empty
from visualization_msgs.msg import Marker, MarkerArray

from tugwar_ros.io.lab_file import Lab, load_lab
from tugwar_ros.model import HelixArrays, brownian_covariance, compute_coefficients, fabricate
from tugwar_ros.model.coupled import helix_rates
from tugwar_ros.nodes import parameters as params
from tugwar_ros.nodes.parameters import Spec

TWO_PI = 2.0 * math.pi

SPECS = (
    Spec("lab_file", "", "lab YAML with the fleet (empty: the shipped config/lab.yaml)", read_only=True),
    Spec("publish_rate", 50.0, "rate of swimmers/* topics, Hz (of ROS time: sim time when use_sim_time)",
         0.1, 1000.0),
    Spec("max_step", 0.004, "fixed RK4 step of the phase dynamics, s", 1e-5, 0.1),
    Spec("time_scale", 1.0, "with use_sim_time: sim seconds per wall second", 0.01, 1000.0),
    Spec("clock_rate", 100.0, "wall-clock rate of the integration loop (and of /clock with use_sim_time), Hz",
         1.0, 5000.0),
    Spec("field_timeout", 1.0, "a field/state older than this counts as no field, s", 1e-3, 60.0),
    Spec("frame_id", "lab", "frame of every pose and marker"),
    Spec("per_motor_topics", True, "also publish swimmers/<name>/pose and swimmers/<name>/helices", read_only=True),
    Spec("publish_markers", True, "publish swimmers/markers (helices as line strips)"),
    Spec("marker_rate", 10.0, "rate of swimmers/markers, Hz", 0.1, 100.0),
)


def wrap_to_pi(angle):
    return (np.asarray(angle) + math.pi) % TWO_PI - math.pi


class FieldHistory:
    """Recent ``field/state`` samples, and psi(t), B(t) between them.

    Phases arrive wrapped; each is unwrapped against the phase the previous sample predicts
    (trapezoid of the two angular frequencies).  Between samples psi is the cubic Hermite
    interpolant of (psi, omega) at both ends: continuous with a continuous rate, exact at samples.
    """

    def __init__(self, keep: int = 512):
        self.keep = keep
        self.clear()

    def clear(self) -> None:
        self.time = np.zeros(0)
        self.phase = np.zeros(0)
        self.omega = np.zeros(0)
        self.amplitude = np.zeros(0)

    @property
    def last_time(self) -> float | None:
        return float(self.time[-1]) if self.time.size else None

    def append(self, t: float, phase: float, omega: float, amplitude: float) -> None:
        if self.time.size:
            last = self.time[-1]
            if t <= last:
                if t < last:  # time went back (a sim-time reset): start over
                    self.clear()
                else:
                    return
        if self.time.size:
            predicted = self.phase[-1] + 0.5 * (self.omega[-1] + omega) * (t - self.time[-1])
            phase = predicted + float(wrap_to_pi(phase - predicted))
        self.time = np.append(self.time, t)[-self.keep:]
        self.phase = np.append(self.phase, phase)[-self.keep:]
        self.omega = np.append(self.omega, omega)[-self.keep:]
        self.amplitude = np.append(self.amplitude, amplitude)[-self.keep:]

    def forget_before(self, t: float) -> None:
        """Drop samples no longer needed for times >= t (keep the one at or before t)."""
        index = int(np.searchsorted(self.time, t, side="right")) - 1
        if index > 0:
            for name in ("time", "phase", "omega", "amplitude"):
                setattr(self, name, getattr(self, name)[index:])

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(psi rad, B T) at ``times``; B = 0 outside the sampled interval (no field known)."""
        times = np.asarray(times, dtype=float)
        if self.time.size == 0:
            return np.zeros_like(times), np.zeros_like(times)
        if self.time.size == 1:
            inside = np.isclose(times, self.time[0])
            return np.full_like(times, self.phase[0]), np.where(inside, self.amplitude[0], 0.0)
        index = np.clip(np.searchsorted(self.time, times, side="right") - 1, 0, self.time.size - 2)
        t0, t1 = self.time[index], self.time[index + 1]
        span = t1 - t0
        s = (times - t0) / span
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        phase = (h00 * self.phase[index] + h10 * span * self.omega[index]
                 + h01 * self.phase[index + 1] + h11 * span * self.omega[index + 1])
        amplitude = self.amplitude[index] + s * (self.amplitude[index + 1] - self.amplitude[index])
        inside = (times >= self.time[0] - 1e-12) & (times <= self.time[-1] + 1e-12)
        return phase, np.where(inside, amplitude, 0.0)


class Fleet:
    """Every motor's helix angles in one (M, N) array, advanced by RK4 on Eq (18); no ROS here.

    The motors are the lab's designs, each fabricated once with its ``fabrication_error`` (seeded).
    """

    def __init__(self, lab: Lab, seed: int | None = None):
        self.lab = lab
        self.seed = lab.seed if seed is None else seed
        rng = np.random.default_rng(self.seed)
        realized = []
        for member in lab.fleet:
            if member.fabrication_error > 0:
                arrays = fabricate(member.motor, 1, member.fabrication_error, rng)
                realized.append(arrays.motor(0, member.name))
            else:
                realized.append(member.motor)
        self.realized_motors = realized
        self.helix_arrays = HelixArrays.from_motors(realized)
        self.coefficients = compute_coefficients(self.helix_arrays)
        self.response = self.coefficients.response
        self.propulsion = self.coefficients.propulsion
        self.mask = self.coefficients.mask
        self.start = lab.positions()  # (M, 3) m
        self.axis = lab.rotation_axis
        self.length_scale = lab.length_scale
        self.omega_per_tesla = lab.characteristic_frequency / lab.reference_field  # Omega_B / B, rad/(s T)
        self.noise_factor = None
        if lab.temperature > 0:
            covariance = brownian_covariance(self.helix_arrays, lab.physical, lab.temperature)  # (M, N+1, N+1)
            keep = np.concatenate([np.ones((len(realized), 1), bool), self.mask], axis=1)
            padded = covariance + np.eye(keep.shape[1]) * (~keep)[:, None, :]  # keep Cholesky defined
            self.noise_factor = np.linalg.cholesky(padded) * keep[:, :, None]
        self.reset()

    @property
    def count(self) -> int:
        return self.mask.shape[0]

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed + 1)
        self.angle = np.zeros(self.mask.shape)  # Theta_i, rad
        self.rate = np.zeros(self.mask.shape)  # dTheta_i/dt of the last step, rad/s
        self.noise_angle = np.zeros(self.mask.shape)  # Brownian part of Theta
        self.noise_displacement = np.zeros(self.count)  # Brownian part of z, m

    def displacement(self) -> np.ndarray:
        """z along the axis from the start, m: R sum_j A_j (Theta_j - Brownian part) + Brownian z."""
        deterministic = np.einsum("mn,mn->m", self.propulsion, self.angle - self.noise_angle)
        return self.length_scale * deterministic + self.noise_displacement

    def positions(self) -> np.ndarray:
        return self.start + self.displacement()[:, None] * self.axis

    def advance(self, phase: np.ndarray, amplitude: np.ndarray, step: float) -> None:
        """RK4 steps of ``step`` s; ``phase``/``amplitude`` at the 2n+1 half-step nodes t0 + k step / 2."""
        steps = (phase.size - 1) // 2
        if steps <= 0:
            return
        omega = self.omega_per_tesla * amplitude  # Omega_B(t), rad/s
        response, angle, half = self.response, self.angle, 0.5 * step
        noise = None
        if self.noise_factor is not None:
            draws = self.rng.standard_normal((steps,) + self.noise_factor.shape[:2])
            noise = np.einsum("mij,kmj->kmi", self.noise_factor, draws) * math.sqrt(step)
        for k in range(steps):
            start = angle
            if omega[2 * k] != 0.0 or omega[2 * k + 1] != 0.0 or omega[2 * k + 2] != 0.0:
                p0, p1, p2 = phase[2 * k], phase[2 * k + 1], phase[2 * k + 2]
                o0, o1, o2 = omega[2 * k], omega[2 * k + 1], omega[2 * k + 2]
                k1 = o0 * helix_rates(response, p0, angle)
                k2 = o1 * helix_rates(response, p1, angle + half * k1)
                k3 = o1 * helix_rates(response, p1, angle + half * k2)
                k4 = o2 * helix_rates(response, p2, angle + step * k3)
                angle = angle + (step / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if noise is not None:
                angle = angle + noise[k, :, 1:]
                self.noise_angle += noise[k, :, 1:]
                self.noise_displacement += noise[k, :, 0]
            if k == steps - 1:
                self.rate = (angle - start) / step
        self.angle = angle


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


def stamp_of(seconds: float, origin_ns: int) -> TimeMsg:
    total = origin_ns + int(round(seconds * 1e9))
    return TimeMsg(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


class SwimmerSimulator(Node):
    """Integrates the fleet driven by ``field/state``; publishes poses, helices, markers, /clock."""

    def __init__(self, lab: Lab | None = None, **node_options):
        super().__init__("swimmer_simulator", **node_options)
        params.declare(self, SPECS)
        self.add_on_set_parameters_callback(params.validator(SPECS))
        self.add_post_set_parameters_callback(self._apply)
        self.config = params.values(self, SPECS)
        self.lab = lab if lab is not None else load_lab(self.config["lab_file"] or None)
        self.fleet = Fleet(self.lab)
        self.names = self.lab.names
        self.sim_time_mode = bool(self.get_parameter("use_sim_time").value)
        self.field = FieldHistory()
        self.field_stale = False
        self.rejected_field_messages = 0
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.sim_time_mode:
            self.origin_ns = 0
            self.clock_publisher = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=1))
        else:
            self.origin_ns = self.get_clock().now().nanoseconds
        self.now = 0.0  # s since origin: the clock (sim time, or ROS time minus origin)
        self.state_time = 0.0  # s since origin: the time the fleet state is at
        self.last_wall = None
        self.last_publish = -math.inf
        self.last_markers = -math.inf
        self.last_field_time = None  # for the stale warning
        frame = self.config["frame_id"]
        self.poses_publisher = self.create_publisher(PoseArray, "swimmers/poses", 10)
        self.markers_publisher = self.create_publisher(MarkerArray, "swimmers/markers", 10)
        self.pose_publishers, self.helix_publishers = [], []
        if self.config["per_motor_topics"]:
            for name in self.names:
                self.pose_publishers.append(self.create_publisher(PoseStamped, f"swimmers/{name}/pose", 10))
                self.helix_publishers.append(self.create_publisher(JointState, f"swimmers/{name}/helices", 10))
        self.create_subscription(JointState, "field/state", self.on_field, 20)
        self.create_service(Empty, "reset", self.on_reset)
        orientation = axis_quaternion(self.lab.rotation_axis)
        self.pose_array = PoseArray()
        self.pose_array.header.frame_id = frame
        self.pose_array.poses = [Pose(orientation=orientation) for _ in self.names]
        self.helix_names = [[f"{name}/helix_{k + 1}" for k in np.flatnonzero(self.fleet.mask[row])]
                            for row, name in enumerate(self.names)]
        self.motor_messages = []  # reused each publish: only stamps and numbers change
        for row in range(len(self.names)):
            pose, helices = PoseStamped(), JointState()
            pose.header.frame_id = helices.header.frame_id = frame
            helices.name = self.helix_names[row]
            self.motor_messages.append((pose, helices))
        self.marker_array = None  # built at the first markers publish
        q = axis_quaternion(self.lab.rotation_axis)
        self.axis_rotation = np.array([q.x, q.y, q.z, q.w])
        self.timer = self.create_timer(1.0 / self.config["clock_rate"], self.tick, clock=self.steady)
        noise = f", thermal noise at {self.lab.temperature:g} K" if self.fleet.noise_factor is not None else ""
        errors = [m.fabrication_error for m in self.lab.fleet]
        self.get_logger().info(
            f"{len(self.names)} motors from {self.lab.path} ({', '.join(self.names[:6])}"
            f"{' ...' if len(self.names) > 6 else ''}); fabrication error up to {max(errors):g}{noise}; "
            f"step {self.config['max_step'] * 1e3:g} ms; "
            + (f"sim time x{self.config['time_scale']:g}, /clock at {self.config['clock_rate']:g} Hz"
               if self.sim_time_mode else "wall time"))

    def _apply(self, parameters) -> None:
        self.config = params.values(self, SPECS)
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
            self.rejected_field_messages += 1
            self.get_logger().warning("ignored field/state without a 'field' position, velocity and effort",
                                      throttle_duration_sec=2.0)
            return
        if not all(math.isfinite(v) for v in (phase, omega, amplitude)) or amplitude < 0:
            self.rejected_field_messages += 1
            self.get_logger().warning(
                f"ignored field/state with phase {phase!r}, angular frequency {omega!r}, amplitude {amplitude!r}: "
                f"not finite ({self.rejected_field_messages} rejected so far)", throttle_duration_sec=2.0)
            return
        t = (message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec - self.origin_ns) * 1e-9
        if self.field.last_time is not None and t < self.field.last_time and t < self.state_time:
            self.get_logger().info("field time went back: restarting the field history")
        self.field.append(t, phase, omega, amplitude)

    def on_reset(self, request, response):
        self.fleet.reset()
        self.get_logger().info("reset: every motor back at its start, helix angles 0")
        return response

    # the loop -----------------------------------------------------------------------------
    def tick(self) -> None:
        if self.sim_time_mode:
            wall = time.monotonic()
            if self.last_wall is not None:
                elapsed = min(wall - self.last_wall, 2.0 / self.config["clock_rate"])  # a stall slows sim time, never jumps it
                self.now += self.config["time_scale"] * elapsed
            self.last_wall = wall
            self.clock_publisher.publish(ClockMsg(clock=stamp_of(self.now, self.origin_ns)))
        else:
            self.now = (self.get_clock().now().nanoseconds - self.origin_ns) * 1e-9
        self.advance_to(self.now)
        if self.now - self.last_publish >= 1.0 / self.config["publish_rate"] - 1e-9:
            self.last_publish = self.now
            self.publish()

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
        step = self.config["max_step"]
        steps = int(math.floor((target - self.state_time) / step + 1e-9))
        if steps <= 0:
            return
        times = self.state_time + 0.5 * step * np.arange(2 * steps + 1)
        if with_field:
            phase, amplitude = self.field.evaluate(times)
        else:
            phase, amplitude = np.zeros_like(times), np.zeros_like(times)
        self.fleet.advance(phase, amplitude, step)
        self.state_time = self.state_time + steps * step

    # outputs ------------------------------------------------------------------------------
    def publish(self) -> None:
        stamp = stamp_of(self.state_time, self.origin_ns)
        frame = self.config["frame_id"]
        positions = self.fleet.positions().tolist()
        self.pose_array.header.stamp = stamp
        for pose, (x, y, z) in zip(self.pose_array.poses, positions):
            point = pose.position
            point.x, point.y, point.z = x, y, z
        self.poses_publisher.publish(self.pose_array)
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
    return params.run(lambda: SwimmerSimulator(), "swimmer_simulator", args)


if __name__ == "__main__":
    sys.exit(main())
