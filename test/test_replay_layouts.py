"""Replay of every MCAP layout and of rosbag2's bag layouts, watched by a DDS observer: relative
topic names, service-event topics, types that are not installed, several files of one bag."""

import sys
from pathlib import Path

import pytest
from mcap import records as mcap_records

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import reader
from tugwar_ros.recording import schema as mcap_schema

sys.path.insert(0, str(Path(__file__).parent))
import mcap_variants as variants  # noqa: E402

from conftest import spinning, wait_for  # noqa: E402

STRING = "std_msgs/msg/String"
FLOAT = "std_msgs/msg/Float64"
ROS_HEADER = mcap_records.Header(profile="ros2", library="rosbag2")
_TIMES = (0, 2, 1, 3, 3, 5, 4, 7, 8, 9)  # out of log-time order, as the suite's TenMessages


def _cdr(type_name, value) -> bytes:
    from rclpy.serialization import serialize_message

    message = mcap_schema.message_class(type_name)()
    message.data = value
    return serialize_message(message)


def _schema(schema_id, type_name):
    return mcap_records.Schema(id=schema_id, name=type_name, encoding="ros2msg",
                               data=mcap_schema.message_definition(type_name).encode())


def ros_records(extra=()) -> list:
    """A relative topic ``chatter`` (as rosbag2 records a node's relative name) and ``/level``."""
    records = [_schema(1, STRING), _schema(2, FLOAT),
               mcap_records.Channel(id=1, topic="chatter", schema_id=1, message_encoding="cdr", metadata={}),
               mcap_records.Channel(id=2, topic="/level", schema_id=2, message_encoding="cdr", metadata={}),
               *extra]
    for index, offset in enumerate(_TIMES):
        log_time = 1_000_000_000 + offset * 2_000_000
        channel, type_name, value = (1, STRING, f"hello {index}") if index % 2 == 0 else (2, FLOAT, float(index))
        records.append(mcap_records.Message(channel_id=channel, sequence=index, log_time=log_time,
                                            publish_time=log_time, data=_cdr(type_name, value)))
    return records


def _layouts():
    """Each chunk layout (none, chunk, + message index, + chunk index, both), bare or with every
    summary group and padding."""
    chunkings = [set(), {"ch"}, {"ch", "mx"}, {"ch", "chx"}, {"ch", "mx", "chx"}]
    for chunking in chunkings:
        for extra in (set(), {"st", "rch", "rsh", "sum", "pad"}):
            features = frozenset(chunking | extra)
            yield variants.Variant("Ros-" + "-".join(sorted(features)), features, tuple(ros_records()))


LAYOUTS = list(_layouts())


def _listener(context, received):
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

    listener = Node("observer", context=context)
    for topic, type_name in (("/chatter", STRING), ("/level", FLOAT)):
        listener.create_subscription(mcap_schema.message_class(type_name), topic,
                                     lambda data, topic=topic: received.append((topic, bytes(data))),
                                     QoSProfile(depth=1000), raw=True)
    return listener


def test_every_layout_replays_every_message_in_order(ros_context, tmp_path):
    from tugwar_ros.nodes.replay import ReplayNode

    received = []
    listener = _listener(ros_context, received)
    with spinning(ros_context, listener):
        for variant in LAYOUTS:
            path = tmp_path / f"{variant.name}.mcap"
            path.write_bytes(variants.generate(variant, ROS_HEADER))
            received.clear()
            replay = ReplayNode(path, rate=10.0, context=ros_context)
            assert replay.wait_for_subscribers(10), variant.name
            statistics = replay.play()
            expected = [("/" + topic.lstrip("/"), data) for topic, _, _, data, _ in variants.expected_messages(variant)]
            assert wait_for(lambda: len(received) == 10, 5), (variant.name, len(received))
            assert statistics.messages == 10 and not statistics.unreadable, variant.name
            for topic in ("/chatter", "/level"):  # each topic in the order the reader yields
                assert [d for t, d in received if t == topic] == [d for t, d in expected if t == topic], variant.name
            replay.destroy_node()
    listener.destroy_node()


def _bag(tmp_path, name, extra_records, features=frozenset({"ch", "mx", "chx", "st", "rch", "rsh", "sum"})):
    path = tmp_path / f"{name}.mcap"
    records = ros_records(extra_records)
    path.write_bytes(variants.generate(variants.Variant(name, features, tuple(records)), ROS_HEADER))
    return path


SET_BOOL_SRV = b"bool data # e.g. for hardware enabling / disabling\n---\nbool success\nstring message\n"
SERVICE_EVENT = [mcap_records.Schema(id=3, name="std_srvs/srv/SetBool_Event", encoding="ros2msg", data=SET_BOOL_SRV),
                 mcap_records.Channel(id=3, topic="/enable/_service_event", schema_id=3, message_encoding="cdr",
                                      metadata={}),
                 mcap_records.Message(channel_id=3, sequence=0, log_time=1_000_000_000, publish_time=1_000_000_000,
                                      data=b"\x00\x01\x00\x00")]
MISSING_TYPE = [mcap_records.Schema(id=4, name="not_installed_msgs/msg/Thing", encoding="ros2msg", data=b"int32 x\n"),
                mcap_records.Channel(id=4, topic="/thing", schema_id=4, message_encoding="cdr", metadata={}),
                mcap_records.Message(channel_id=4, sequence=0, log_time=1_000_000_000, publish_time=1_000_000_000,
                                     data=b"\x00\x01\x00\x00\x07\x00\x00\x00")]


@pytest.mark.parametrize("extra, words", [(SERVICE_EVENT, "skipped /enable/_service_event "
                                           "(std_srvs/srv/SetBool_Event): service events are not replayed"),
                                          (MISSING_TYPE, "skipped 1 topic(s) whose messages cannot be published here: "
                                           "/thing (not_installed_msgs/msg/Thing)")])
def test_unplayable_topics_are_skipped_with_one_line_and_the_rest_played(tmp_path, capsys, domain_id, monkeypatch,
                                                                         extra, words):
    from tugwar_ros.cli.main import main

    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    path = _bag(tmp_path, "bag_0", extra)
    assert main(["replay", str(path), "--rate", "20", "--delay", "0"]) == 0
    captured = capsys.readouterr()
    assert "replayed 10 messages (1 pass)" in captured.out
    assert captured.err.count("\n") == 1 and words in captured.err, captured.err
    assert "Error with" not in captured.err
    name = extra[1].topic
    assert main(["replay", str(path), "--topics", name, "--delay", "0"]) == 2  # asked for by name: refused
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{name} cannot be replayed" in error


def test_topics_match_as_recorded_with_or_without_the_leading_slash(ros_context, tmp_path):
    from tugwar_ros.nodes.replay import ReplayNode

    path = _bag(tmp_path, "bag_0", ())
    for names in (["chatter"], ["/chatter"], ["level", "chatter"]):
        replay = ReplayNode(path, topics=names, context=ros_context)
        assert sorted(replay.topics) == sorted("chatter" if "chatter" in name else "/level" for name in names)
        replay.destroy_node()
    with pytest.raises(TugwarInputError, match=r"/AAA not in .*\(recorded: /level, chatter; a name matches with or "
                                               r"without its leading /\)"):
        ReplayNode(path, topics=["/AAA"], context=ros_context)


def test_each_file_of_a_split_bag_reads_and_replays_on_its_own(ros_context, tmp_path):
    """rosbag2 splits a bag into files that each repeat their schemas and channels."""
    from tugwar_ros.nodes.replay import ReplayNode

    bag = tmp_path / "bag"
    bag.mkdir()
    first = _bag(bag, "bag_0", (), frozenset({"ch", "mx", "chx", "st", "rch", "rsh", "sum"}))
    later = [record if not isinstance(record, mcap_records.Message) else mcap_records.Message(
        channel_id=record.channel_id, sequence=record.sequence + 10, log_time=record.log_time + 10**9,
        publish_time=record.publish_time + 10**9, data=record.data) for record in ros_records()]
    second = bag / "bag_1.mcap"
    second.write_bytes(variants.generate(variants.Variant("bag_1", frozenset({"ch", "mx", "chx", "st"}),
                                                          tuple(later)), ROS_HEADER))
    for path, start in ((first, 10**9), (second, 2 * 10**9)):
        summary = reader.read_summary(path)
        assert (summary.message_count, summary.start_time) == (10, start)
        assert [topic.topic for topic in summary.topics] == ["chatter", "/level"]
    received = []
    listener = _listener(ros_context, received)
    with spinning(ros_context, listener):
        replay = ReplayNode(second, rate=10.0, context=ros_context)
        assert replay.wait_for_subscribers(10)
        assert replay.play().messages == 10
        assert wait_for(lambda: len(received) == 10, 5)
    replay.destroy_node()
    listener.destroy_node()
