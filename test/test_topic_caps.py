"""At most MAX_TOPICS topics are recorded or replayed: a file or a peer with tens of thousands of
topics cannot make the recorder or the replay create a subscription or publisher for each."""

import sys
from pathlib import Path

import pytest
from mcap import records as mcap_records

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import MAX_TOPICS

sys.path.insert(0, str(Path(__file__).parent))
import mcap_variants as variants  # noqa: E402
from test_replay_layouts import FLOAT, ROS_HEADER, _cdr, _schema  # noqa: E402

from conftest import spinning, wait_for  # noqa: E402


def test_the_cap_is_the_live_views():
    from tugwar_ros.live import MAX_TOPICS as LIVE_VIEW_TOPICS

    assert MAX_TOPICS == LIVE_VIEW_TOPICS == 1000


def _many_topics(path, count):
    records = [_schema(1, FLOAT)]
    for channel in range(1, count + 1):
        records.append(mcap_records.Channel(id=channel, topic=f"/level_{channel}", schema_id=1,
                                            message_encoding="cdr", metadata={}))
        records.append(mcap_records.Message(channel_id=channel, sequence=0, log_time=10**9 + channel,
                                            publish_time=10**9, data=_cdr(FLOAT, 1.0)))
    features = frozenset({"ch", "mx", "chx", "st", "rch", "rsh"})
    path.write_bytes(variants.generate(variants.Variant("many", features, tuple(records)), ROS_HEADER))
    return path


def test_replay_publishes_at_most_max_topics(ros_context, tmp_path, monkeypatch):
    from tugwar_ros.nodes import replay as replay_module

    monkeypatch.setattr(replay_module, "MAX_TOPICS", 3)
    path = _many_topics(tmp_path / "many.mcap", 5)
    replay = replay_module.ReplayNode(path, context=ros_context)
    assert list(replay.publishers_by_topic) == ["/level_1", "/level_2", "/level_3"]
    assert replay.skipped == ["replaying the first 3 topics; 2 more are not replayed (at most 3; choose with --topics)"]
    assert replay.play().messages == 3
    replay.destroy_node()
    with pytest.raises(TugwarInputError, match="--topics: 4 topics selected; allowed: at most 3"):
        replay_module.ReplayNode(path, topics=[f"level_{k}" for k in range(1, 5)], context=ros_context)


def test_the_recorder_records_at_most_max_topics(ros_context, tmp_path, monkeypatch):
    from rclpy.node import Node
    from std_msgs.msg import Float64
    from test_recorder import recorder_node

    from tugwar_ros.nodes import recorder as recorder_module

    monkeypatch.setattr(recorder_module, "MAX_TOPICS", 2)
    peer = Node("flooding_peer", context=ros_context)
    for index in range(4):
        peer.create_publisher(Float64, f"/flood_{index}", 10)
    recorder = recorder_node(ros_context, tmp_path / "capped.mcap", topic_regex="/flood_.*", record_parameters=False)
    with spinning(ros_context, peer, recorder):
        assert wait_for(lambda: "max_topics" in recorder._warned, 10)  # it saw a third topic and refused it
        assert len(recorder.recorded_topics) == 2
    recorder.close()
    recorder.destroy_node()
    peer.destroy_node()
