"""Reading recordings: validation, summary, streamed messages, metadata and attachments.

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
from tugwar_ros.io.schema import checked_path, open_regular_file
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
    """Refuse a missing file, a directory, a FIFO or device (opened without blocking: it never
    hangs), a non-MCAP file and a truncated MCAP file."""
    path = checked_path(path, "recording")
    stream = os.fdopen(open_regular_file(path, "file (an .mcap recording)"), "rb")
    try:
        with stream:
            size = os.fstat(stream.fileno()).st_size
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


@dataclass
class ReadDamage:
    """What a tolerant read (``iter_messages(..., damage=ReadDamage())``) could not read."""
    damaged_chunks: int = 0
    unreadable_messages: int = 0  # counted from the damaged chunks' message indexes (wanted topics, times)
    uncounted_chunks: int = 0  # damaged chunks whose message index was unreadable too

    def __bool__(self) -> bool:
        return bool(self.damaged_chunks)

    def describe(self) -> str:
        """``N messages in K damaged chunks were unreadable`` (one clause for a one-line message)."""
        count = f"{self.unreadable_messages}{' or more' if self.uncounted_chunks else ''}"
        return f"{count} messages in {self.damaged_chunks} damaged chunk(s) were unreadable"


_MESSAGE_FIXED = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time


def _indexed_count(stream, index, channel_ids, start_time, end_time) -> int | None:
    """Messages of ``channel_ids`` in [start, end) per the chunk's MessageIndex records; None if unreadable."""
    total = 0
    for channel_id, offset in index.message_index_offsets.items():
        if channel_ids is not None and channel_id not in channel_ids:
            continue
        stream.seek(offset)
        head = stream.read(9 + 2 + 4)
        if len(head) < 15 or head[0] != 0x07:
            return None
        _, _, entries_length = struct.unpack_from("<QHI", head, 1)
        if entries_length % 16 or entries_length > index.message_index_length:
            return None
        body = stream.read(entries_length)
        if len(body) != entries_length:
            return None
        times = struct.unpack(f"<{entries_length // 16 * 2}Q", body)[0::2]
        total += sum(1 for t in times if (start_time is None or t >= start_time)
                     and (end_time is None or t < end_time))
    return total


def iter_messages(path, topics=None, start_time: int | None = None, end_time: int | None = None,
                  damage: ReadDamage | None = None) -> Iterator[RecordedMessage]:
    """Stream the recording's messages in log-time order, one chunk in memory at a time.

    ``topics``: names to keep (None: all); ``start_time``/``end_time``: log-time bounds (ns,
    end exclusive).  A damaged chunk (bad CRC, bad compressed data, bad records) stops the
    iteration with a TugwarInputError, unless ``damage`` is given: then it is skipped and its
    messages are counted in ``damage`` (from the chunk's message index), so the caller can say how
    many were unreadable.
    """
    import heapq

    from tugwar_ros.recording.recover import _decompressed_records, _inner_records

    path = check_file(path)
    stream, reader = _open_reader(path)
    with stream:
        _, summary = _summary_of(path, reader)
        type_names = {schema_id: schema.name for schema_id, schema in summary.schemas.items()}
        channels = summary.channels
        wanted = None if topics is None else set(topics)
        channel_ids = None if wanted is None else {cid for cid, channel in channels.items() if channel.topic in wanted}
        indexes = sorted((index for index in summary.chunk_indexes
                          if (end_time is None or index.message_start_time < end_time)
                          and (start_time is None or index.message_end_time >= start_time)),
                         key=lambda index: (index.message_start_time, index.chunk_start_offset))

        def load(index):  # messages as (log time, chunk offset, position, ...): the mcap library's order
            stream.seek(index.chunk_start_offset)
            raw = stream.read(index.chunk_length)
            try:
                if len(raw) != index.chunk_length or raw[0] != 0x06:
                    raise ValueError("no chunk record at the indexed offset")
                messages = []
                for opcode, body in _inner_records(_decompressed_records(raw[9:])):
                    if opcode != 0x05:
                        continue
                    channel_id, sequence, log_time, publish_time = _MESSAGE_FIXED.unpack_from(body, 0)
                    if channel_id not in channels:
                        raise ValueError(f"message on unknown channel {channel_id}")
                    if ((channel_ids is None or channel_id in channel_ids)
                            and (start_time is None or log_time >= start_time)
                            and (end_time is None or log_time < end_time)):
                        messages.append((log_time, index.chunk_start_offset, len(messages), channel_id, publish_time,
                                         sequence, body[_MESSAGE_FIXED.size:]))
                return messages
            except Exception as error:  # noqa: BLE001 - zstd/lz4/CRC/struct errors: a damaged chunk
                if damage is None:
                    raise TugwarInputError(f"{path}: corrupted MCAP data ({type(error).__name__}: {error}); "
                                           f"{_recover_hint(path)}") from None
                damage.damaged_chunks += 1
                count = _indexed_count(stream, index, channel_ids, start_time, end_time)
                if count is None:
                    damage.uncounted_chunks += 1
                else:
                    damage.unreadable_messages += count
                return []

        heap: list = []
        following = 0
        while following < len(indexes) or heap:
            while following < len(indexes) and (not heap or indexes[following].message_start_time <= heap[0][0]):
                for item in load(indexes[following]):
                    heapq.heappush(heap, item)
                following += 1
            if heap:
                log_time, _, _, channel_id, publish_time, sequence, data = heapq.heappop(heap)
                channel = channels[channel_id]
                yield RecordedMessage(channel.topic, type_names.get(channel.schema_id, ""), log_time, publish_time,
                                      bytes(data), sequence, channel_id)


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
    """Every Attachment by name: the lab file, the motor files and anything else saved.  A name that
    two attachments share is left out (which of them is meant cannot be told)."""
    def collect(reader) -> dict[str, bytes]:
        found, shared = {}, set()
        for record in reader.iter_attachments():
            if record.name in found:
                shared.add(record.name)
            found[record.name] = bytes(record.data)
        return {name: data for name, data in found.items() if name not in shared}

    return _read_records(path, "attachment", collect)
