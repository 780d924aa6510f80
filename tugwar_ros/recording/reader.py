"""Reading recordings: validation, summary, streamed messages, metadata and crash recovery.

Every failure a user can cause (missing file, not MCAP, truncated, corrupted chunk, unknown
schema) is a :class:`TugwarInputError` with a one-line message; for a file without its summary
(recorder killed, disk full, power loss) the message says to run ``tugwar recover``.
Messages are streamed chunk by chunk (the ``mcap`` SeekingReader), never loaded whole.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording.writer import MAGIC

FOOTER_RECORD_SIZE = 1 + 8 + 20


def _recover_hint(path) -> str:
    return f"run `tugwar recover {path} FIXED.mcap` to rewrite it from its completed chunks"


@dataclass
class TopicSummary:
    """One channel of a recording."""
    topic: str
    type_name: str
    message_count: int
    channel_id: int
    schema_encoding: str
    message_encoding: str
    offered_qos_profiles: str = ""
    topic_type_hash: str = ""
    schema_data: bytes = field(default=b"", repr=False)

    def rate(self, duration_seconds: float) -> float:
        """Mean message rate over the recording (Hz); 0 for an instant."""
        return (self.message_count - 1) / duration_seconds if duration_seconds > 0 and self.message_count > 1 else 0.0


@dataclass
class RecordingSummary:
    """What ``ros2 bag info`` shows, read from the summary section only."""
    path: Path
    size_bytes: int
    profile: str
    library: str
    message_count: int
    start_time: int
    end_time: int
    chunk_count: int
    compression: str
    topics: list[TopicSummary] = field(default_factory=list)
    metadata_names: list[str] = field(default_factory=list)
    attachment_names: list[str] = field(default_factory=list)

    @property
    def duration_seconds(self) -> float:
        return max(self.end_time - self.start_time, 0) / 1e9

    def topic(self, name: str) -> TopicSummary | None:
        return next((topic for topic in self.topics if topic.topic == name), None)


class RecordedMessage(NamedTuple):
    """One message as stored: serialized CDR bytes and its two timestamps (ns)."""
    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int
    channel_id: int


def check_file(path) -> Path:
    """Refuse a missing file, a directory, a non-MCAP file and a truncated MCAP file."""
    path = Path(path)
    if not path.exists():
        raise TugwarInputError(f"{path}: no such file")
    if path.is_dir():
        raise TugwarInputError(f"{path}: is a directory, not an .mcap file")
    try:
        size = path.stat().st_size
        with open(path, "rb") as stream:
            head = stream.read(len(MAGIC))
            if head != MAGIC:
                raise TugwarInputError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")
            if size < 2 * len(MAGIC) + FOOTER_RECORD_SIZE:
                raise TugwarInputError(f"{path}: truncated MCAP file (no summary or footer); {_recover_hint(path)}")
            stream.seek(-(FOOTER_RECORD_SIZE + len(MAGIC)), io.SEEK_END)
            tail = stream.read(FOOTER_RECORD_SIZE + len(MAGIC))
    except OSError as error:
        raise TugwarInputError(f"{path}: cannot read: {error.strerror or error}") from None
    if tail[-len(MAGIC):] != MAGIC or tail[0] != 0x02 or struct.unpack_from("<Q", tail, 1)[0] != 20:
        raise TugwarInputError(f"{path}: truncated MCAP file (no summary or footer); {_recover_hint(path)}")
    return path


def _open_reader(path: Path):
    from mcap.reader import SeekingReader

    stream = open(path, "rb")
    try:
        return stream, SeekingReader(stream, validate_crcs=True)
    except Exception as error:  # noqa: BLE001 - any parse failure is a corrupted file
        stream.close()
        raise TugwarInputError(f"{path}: corrupted MCAP file ({type(error).__name__}: {error})") from None


def _summary_of(path: Path, reader):
    try:
        summary = reader.get_summary()
        header = reader.get_header()
    except TugwarInputError:
        raise
    except Exception as error:  # noqa: BLE001
        raise TugwarInputError(f"{path}: corrupted MCAP summary ({type(error).__name__}: {error}); "
                               f"{_recover_hint(path)}") from None
    if summary is None:
        raise TugwarInputError(f"{path}: MCAP file without a summary section; {_recover_hint(path)}")
    return header, summary


def read_summary(path) -> RecordingSummary:
    """The recording's topics, counts, times and metadata names, from its summary section."""
    path = check_file(path)
    stream, reader = _open_reader(path)
    with stream:
        header, summary = _summary_of(path, reader)
    statistics = summary.statistics
    counts = statistics.channel_message_counts if statistics else {}
    topics = []
    for channel_id, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        topics.append(TopicSummary(
            topic=channel.topic, type_name=schema.name if schema else "", message_count=int(counts.get(channel_id, 0)),
            channel_id=channel_id, schema_encoding=schema.encoding if schema else "",
            message_encoding=channel.message_encoding,
            offered_qos_profiles=channel.metadata.get("offered_qos_profiles", ""),
            topic_type_hash=channel.metadata.get("topic_type_hash", ""), schema_data=schema.data if schema else b""))
    compressions = sorted({index.compression or "none" for index in summary.chunk_indexes})
    return RecordingSummary(
        path=path, size_bytes=path.stat().st_size, profile=header.profile, library=header.library,
        message_count=statistics.message_count if statistics else sum(t.message_count for t in topics),
        start_time=statistics.message_start_time if statistics else 0,
        end_time=statistics.message_end_time if statistics else 0,
        chunk_count=len(summary.chunk_indexes), compression=",".join(compressions) or "none",
        topics=topics,
        metadata_names=[index.name for index in summary.metadata_indexes],
        attachment_names=[index.name for index in summary.attachment_indexes])


def iter_messages(path, topics=None, start_time: int | None = None, end_time: int | None = None
                  ) -> Iterator[RecordedMessage]:
    """Stream the recording's messages in log-time order, one chunk in memory at a time.

    ``topics``: names to keep (None: all); ``start_time``/``end_time``: log-time bounds (ns,
    end exclusive).  A corrupted chunk stops the iteration with a TugwarInputError.
    """
    path = check_file(path)
    stream, reader = _open_reader(path)
    with stream:
        _, summary = _summary_of(path, reader)
        type_names = {schema_id: schema.name for schema_id, schema in summary.schemas.items()}
        wanted = None if topics is None else list(topics)
        try:
            for schema, channel, message in reader.iter_messages(
                    topics=wanted, starting_at=start_time, ending_before=end_time, log_time_order=True):
                yield RecordedMessage(channel.topic, type_names.get(channel.schema_id, ""), message.log_time,
                                      message.publish_time, message.data, message.sequence, channel.id)
        except TugwarInputError:
            raise
        except GeneratorExit:
            raise
        except Exception as error:  # noqa: BLE001 - zstd/lz4/CRC/struct errors: a damaged chunk
            raise TugwarInputError(f"{path}: corrupted MCAP data ({type(error).__name__}: {error}); "
                                   f"{_recover_hint(path)}") from None


def _read_records(path, kind: str, records):
    """``records(reader)`` over the summary's index, with one-line errors for a damaged ``kind``."""
    path = check_file(path)
    stream, reader = _open_reader(path)
    with stream:
        _summary_of(path, reader)
        try:
            return records(reader)
        except Exception as error:  # noqa: BLE001 - CRC/struct/decompression errors: a damaged record
            raise TugwarInputError(f"{path}: corrupted {kind} record ({type(error).__name__}: {error})") from None


def read_metadata(path) -> dict[str, dict[str, str]]:
    """Every Metadata record by name (a later record of the same name replaces an earlier one)."""
    return _read_records(path, "metadata",
                         lambda reader: {record.name: dict(record.metadata) for record in reader.iter_metadata()})


def read_attachments(path) -> dict[str, bytes]:
    """Every Attachment by name: the lab file, the motor files and anything else saved."""
    return _read_records(path, "attachment",
                         lambda reader: {record.name: bytes(record.data) for record in reader.iter_attachments()})


# -- recovery ------------------------------------------------------------------------------------
@dataclass
class RecoveryReport:
    """What ``recover`` salvaged from a damaged or unfinished file."""
    messages: int = 0
    chunks: int = 0
    damaged_chunks: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    had_footer: bool = False
    stopped_at: int = 0
    file_size: int = 0
    reason: str = ""


def _scan_records(stream, size: int, report: RecoveryReport):
    """Yield (opcode, body) for every complete record after the magic; stop at the first bad one."""
    position = len(MAGIC)
    while True:
        head = stream.read(9)
        if len(head) < 9:
            report.reason = "end of file" if not head else "cut inside a record header"
            break
        opcode, length = struct.unpack("<BQ", head)
        if opcode == 0 or position + 9 + length > size:
            report.reason = f"cut inside a record (opcode 0x{opcode:02x}) at byte {position}"
            break
        body = stream.read(length)
        if len(body) < length:
            report.reason = f"cut inside a record at byte {position}"
            break
        position += 9 + length
        report.stopped_at = position
        yield opcode, body
        if opcode == 0x02:  # footer
            report.had_footer = True
            report.reason = "complete file"
            break


def _chunk_records(body: bytes):
    """The records inside one Chunk record body; raises on a damaged chunk."""
    import zlib

    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("uncompressed size mismatch")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("CRC mismatch")
    offset = 0
    while offset < len(data):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        if offset + 9 + length > len(data):
            raise ValueError("record overruns chunk")
        yield opcode, data[offset + 9: offset + 9 + length]
        offset += 9 + length


def recover(source, destination, **writer_options) -> RecoveryReport:
    """Rewrite ``source`` (truncated, killed mid-run, or with damaged chunks) into a valid file.

    Every schema, channel, metadata record and attachment seen and every message in every intact
    chunk is copied; a damaged chunk is skipped (counted); reading stops at the first incomplete
    record.  The destination is a complete, indexed file with statistics.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Attachment, Channel, Message, Metadata, Schema

    from tugwar_ros.recording.writer import McapRecordingWriter

    source, destination = Path(source), Path(destination)
    if not source.exists():
        raise TugwarInputError(f"{source}: no such file")
    if source.is_dir():
        raise TugwarInputError(f"{source}: is a directory, not an .mcap file")
    if destination.exists() and destination.resolve() == source.resolve():
        raise TugwarInputError(f"{destination}: the output must be a different file from the input")
    size = source.stat().st_size
    report = RecoveryReport(file_size=size)
    with open(source, "rb") as stream:
        if stream.read(len(MAGIC)) != MAGIC:
            raise TugwarInputError(f"{source}: not an MCAP file (it does not start with the MCAP magic bytes)")
        header_library = "tugwar_ros"
        writer = None
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}
        pending_schemas: dict[int, Schema] = {}
        temporary = destination.with_name(destination.name + ".partial")
        try:
            for opcode, body in _scan_records(stream, size, report):
                records = [(opcode, body)]
                if opcode == 0x06:  # chunk
                    try:
                        records = list(_chunk_records(body))
                    except Exception:  # noqa: BLE001 - a damaged chunk is skipped, the rest kept
                        report.damaged_chunks += 1
                        continue
                    report.chunks += 1
                for inner_opcode, inner in records:
                    data_stream = ReadDataStream(io.BytesIO(inner))
                    if inner_opcode == 0x01 and writer is None:  # header
                        from mcap.records import Header

                        header = Header.read(data_stream)
                        header_library = header.library or header_library
                        continue
                    if writer is None:
                        writer = McapRecordingWriter(temporary, library=f"{header_library} (recovered)",
                                                     **writer_options)
                    if inner_opcode == 0x03:
                        schema = Schema.read(data_stream)
                        pending_schemas[schema.id] = schema
                    elif inner_opcode == 0x04:
                        channel = Channel.read(data_stream)
                        if channel.id in channel_map:
                            continue
                        schema_id = 0
                        if channel.schema_id:
                            if channel.schema_id not in schema_map:
                                schema = pending_schemas.get(channel.schema_id)
                                if schema is None:
                                    continue
                                schema_map[channel.schema_id] = writer.add_schema(schema.name, schema.encoding, schema.data)
                            schema_id = schema_map[channel.schema_id]
                        channel_map[channel.id] = writer.add_channel(channel.topic, channel.message_encoding,
                                                                     schema_id, dict(channel.metadata))
                        report.channels += 1
                    elif inner_opcode == 0x05:
                        message = Message.read(data_stream, len(inner))
                        new_channel = channel_map.get(message.channel_id)
                        if new_channel is None:
                            continue
                        writer.add_message(new_channel, message.log_time, message.publish_time,
                                           message.data, message.sequence)
                        report.messages += 1
                    elif inner_opcode == 0x0C:
                        record = Metadata.read(data_stream)
                        writer.add_metadata(record.name, dict(record.metadata))
                        report.metadata += 1
                    elif inner_opcode == 0x09:
                        record = Attachment.read(data_stream)
                        writer.add_attachment(record.name, record.data, record.media_type, record.create_time)
                        report.attachments += 1
            if writer is None:
                raise TugwarInputError(f"{source}: nothing to recover (not even an MCAP header)")
            writer.close()
            os.replace(temporary, destination)
        except BaseException:
            if writer is not None:
                writer.abandon()
            if temporary.exists():
                temporary.unlink()
            raise
    return report
