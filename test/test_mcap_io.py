"""The MCAP layer on its own: schemas, QoS YAML, writer/reader round trip, bad files, recovery."""

import struct

import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import qos as mcap_qos
from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.recording import schema as mcap_schema
from tugwar_ros.recording.recover import recover
from tugwar_ros.recording.writer import McapRecordingWriter

LAB_TYPES = [
    "sensor_msgs/msg/JointState", "std_msgs/msg/Float64", "sensor_msgs/msg/MagneticField",
    "geometry_msgs/msg/PoseArray", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PointStamped",
    "visualization_msgs/msg/MarkerArray", "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock",
]


def sample_message(type_name: str, index: int):
    """A message of each lab type whose content depends on ``index``."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, MagneticField
    from std_msgs.msg import Float64
    from visualization_msgs.msg import Marker, MarkerArray

    stamp = Time(sec=100 + index, nanosec=index * 1000)
    if type_name.endswith("JointState"):
        message = JointState(name=["field"], position=[0.1 * index], velocity=[6.28], effort=[0.005])
    elif type_name.endswith("Float64"):
        return Float64(data=0.5 * index)
    elif type_name.endswith("MagneticField"):
        message = MagneticField()
        message.magnetic_field.x = 0.005 * index
    elif type_name.endswith("PoseArray"):
        message = PoseArray(poses=[Pose(position=Point(x=1e-6 * index, y=float(k))) for k in range(3)])
    elif type_name.endswith("PoseStamped"):
        message = PoseStamped(pose=Pose(position=Point(z=2e-6 * index)))
    elif type_name.endswith("PointStamped"):
        message = PointStamped(point=Point(x=3e-6 * index))
    elif type_name.endswith("MarkerArray"):
        return MarkerArray(markers=[Marker(ns="alpha", id=index, type=Marker.LINE_STRIP,
                                           points=[Point(x=float(k), y=float(index)) for k in range(5)])])
    elif type_name.endswith("DiagnosticArray"):
        message = DiagnosticArray(status=[DiagnosticStatus(name="selector", message=f"step {index}",
                                                           values=[KeyValue(key="selected", value="alpha")])])
    elif type_name.endswith("Clock"):
        return Clock(clock=stamp)
    else:
        raise ValueError(type_name)
    message.header.stamp = stamp
    message.header.frame_id = "lab"
    return message


def write_file(path, count=300, chunk_size=4096, compression="zstd"):
    """Two channels, ``count`` messages each interleaved, 1 ms apart; returns the list written."""
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message

    writer = McapRecordingWriter(path, chunk_size=chunk_size, compression=compression, fsync=False)
    written = []
    channels = {}
    for topic, type_name in (("/field/frequency", "std_msgs/msg/Float64"), ("/swimmers/poses", "geometry_msgs/msg/PoseArray")):
        schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
        channels[topic] = (writer.add_channel(topic, "cdr", schema, {
            "offered_qos_profiles": mcap_qos.profiles_yaml([QoSProfile(depth=10)]),
            "topic_type_hash": mcap_schema.type_hash(type_name)}), type_name)
    time = 1_000_000_000
    for index in range(count):
        for topic, (channel, type_name) in channels.items():
            data = serialize_message(sample_message(type_name, index))
            time += 1_000_000
            writer.add_message(channel, time, time - 500, data, index)
            written.append((topic, time, data))
    writer.add_metadata("tugwar_ros", {"package_version": "test"})
    writer.add_attachment("lab/lab.yaml", b"fleet: []\n", "application/yaml")
    writer.close()
    return written


@pytest.mark.parametrize("type_name", LAB_TYPES)
def test_schema_text_is_rosbag2_format_and_decodes(type_name):
    from mcap_ros2._dynamic import generate_dynamic
    from rclpy.serialization import serialize_message

    text = mcap_schema.message_definition(type_name)
    root = mcap_schema.message_file_text(type_name)
    assert text.startswith(root)
    sections = text.split("\n" + "=" * 80 + "\n")
    names = [section.split("\n", 1)[0] for section in sections[1:]]
    assert all(name.startswith("MSG: ") and name.count("/") == 1 for name in names)
    assert len(set(names)) == len(names)
    if type_name in ("std_msgs/msg/Float64",):
        assert len(sections) == 1
    else:
        assert len(sections) > 1
    decoders = generate_dynamic(type_name, text)
    original = sample_message(type_name, 7)
    decoded = decoders[type_name](serialize_message(original))
    if hasattr(original, "header"):
        assert decoded.header.frame_id == "lab" and decoded.header.stamp.sec == 107
    assert mcap_schema.type_hash(type_name).startswith("RIHS01_")


def test_dependencies_ignore_comments_constants_and_primitives():
    text = "# a comment with Words\nuint8 FOO=1\nHeader header\nstring<=5 name\nfloat64[3] x\nPoint p\ngeometry_msgs/Pose[] poses\n"
    assert mcap_schema.dependencies(text, "pkg") == ["geometry_msgs/Pose", "pkg/Point", "std_msgs/Header"]


def test_unknown_type_is_a_clear_error():
    with pytest.raises(TugwarInputError, match="not installed"):
        mcap_schema.message_definition("no_such_msgs/msg/Thing")
    with pytest.raises(TugwarInputError, match="pkg/msg/Type"):
        mcap_schema.split_type_name("bad")


def test_qos_yaml_round_trip_and_jazzy_spelling():
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    profile = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL, deadline=Duration(seconds=1.5))
    text = mcap_qos.profiles_yaml([profile])
    assert "reliability: best_effort" in text and "durability: transient_local" in text
    assert "deadline:\n    sec: 1\n    nsec: 500000000" in text
    (parsed,) = mcap_qos.parse_profiles(text)
    assert parsed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert parsed.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert parsed.deadline.nanoseconds == 1_500_000_000 and parsed.depth == 5
    # the integer spelling of older rosbag2 versions is read too
    (old,) = mcap_qos.parse_profiles("- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  liveliness: 1\n")
    assert old.reliability == ReliabilityPolicy.RELIABLE and old.durability == DurabilityPolicy.VOLATILE
    with pytest.raises(TugwarInputError, match="reliability"):
        mcap_qos.parse_profiles("- reliability: sometimes\n")
    assert mcap_qos.parse_profiles("") == []


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_with_plain_mcap_reader(tmp_path, compression):
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    written = write_file(path, compression=compression)
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        assert summary.statistics.message_count == len(written)
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 5
        assert all(index.message_index_offsets for index in summary.chunk_indexes)
        assert {schema.encoding for schema in summary.schemas.values()} == {"ros2msg"}
        assert {channel.message_encoding for channel in summary.channels.values()} == {"cdr"}
        assert all({"offered_qos_profiles", "topic_type_hash"} <= set(channel.metadata) for channel in summary.channels.values())
        assert [index.name for index in summary.metadata_indexes].count("rosbag2") == 2  # at open and at close
        read = [(channel.topic, message.log_time, message.data) for _, channel, message in reader.iter_messages()]
    assert read == written
    ours = [(message.topic, message.log_time, message.data) for message in mcap_reader.iter_messages(path)]
    assert ours == written
    summary = mcap_reader.read_summary(path)
    assert summary.message_count == len(written) and summary.duration_seconds == pytest.approx(0.599)
    assert summary.metadata_names == ["rosbag2", "tugwar_ros", "rosbag2"]
    assert summary.attachment_names == ["lab/lab.yaml"]
    assert mcap_reader.read_attachments(path) == {"lab/lab.yaml": b"fleet: []\n"}


def test_bad_files_are_one_line_errors(tmp_path):
    with pytest.raises(TugwarInputError, match="no such file"):
        mcap_reader.read_summary(tmp_path / "missing.mcap")
    with pytest.raises(TugwarInputError, match="directory"):
        mcap_reader.read_summary(tmp_path)
    text = tmp_path / "notes.mcap"
    text.write_text("just some text, not a recording\n" * 10)
    with pytest.raises(TugwarInputError, match="not an MCAP file"):
        mcap_reader.read_summary(text)
    path = tmp_path / "run.mcap"
    write_file(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(TugwarInputError, match="truncated.*tugwar recover") as caught:
        list(mcap_reader.iter_messages(cut))
    assert "\n" not in str(caught.value)


def _chunk_offsets(path):
    with open(path, "rb") as stream:
        from mcap.reader import make_reader

        return [index.chunk_start_offset for index in make_reader(stream).get_summary().chunk_indexes]


def test_corrupted_chunk_is_reported_and_skipped_by_recover(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_file(path)
    offsets = _chunk_offsets(path)
    data = bytearray(path.read_bytes())
    target = offsets[2] + 9 + 8 + 8 + 8 + 4 + 4 + 4 + 8 + 20  # inside chunk 3's compressed data
    data[target: target + 8] = b"\xde\xad\xbe\xef" * 2
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(TugwarInputError, match="corrupted"):
        list(mcap_reader.iter_messages(broken))
    fixed = tmp_path / "fixed.mcap"
    report = recover(broken, fixed)
    assert report.damaged_chunks == 1 and report.had_footer
    recovered = [(m.topic, m.log_time, m.data) for m in mcap_reader.iter_messages(fixed)]
    assert 0 < len(recovered) < len(written)
    assert set(recovered) <= set(written) and recovered == sorted(recovered, key=lambda item: item[1])


def test_recover_truncated_file_keeps_every_completed_chunk(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_file(path)
    offsets = _chunk_offsets(path)
    data = path.read_bytes()
    cut_at = offsets[-3] + 40  # inside the third-last chunk: the chunks before it are complete
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:cut_at])
    fixed = tmp_path / "fixed.mcap"
    report = recover(cut, fixed)
    assert not report.had_footer and report.chunks == len(offsets) - 3
    recovered = [(m.topic, m.log_time, m.data) for m in mcap_reader.iter_messages(fixed)]
    assert recovered == written[: len(recovered)] and len(recovered) == report.messages > len(written) // 2
    summary = mcap_reader.read_summary(fixed)
    assert summary.message_count == len(recovered) and len(summary.topics) == 2
    assert set(mcap_reader.read_metadata(fixed)) == {"rosbag2"}  # ours came after the last message: cut off
    with pytest.raises(TugwarInputError, match="different file"):
        recover(fixed, fixed)
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    with pytest.raises(TugwarInputError, match="not an MCAP file"):
        recover(notes, tmp_path / "x.mcap")


def test_iteration_streams_one_chunk_at_a_time(tmp_path):
    import tracemalloc

    from rclpy.serialization import serialize_message

    path = tmp_path / "big.mcap"
    writer = McapRecordingWriter(path, chunk_size=64 * 1024, compression="zstd", fsync=False)
    schema = writer.add_schema("geometry_msgs/msg/PoseArray", "ros2msg", b"")
    channel = writer.add_channel("/swimmers/poses", "cdr", schema, {})
    payload = serialize_message(sample_message("geometry_msgs/msg/PoseArray", 3)) + bytes(range(256)) * 4
    for index in range(8000):
        writer.add_message(channel, 1_000_000 * (index + 1), 0, payload, index)
    writer.close()
    total = 8000 * len(payload)
    tracemalloc.start()
    count = sum(1 for _ in mcap_reader.iter_messages(path))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert count == 8000
    assert peak < total / 4, (peak, total)


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    from tugwar_ros.cli.main import main

    notes = tmp_path / "notes.mcap"
    notes.write_bytes(b"PK\x03\x04 not mcap at all")
    for argv in (["report", str(tmp_path / "missing.mcap")], ["report", str(notes)],
                 ["recover", str(notes), str(tmp_path / "out.mcap")], ["replay", str(notes)]):
        assert main(argv) == 2
        error = capsys.readouterr().err.strip()
        assert error.count("\n") == 0 and "error:" in error


def test_writer_rejects_bad_options(tmp_path):
    with pytest.raises(TugwarInputError, match="compression"):
        McapRecordingWriter(tmp_path / "a.mcap", compression="gzip")
    with pytest.raises(TugwarInputError, match="chunk_size"):
        McapRecordingWriter(tmp_path / "b.mcap", chunk_size=10)


def test_message_fields_survive_exactly(tmp_path):
    """Hand-packed Message records: channel, sequence (mod 2**32), both times and bytes exact."""
    from mcap.reader import make_reader

    path = tmp_path / "one.mcap"
    writer = McapRecordingWriter(path, compression="none", fsync=False)
    channel = writer.add_channel("/x", "cdr", writer.add_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n"), {})
    payload = b"\x00\x01\x00\x00" + struct.pack("<d", 2.5)
    writer.add_message(channel, 123, 45, payload, sequence=2**32 + 7)
    writer.close()
    with open(path, "rb") as stream:
        ((_, read_channel, message),) = list(make_reader(stream, validate_crcs=True).iter_messages())
    assert (read_channel.topic, message.log_time, message.publish_time, message.sequence) == ("/x", 123, 45, 7)
    assert message.data == payload


def test_undecodable_schema_is_refused(tmp_path, ros_context):
    from tugwar_ros.nodes.replay import ReplayNode
    from tugwar_ros.report import build_report

    path = tmp_path / "bad_schema.mcap"
    writer = McapRecordingWriter(path, fsync=False)
    schema = writer.add_schema("std_msgs/msg/Float64", "ros2msg", b"flot64 data\nthis is not a definition ][\n")
    channel = writer.add_channel("/field/frequency", "cdr", schema, {})
    writer.add_message(channel, 1, 1, b"\x00\x01\x00\x00" + struct.pack("<d", 1.0))
    writer.close()
    with pytest.raises(TugwarInputError, match="schema std_msgs/msg/Float64 cannot be decoded") as caught:
        ReplayNode(path, context=ros_context)
    assert "\n" not in str(caught.value)
    with pytest.raises(TugwarInputError, match="cannot be decoded"):
        build_report(path, tmp_path / "out")
    mcap_schema.check_schema("/ok", "std_msgs/msg/Float64", "ros2msg",
                             mcap_schema.message_definition("std_msgs/msg/Float64").encode())


def test_rosbag2_metadata_record_is_what_ros2_bag_info_reads(tmp_path):
    """Metadata ``rosbag2`` / ``serialized_metadata``: rosbag2's BagMetadata YAML (version 9, Jazzy),
    the file's own topics and counts in the last record, as rosbag2_storage_mcap reads it."""
    import yaml
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    written = write_file(path, count=50)
    with open(path, "rb") as stream:
        records = [record for record in make_reader(stream).iter_metadata() if record.name == "rosbag2"]
    first, last = (yaml.safe_load(record.metadata["serialized_metadata"]) for record in records)
    assert set(records[-1].metadata) == {"serialized_metadata"}
    assert first["topics_with_message_count"] == [] and first["message_count"] == 0
    assert last["version"] == 9 and last["ros_distro"] == "jazzy" and last["storage_identifier"] == "mcap"
    assert last["message_count"] == len(written) == 100
    counts = {topic["topic_metadata"]["name"]: topic["message_count"] for topic in last["topics_with_message_count"]}
    assert counts == {"/field/frequency": 50, "/swimmers/poses": 50}
    topic = last["topics_with_message_count"][0]["topic_metadata"]
    assert topic["type"] == "std_msgs/msg/Float64" and topic["serialization_format"] == "cdr"
    assert topic["type_description_hash"].startswith("RIHS01_")
    (profile,) = topic["offered_qos_profiles"]  # version 9: a list of mappings, not a YAML string
    assert profile["depth"] == 10 and "reliability" in profile and "deadline" in profile
    times = [t for _, t, _ in written]
    assert last["starting_time"] == {"nanoseconds_since_epoch": min(times)}
    assert last["duration"] == {"nanoseconds": max(times) - min(times)}
    assert last["relative_file_paths"] == ["run.mcap"] and last["files"][0]["message_count"] == 100
    for key in ("compression_format", "compression_mode", "custom_data"):
        assert key in last


def test_with_fsync_every_completed_chunk_is_synced_before_the_next(tmp_path, monkeypatch):
    """recording.md's "fsync each chunk (power-loss safe)": os.fsync runs at each closed chunk, with
    the chunk's bytes already in the file (fsync=False, the tests' setting, syncs nothing)."""
    import os

    from tugwar_ros.recording import writer as writer_module

    synced = []
    monkeypatch.setattr(writer_module.os, "fsync", lambda fd: synced.append(os.fstat(fd).st_size))
    writer = McapRecordingWriter(tmp_path / "a.mcap", chunk_size=2048, fsync=True)
    schema = writer.add_schema("std_msgs/msg/Float64", "ros2msg",
                               mcap_schema.message_definition("std_msgs/msg/Float64").encode())
    channel = writer.add_channel("/x", "cdr", schema, {})
    for index in range(400):
        writer.add_message(channel, 1_000_000 * (index + 1), 1_000_000 * (index + 1), bytes(16))
    chunks_before_close = len(writer._chunk_indexes)
    writer.close()
    summary = mcap_reader.read_summary(tmp_path / "a.mcap")
    assert chunks_before_close >= 5 and summary.chunk_count >= chunks_before_close
    assert len(synced) >= summary.chunk_count and synced == sorted(synced)  # each after more bytes were written
    synced.clear()
    quiet = McapRecordingWriter(tmp_path / "b.mcap", chunk_size=2048, fsync=False)
    quiet.close()
    assert synced == []
