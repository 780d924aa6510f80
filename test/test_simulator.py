"""swimmer_simulator: the model's mean velocity over real DDS, topics, /clock, stale field, reset,
NaN input, thermal noise (Eq 46), fabrication error, and the camera (frames vs. the recorded truth)."""

import math

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Empty  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from tugwar_ros.fleets import lab_fleet  # noqa: E402
from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.model import brownian_covariance, motor_coefficients, velocity_profile  # noqa: E402
from tugwar_ros.model.fleet import FieldHistory  # noqa: E402
from tugwar_ros.nodes.field_generator import FieldGenerator  # noqa: E402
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
        self.poses, self.clock, self.markers, self.helix_poses = [], [], [], []
        self.pose, self.helices = {}, {}
        self.node.create_subscription(PoseArray, "swimmers/poses", self.poses.append, 100)
        self.node.create_subscription(Clock, "/clock", self.clock.append, 10)
        self.node.create_subscription(MarkerArray, "swimmers/markers", self.markers.append, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))  # the geometry, sent once
        self.node.create_subscription(PoseArray, "swimmers/helix_poses", self.helix_poses.append, 100)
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
    # at x20 the default 1 s timeout is 50 ms of wall time: on a busy machine a stall would switch the field off
    executor, generator, simulator, watcher = running(lab, frequency, field_timeout=30.0)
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


@pytest.mark.slow
def test_topics_clock_markers_and_reset(tmp_path, running):
    lab = make_lab(tmp_path, ["fig5", "fig6"])
    executor, generator, simulator, watcher = running(lab, 7.0, publish_markers=True, marker_rate=5.0,
                                                         field_timeout=30.0)  # a stall never means no field
    # until the field turns the helices (on a loaded machine the first field states can come late)
    assert spin_until(executor, lambda: watcher.markers and len(watcher.helix_poses) >= 2 and len(watcher.poses) > 10
                      and all(watcher.helices.get(n) for n in lab.names)
                      and any(v != 0 for v in watcher.helices["m1"][-1].velocity), 20.0)
    assert spin_until(executor, lambda: watcher.clock
                      and watcher.clock[-1].clock.sec + 1e-9 * watcher.clock[-1].clock.nanosec > 1.0, 20.0)
    last = watcher.poses[-1]
    assert last.header.frame_id == "lab" and len(last.poses) == 2
    # never stamped 0 (ROS's "unstamped", which the selector times on arrival), not even at sim time 0
    assert stamp(watcher.poses[0]) > 0 and all(stamp(m) > 0 for m in watcher.pose["m1"] + watcher.helices["m1"])
    assert watcher.pose["m1"][-1].header.frame_id == "lab"
    helices = watcher.helices["m1"][-1]
    assert list(helices.name) == ["m1/helix_1", "m1/helix_2", "m1/helix_3"]
    assert all(math.isfinite(v) for v in helices.velocity) and any(v != 0 for v in helices.velocity)
    markers = watcher.markers[-1].markers
    assert len(markers) == 5  # 2 + 3 helices, each a line strip
    assert all(m.type == m.LINE_STRIP and len(m.points) > 8 for m in markers)
    # turning: the line strips' poses (swimmers/helix_poses, one per marker) change from sample to sample
    def orientations():
        return np.array([[p.orientation.z for p in array.poses] for array in watcher.helix_poses])

    assert spin_until(executor, lambda: len(watcher.helix_poses) >= 3 and np.ptp(orientations(), axis=0).max() > 1e-3,
                      20.0)
    poses = watcher.helix_poses[-1].poses
    assert len(poses) == len(markers)
    assert all(abs(p.orientation.x ** 2 + p.orientation.y ** 2 + p.orientation.z ** 2 + p.orientation.w ** 2 - 1.0)
               < 1e-9 for p in poses)
    assert all(abs(m.pose.orientation.x ** 2 + m.pose.orientation.y ** 2 + m.pose.orientation.z ** 2
                   + m.pose.orientation.w ** 2 - 1.0) < 1e-9 for m in markers)
    assert [m.ns for m in markers] == ["m0", "m0", "m1", "m1", "m1"]
    assert len(watcher.markers) == 1  # the geometry went out once: a redraw is not a resend
    assert simulator.camera is None and "/swimmers/true_poses" not in dict(watcher.node.get_topic_names_and_types())
    assert np.abs(simulator.fleet.displacement()).max() > 1e-6
    # reset service: every motor back at its start (Fleet.reset, tested alone below).  The field keeps
    # turning, so they swim on at once: by the check, as far as the state time integrated since the
    # reset (recorded; how much that is depends on the machine's load) lets them, plus a slip's wobble
    client = watcher.node.create_client(Empty, "reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Empty.Request())
    assert spin_until(executor, future.done, 5.0)
    assert simulator.resets == 1 and simulator.last_reset_s is not None
    since = simulator.state_time - simulator.last_reset_s
    speed = LENGTH * OMEGA * np.abs(velocity_profile(motor_coefficients(lab.motors),
                                                     [2 * math.pi * 7.0 / OMEGA]).velocity[:, 0])
    assert np.all(np.abs(simulator.fleet.displacement()) <= 1.05 * speed * since + 1.5e-6)


def test_a_frame_id_set_at_run_time_is_the_frame_of_every_message_after_it(tmp_path, running):
    lab = make_lab(tmp_path, ["fig5", "fig6"])
    executor, generator, simulator, watcher = running(lab, 7.0, publish_markers=True, marker_rate=5.0)
    assert spin_until(executor, lambda: watcher.markers and watcher.poses and watcher.pose.get("m1")
                      and watcher.helices.get("m1") and watcher.helix_poses, 20.0)
    assert simulator.set_parameters([Parameter("frame_id", value="world")])[0].successful
    counts = len(watcher.poses), len(watcher.markers), len(watcher.helix_poses)
    assert spin_until(executor, lambda: len(watcher.poses) > counts[0] + 20 and len(watcher.markers) > counts[1]
                      and len(watcher.helix_poses) > counts[2] + 3, 20.0)
    newest = [watcher.poses[-1], watcher.pose["m1"][-1], watcher.helices["m1"][-1], watcher.helix_poses[-1]]
    newest += list(watcher.markers[-1].markers)  # the geometry again, in the new frame
    assert {message.header.frame_id for message in newest} == {"world"}


def test_a_long_integration_runs_in_pieces_to_the_same_state(tmp_path, ros_context, monkeypatch):
    """The field samples of one integration are bounded (MAX_STEPS_PER_CALL steps at once): a span of
    many pieces ends where one piece would, to the last bit of the state's rounding."""
    from tugwar_ros.nodes import swimmer_simulator as module

    lab = make_lab(tmp_path, ["lab_low", "lab_mid"])
    states = []
    for pieces in (module.MAX_STEPS_PER_CALL, 7):
        monkeypatch.setattr(module, "MAX_STEPS_PER_CALL", pieces)
        simulator = SwimmerSimulator(lab=lab, context=ros_context)
        try:
            for k in range(401):  # 2 s of a 4.5 Hz field, 5 ms samples
                t = 0.005 * k
                simulator.field.append(t, 2 * math.pi * 4.5 * t, 2 * math.pi * 4.5, FIELD)
            simulator._steps(2.0, with_field=True)
            states.append((simulator.state_time, simulator.fleet.displacement().copy(), simulator.fleet.angle.copy()))
        finally:
            simulator.destroy_node()
    (time_a, moved_a, angle_a), (time_b, moved_b, angle_b) = states
    assert time_a == pytest.approx(time_b, abs=1e-12) and time_a == pytest.approx(2.0, abs=0.004)
    assert np.abs(moved_a).max() > 1e-6  # it moved
    assert np.allclose(moved_a, moved_b, rtol=1e-9, atol=1e-15) and np.allclose(angle_a, angle_b, rtol=1e-9)


def test_sim_time_integrates_at_most_its_step_budget_a_tick(tmp_path, ros_context):
    """time_scale 1000 at clock_rate 1 with max_step 0.1 ms would be 2e7 steps in one tick (GBs of
    samples, hours of work): sim time runs slower instead, MAX_STEPS_PER_TICK steps a tick."""
    import time

    from tugwar_ros.nodes.swimmer_simulator import MAX_STEPS_PER_TICK

    lab = make_lab(tmp_path, ["lab_low"])
    simulator = SwimmerSimulator(lab=lab, context=ros_context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("time_scale", value=1000.0),
        Parameter("clock_rate", value=1.0), Parameter("max_step", value=1e-4)])
    try:
        simulator.last_wall = time.monotonic() - 10.0  # a tick that may advance 2 s of wall x 1000
        simulator.tick()
        assert simulator.now == pytest.approx(MAX_STEPS_PER_TICK * 1e-4)
        assert simulator.state_time == pytest.approx(simulator.now, abs=1e-4)
    finally:
        simulator.destroy_node()


def test_stale_field_is_no_field_and_nan_field_state_is_rejected(tmp_path, running):
    lab = make_lab(tmp_path, ["lab_mid"])
    executor, generator, simulator, watcher = running(lab, 3.8, time_scale=5.0, field_timeout=0.5)
    # at x5 the 0.5 s timeout is 100 ms of wall time: a loaded machine may flag a gap for a moment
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


def test_a_first_field_phase_of_1e18_rad_does_not_freeze_the_field():
    """The first sample is kept within one turn: stored as 1e18 rad, every later sample unwrapped
    against it moved by less than one unit in the last place, and the field stood still."""
    history = FieldHistory()
    omega = 2 * math.pi * 3.8
    history.append(0.0, 1e18, omega, 0.005)
    for k in range(1, 11):
        t = 0.005 * k
        history.append(t, math.fmod(math.fmod(1e18, 2 * math.pi) + omega * t, 2 * math.pi), omega, 0.005)
    assert abs(history.phase[0]) <= math.pi  # which angle 1e18 rad is, doubles cannot say: one in a turn
    np.testing.assert_allclose(np.diff(history.phase)[1:], omega * 0.005, rtol=1e-9)  # the field turns on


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
    from tugwar_ros.model.field import slew_step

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


def recorded(path, topic, message_type):
    """(log time s, publish time ns, message) of every recorded message on ``topic``, in log-time order."""
    from rclpy.serialization import deserialize_message

    from tugwar_ros.recording.reader import iter_messages

    return [(m.log_time * 1e-9, m.publish_time, deserialize_message(m.data, message_type))
            for m in iter_messages(path, topics=[topic])]


def test_camera_frames_are_on_the_grid_delayed_noisy_seeded_and_the_truth_is_recorded(tmp_path, running):
    """Two locked motors swim at constant speed (+-4 um/s at 2 Hz: fig3_p0 and fig3_p4 lock up to
    9 and 4.5 Hz), so the truth is a straight line in time and every frame's error is its noise."""
    from tugwar_ros.model.camera import Camera, CameraSpec, camera_seed
    from tugwar_ros.nodes.recorder import RecorderNode

    rate, sigma, latency = 25.0, 2.0e-7, 0.1
    lab = make_lab(tmp_path, ["fig3_p0", "fig3_p4"], seed=5,
                   camera={"frame_rate": rate, "position_noise": sigma, "latency": latency})
    # a generous field_timeout: a busy machine's stall delays the field, never switches it off (the truth stays a line)
    executor, generator, simulator, watcher = running(lab, 2.0, field_timeout=30.0)
    recorder = RecorderNode(context=executor.context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("output", value=str(tmp_path / "run.mcap")),
        Parameter("fsync", value=False), Parameter("discovery_period", value=0.05)])
    executor.add_node(recorder)
    assert spin_until(executor, lambda: "/swimmers/true_poses" in recorder.recorded_topics
                      and "/swimmers/poses" in recorder.recorded_topics, 10.0)  # the default topic set
    assert spin_until(executor, lambda: watcher.poses and stamp(watcher.poses[-1]) > 14.0, 60.0)
    executor.remove_node(recorder)
    recorder.close()
    frames = recorded(tmp_path / "run.mcap", "/swimmers/poses", PoseArray)
    truth = recorded(tmp_path / "run.mcap", "/swimmers/true_poses", PoseArray)
    assert len(frames) > 200 and len(truth) > 40

    # stamps on the exposure grid k / frame_rate, none missing
    frame_stamps = np.array([stamp(m) for _, _, m in frames])
    index = np.round(frame_stamps * rate).astype(int)
    assert np.allclose(frame_stamps, index / rate, atol=2e-9)
    assert np.array_equal(index, np.arange(index[0], index[0] + len(index)))
    assert index[0] >= 1  # never a frame stamped 0 (ROS's "unstamped")
    # delivered `latency` after the exposure: published in the first step whose state (the truth's
    # stamp) reached exposure + latency; DDS source times order the two topics of one process
    truth_stamps = np.array([stamp(m) for _, _, m in truth])
    truth_published = np.array([published for _, published, _ in truth])
    checked = 0
    for (_, published, _), exposure in zip(frames, frame_stamps):
        before = np.searchsorted(truth_published, published) - 1
        if before < 0 or before + 1 >= len(truth):
            continue
        assert truth_stamps[before] < exposure + latency - 1e-9 <= truth_stamps[before + 1], exposure
        checked += 1
    assert checked > 200

    # the truth is a straight line per motor (locked motors); each frame's error is its noise
    def xyz(message):
        return np.array([(p.position.x, p.position.y, p.position.z) for p in message.poses])

    late = truth_stamps > 3.0  # after the locking transient
    true_positions = np.array([xyz(m) for _, _, m in truth])[late]
    fits = [np.polyfit(truth_stamps[late], true_positions[:, row, 2], 1) for row in range(2)]
    assert fits[0][0] > 3e-6 and fits[1][0] < -3e-6  # m/s: the two motors swim apart
    for row in range(2):
        assert np.abs(np.polyval(fits[row], truth_stamps[late]) - true_positions[:, row, 2]).max() < 1e-11
    use = frame_stamps > 3.0
    measured = np.array([xyz(m) for _, _, m in frames])[use]
    expected = np.repeat(lab.positions()[None], use.sum(), axis=0)
    for row in range(2):
        expected[:, row, 2] = np.polyval(fits[row], frame_stamps[use])
    errors = measured - expected  # (K, 2, 3)
    count = errors.shape[0]
    assert np.std(errors) == pytest.approx(sigma, rel=0.1)
    # unbiased: a frame stamped at its delivery instead of its exposure would be off by v * latency = 0.4 um
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * sigma / math.sqrt(count))
    # seeded from the lab's seed: exactly the camera model's draws for these exposures
    camera = Camera(CameraSpec(rate, sigma), seed=camera_seed(lab.seed))  # latency 0: each frame at once
    draws = np.array([camera.observe(k / rate, np.zeros((2, 3)))[0].positions for k in range(1, index[-1] + 1)])
    assert np.allclose(errors, draws[index[use] - 1], rtol=0, atol=1e-12)  # the first exposure is k = 1

    # per-motor poses are the truth: each equals the true_poses message of its stamp
    by_stamp = {round(t, 6): xyz(m) for t, m in zip(truth_stamps, (m for _, _, m in truth))}
    pose = watcher.pose["m1"][len(watcher.pose["m1"]) // 2]
    position = pose.pose.position
    assert np.array_equal(by_stamp[round(stamp(pose), 6)][1], [position.x, position.y, position.z])


def test_physically_impossible_field_states_are_ignored_counted_and_the_motion_goes_on(tmp_path, running):
    """One finite message with velocity and effort 1e308 used to make every later pose NaN for good."""
    from diagnostic_msgs.msg import DiagnosticArray

    from tugwar_ros.model.fleet import MAX_FIELD_AMPLITUDE, MAX_FIELD_FREQUENCY

    lab = make_lab(tmp_path, ["lab_mid"])
    executor, generator, simulator, watcher = running(lab, 3.8, field_timeout=30.0)  # a stall never means no field
    statuses = []
    watcher.node.create_subscription(DiagnosticArray, "swimmers/status", statuses.append, 10)
    assert spin_until(executor, lambda: simulator.state_time > 4.0 and not simulator.field_stale, 20.0)
    hostile = watcher.node.create_publisher(JointState, "field/state", 10)
    assert spin_until(executor, lambda: hostile.get_subscription_count() > 0, 5.0)
    before = simulator.fleet.displacement()[0]
    start = simulator.state_time
    now = watcher.node.get_clock().now()
    in_the_past = now.to_msg()
    in_the_past.sec -= 2
    ahead = now.to_msg()
    ahead.sec += 100
    messages = [  # (reason, stamp, phase, angular frequency, amplitude)
        ("amplitude", now.to_msg(), 0.3, 1e308, 1e308),
        ("amplitude", now.to_msg(), 0.3, 2 * math.pi * 3.8, MAX_FIELD_AMPLITUDE * 1.01),
        ("amplitude", now.to_msg(), 0.3, 2 * math.pi * 3.8, -0.005),
        ("frequency", now.to_msg(), 0.3, 2 * math.pi * MAX_FIELD_FREQUENCY * 1.01, 0.005),
        ("non_finite", now.to_msg(), math.inf, 2 * math.pi * 3.8, 0.005),
        ("backwards", in_the_past, 0.3, 2 * math.pi * 3.8, 0.005),
        ("future", ahead, 0.3, 2 * math.pi * 3.8, 0.005),
    ]
    for _, when, phase, omega, amplitude in messages:
        message = JointState(name=["field"], position=[phase], velocity=[omega], effort=[amplitude])
        message.header.stamp = when
        hostile.publish(message)
    assert spin_until(executor, lambda: simulator.rejected_field_messages >= len(messages), 10.0)
    assert simulator.rejected_field_messages == len(messages), (  # foreign nodes on this domain would show here
        simulator.rejected_by_reason, watcher.node.get_node_names_and_namespaces())
    for reason in ("amplitude", "frequency", "non_finite", "backwards", "future"):
        assert simulator.rejected_by_reason[reason] == sum(r == reason for r, *_ in messages), reason
    # the generator's next states drive the motor on: it keeps swimming at the model's speed
    coefficients = motor_coefficients(lab.motors)
    speed = LENGTH * OMEGA * velocity_profile(coefficients, [2 * math.pi * 3.8 / OMEGA]).velocity[0, 0]
    assert spin_until(executor, lambda: simulator.state_time > start + 10.0, 30.0)
    poses = [p for p in watcher.poses if stamp(p) > start]
    assert all(math.isfinite(p.poses[0].position.z) for p in poses)
    moved = simulator.fleet.displacement()[0] - before
    duration = simulator.state_time - start
    assert abs(speed) > 1e-6 and moved == pytest.approx(speed * duration, rel=0.1, abs=1.5e-6), (
        simulator.rejected_by_reason, simulator.field_stale, simulator.field.last_time, simulator.now)
    assert simulator.fleet.rejected_field_nodes == 0 and simulator.fleet.held_motor_steps == 0  # stopped upstream
    # swimmers/status reports the counts
    def values(array):
        return {v.key: v.value for v in array.status[0].values}

    assert spin_until(executor, lambda: statuses and values(statuses[-1])["rejected_field_states"] == "7", 5.0)
    assert values(statuses[-1])["rejected_amplitude"] == "3" and values(statuses[-1])["rejected_backwards"] == "1"
    warned = [s.status[0].message for s in statuses if s.status[0].level == s.status[0].WARN]
    # each status warns of the messages ignored since the one before (the seven may straddle two)
    assert sum(int(message.split("; ")[1].split()[0]) for message in warned) == 7, warned
    assert statuses[-1].status[0].level == statuses[-1].status[0].OK  # afterwards the field is fine again


def test_field_state_limits_are_the_field_generators_own():
    from tugwar_ros.model.fleet import MAX_FIELD_AMPLITUDE, MAX_FIELD_FREQUENCY
    from tugwar_ros.nodes.field_generator import SPECS

    specs = {spec.name: spec for spec in SPECS}
    assert specs["amplitude"].high == MAX_FIELD_AMPLITUDE and specs["amplitude"].low == 0.0
    assert specs["max_frequency"].high == MAX_FIELD_FREQUENCY


@pytest.mark.parametrize("sample, reason", [
    ((5.0, 0.1, 2 * math.pi * 4.0, 0.005, 4.99, 5.0), None),
    ((5.0, 0.1, -2 * math.pi * 1000.0, 1.0, None, 5.0), None),  # the limits themselves are possible
    ((5.0, math.nan, 1.0, 0.005, 4.99, 5.0), "non_finite"),
    ((5.0, 0.1, -math.inf, 0.005, 4.99, 5.0), "non_finite"),
    ((5.0, 0.1, 1.0, 1e308, 4.99, 5.0), "amplitude"),
    ((5.0, 0.1, 1.0, -1e-9, 4.99, 5.0), "amplitude"),
    ((5.0, 0.1, 1e308, 0.005, 4.99, 5.0), "frequency"),
    ((4.0, 0.1, 1.0, 0.005, 4.99, 5.0), "backwards"),
    ((9.0, 0.1, 1.0, 0.005, 4.99, 5.0), "future"),
])
def test_field_state_problem_names_the_impossible(sample, reason):
    from tugwar_ros.model.fleet import field_state_problem

    problem = field_state_problem(*sample)
    assert (problem and problem[0]) == reason or (problem is None and reason is None)
    if problem:
        assert "\n" not in problem[1] and problem[1]


def test_fleet_integrates_an_impossible_field_as_no_field_and_goes_on():
    """Fleet alone (no ROS): finite but impossible amplitudes (1e308 T, < 0) and a non-finite phase
    act as no field; the same run with B = 0 there ends at exactly the same place."""
    from tugwar_ros.io.lab_file import lab_from_mapping

    lab = lab_from_mapping({"length_scale": LENGTH, "characteristic_frequency": OMEGA, "reference_field": FIELD,
                            "fleet": [{"name": name, "motor": str(MOTORS / f"{name}.yaml"), "position": [0, 0, 0]}
                                      for name in ("lab_low", "lab_mid", "lab_high")]}, "guard")
    step, nodes = 0.004, 501  # 1 s per chunk
    times = 0.5 * step * np.arange(nodes)
    good = (2 * math.pi * 3.8 * times, np.full(nodes, FIELD))
    bad_amplitude = np.full(nodes, FIELD)
    bad_amplitude[::7], bad_amplitude[3::11] = 1e308, -0.005
    bad_phase = good[0] + 2 * math.pi * 3.8 * 1.0
    bad_phase[5::13] = math.nan
    impossible = np.isnan(bad_phase) | (bad_amplitude != FIELD)
    guarded, reference = lab_fleet(lab), lab_fleet(lab)
    for fleet, chunk in ((guarded, (bad_phase, bad_amplitude)),
                         (reference, (np.where(impossible, 0.0, bad_phase), np.where(impossible, 0.0, FIELD)))):
        fleet.advance(*good, step)
        fleet.advance(*chunk, step)
        middle = fleet.displacement().copy()
        fleet.advance(good[0] + 2 * math.pi * 3.8 * 2.0, good[1], step)
        assert np.all(np.isfinite(fleet.positions())) and np.all(np.isfinite(fleet.rate))
        assert abs(fleet.displacement()[1] - middle[1]) > 1e-6  # lab_mid swims on with the good field
    assert np.array_equal(guarded.angle, reference.angle)
    assert guarded.rejected_field_nodes == np.count_nonzero(impossible) > 100 and reference.rejected_field_nodes == 0


def test_fleet_state_stays_finite_when_an_absurd_lab_overflows():
    """A lab whose Omega / B_ref overflows (1e306 rad/s at 5 mT) must not produce NaN either: a motor whose
    step would be non-finite keeps its state, and the fleet counts those steps."""
    from tugwar_ros.io.motor_file import load_motor
    from tugwar_ros.model.fleet import Fleet

    # (a lab file refuses such an Omega now, SCALE_LIMITS: the fleet is built directly)
    fleet = Fleet([load_motor(MOTORS / "lab_mid.yaml")], np.zeros((1, 3)), axis=np.array([0.0, 0.0, 1.0]),
                  length_scale=LENGTH, omega_per_tesla=1e306 / FIELD)
    fleet.advance(np.linspace(0.0, 1.0, 21), np.full(21, FIELD), 0.004)
    assert np.all(np.isfinite(fleet.positions())) and np.all(np.isfinite(fleet.angle))
    assert fleet.held_motor_steps == 10


def test_a_reset_aligns_every_helix_with_the_field_so_no_motor_snaps_away():
    """Fleet.reset(psi): the motors at their starts with every moment along the field.  In a static
    field at psi = 2 rad the fleet then stays put; reset with the angles at 0 instead, the helices
    snap to the field and carry their motors by R sum_j A_j x the snap (what the reset service did;
    the paper's Fig. 5 and 6 motors are not balanced, Sigma A != 0)."""
    from tugwar_ros.io.lab_file import lab_from_mapping

    lab = lab_from_mapping({"length_scale": LENGTH, "characteristic_frequency": OMEGA, "reference_field": FIELD,
                            "fleet": [{"name": name, "motor": str(MOTORS / f"{name}.yaml"), "position": [0, 0, 0]}
                                      for name in ("fig5", "fig6")]}, "reset")
    nodes = 501  # 1 s of 4 ms steps
    static = (np.full(nodes, 2.0), np.full(nodes, FIELD))
    moved = {}
    for phase in (2.0, 0.0):
        fleet = lab_fleet(lab)
        fleet.advance(2 * math.pi * 3.0 * 0.002 * np.arange(nodes), np.full(nodes, FIELD), 0.004)  # it swam
        assert np.abs(fleet.displacement()).max() > 1e-9
        fleet.reset(phase)
        assert np.array_equal(fleet.positions(), fleet.start) and np.all(fleet.angle == phase)
        fleet.advance(*static, 0.004)
        moved[phase] = np.abs(fleet.displacement()).max()
    sigma_a = np.abs(motor_coefficients(lab.motors).propulsion.sum(axis=1)).max()
    assert moved[2.0] == 0.0  # already along the field: no torque, no motion
    assert moved[0.0] == pytest.approx(LENGTH * sigma_a * 2.0, rel=0.05)  # the whole 2 rad snap, R Sigma A x 2
