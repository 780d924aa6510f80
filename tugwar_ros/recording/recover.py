"""``tugwar recover``: rewrite a truncated or damaged MCAP recording into a valid, indexed file.

The input is scanned record by record.  A record is taken only if it is plausible: a known
opcode, a length that fits in the file, a body that parses to exactly that length, and for a
chunk a valid CRC of its decompressed records (for an attachment, a valid CRC of the attachment).
Where a record is not plausible (a length of 2^63, a zeroed chunk, a cut), the scan resynchronizes:
it looks for the next offset where a plausible record starts and goes on from there, counting the
bytes it skipped.  Every schema, channel, metadata record, intact attachment and every message of
every intact chunk is copied; damaged chunks and attachments are counted, never copied.

The output is never the input (not even through a link), never a device or other non-regular
file, and an existing file is replaced only with ``force``; it is written to a temporary file in
the same directory and renamed into place once complete.
"""

from __future__ import annotations

import io
import mmap
import os
import re
import stat
import struct
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import checked_path, replaced_file_mode
from tugwar_ros.recording import rosbag2
from tugwar_ros.recording.writer import MAGIC

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT = range(1, 10)
ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = range(0x0A, 0x10)
KNOWN_OPCODES = frozenset(range(0x01, 0x10))
COMPRESSIONS = ("", "zstd", "lz4")
MAX_CHUNK_BYTES = 1 << 30  # decompressed size of one chunk: a corrupted size field cannot ask for more
_CANDIDATE = re.compile(rb"[\x01-\x0f]")  # where a record may start when resynchronizing


@dataclass
class RecoveryReport:
    """What ``recover`` salvaged from a damaged or unfinished file."""
    messages: int = 0
    chunks: int = 0
    damaged_chunks: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    damaged_attachments: int = 0
    orphan_messages: int = 0  # in intact chunks, but on a channel whose record was lost
    skipped_bytes: int = 0  # bytes the scan passed over to resynchronize
    skipped_regions: int = 0
    had_footer: bool = False
    stopped_at: int = 0
    file_size: int = 0
    reason: str = ""

    def damage(self) -> str:
        """``, skipped ...`` for the one-line summary, or '' for an undamaged file."""
        parts = []
        if self.damaged_chunks:
            parts.append(f"{self.damaged_chunks} damaged chunk(s)")
        if self.damaged_attachments:
            parts.append(f"{self.damaged_attachments} damaged attachment(s)")
        if self.skipped_regions:
            parts.append(f"{self.skipped_bytes} unreadable byte(s) in {self.skipped_regions} region(s)")
        if self.orphan_messages:
            parts.append(f"{self.orphan_messages} message(s) of unknown channels")
        return f", skipped {', '.join(parts)}" if parts else ""


def _decompressed_records(body: bytes) -> bytes:
    """The records inside one Chunk record body, CRC-checked; raises ValueError on any damage."""
    if len(body) < 8 + 8 + 8 + 4 + 4:
        raise ValueError("chunk too short")
    start, end, size, crc, name_length = struct.unpack_from("<QQQII", body, 0)
    offset = 32
    if name_length > 16 or offset + name_length + 8 > len(body):
        raise ValueError("bad compression field")
    compression = body[offset: offset + name_length].decode("ascii", "replace")
    offset += name_length
    if compression not in COMPRESSIONS:
        raise ValueError(f"unknown compression {compression!r}")
    (records_length,) = struct.unpack_from("<Q", body, offset)
    offset += 8
    if offset + records_length != len(body) or size > MAX_CHUNK_BYTES:
        raise ValueError("chunk length fields disagree")
    data = body[offset:]
    if compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
    if len(data) != size:
        raise ValueError("uncompressed size mismatch")
    if crc and zlib.crc32(data) != crc:
        raise ValueError("CRC mismatch")
    return data


def _inner_records(data: bytes):
    offset = 0
    while offset < len(data):
        if offset + 9 > len(data):
            raise ValueError("record header overruns chunk")
        opcode, length = struct.unpack_from("<BQ", data, offset)
        if offset + 9 + length > len(data):
            raise ValueError("record overruns chunk")
        yield opcode, data[offset + 9: offset + 9 + length]
        offset += 9 + length


def _parse(opcode: int, body: bytes):
    """The mcap record of ``body``, parsed and required to use every byte; raises on damage."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

    kinds = {HEADER: Header, SCHEMA: Schema, CHANNEL: Channel, METADATA: Metadata, ATTACHMENT: Attachment}
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == MESSAGE:
        return Message.read(stream, len(body))
    record = kinds[opcode].read(stream)
    if stream.count != len(body):
        raise ValueError("record shorter than its length")
    if opcode == ATTACHMENT:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc and zlib.crc32(body[:-4]) != crc:
            raise _DamagedAttachment()
    return record


class _DamagedAttachment(ValueError):
    pass


class _Scanner:
    """Plausible top-level records of a memory-mapped MCAP file, resynchronizing past damage."""

    def __init__(self, data, report: RecoveryReport):
        self.data = data
        self.size = len(data)
        self.report = report

    def _header_fits(self, position: int) -> bool:
        if position == self.size:
            return True
        if position + 9 > self.size or self.data[position] not in KNOWN_OPCODES:
            return False
        (length,) = struct.unpack_from("<Q", self.data, position + 1)
        return position + 9 + length <= self.size

    def _record(self, position: int, strict: bool):
        """(opcode, length, parsed) if a plausible record starts at ``position``, else None.

        Chunks are checked by CRC; other records must parse exactly, and when resynchronizing
        (``strict``) also be followed by another plausible record header or the end of the file.
        """
        data = self.data
        if position + 9 > self.size:
            return None
        opcode = data[position]
        (length,) = struct.unpack_from("<Q", data, position + 1)
        if opcode not in KNOWN_OPCODES or position + 9 + length > self.size:
            return None
        body = data[position + 9: position + 9 + length]
        end = position + 9 + length
        if opcode == CHUNK:
            try:
                return opcode, length, _decompressed_records(body)
            except Exception:  # noqa: BLE001 - zstd/lz4/struct errors: a damaged chunk
                if not strict and self._header_fits(end):  # the header is sound, its data is not
                    self.report.damaged_chunks += 1
                    return opcode, length, None
                return None
        if opcode in (HEADER, SCHEMA, CHANNEL, MESSAGE, METADATA, ATTACHMENT):
            try:
                parsed = _parse(opcode, body)
            except _DamagedAttachment:
                if not strict and self._header_fits(end):
                    self.report.damaged_attachments += 1
                    return opcode, length, None
                return None
            except Exception:  # noqa: BLE001 - a body that does not parse: not this record
                return None
        else:
            parsed = None  # indexes, statistics, footer, data end: rebuilt, not copied
            fixed = {FOOTER: 20, DATA_END: 4}
            if opcode in fixed and length != fixed[opcode]:
                return None
        if strict and not self._header_fits(end):
            return None
        return opcode, length, parsed

    def records(self):
        """Yield (opcode, parsed or None) for every plausible record after the magic."""
        position = len(MAGIC)
        report = self.report
        strict = False
        while position < self.size:
            found = self._record(position, strict)
            if found is None:
                if self.size - position < 9:
                    report.reason = f"cut inside a record header at byte {position}"
                    break
                resumed = self._resynchronize(position + 1)
                if resumed is None:
                    report.reason = f"no readable record after byte {position}"
                    report.skipped_bytes += self.size - position
                    report.skipped_regions += 1
                    break
                report.skipped_bytes += resumed - position
                report.skipped_regions += 1
                position = resumed
                continue
            opcode, length, parsed = found
            position += 9 + length
            report.stopped_at = position
            yield opcode, parsed
            if opcode == FOOTER:
                report.had_footer = True
                report.reason = "complete file"
                return
        if not report.reason:
            report.reason = "end of file"

    def _resynchronize(self, start: int):
        for match in _CANDIDATE.finditer(self.data, start):
            position = match.start()
            if self._record(position, strict=True) is not None:
                return position
        return None


def _check_paths(source: Path, destination: Path, force: bool) -> None:
    try:
        source_stat = source.stat()
    except FileNotFoundError:
        raise TugwarInputError(f"{source}: no such file") from None
    except OSError as error:
        raise TugwarInputError(f"{source}: cannot read ({error.strerror or error})") from None
    if stat.S_ISDIR(source_stat.st_mode):
        raise TugwarInputError(f"{source}: is a directory, not an .mcap file")
    if not stat.S_ISREG(source_stat.st_mode):
        raise TugwarInputError(f"{source}: is not a regular file; allowed: an .mcap file")
    try:
        target_stat = destination.stat()
    except FileNotFoundError:
        target_stat = None
    except OSError as error:
        raise TugwarInputError(f"{destination}: cannot write ({error.strerror or error})") from None
    if target_stat is not None:
        if (target_stat.st_dev, target_stat.st_ino) == (source_stat.st_dev, source_stat.st_ino):
            raise TugwarInputError(f"{destination}: the output must be a different file from the input")
        if stat.S_ISDIR(target_stat.st_mode):
            raise TugwarInputError(f"{destination}: is a directory; allowed: a new .mcap file path")
        if not stat.S_ISREG(target_stat.st_mode):
            raise TugwarInputError(f"{destination}: is not a regular file (a device, FIFO or socket); it is never "
                                   "replaced; allowed: a new .mcap file path")
        if not force:
            raise TugwarInputError(f"{destination}: exists; allowed: a new file path, or --force to replace it")
    parent = destination.parent
    if not parent.is_dir():
        raise TugwarInputError(f"{destination}: no such directory {parent}; allowed: a path in an existing directory")


def recover(source, destination, *, force: bool = False, **writer_options) -> RecoveryReport:
    """Rewrite ``source`` (truncated, killed mid-run, or with damaged records) into ``destination``.

    Returns what was copied and skipped; see the module docstring for the rules.
    """
    from tugwar_ros.recording.writer import McapRecordingWriter

    source, destination = checked_path(source, "recording"), checked_path(destination, "output")
    _check_paths(source, destination, force)
    with open(source, "rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        report = RecoveryReport(file_size=size)
        if stream.read(len(MAGIC)) != MAGIC:
            raise TugwarInputError(f"{source}: not an MCAP file (it does not start with the MCAP magic bytes)")
        if size <= len(MAGIC):
            raise TugwarInputError(f"{source}: nothing to recover (an MCAP file of {size} bytes)")
        data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
    try:  # beside the output (renamed onto it at the end); a short prefix keeps its name legal
        descriptor, temporary_name = tempfile.mkstemp(prefix=f".{destination.name[:64]}.", suffix=".partial",
                                                      dir=destination.parent)
    except OSError as error:
        raise TugwarInputError(f"{destination}: cannot write ({error.strerror or error}); allowed: a path in a "
                               "writable directory") from None
    os.close(descriptor)
    temporary = Path(temporary_name)
    writer = None
    try:
        library = "tugwar_ros"
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}
        pending_schemas: dict = {}

        def copy(opcode, record):
            nonlocal writer, library
            if opcode == HEADER:
                if writer is None:
                    library = record.library or library
                return
            if writer is None:
                writer = McapRecordingWriter(temporary, library=f"{library} (recovered)", overwrite=True,  # its own
                                             **writer_options)
            if opcode == SCHEMA:
                pending_schemas[record.id] = record
            elif opcode == CHANNEL:
                if record.id in channel_map:
                    return
                schema_id = 0
                if record.schema_id:
                    if record.schema_id not in schema_map:
                        schema = pending_schemas.get(record.schema_id)
                        if schema is None:
                            return
                        schema_map[record.schema_id] = writer.add_schema(schema.name, schema.encoding, schema.data)
                    schema_id = schema_map[record.schema_id]
                channel_map[record.id] = writer.add_channel(record.topic, record.message_encoding, schema_id,
                                                            dict(record.metadata))
                report.channels += 1
            elif opcode == MESSAGE:
                channel = channel_map.get(record.channel_id)
                if channel is None:
                    report.orphan_messages += 1
                    return
                writer.add_message(channel, record.log_time, record.publish_time, record.data, record.sequence)
                report.messages += 1
            elif opcode == METADATA:
                if record.name == rosbag2.METADATA_NAME:
                    return  # the recovered file gets its own, with the counts it really holds
                writer.add_metadata(record.name, dict(record.metadata))
                report.metadata += 1
            elif opcode == ATTACHMENT:
                writer.add_attachment(record.name, record.data, record.media_type, record.create_time)
                report.attachments += 1

        with data:
            for opcode, parsed in _Scanner(data, report).records():
                if parsed is None:
                    continue
                if opcode != CHUNK:
                    copy(opcode, parsed)
                    continue
                try:
                    inner_records = [(inner_opcode, _parse(inner_opcode, inner))
                                     for inner_opcode, inner in _inner_records(parsed)
                                     if inner_opcode in (HEADER, SCHEMA, CHANNEL, MESSAGE, METADATA, ATTACHMENT)]
                except Exception:  # noqa: BLE001 - a CRC-valid chunk whose records do not parse
                    report.damaged_chunks += 1
                    continue
                report.chunks += 1
                for inner_opcode, record in inner_records:
                    copy(inner_opcode, record)
        if writer is None:
            raise TugwarInputError(f"{source}: nothing to recover (no readable MCAP record after the magic bytes)")
        writer.close()
        os.chmod(temporary, replaced_file_mode(destination))  # not mkstemp's 0600
        os.replace(temporary, destination)
    except BaseException:
        if writer is not None:
            writer.abandon()
        temporary.unlink(missing_ok=True)
        raise
    return report
