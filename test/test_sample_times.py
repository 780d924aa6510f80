"""Every sample at its sim time: the swimmer simulator publishes each sample of every topic at its own
time of the grid and stamp, whatever the time scale (several a tick when sim time runs faster than its
loop), over real DDS; the camera's frames reach the selector at the camera's rate."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.nodes.field_generator import FieldGenerator  # noqa: E402
from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator  # noqa: E402

from conftest import REPO, spin_until  # noqa: E402

DEEP = 10_000  # the test's queues keep every sample of a run even if nothing is taken meanwhile


def seconds(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def grid_indices(stamps, rate: float) -> np.ndarray:
    """The index k of each stamp on the grid k / rate; asserts every stamp lies on it."""
    stamps = np.asarray(stamps)
    index = np.round(stamps * rate).astype(int)
    assert np.allclose(stamps, index / rate, rtol=0, atol=2e-9), stamps
    return index


def start_lab(context, lab, time_scale: float, selector: bool = False):
    sim = [Parameter("use_sim_time", value=True)]
    nodes = [FieldGenerator(context=context, parameter_overrides=sim + [Parameter("initial_frequency", value=3.0),
                                                                        Parameter("command_timeout", value=0.0)]),
             SwimmerSimulator(lab=lab, context=context, parameter_overrides=sim + [
                 Parameter("time_scale", value=time_scale), Parameter("field_timeout", value=60.0)])]
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor, nodes


@pytest.mark.slow
@pytest.mark.parametrize("time_scale", [1.0, 20.0, 100.0])
def test_poses_markers_and_per_motor_topics_come_at_their_rates_of_sim_time(ros_context, time_scale):
    """The shipped lab: swimmers/poses and swimmers/<name>/pose at publish_rate (50 Hz), the markers'
    motion (helix_poses) at marker_rate (10 Hz) of sim time, every grid time once, none missing, at x1,
    x20 and x100; their geometry once."""
    lab = load_lab()
    executor, nodes = start_lab(ros_context, lab, time_scale)
    simulator = nodes[1]
    watcher = Node("rate_watcher", context=ros_context)
    poses, pose, markers = [], [], []
    watcher.create_subscription(PoseArray, "swimmers/poses", lambda m: poses.append(seconds(m.header)), DEEP)
    watcher.create_subscription(PoseStamped, f"swimmers/{lab.names[0]}/pose",
                                lambda m: pose.append(seconds(m.header)), DEEP)
    watcher.create_subscription(PoseArray, "swimmers/helix_poses", lambda m: markers.append(seconds(m.header)), DEEP)
    geometry = []
    watcher.create_subscription(MarkerArray, "swimmers/markers", geometry.append,
                                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor.add_node(watcher)
    try:
        sim_seconds = {1.0: 2.0, 20.0: 6.0, 100.0: 12.0}[time_scale]
        assert spin_until(executor, lambda: simulator.state_time >= sim_seconds, 60.0 + 2 * sim_seconds)
        simulator.timer.cancel()  # the simulator stops here
        end = simulator.state_time
        # every sample published by now has arrived (loopback, deep queues): take them all
        assert spin_until(executor, lambda: len(poses) == len(pose) == simulator.sample_index - 1
                          and len(markers) == (len(poses) + 4) // 5, 60.0), (len(poses), len(pose), len(markers))
        for stamps, rate in ((poses, 50.0), (pose, 50.0)):
            index = grid_indices(stamps, rate)
            assert np.array_equal(index, np.arange(1, len(index) + 1))  # from the first, each once, none missing
            assert index[-1] >= math.floor(sim_seconds * rate)
            per_second = np.bincount((index - 1) // int(rate))  # stamps in each sim second (s, s + 1]
            assert (per_second[:int(end)] == rate).all(), per_second
        index = grid_indices(markers, 50.0)
        assert np.array_equal(np.diff(index), np.full(len(index) - 1, 5))  # 10 Hz: every fifth sample, from the first
        assert len(markers) >= 10 * sim_seconds - 1
        assert len(geometry) == 1 and len(geometry[0].markers) == 9  # the markers' geometry once: 3 x 3 helices
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in nodes + [watcher]:
            node.destroy_node()


def test_a_tick_that_spans_many_samples_publishes_each_at_its_own_stamp(ros_context):
    """One tick of 2 s of sim time (x1000 at a 1 Hz loop, capped by the tick's budget) lands on every
    sample time in it: 100 samples of swimmers/poses, each with its stamp, in one burst."""
    import time

    from tugwar_ros.nodes.swimmer_simulator import SAMPLE_QUEUE

    lab = load_lab()
    simulator = SwimmerSimulator(lab=lab, context=ros_context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("time_scale", value=1000.0),
        Parameter("clock_rate", value=1.0), Parameter("per_motor_topics", value=False)])
    published = []
    simulator.publish = lambda: published.append(simulator.state_time)  # what would go out, and when
    try:
        simulator.last_wall = time.monotonic() - 10.0
        simulator.tick()
        assert simulator.now == pytest.approx(SAMPLE_QUEUE / 50.0)  # the budget: SAMPLE_QUEUE samples a tick
        assert np.array_equal(grid_indices(published, 50.0), np.arange(1, SAMPLE_QUEUE + 1))
    finally:
        simulator.destroy_node()


@pytest.mark.slow
def test_the_selector_sees_every_camera_frame_at_the_cameras_rate(ros_context):
    """config/lab_camera.yaml (30 fps, 50 ms latency) at x20: every frame the camera exposes reaches
    the selector's poses callback, stamped on the exposure grid k / 30, none missing."""
    from tugwar_ros.nodes.selector import Selector

    seen = []

    class Watching(Selector):
        def on_poses(self, message):
            seen.append(seconds(message.header))
            super().on_poses(message)

        def newest_waiting_poses(self):  # a lagging selector skips a backlog: those frames it saw too
            return None

    lab = load_lab(REPO / "config" / "lab_camera.yaml")
    executor, nodes = start_lab(ros_context, lab, 20.0)
    selector = Watching(lab=lab, context=ros_context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor.add_node(selector)
    simulator = nodes[1]
    try:
        assert spin_until(executor, lambda: simulator.state_time >= 6.0, 120.0)
        simulator.timer.cancel()
        assert spin_until(executor, lambda: len(seen) == simulator.camera.delivered, 60.0)
        index = grid_indices(seen, 30.0)
        assert np.array_equal(index, np.arange(1, len(index) + 1))
        assert len(seen) >= math.floor((6.0 - lab.camera.latency) * 30)  # delivered by sim time 6
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in nodes + [selector]:
            node.destroy_node()
