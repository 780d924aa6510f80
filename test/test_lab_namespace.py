"""Two labs on one domain, over DDS: under a namespace the sim clock is the namespace's (the launch
files remap /clock to the relative clock), the shipped params files still apply, and a namespaced
recorder records its own lab only."""

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from conftest import REPO, spin_until, spinning, wait_for  # noqa: E402

CLOCK_REMAP = ["--ros-args", "-r", "/clock:=clock"]  # as both launch files give every node


def test_the_clock_remapping_puts_each_lab_on_its_own_clock(ros_context):
    sim_time = [Parameter("use_sim_time", value=True)]
    lab1 = Node("selector", namespace="lab1", context=ros_context, cli_args=CLOCK_REMAP, parameter_overrides=sim_time)
    lab2 = Node("selector", namespace="lab2", context=ros_context, cli_args=CLOCK_REMAP, parameter_overrides=sim_time)
    root = Node("selector", context=ros_context, cli_args=CLOCK_REMAP, parameter_overrides=sim_time)
    simulator = Node("swimmer_simulator", namespace="lab1", context=ros_context, cli_args=CLOCK_REMAP)
    clock = simulator.create_publisher(Clock, "/clock", 1)  # the simulator's absolute name
    assert clock.topic_name == "/lab1/clock"
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (lab1, lab2, root, simulator):
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: clock.get_subscription_count() >= 1, 10.0)
        message = Clock()
        message.clock.sec = 42

        def ticked():
            clock.publish(message)
            return lab1.get_clock().now().nanoseconds == 42_000_000_000

        assert spin_until(executor, ticked, 10.0)
        assert lab2.get_clock().now().nanoseconds == 0 and root.get_clock().now().nanoseconds == 0
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in (lab1, lab2, root, simulator):
            node.destroy_node()


def test_the_shipped_params_files_apply_under_a_namespace(ros_context, tmp_path):
    """Keyed `field_generator:`, the file applied to /field_generator only and was ignored, silently,
    under a namespace: its keys are /**/field_generator now (the value changed to tell it apart)."""
    from tugwar_ros.nodes.field_generator import FieldGenerator

    data = yaml.safe_load((REPO / "config" / "field_generator_params.yaml").read_text())
    ((key, section),) = data.items()
    section["ros__parameters"]["publish_rate"] = 123.0
    path = tmp_path / "field_generator_params.yaml"
    path.write_text(yaml.safe_dump({key: section}))
    node = FieldGenerator(namespace="lab1", context=ros_context, cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert node.get_fully_qualified_name() == "/lab1/field_generator"
        assert node.get_parameter("publish_rate").value == 123.0
    finally:
        node.destroy_node()


def test_a_namespaced_recorder_records_its_own_lab_only(ros_context, tmp_path):
    """Each lab's recorder recorded every lab's topics."""
    from tugwar_ros.nodes.recorder import RecorderNode

    publisher_node = Node("publisher", context=ros_context)
    ours = publisher_node.create_publisher(PoseArray, "/lab1/swimmers/poses", 10)
    publisher_node.create_publisher(PoseArray, "/lab2/swimmers/poses", 10)
    publisher_node.create_publisher(PoseArray, "/swimmers/poses", 10)
    recorder = RecorderNode(namespace="lab1", context=ros_context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "ns.mcap")), Parameter("fsync", value=False),
        Parameter("discovery_period", value=0.05)])
    try:
        with spinning(ros_context, recorder, publisher_node):
            assert wait_for(lambda: recorder.recorded_topics == ["/lab1/swimmers/poses"], 10), recorder.recorded_topics
            topics = {"/lab1/swimmers/poses", "/lab2/swimmers/poses", "/swimmers/poses"}
            assert wait_for(lambda: topics <= {name for name, _ in recorder.get_topic_names_and_types()}, 10)
            recorder._discover()  # a scan that saw every lab's topics
            assert recorder.recorded_topics == ["/lab1/swimmers/poses"]
            assert ours.get_subscription_count() == 1
            assert "/publisher" not in recorder._known_nodes  # nor the parameters of another lab's nodes
    finally:
        recorder.destroy_node()
        publisher_node.destroy_node()
