"""Hostile ROS peers, over DDS: a ``/clock`` rclpy refuses does not end the one spin (it is ignored
and counted), a callback's genuine error is said in one line and counted, and ends the run only if
it repeats without end; ``use_sim_time`` cannot be switched off at run time on any lab node."""

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.nodes import runtime  # noqa: E402
from tugwar_ros.nodes.runtime import CallbackFaultError, CallbackFaults, SpinEnd, spin  # noqa: E402

from conftest import REPO, spinning, wait_for  # noqa: E402


def sim_time_node(context, name="sim_time_listener"):
    return Node(name, context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])


def test_a_negative_clock_from_a_peer_is_ignored_and_counted(ros_context):
    listener = sim_time_node(ros_context)
    peer = Node("clock_peer", context=ros_context)
    clock = peer.create_publisher(Clock, "/clock", 10)
    faults = CallbackFaults()
    sent = []

    def publish_bad_clock():
        if clock.get_subscription_count() > 0:
            message = Clock()
            message.clock.sec = -1
            clock.publish(message)
            sent.append(1)

    peer.create_timer(0.02, publish_bad_clock)
    try:
        ended = spin([listener, peer], until=lambda: faults.peer_messages >= 5, timeout=60.0, faults=faults)
        assert ended is SpinEnd.CONDITION
        assert faults.errors == 0
        # a good clock still sets the time afterwards: the time source is intact
        good = Clock()
        good.clock.sec = 42
        clock.publish(good)
        ended = spin([listener, peer], until=lambda: listener.get_clock().now().nanoseconds // 10**9 == 42,
                     timeout=60.0, faults=faults)
        assert ended is SpinEnd.CONDITION
    finally:
        listener.destroy_node()
        peer.destroy_node()


def test_a_set_parameters_request_with_no_such_type_is_ignored_and_counted(ros_context):
    from rcl_interfaces.msg import Parameter as ParameterMessage
    from rcl_interfaces.msg import ParameterValue

    target = Node("parameter_target", context=ros_context)
    peer = Node("parameter_peer", context=ros_context)
    client = peer.create_client(SetParameters, "/parameter_target/set_parameters")
    faults = CallbackFaults()
    sent = []

    def send_bad_type():
        if client.service_is_ready() and len(sent) < 5:
            sent.append(client.call_async(SetParameters.Request(parameters=[ParameterMessage(
                name="use_sim_time", value=ParameterValue(type=200))])))

    peer.create_timer(0.02, send_bad_type)
    try:
        ended = spin([target, peer], until=lambda: faults.peer_messages >= 3, timeout=60.0, faults=faults)
        assert ended is SpinEnd.CONDITION and faults.errors == 0
    finally:
        target.destroy_node()
        peer.destroy_node()


def test_a_callback_error_is_one_line_counted_and_ends_the_run_only_if_it_repeats(ros_context, monkeypatch, capsys):
    monkeypatch.setattr(runtime, "MAX_REPEATED_FAULTS", 20)
    node = Node("buggy", context=ros_context)

    def buggy():
        raise ZeroDivisionError("division by zero")

    node.create_timer(0.001, buggy)
    faults = CallbackFaults()
    try:
        assert spin([node], until=lambda: faults.errors >= 12, timeout=60.0, faults=faults) is SpinEnd.CONDITION
        assert faults.peer_messages == 0
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if "a callback raised" in line]
        assert len(lines) == 2 and "Traceback" not in err  # the 1st and the 10th
        assert "ZeroDivisionError: division by zero" in lines[0] and "test_hostile_peers.py" in lines[0]
        with pytest.raises(CallbackFaultError, match="20 times; stopping"):
            spin([node], timeout=60.0, faults=faults)
    finally:
        node.destroy_node()


@pytest.mark.parametrize("kind", [KeyboardInterrupt, SystemExit])
def test_keyboard_interrupt_and_system_exit_are_not_swallowed(ros_context, kind):
    node = Node("exiting", context=ros_context)

    def leave():
        raise kind()

    node.create_timer(0.001, leave)
    faults = CallbackFaults()
    try:
        if kind is SystemExit:
            with pytest.raises(SystemExit):
                spin([node], timeout=60.0, faults=faults)
        else:
            assert spin([node], timeout=60.0, faults=faults) is SpinEnd.SHUTDOWN
        assert faults.errors == 0
    finally:
        node.destroy_node()


# -- use_sim_time is set at start only ---------------------------------------------------------------

def _lab_nodes(context):
    from tugwar_ros.nodes.field_generator import FieldGenerator
    from tugwar_ros.nodes.recorder import RecorderNode as Recorder
    from tugwar_ros.nodes.selector import Selector
    from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator

    lab = load_lab(REPO / "config" / "lab.yaml")
    sim = [Parameter("use_sim_time", value=True)]
    return [FieldGenerator(context=context, parameter_overrides=sim),
            SwimmerSimulator(lab=lab, context=context, parameter_overrides=sim),
            Selector(lab=lab, context=context, parameter_overrides=sim),
            Recorder(context=context, parameter_overrides=sim)]


def test_a_peer_cannot_switch_use_sim_time_on_any_lab_node(ros_context, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        nodes = _lab_nodes(ros_context)
    except TypeError as error:  # a node whose constructor differs: say so rather than skip silently
        pytest.fail(f"building the lab's nodes: {error}")
    from tugwar_ros.nodes.live_view import LiveViewNode as LiveView

    nodes.append(LiveView(context=ros_context, parameter_overrides=[Parameter("use_sim_time", value=True),
                                                                   Parameter("port", value=0)]))
    peer = Node("parameter_peer", context=ros_context)
    from rcl_interfaces.msg import Parameter as ParameterMessage
    from rcl_interfaces.msg import ParameterType, ParameterValue

    try:
        with spinning(ros_context, *nodes, peer):
            for node in nodes:
                client = peer.create_client(SetParameters, f"/{node.get_name()}/set_parameters")
                assert client.wait_for_service(timeout_sec=60.0), node.get_name()
                for value in (False, True):
                    request = SetParameters.Request(parameters=[ParameterMessage(
                        name="use_sim_time",
                        value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value))])
                    future = client.call_async(request)
                    assert wait_for(future.done, 60.0), node.get_name()
                    result = future.result().results[0]
                    assert not result.successful, (node.get_name(), value)
                    assert "use_sim_time" in result.reason and "\n" not in result.reason
                assert node.get_parameter("use_sim_time").value is True
                assert node.get_clock().ros_time_is_active, node.get_name()
                peer.destroy_client(client)
    finally:
        for node in nodes:
            node.destroy_node()
        peer.destroy_node()
