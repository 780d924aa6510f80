"""The live view over real DDS and a real WebSocket: a running lab (the nodes `tugwar lab --live`
builds) streamed to a client speaking Foxglove's WebSocket protocol (advertise, subscribe, binary
message data).  foxglove-sdk's server negotiates it under its current name, foxglove.sdk.v1; the
frames are those of foxglove.websocket.v1, of which it is the renamed successor (foxglove_bridge 3.x
and the Foxglove app speak it too)."""

import json
import math
import struct
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402
from websockets.sync import client as websockets_client  # noqa: E402  (setup.py's test extra)

from tugwar_ros.errors import TugwarInputError  # noqa: E402
from tugwar_ros.io.lab_file import load_lab  # noqa: E402
from tugwar_ros.live import LiveServer, check_port  # noqa: E402
from tugwar_ros.nodes.composition import LabSession  # noqa: E402
from tugwar_ros.nodes.live_view import LiveViewNode  # noqa: E402
from tugwar_ros.recording.schema import message_definition  # noqa: E402

from conftest import spinning  # noqa: E402

PROTOCOL = "foxglove.sdk.v1"  # = foxglove.websocket.v1 renamed; the SDK refuses the old name (HTTP 400)
MESSAGE_DATA = 0x01  # binary opcode: uint32 subscription id, uint64 log time (ns), payload
WATCHED = {"/swimmers/poses": PoseArray, "/swimmers/markers": MarkerArray, "/field/frequency": Float64}


@pytest.fixture
def running_lab(ros_context):
    """The lab's three nodes in sim time and a live view on a free port, spinning in a thread."""
    lab = load_lab(None)
    with LabSession(lab, time_scale=5.0, live_port=0, context=ros_context) as session:
        assert isinstance(session.live_view, LiveViewNode)
        with spinning(ros_context, *session.nodes):
            yield lab, session.live_view


def receive_until(connection, predicate, timeout: float):
    """Feed every frame to ``predicate(frame)`` until it returns True or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            frame = connection.recv(timeout=max(0.01, deadline - time.monotonic()))
        except TimeoutError:
            break
        if predicate(frame):
            return True
    return False


def test_live_view_streams_a_running_lab_to_a_foxglove_client(running_lab):
    lab, live = running_lab
    channels, received, stray = {}, {}, []
    with websockets_client.connect(f"ws://127.0.0.1:{live.server.port}", subprotocols=[PROTOCOL],
                                   open_timeout=20.0) as connection:
        assert connection.subprotocol == PROTOCOL

        def on_control(frame):
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    channels.update({channel["topic"]: channel for channel in message["channels"]})
            return set(WATCHED) <= set(channels)

        assert receive_until(connection, on_control, 30.0), f"advertised only {sorted(channels)}"
        for topic, channel in channels.items():
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
            assert channel["schema"] == message_definition(channel["schemaName"]), topic
        assert channels["/swimmers/markers"]["schemaName"] == "visualization_msgs/msg/MarkerArray"
        assert channels["/field/state"]["schemaName"] == "sensor_msgs/msg/JointState"

        subscriptions = {index: topic for index, topic in enumerate(WATCHED, start=1)}
        connection.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": index, "channelId": channels[topic]["id"]} for index, topic in subscriptions.items()]}))

        def on_data(frame):
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                if subscription not in subscriptions:
                    stray.append(subscription)
                else:
                    received.setdefault(subscriptions[subscription], []).append((log_time, frame[13:]))
            # the marker geometry goes out once (transient local): a client gets it when it subscribes
            return all(len(received.get(topic, [])) >= (1 if topic == "/swimmers/markers" else 5) for topic in WATCHED)

        assert receive_until(connection, on_data, 60.0), {topic: len(m) for topic, m in received.items()}
    assert not stray, "messages of channels the client did not subscribe to"
    for topic, messages in received.items():
        stamps = [log_time for log_time, _ in messages]
        assert stamps == sorted(stamps) and stamps[0] > 0, f"{topic}: log times (sim time) out of order"
    poses = [deserialize_message(data, PoseArray) for _, data in received["/swimmers/poses"]]
    assert all(len(message.poses) == len(lab.names) and message.header.frame_id == "lab" for message in poses)
    markers = deserialize_message(received["/swimmers/markers"][-1][1], MarkerArray)
    assert {marker.ns for marker in markers.markers} == set(lab.names)
    frequencies = [deserialize_message(data, Float64).data for _, data in received["/field/frequency"]]
    assert all(math.isfinite(value) for value in frequencies)
    assert live.server.message_counts["/swimmers/poses"] >= 5


def test_ports_are_checked_in_one_line():
    assert check_port(0) == 0 and check_port(8765) == 8765
    for bad in (-1, 65536, True, 1.5):
        with pytest.raises(TugwarInputError, match="allowed: 0 .. 65535"):
            check_port(bad)
    server = LiveServer(port=0)
    try:
        with pytest.raises(TugwarInputError,
                           match=f"cannot listen on host '127.0.0.1', port {server.port} .*allowed: a free port"):
            LiveServer(port=server.port)
    finally:
        server.close()
    for host in ("a\nb", "   "):  # one line, naming the host as given
        with pytest.raises(TugwarInputError, match="live view host = .*allowed: an address") as refused:
            LiveServer(host=host, port=0)
        assert "\n" not in str(refused.value)
    ipv6 = LiveServer(host="::1", port=0)
    try:
        assert ipv6.url == f"ws://[::1]:{ipv6.port}"
    finally:
        ipv6.close()


def test_a_type_name_from_the_graph_imports_only_installed_message_packages(capsys):
    """A graph participant advertising 'this/msg/X' made the live view import Python's `this`
    (it prints the Zen of Python): a type name is data, checked against the ament index first."""
    from tugwar_ros.recording.schema import message_class

    with pytest.raises(TugwarInputError, match="not installed"):
        message_class("this/msg/X")
    assert "Zen of Python" not in capsys.readouterr().out
    assert message_class("std_msgs/msg/Float64") is Float64


@pytest.mark.subprocess
def test_live_view_executable_refuses_a_bad_port(domain_id):
    result = subprocess.run([sys.executable, "-m", "tugwar_ros.nodes.live_view", "--ros-args", "-p", "port:=70000"],
                            capture_output=True, text=True, timeout=60,
                            env={**__import__("os").environ, "ROS_DOMAIN_ID": str(domain_id)})
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("live_view: error: ") and "port" in lines[0]


@pytest.mark.subprocess
def test_tugwar_lab_refuses_a_bad_live_port_before_starting(domain_id):
    result = subprocess.run([sys.executable, "-m", "tugwar_ros.cli.main", "lab", "--live", "70000", "--no-record",
                             "--domain-id", str(domain_id)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == ("tugwar lab: error: live view port = 70000 is out of range; "
                                     "allowed: 0 .. 65535 (0: any free port), whole")


@pytest.mark.subprocess
def test_tugwar_lab_with_a_busy_live_port_leaves_no_recording_behind(domain_id, tmp_path):
    """The live view starts before the recorder: a port it cannot take ends the run in one line before
    a recording file exists (it had left an empty one)."""
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = subprocess.run([sys.executable, "-m", "tugwar_ros.cli.main", "lab", "--live", str(port),
                                 "--record", str(tmp_path / "run.mcap"), "--domain-id", str(domain_id)],
                                capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert f"cannot listen on host '127.0.0.1', port {port}" in result.stderr
    assert not (tmp_path / "run.mcap").exists()


def test_tugwar_lab_takes_live_with_and_without_a_port():
    from tugwar_ros.cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args(["lab", "--live"]).live == 8765
    assert parser.parse_args(["lab", "--live", "9000"]).live == 9000
    assert parser.parse_args(["lab"]).live is None


def test_a_client_offering_only_the_old_subprotocol_is_refused():
    """lab.md: a client that offers only foxglove.websocket.v1 is refused (HTTP 400) by the SDK's
    server; one that offers foxglove.sdk.v1 is taken."""
    from websockets.exceptions import InvalidStatus

    server = LiveServer(port=0)
    try:
        with pytest.raises(InvalidStatus) as refused:
            websockets_client.connect(f"ws://127.0.0.1:{server.port}", subprotocols=["foxglove.websocket.v1"],
                                      open_timeout=10.0)
        assert refused.value.response.status_code == 400
        with websockets_client.connect(f"ws://127.0.0.1:{server.port}", subprotocols=[PROTOCOL],
                                       open_timeout=10.0) as connection:
            assert connection.subprotocol == PROTOCOL
    finally:
        server.close()
