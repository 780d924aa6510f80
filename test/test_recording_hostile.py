"""Hostile MCAP files an outside tester found: many channels, a damaged footer, a message before its
channel, a lying Statistics record.  Each file is built here, byte by byte, and is small."""

import os
import struct
import subprocess
import sys

import pytest
import yaml

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.recording import rosbag2
from tugwar_ros.recording.recover import recover

MAGIC = b"\x89MCAP0\r\n"
PAYLOAD = b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00"  # a CDR std_msgs/String "a"


def record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def text(value: str) -> bytes:
    return struct.pack("<I", len(value.encode())) + value.encode()


HEADER = record(0x01, text("ros2") + text("hostile"))
SCHEMA = record(0x03, struct.pack("<H", 1) + text("std_msgs/msg/String") + text("ros2msg")
                + struct.pack("<I", 12) + b"string data\n")


def channel(channel_id: int, topic: str = "/chat") -> bytes:
    return record(0x04, struct.pack("<HH", channel_id, 1) + text(topic) + text("cdr") + struct.pack("<I", 0))


def message(channel_id: int, log_time: int) -> bytes:
    return record(0x05, struct.pack("<HIQQ", channel_id, 0, log_time, log_time) + PAYLOAD)


def footer(summary_start: int = 0, summary_offset_start: int = 0, crc: int = 0) -> bytes:
    return record(0x02, struct.pack("<QQI", summary_start, summary_offset_start, crc))


DATA_END = record(0x0F, struct.pack("<I", 0))


def unindexed(*body: bytes) -> bytes:
    """A valid unchunked layout without a summary: magic, header, ``body``, data end, footer, magic."""
    return MAGIC + HEADER + b"".join(body) + DATA_END + footer() + MAGIC


# -- F4: many channels -------------------------------------------------------------------------------
def test_recover_syncs_the_output_once_not_once_per_channel(tmp_path, monkeypatch):
    """An fsync per channel made a file of 60,000 channels (one message each) take minutes."""
    source = tmp_path / "channels.mcap"
    source.write_bytes(unindexed(SCHEMA, *(channel(i, f"/t{i}") + message(i, 1000 + i) for i in range(1, 301))))
    syncs = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda descriptor: (syncs.append(descriptor), real_fsync(descriptor)))
    report = recover(source, tmp_path / "fixed.mcap")
    assert (report.channels, report.messages) == (300, 300)  # every record copied: no cap
    assert len(syncs) <= 2
    summary = mcap_reader.read_summary(tmp_path / "fixed.mcap")
    assert summary.message_count == 300 and len(summary.topics) == 300


def test_the_rosbag2_metadata_text_is_what_the_pure_python_dumper_writes():
    topics = [(f"/t{i}", "std_msgs/msg/String", "cdr", "", "", i) for i in range(5)]
    expected = yaml.safe_dump(rosbag2.bag_metadata("x.mcap", topics, 1, 9, 10), sort_keys=False,
                              default_flow_style=False)
    assert rosbag2.serialized_metadata("x.mcap", topics, 1, 9, 10) == {rosbag2.METADATA_KEY: expected}


# -- F9: a footer pointing outside the file ------------------------------------------------------------
def bad_footer_file(tmp_path):
    path = tmp_path / "bad_footer.mcap"
    path.write_bytes(MAGIC + HEADER + SCHEMA + channel(1) + message(1, 5) + DATA_END + footer(2**60, 2**60) + MAGIC)
    return path


def test_recover_says_a_footer_pointing_past_the_file_was_damaged(tmp_path):
    report = recover(bad_footer_file(tmp_path), tmp_path / "fixed.mcap")
    assert report.had_footer and not report.complete and report.messages == 1
    assert report.state().startswith("its footer/summary was damaged (summary start 1152921504606846976 is outside")
    assert "the summary was rebuilt" in report.state()
    assert mcap_reader.read_summary(tmp_path / "fixed.mcap").message_count == 1


def test_recover_says_a_summary_crc_mismatch_was_damage(tmp_path):
    path = tmp_path / "bad_crc.mcap"
    data = MAGIC + HEADER + SCHEMA + channel(1) + message(1, 5) + DATA_END
    summary = channel(1)
    path.write_bytes(data + summary + footer(len(data), 0, crc=12345) + MAGIC)
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.footer_damage == "summary CRC does not match its bytes"


def test_report_names_a_damaged_footer_in_one_line_without_an_errno(tmp_path):
    path = bad_footer_file(tmp_path)
    with pytest.raises(TugwarInputError) as caught:
        mcap_reader.read_summary(path)
    line = str(caught.value)
    assert "corrupted MCAP footer (summary start 1152921504606846976 is outside the file; allowed: 8 to" in line
    assert "tugwar recover" in line and "Errno" not in line and "\n" not in line


def test_recover_still_calls_a_sound_file_complete(tmp_path):
    path = tmp_path / "sound.mcap"
    path.write_bytes(unindexed(SCHEMA, channel(1), message(1, 5)))
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.complete and report.state() == "it was complete"


# -- F8: a message before its channel ------------------------------------------------------------------
@pytest.mark.parametrize("body", [
    (SCHEMA, message(1, 1), channel(1), message(1, 2)),  # the channel comes after its first message
    (SCHEMA, channel(1), message(1, 1), message(77, 2), message(1, 3)),  # channel 77 never comes
], ids=["channel_after_message", "unknown_channel"])
def test_report_and_reader_both_refuse_a_message_before_its_channel(tmp_path, body):
    """The MCAP specification: a Channel record occurs before any message on it.  The count path
    (read_summary) refused nothing and said "Messages: 2"; the message path refused the file."""
    path = tmp_path / "early.mcap"
    path.write_bytes(unindexed(*body))
    refusals = []
    for read in (mcap_reader.read_summary, lambda p: list(mcap_reader.iter_messages(p))):
        with pytest.raises(TugwarInputError) as caught:
            read(path)
        refusals.append(str(caught.value))
    assert refusals[0] == refusals[1]
    assert "before its Channel record; allowed: a Channel record first" in refusals[0]


# -- F12: a lying Statistics record --------------------------------------------------------------------
def lying_statistics_file(tmp_path, count: int, per_channel: int):
    path = tmp_path / "lying.mcap"
    data = MAGIC + HEADER + SCHEMA + channel(1) + message(1, 1) + DATA_END
    statistics = (struct.pack("<QHIIIIQQ", count, 1, 1, 0, 0, 0, 1, 1)
                  + struct.pack("<I", 10) + struct.pack("<HQ", 1, per_channel))
    path.write_bytes(data + SCHEMA + channel(1) + record(0x0B, statistics) + footer(len(data)) + MAGIC)
    return path


@pytest.mark.parametrize(("count", "per_channel", "why"), [
    (2**63 - 1, 2**63 - 1, "messages are more than"),
    (5, 1, "are not the sum of its per-channel counts (1)"),
], ids=["more_than_the_file_holds", "not_the_sum"])
def test_a_statistics_count_the_file_cannot_hold_is_not_believed(tmp_path, count, per_channel, why):
    from tugwar_ros.report.summary import summary_text

    summary = mcap_reader.read_summary(lying_statistics_file(tmp_path, count, per_channel))
    assert summary.message_count == 1 and summary.topics[0].message_count == 1
    assert summary.count_source == mcap_reader.CountSource.SCAN and why in summary.statistics_refused
    line = next(line for line in summary_text(summary).splitlines() if line.startswith("Messages:"))
    assert line.startswith("Messages:          1 (from a scan of every message; the Statistics record's ")


def test_a_believable_statistics_record_is_still_used(tmp_path):
    summary = mcap_reader.read_summary(lying_statistics_file(tmp_path, 1, 1))
    assert summary.count_source == mcap_reader.CountSource.STATISTICS and summary.statistics_refused == ""


# -- F11: the mode of recover's output -----------------------------------------------------------------
def test_recover_writes_its_output_with_the_umask_mode_not_0600(tmp_path):
    source = tmp_path / "sound.mcap"
    source.write_bytes(unindexed(SCHEMA, channel(1), message(1, 5)))
    script = ("import os, sys; os.umask(0o022); from tugwar_ros.recording.recover import recover; "
              "recover(sys.argv[1], sys.argv[2])")
    subprocess.run([sys.executable, "-c", script, str(source), str(tmp_path / "fixed.mcap")], check=True)
    assert (tmp_path / "fixed.mcap").stat().st_mode & 0o777 == 0o644
