"""Attachments are never held whole: ``report`` reads only the lab and motor files (and none over
MAX_ATTACHMENT_BYTES), ``recover`` copies each a piece at a time.  Three sparse 100 MB attachments
(holes: no disk used) in a file without a summary, measured in a child process's peak RSS."""

import struct
import subprocess
import sys

from mcap.data_stream import RecordBuilder
from mcap.records import Footer, Header, Metadata

MAGIC = b"\x89MCAP0\r\n"
BIG = 100 << 20
NAMES = ("files/camera_0.bin", "files/camera_1.bin", "lab/huge.yaml")  # the last over MAX_ATTACHMENT_BYTES


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def sparse_recording(path):
    """Header, a metadata record, three attachments of BIG zero bytes (holes; CRC 0: unchecked), footer."""
    with open(path, "wb") as out:
        out.write(MAGIC + _record(Header(profile="", library="test")) + _record(Metadata(name="m", metadata={})))
        for name in NAMES:
            fields = struct.pack("<QQI", 2, 1, len(name)) + name.encode() + struct.pack("<I", 3) + b"bin"
            out.write(struct.pack("<BQ", 0x09, len(fields) + 8 + BIG + 4) + fields + struct.pack("<Q", BIG))
            out.seek(BIG, 1)
            out.write(struct.pack("<I", 0))
        out.write(_record(Footer(summary_start=0, summary_offset_start=0, summary_crc=0)) + MAGIC)


def peak_growth_mb(code: str) -> float:
    """Peak RSS of a child running ``code`` less its RSS just before (MB).  VmHWM, not ru_maxrss:
    that one keeps the parent's peak across fork and exec."""
    script = f"""
import tugwar_ros.recording.reader, tugwar_ros.recording.recover, tugwar_ros.report.summary

def status(field):
    with open("/proc/self/status") as lines:
        return next(int(line.split()[1]) for line in lines if line.startswith(field + ":")) / 1024

before = status("VmRSS")
{code}
print(status("VmHWM") - before)
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    return float(result.stdout.split()[-1])


def test_report_reads_only_the_attachments_it_needs(tmp_path):
    path = tmp_path / "big.mcap"
    sparse_recording(path)
    code = f"""
from tugwar_ros.recording.reader import read_attachments
from tugwar_ros.recording.metadata import LAB_PREFIX, MOTOR_PREFIX
assert read_attachments({str(path)!r}, prefixes=(LAB_PREFIX, MOTOR_PREFIX)) == {{}}  # the lab file: too big
"""
    assert peak_growth_mb(code) < 40
    assert peak_growth_mb(f"from tugwar_ros.report.summary import build_report; "
                          f"build_report({str(path)!r}, {str(tmp_path / 'report')!r})") < 120  # matplotlib's share


def test_recover_copies_attachments_a_piece_at_a_time(tmp_path):
    path = tmp_path / "big.mcap"
    sparse_recording(path)
    out = tmp_path / "fixed.mcap"
    code = f"""
from tugwar_ros.recording.recover import recover
report = recover({str(path)!r}, {str(out)!r})
assert (report.attachments, report.metadata, report.had_footer, report.damage()) == (3, 1, True, "")
"""
    assert peak_growth_mb(code) < 40
    import os

    from tugwar_ros.recording import records

    with open(out, "rb") as stream:  # the copies' fields, their data not read
        descriptor = stream.fileno()
        heads = [records.attachment_head(lambda offset, size: os.pread(descriptor, size, offset), offset + 9, length)
                 for _, offset, length in records.top_level_records(stream, 8, out.stat().st_size - 8,
                                                                    {records.ATTACHMENT})]
    assert [(head.name, head.data_size, head.log_time, head.create_time, head.media_type) for head in heads] == [
        (name, BIG, 2, 1, "bin") for name in NAMES]
