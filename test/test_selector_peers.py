"""The selector among other ROS peers, over DDS: a camera driver's best-effort poses reach it, a peer
cannot point save_calibration at another file at run time, a second commander of the field is
said, and a lab camera slower than max_pose_age is refused at start."""

import dataclasses

import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import Pose, PoseArray  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from tugwar_ros.errors import TugwarInputError  # noqa: E402
from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.nodes.selector import Selector  # noqa: E402

from conftest import REPO, spin_until  # noqa: E402


@pytest.fixture(scope="module")
def lab():
    return load_lab(REPO / "config" / "lab.yaml")


@pytest.fixture
def selector_and_peer(ros_context, lab):
    selector = Selector(lab=lab, context=ros_context)
    peer = Node("peer", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(selector)
    executor.add_node(peer)
    yield selector, peer, executor
    executor.shutdown(timeout_sec=1.0)
    peer.destroy_node()
    selector.destroy_node()


def test_best_effort_poses_reach_the_selector(selector_and_peer, lab):
    """A camera driver publishes with the sensor-data QoS (best effort): a reliable subscription
    does not match it, and the selector saw nothing."""
    selector, peer, executor = selector_and_peer
    publisher = peer.create_publisher(PoseArray, "swimmers/poses", qos_profile_sensor_data)
    assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), "no match"
    message = PoseArray()
    for x, y, z in lab.positions():
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = float(x), float(y), float(z) + 1e-6
        message.poses.append(pose)

    def received():
        publisher.publish(message)  # best effort: a first one may go before the match completes
        return selector.positions is not None

    assert spin_until(executor, received, 10.0)
    assert selector.positions[0, 2] == pytest.approx(lab.positions()[0, 2] + 1e-6)


def test_a_peer_cannot_set_save_calibration_at_run_time(selector_and_peer, tmp_path):
    """Any peer could set save_calibration to a file of the lab's user (the lab file itself) and
    call selector/save_calibration to overwrite it."""
    selector, peer, executor = selector_and_peer
    victim = tmp_path / "lab.yaml"
    victim.write_text("precious: true\n")
    client = peer.create_client(SetParameters, "selector/set_parameters")
    assert spin_until(executor, client.service_is_ready, 10.0)
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter("save_calibration", value=str(victim)).to_parameter_msg()]))
    assert spin_until(executor, future.done, 10.0)
    (result,) = future.result().results
    assert not result.successful and "read-only" in result.reason, result.reason
    assert selector.get_parameter("save_calibration").value == ""
    trigger = peer.create_client(Trigger, "selector/save_calibration")
    assert spin_until(executor, trigger.service_is_ready, 10.0)
    answer = trigger.call_async(Trigger.Request())
    assert spin_until(executor, answer.done, 10.0)
    assert not answer.result().success
    assert victim.read_text() == "precious: true\n"


def test_save_calibration_is_fixed_at_start(ros_context, lab, tmp_path):
    target = tmp_path / "fleet.json"
    selector = Selector(lab=lab, context=ros_context,
                        parameter_overrides=[Parameter("save_calibration", value=str(target))])
    try:
        assert selector.get_parameter("save_calibration").value == str(target)
        assert selector.describe_parameter("save_calibration").read_only
        assert selector.save_calibration()[0] and target.is_file()
    finally:
        selector.destroy_node()


def test_another_commander_of_the_field_is_said(selector_and_peer):
    selector, peer, executor = selector_and_peer
    said = []
    peer.create_subscription(Log, "/rosout", lambda log: said.append(log.msg) if log.name == "selector" else None,
                             100)
    peer.create_publisher(Float64, "field/frequency_command", 10)
    assert spin_until(executor, lambda: any("also commands" in text for text in said), 15.0), said
    (line,) = [text for text in said if "also commands" in text][:1]
    assert line.startswith("/peer also commands /field/frequency_command"), line


def test_a_camera_latency_beyond_max_pose_age_is_refused(ros_context, lab):
    """Every frame of a camera later than max_pose_age was skipped as stale, with a warning that
    blamed the selector's lag."""
    camera_lab = load_lab(REPO / "config" / "lab_camera.yaml")
    slow = dataclasses.replace(camera_lab, camera=dataclasses.replace(camera_lab.camera, latency=2.0))
    with pytest.raises(TugwarInputError, match=r"max_pose_age = 1 s is not above the lab camera's latency 2 s"):
        Selector(lab=slow, context=ros_context)
    selector = Selector(lab=slow, context=ros_context, parameter_overrides=[Parameter("max_pose_age", value=2.5)])
    try:
        result = selector.set_parameters([Parameter("max_pose_age", value=1.5)])[0]
        assert not result.successful and "allowed: more than 2 s, or 0 (off)" in result.reason
        assert selector.set_parameters([Parameter("max_pose_age", value=0.0)])[0].successful
    finally:
        selector.destroy_node()
