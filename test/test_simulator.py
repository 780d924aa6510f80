"""swimmer_simulator: the model's mean velocity over real DDS, topics, /clock, stale field, reset,
NaN input, thermal noise (Eq 46) and fabrication error."""

import math

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Empty  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.model import brownian_covariance, motor_coefficients, velocity_profile  # noqa: E402
from tugwar_ros.nodes.field_generator import FieldGenerator  # noqa: E402
from tugwar_ros.io.lab_file import lab_fleet  # noqa: E402
from tugwar_ros.model.fleet import FieldHistory  # noqa: E402
from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator  # noqa: E402

from conftest import MOTORS, spin_until  # noqa: E402

LENGTH, OMEGA, FIELD = 1.0e-6, 2 * math.pi, 0.005  # Omega = 2 pi rad/s: f (nondimensional) = F (Hz)


def make_lab(tmp_path, motors, **extra):
    data = {"length_scale": LENGTH, "characteristic_frequency": OMEGA, "reference_field": FIELD,
            "fleet": [{"name": f"m{k}", "motor": str(MOTORS / f"{motor}.yaml"), "position": [k * 1e-5, 0.0, 0.0]}
                      for k, motor in enumerate(motors)]}
    data.update(extra)
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_lab(path)


class Watcher:
    def __init__(self, context, names):
        self.node = Node("sim_watcher", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.poses, self.clock, self.markers = [], [], []
        self.pose, self.helices = {}, {}
        self.node.create_subscription(PoseArray, "swimmers/poses", self.poses.append, 100)
        self.node.create_subscription(Clock, "/clock", self.clock.append, 10)
        self.node.create_subscription(MarkerArray, "swimmers/markers", self.markers.append, 10)
        for name in names:
            self.node.create_subscription(PoseStamped, f"swimmers/{name}/pose",
                                          lambda m, name=name: self.pose.setdefault(name, []).append(m), 10)
            self.node.create_subscription(JointState, f"swimmers/{name}/helices",
                                          lambda m, name=name: self.helices.setdefault(name, []).append(m), 10)


@pytest.fixture
def running(ros_context):
    made = []

    def start(lab, frequency, time_scale=20.0, **simulator):
        sim = [Parameter("use_sim_time", value=True)]
        generator = FieldGenerator(context=ros_context, parameter_overrides=sim + [
            Parameter("initial_frequency", value=frequency), Parameter("command_timeout", value=0.0),
            Parameter("max_slew_rate", value=1000.0), Parameter("amplitude", value=FIELD)])
        simulator_node = SwimmerSimulator(lab=lab, context=ros_context, parameter_overrides=sim + [
            Parameter("time_scale", value=time_scale)] + [Parameter(k, value=v) for k, v in simulator.items()])
        watcher = Watcher(ros_context, lab.names)
        executor = SingleThreadedExecutor(context=ros_context)
        for node in (generator, simulator_node, watcher.node):
            executor.add_node(node)
        made.append((executor, [generator, simulator_node, watcher.node]))
        return executor, generator, simulator_node, watcher

    yield start
    for executor, nodes in made:
        executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # already destroyed by the test
                pass


def stamp(message):
    return message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec


def test_displacement_over_constant_frequency_matches_the_model_mean_velocity(tmp_path, running):
    lab = make_lab(tmp_path, ["lab_low", "lab_mid", "lab_high"])
    frequency = 4.5  # Hz: mid in its reversing band, low in its tail, high below its first step-out
    executor, generator, simulator, watcher = running(lab, frequency)
    assert spin_until(executor, lambda: watcher.poses and stamp(watcher.poses[-1]) > 32.0, 30.0)
    poses = [p for p in watcher.poses if stamp(p) >= 2.0]  # skip the start-up transient
    first, last = poses[0], poses[-1]
    duration = stamp(last) - stamp(first)
    moved = np.array([b.position.z - a.position.z for a, b in zip(first.poses, last.poses)])
    coefficients = motor_coefficients(lab.motors)
    expected = LENGTH * OMEGA * velocity_profile(coefficients, [2 * math.pi * frequency / OMEGA]).velocity[:, 0]
    # one slip cycle moves a motor back and forth by about R |A_j| 2 pi ~ 1 um: compare to that
    assert np.all(np.abs(moved - expected * duration) <= 0.02 * np.abs(expected) * duration + 1.5e-6), (
        moved, expected * duration)
    assert abs(moved[1]) > 10e-6  # mid moved a lot, backwards at 4.5 Hz
    assert moved[1] < 0
    assert abs(moved[2]) < 0.2e-6  # balanced tug-of-war below its band: still
    # the motors moved only along the axis
    assert all(abs(b.position.x - a.position.x) < 1e-12 for a, b in zip(first.poses, last.poses))


def test_topics_clock_markers_and_reset(tmp_path, running):
    lab = make_lab(tmp_path, ["fig5", "fig6"])
    executor, generator, simulator, watcher = running(lab, 7.0, publish_markers=True, marker_rate=5.0)
    assert spin_until(executor, lambda: len(watcher.markers) >= 2 and len(watcher.poses) > 10
                      and all(watcher.helices.get(n) for n in lab.names), 20.0)
    assert watcher.clock and watcher.clock[-1].clock.sec + 1e-9 * watcher.clock[-1].clock.nanosec > 1.0
    last = watcher.poses[-1]
    assert last.header.frame_id == "lab" and len(last.poses) == 2
    assert watcher.pose["m1"][-1].header.frame_id == "lab"
    helices = watcher.helices["m1"][-1]
    assert list(helices.name) == ["m1/helix_1", "m1/helix_2", "m1/helix_3"]
    assert all(math.isfinite(v) for v in helices.velocity) and any(v != 0 for v in helices.velocity)
    markers = watcher.markers[-1].markers
    assert len(markers) == 5  # 2 + 3 helices, each a line strip
    assert all(m.type == m.LINE_STRIP and len(m.points) > 8 for m in markers)
    # turning: the line strips' orientations differ between two publishes; moving: with the motor
    earlier = watcher.markers[-2].markers
    assert any(abs(a.pose.orientation.z - b.pose.orientation.z) > 1e-3 for a, b in zip(earlier, markers))
    assert all(abs(m.pose.orientation.x ** 2 + m.pose.orientation.y ** 2 + m.pose.orientation.z ** 2
                   + m.pose.orientation.w ** 2 - 1.0) < 1e-9 for m in markers)
    assert [m.ns for m in markers] == ["m0", "m0", "m1", "m1", "m1"]
    assert np.abs(simulator.fleet.displacement()).max() > 1e-6
    # reset service: every motor back at its start
    client = watcher.node.create_client(Empty, "reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Empty.Request())
    assert spin_until(executor, future.done, 5.0)
    # the field keeps turning, so it moves again at once; right after the reset it is near the start
    assert np.abs(simulator.fleet.displacement()).max() < 0.5e-6


def test_stale_field_is_no_field_and_nan_field_state_is_rejected(tmp_path, running):
    lab = make_lab(tmp_path, ["lab_mid"])
    executor, generator, simulator, watcher = running(lab, 3.8, field_timeout=0.5)
    # at x20 the 0.5 s timeout is 25 ms of wall time: a loaded machine may flag a gap for a moment
    assert spin_until(executor, lambda: simulator.state_time > 3.0 and not simulator.field_stale, 20.0)
    executor.remove_node(generator)
    generator.destroy_node()
    assert spin_until(executor, lambda: simulator.field_stale, 10.0)
    frozen = simulator.fleet.displacement().copy()
    start = simulator.state_time
    assert spin_until(executor, lambda: simulator.state_time > start + 2.0, 10.0)
    assert np.allclose(simulator.fleet.displacement(), frozen, atol=1e-15)  # no field, no noise: no motion
    bad = watcher.node.create_publisher(JointState, "field/state", 10)
    spin_until(executor, lambda: bad.get_subscription_count() > 0, 5.0)
    message = JointState(name=["field"], position=[math.nan], velocity=[1.0], effort=[0.005])
    bad.publish(message)
    assert spin_until(executor, lambda: simulator.rejected_field_messages >= 1, 5.0)
    assert simulator.field_stale


def test_field_history_is_continuous_and_exact_at_samples():
    history = FieldHistory()
    omega = [2.0, 2.0, 5.0, 5.0, -3.0]
    phase, t = 0.0, 0.0
    for k, w in enumerate(omega):
        history.append(t, math.fmod(phase, 2 * math.pi), w, 0.005)
        if k + 1 < len(omega):
            phase += 0.5 * (w + omega[k + 1]) * 0.1
            t += 0.1
    times = np.linspace(0.0, 0.4, 4001)
    psi, amplitude = history.evaluate(times)
    assert np.max(np.abs(np.diff(psi))) < 0.01  # no jump anywhere (rates <= 5 rad/s, dt = 1e-4 s)
    sample_psi, _ = history.evaluate(np.array([0.1, 0.2, 0.3]))
    assert np.allclose(sample_psi, history.phase[1:4])
    assert np.all(amplitude == 0.005)
    assert history.evaluate(np.array([0.5]))[1][0] == 0.0  # beyond the last sample: no field known


def test_thermal_noise_follows_the_fluctuation_dissipation_covariance(tmp_path):
    count = 400
    data = {"length_scale": 1e-6, "reference_field": 0.005, "temperature": 300.0, "seed": 3,
            "physical": {"magnetization": 100.0, "wire_radius": 1e-7},
            "fleet": [{"name": f"m{k}", "motor": str(MOTORS / "fig5.yaml"), "position": [0.0, 0.0, 0.0]}
                      for k in range(count)]}
    path = tmp_path / "noisy.yaml"
    path.write_text(yaml.safe_dump(data))
    lab = load_lab(path)
    fleet = lab_fleet(lab)
    steps, step = 500, 0.004
    nodes = 2 * steps + 1
    fleet.advance(np.zeros(nodes), np.zeros(nodes), step)  # no field: pure Brownian motion
    covariance = brownian_covariance(fleet.helix_arrays, lab.physical, lab.temperature)[0]
    duration = steps * step
    variance_z = np.var(fleet.displacement())
    assert variance_z == pytest.approx(covariance[0, 0] * duration, rel=0.2)
    variance_angle = np.var(fleet.angle[:, 0])
    assert variance_angle == pytest.approx(covariance[1, 1] * duration, rel=0.2)
    again = lab_fleet(lab)
    again.advance(np.zeros(nodes), np.zeros(nodes), step)
    assert np.array_equal(again.displacement(), fleet.displacement())  # seeded


def test_fabrication_error_gives_each_motor_its_own_helices(tmp_path):
    lab = make_lab(tmp_path, ["lab_mid"] * 3)
    data = yaml.safe_load((tmp_path / "lab.yaml").read_text())
    for entry in data["fleet"]:
        entry["fabrication_error"] = 0.05
    (tmp_path / "fab.yaml").write_text(yaml.safe_dump(data))
    fab = load_lab(tmp_path / "fab.yaml")
    fleet, nominal = lab_fleet(fab), lab_fleet(lab)
    assert not np.allclose(fleet.propulsion, nominal.propulsion)
    assert not np.allclose(fleet.propulsion[0], fleet.propulsion[1])
    assert np.allclose(nominal.propulsion[0], nominal.propulsion[1])
    assert np.allclose(lab_fleet(fab).propulsion, fleet.propulsion)  # seeded: the same realization again
    assert np.allclose(fleet.propulsion, nominal.propulsion, rtol=0.5, atol=0.05)


def test_a_stopped_tug_of_war_motor_settles_on_the_lattice_of_its_slipping_helix():
    """In lab_low's first band only helix 1 slips; when the field slows below every step-out, it
    re-locks to the nearest lock phase, and with sum_j A_j = 0 (Eq 23) the motor settles on a
    lattice of spacing 2 pi R |A_1|, whenever it was stopped: the selector's position resolution."""
    from tugwar_ros.io.lab_file import lab_from_mapping
    from tugwar_ros.nodes.field_generator import slew_step

    lab = lab_from_mapping({"length_scale": LENGTH, "characteristic_frequency": OMEGA, "reference_field": FIELD,
                            "fleet": [{"name": "a", "motor": str(MOTORS / "lab_low.yaml"),
                                       "position": [0.0, 0.0, 0.0]}]}, "lattice")
    step, settled = 0.004, []
    for stop in np.linspace(3.0, 5.0, 6):  # run at 1.3 Hz for `stop` s, then rest at 0.5 Hz for 3 s
        fleet, frequency, phase, t, phases = lab_fleet(lab), 0.0, 0.0, 0.0, [0.0]
        for _ in range(2 * int((stop + 3.0) / step)):
            frequency, advance = slew_step(frequency, 1.3 if t < stop else 0.5, 50.0, 0.5 * step)
            phase += advance
            t += 0.5 * step
            phases.append(phase)
        fleet.advance(np.array(phases), np.full(len(phases), FIELD), step)
        settled.append(fleet.displacement()[0])
    spacing = 2 * math.pi * LENGTH * abs(fleet.propulsion[0, 0])
    settled = np.array(settled)
    assert np.ptp(settled) > spacing  # it did move on between the stops ...
    residue = (settled - settled[0]) / spacing
    assert np.allclose(residue, np.round(residue), atol=0.02)  # ... but always stopped on the lattice
