"""``tugwar recover``: resynchronizes past damaged records (lengths of 2^63, zeroed chunks, huge
metadata lengths), checks attachment CRCs, and never clobbers what it must not."""

import os
import struct
import sys
from pathlib import Path

import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.recording.recover import recover
from tugwar_ros.recording.writer import McapRecordingWriter

sys.path.insert(0, str(Path(__file__).parent))
from test_mcap_io import sample_message  # noqa: E402

LAB_TEXT = b"length_scale: 1.0e-6\nfleet: []\n" * 20


def write_recording(path, chunks=40, per_chunk=25):
    """Metadata and the lab attachment first (as the recorder writes them), then ``chunks`` chunks of
    ``per_chunk`` messages, a metadata record half way; returns (messages, chunk offsets, record offsets)."""
    from mcap.reader import make_reader
    from rclpy.serialization import serialize_message

    from tugwar_ros.recording import schema as mcap_schema

    writer = McapRecordingWriter(path, chunk_size=1 << 20, fsync=False)
    writer.add_metadata("tugwar_ros", {"package_version": "test"})
    writer.add_attachment("lab/lab.yaml", LAB_TEXT, "application/yaml")
    type_name = "geometry_msgs/msg/PoseStamped"
    schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
    channel = writer.add_channel("/swimmers/a/pose", "cdr", schema, {})
    written = []
    time = 1_000_000_000
    for chunk in range(chunks):
        for index in range(per_chunk):
            time += 1_000_000
            data = serialize_message(sample_message(type_name, chunk * per_chunk + index))
            writer.add_message(channel, time, time, data, len(written))
            written.append((time, data))
        writer.flush()
        if chunk == chunks // 2:
            writer.add_metadata("half_way", {"chunk": str(chunk)})
    writer.close()
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    chunk_offsets = [index.chunk_start_offset for index in summary.chunk_indexes]
    metadata_offsets = {index.name: index.offset for index in summary.metadata_indexes}
    attachment_offset = summary.attachment_indexes[0].offset
    return written, chunk_offsets, metadata_offsets, attachment_offset


def damaged(path, tmp_path, change, name="damaged.mcap"):
    data = bytearray(path.read_bytes())
    change(data)
    out = tmp_path / name
    out.write_bytes(bytes(data))
    return out


def recovered(source, tmp_path, name="fixed.mcap"):
    fixed = tmp_path / name
    report = recover(source, fixed)
    messages = [(m.log_time, m.data) for m in mcap_reader.iter_messages(fixed)]
    return report, messages, fixed


def test_a_chunk_length_of_2_63_skips_that_chunk_only(tmp_path):
    path = tmp_path / "run.mcap"
    written, chunks, _, _ = write_recording(path)
    broken = damaged(path, tmp_path, lambda d: d.__setitem__(slice(chunks[3] + 1, chunks[3] + 9),
                                                             struct.pack("<Q", 2**63)))
    report, messages, _ = recovered(broken, tmp_path)
    assert messages == written[:3 * 25] + written[4 * 25:]  # 39 of 40 chunks, in order, byte-identical
    assert report.chunks == 39 and report.skipped_regions == 1 and report.skipped_bytes > 0
    assert "unreadable byte(s) in 1 region(s)" in report.damage()


def test_a_zeroed_chunk_keeps_every_chunk_after_it(tmp_path):
    path = tmp_path / "run.mcap"
    written, chunks, _, _ = write_recording(path)
    broken = damaged(path, tmp_path, lambda d: d.__setitem__(slice(chunks[5], chunks[6]), bytes(chunks[6] - chunks[5])))
    report, messages, fixed = recovered(broken, tmp_path)
    assert messages == written[:5 * 25] + written[6 * 25:]
    assert report.chunks == 39 and report.had_footer
    assert set(mcap_reader.read_metadata(fixed)) == {"tugwar_ros", "half_way", "rosbag2"}


def test_a_metadata_length_of_2_40_loses_that_record_only(tmp_path):
    path = tmp_path / "run.mcap"
    written, _, metadata, _ = write_recording(path)
    at = metadata["tugwar_ros"]
    broken = damaged(path, tmp_path, lambda d: d.__setitem__(slice(at + 1, at + 9), struct.pack("<Q", 2**40)))
    report, messages, fixed = recovered(broken, tmp_path)
    assert messages == written and report.chunks == 40
    assert set(mcap_reader.read_metadata(fixed)) == {"half_way", "rosbag2"}
    assert mcap_reader.read_attachments(fixed) == {"lab/lab.yaml": LAB_TEXT}


def test_a_flipped_byte_in_an_attachment_is_caught_by_its_crc(tmp_path):
    path = tmp_path / "run.mcap"
    written, _, _, attachment = write_recording(path)
    data = path.read_bytes()
    inside = data.index(LAB_TEXT, attachment) + 10
    broken = damaged(path, tmp_path, lambda d: d.__setitem__(inside, d[inside] ^ 0x01))
    report, messages, fixed = recovered(broken, tmp_path)
    assert report.damaged_attachments == 1 and report.attachments == 0
    assert mcap_reader.read_attachments(fixed) == {}  # never rewritten under a fresh CRC
    assert messages == written and "1 damaged attachment(s)" in report.damage()


def test_random_damage_never_yields_a_message_that_was_not_written(tmp_path):
    import random

    path = tmp_path / "run.mcap"
    written, _, _, _ = write_recording(path, chunks=12)
    original = set(written)
    rng = random.Random(8)
    size = path.stat().st_size
    for trial in range(12):
        def scramble(data):
            for _ in range(rng.randint(1, 4)):
                start = rng.randrange(8, size - 1)
                length = rng.choice((1, 8, 64, 4096))
                data[start: start + length] = bytes(rng.getrandbits(8) for _ in range(len(data[start: start + length])))

        broken = damaged(path, tmp_path, scramble, f"scrambled{trial}.mcap")
        try:
            _, messages, _ = recovered(broken, tmp_path, f"fixed{trial}.mcap")
        except TugwarInputError as error:
            assert "\n" not in str(error)
            continue
        assert set(messages) <= original and messages == sorted(messages)


def test_output_is_never_the_input_a_device_a_directory_or_an_existing_file(tmp_path, capsys):
    from tugwar_ros.cli.main import main

    path = tmp_path / "run.mcap"
    write_recording(path, chunks=3)
    original = path.read_bytes()
    link = tmp_path / "link.mcap"
    os.link(path, link)
    existing = tmp_path / "existing.mcap"
    existing.write_bytes(b"keep me")
    cases = [
        ([str(path), str(path)], "different file from the input"),
        ([str(path), str(link)], "different file from the input"),
        ([str(path), "/dev/full"], "not a regular file"),
        ([str(path), "/dev/null"], "not a regular file"),
        ([str(path), str(tmp_path)], "is a directory"),
        ([str(path), str(existing)], "exists; allowed: a new file path, or --force"),
        ([str(path), str(tmp_path / "no" / "such" / "x.mcap")], "no such directory"),
        ([str(tmp_path), str(tmp_path / "x.mcap")], "is a directory"),
        (["/dev/zero", str(tmp_path / "x.mcap")], "not a regular file"),
        ([str(path), "x" * 300], "too long"),
    ]
    if Path("/proc/self").is_dir():  # a folder that takes no new file, even from root: mkstemp fails
        cases.append(([str(path), "/proc/out.mcap"], "/proc/out.mcap: cannot write"))
    for arguments, words in cases:
        assert main(["recover", *arguments]) == 2, arguments
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and words in error, (arguments, error)
    assert path.read_bytes() == original and existing.read_bytes() == b"keep me"
    assert not (tmp_path / "x.mcap").exists() and not list(tmp_path.glob("*.partial"))
    import stat

    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    longest = tmp_path / ("y" * 250 + ".mcap")  # a legal name; the temporary beside it was too long
    assert main(["recover", str(path), str(longest)]) == 0 and mcap_reader.read_summary(longest).message_count == 75
    capsys.readouterr()
    assert main(["recover", str(path), str(existing), "--force"]) == 0
    assert "recovered 75 messages in 3 chunks" in capsys.readouterr().out
    assert mcap_reader.read_summary(existing).message_count == 75 and path.read_bytes() == original


def test_a_recovery_keeps_the_mode_of_the_file_it_replaces_and_a_new_one_follows_the_umask(tmp_path):
    """The output is written to a mkstemp file (0600) and renamed: a replaced 0644 file had become 0600."""
    path = tmp_path / "run.mcap"
    write_recording(path, chunks=2)
    existing = tmp_path / "existing.mcap"
    existing.write_bytes(b"old")
    existing.chmod(0o644)
    recover(path, existing, force=True)
    assert existing.stat().st_mode & 0o777 == 0o644
    mask = os.umask(0o027)
    try:
        recover(path, tmp_path / "new.mcap")
    finally:
        os.umask(mask)
    assert (tmp_path / "new.mcap").stat().st_mode & 0o777 == 0o640


def test_a_file_of_only_magic_or_garbage_is_one_line(tmp_path):
    from tugwar_ros.recording.writer import MAGIC

    only_magic = tmp_path / "magic.mcap"
    only_magic.write_bytes(MAGIC)
    with pytest.raises(TugwarInputError, match="nothing to recover"):
        recover(only_magic, tmp_path / "a.mcap")
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(MAGIC + bytes(range(256)) * 64)
    with pytest.raises(TugwarInputError, match="nothing to recover"):
        recover(garbage, tmp_path / "b.mcap")
    assert not list(tmp_path.glob("*.partial")) and not (tmp_path / "b.mcap").exists()


def _ten_messages(tmp_path):
    import mcap_variants as variants

    variant = next(v for v in variants.variants() if v.name == "TenMessages-ch-chx-mx-rch-rsh-st-sum")
    return variant, variants.generate(variant)


def test_a_record_of_an_unknown_kind_is_skipped_not_counted_as_damage(tmp_path):
    """The spec lets writers add record kinds (opcodes 0x10 and up): readers skip them."""
    variant, data = _ten_messages(tmp_path)
    header_end = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]
    unknown = struct.pack("<BQ", 0x80, 5) + b"extra"
    path = tmp_path / "unknown.mcap"
    path.write_bytes(data[:header_end] + unknown + data[header_end:])
    report = recover(path, tmp_path / "out.mcap")
    assert (report.had_footer, report.damage(), report.messages, report.unknown_records) == (True, "", 10, 1)


def test_the_footer_is_taken_after_a_resynchronization(tmp_path):
    """Damage just before the footer: the scan resynchronizes onto the footer; the summary's CRC says it
    was damaged (the recovered file gets a new one)."""
    variant, data = _ten_messages(tmp_path)
    footer = len(data) - 8 - 29
    path = tmp_path / "damaged_summary.mcap"
    path.write_bytes(data[:footer - 26] + b"\xff" * 26 + data[footer:])  # the last summary offset record
    report = recover(path, tmp_path / "out.mcap")
    assert report.had_footer and report.footer_damage == "summary CRC does not match its bytes"
    assert report.messages == 10 and report.skipped_regions == 1


def test_recover_keeps_the_header_and_the_attachment_times(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    writer = McapRecordingWriter(path, fsync=False, library="other-writer 1.0", profile="", rosbag2_metadata=False)
    writer.add_attachment("notes.txt", b"hello", "text/plain", create_time=11, log_time=22)
    writer.close()
    recover(path, tmp_path / "out.mcap")
    with open(tmp_path / "out.mcap", "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        assert (header.profile, header.library) == ("", "other-writer 1.0 (recovered)")
        assert [(a.name, a.create_time, a.log_time, a.media_type, a.data) for a in reader.iter_attachments()] == [
            ("notes.txt", 11, 22, "text/plain", b"hello")]
        assert [m.name for m in reader.iter_metadata()] == []  # no rosbag2 record added to a non-ros2 file


@pytest.mark.parametrize("how", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_a_stop_signal_leaves_nothing_behind_and_says_so(tmp_path, how):
    """The signal comes while the scan is under way (sent by the process to itself after the first
    record, so the moment is certain): no OUT, no hidden .partial, one line, exit 128 + N."""
    import signal
    import subprocess

    source = tmp_path / "run.mcap"
    write_recording(source, chunks=4)
    script = f"""
import os, signal, sys
from tugwar_ros.recording import recover as module
records = module._Scanner.records
def signalled(self):
    for number, item in enumerate(records(self)):
        if number == 1:
            os.kill(os.getpid(), signal.{how})
        yield item
module._Scanner.records = signalled
from tugwar_ros.cli.main import main
sys.exit(main())
"""
    out = tmp_path / "out" / "fixed.mcap"
    out.parent.mkdir()
    result = subprocess.run([sys.executable, "-c", script, "recover", str(source), str(out)], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 128 + getattr(signal, how), result.stderr
    assert result.stderr == f"tugwar recover: stopped by {how}; {out} was not written\n"
    assert list(out.parent.iterdir()) == []
