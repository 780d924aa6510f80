"""Reading recordings: validation, summary, streamed messages, metadata and attachments.

Every valid MCAP layout reads: chunked or not, indexed or not, with or without a summary section,
Statistics or repeated schemas and channels, records with unknown trailing fields, zstd, lz4 or
no compression.  A file whose summary indexes its chunks is read through that index (the
``mcap`` library's SeekingReader for header and summary, chunks one at a time); any other file is
read front to back with the library's StreamReader.  Messages are streamed, never loaded whole.

Every failure a user can cause (missing file, not MCAP, truncated, corrupted chunk, unknown
schema) is a :class:`TugwarInputError` with a one-line message; for a file without its footer
(recorder killed, disk full, power loss) the message says to run ``tugwar recover``.
"""

from __future__ import annotations

import enum
import io
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import checked_path, open_regular_file
from tugwar_ros.recording import records
from tugwar_ros.recording.records import FOOTER_RECORD_SIZE, MESSAGE_RECORD_MIN_BYTES
from tugwar_ros.recording.writer import MAGIC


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
    count_source: CountSource | None = None  # where message_count and the times come from
    statistics_refused: str = ""  # why a Statistics record was not believed ('' if believed or absent)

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


class CountSource(enum.Enum):
    """Where a summary's message counts and times come from (``tugwar report`` says which)."""
    STATISTICS = "the Statistics record"
    MESSAGE_INDEXES = "the message indexes"
    SCAN = "a scan of every message"


class _Layout(NamedTuple):
    """What the start and end of a file say: its header and its summary section (None: no summary)."""
    header: object
    summary: object


def _layout(path: Path, stream) -> _Layout:
    """The header and the (optional) summary of an open file, one line on a damaged one."""
    from mcap.reader import SeekingReader

    size = os.fstat(stream.fileno()).st_size
    footer_offset = size - len(MAGIC) - FOOTER_RECORD_SIZE  # check_file found a footer record there
    problem = records.footer_problem(lambda offset, count: os.pread(stream.fileno(), count, offset), footer_offset,
                                     os.pread(stream.fileno(), 20, footer_offset + records.RECORD_HEADER.size))
    if problem:  # checked here, so that the mcap library never seeks where a damaged footer points
        raise TugwarInputError(f"{path}: corrupted MCAP footer ({problem}); {_recover_hint(path)}")
    try:
        reader = SeekingReader(stream, validate_crcs=True, record_size_limit=size)
        return _Layout(reader.get_header(), reader.get_summary())
    except Exception as error:  # noqa: BLE001 - any parse failure of the header, summary or footer
        # an OSError's text (an errno) says nothing about the file: its kind is named instead
        detail = "a read past its end" if isinstance(error, OSError) else f"{type(error).__name__}: {error}"
        raise TugwarInputError(f"{path}: corrupted MCAP summary ({detail}); {_recover_hint(path)}") from None


def _unbelievable_statistics(statistics, summary, file_size: int) -> str:
    """Why the Statistics record's counts cannot be true, or '' if they can.

    A message record takes at least ``MESSAGE_RECORD_MIN_BYTES`` bytes, outside chunks in the file
    and inside chunks in their uncompressed records (each at most ``MAX_CHUNK_BYTES``, as read);
    a count more than the file and its chunks can hold, or one that is not the sum of the
    per-channel counts, is not believed.  (A record that also lies about its chunk count can
    still raise the bound: this is a sanity check, not a proof.)"""
    indexes = summary.chunk_indexes if summary is not None else []
    unindexed_chunks = max(statistics.chunk_count - len(indexes), 0)
    room = (file_size + sum(min(index.uncompressed_size, records.MAX_CHUNK_BYTES) for index in indexes)
            + unindexed_chunks * records.MAX_CHUNK_BYTES)
    most = room // MESSAGE_RECORD_MIN_BYTES
    per_channel = statistics.channel_message_counts
    if statistics.message_count > most or any(count > most for count in per_channel.values()):
        return (f"the Statistics record's {statistics.message_count} messages are more than "
                f"{file_size} bytes can hold; allowed: at most {most}")
    if per_channel and sum(per_channel.values()) != statistics.message_count:
        return (f"the Statistics record's {statistics.message_count} messages are not the sum of its "
                f"per-channel counts ({sum(per_channel.values())})")
    return ""


def _indexed(summary) -> bool:
    """True if the summary's chunk indexes lead to every chunk (the seeking path); else the stream path."""
    return summary is not None and bool(summary.chunk_indexes)


class _Scan:
    """Every schema, channel and message count of a file, read front to back (the stream path)."""

    def __init__(self):
        self.schemas: dict = {}
        self.channels: dict = {}
        self.counts: dict[int, int] = {}
        self.start_time = 0
        self.end_time = 0
        self.metadata_names: list[str] = []
        self.attachment_names: list[str] = []

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def _stream_records(path: Path, stream, damage: ReadDamage | None = None) -> Iterator:
    """Schemas, channels, messages and metadata in file order, and each attachment as its
    :class:`records.AttachmentHead` (its data never read): top-level records read front to back,
    padding and unknown kinds skipped, chunks opened by :func:`records.decompressed_records`
    (capped, CRC-checked) and read by their records' known fields.  (The ``mcap`` library's
    StreamReader reads every attachment whole, so it is not used here.)"""
    size = os.fstat(stream.fileno()).st_size
    descriptor = stream.fileno()

    def read_at(offset: int, count: int) -> bytes:
        return os.pread(descriptor, count, offset)

    wanted = {records.SCHEMA, records.CHANNEL, records.MESSAGE, records.CHUNK, records.METADATA}
    try:
        header = read_at(len(MAGIC), records.RECORD_HEADER.size)
        if len(header) != records.RECORD_HEADER.size or header[0] != records.HEADER:
            raise ValueError("no header record after the magic")
        for opcode, offset, body in records.top_level_bodies(stream, len(MAGIC), size - len(MAGIC), wanted,
                                                             headed={records.ATTACHMENT}):
            if opcode == records.ATTACHMENT:  # its fields only: its data stays on disk
                (length,) = struct.unpack_from("<Q", read_at(offset + 1, 8))
                yield records.attachment_head(read_at, offset + records.RECORD_HEADER.size, length)
                continue
            if opcode != records.CHUNK:
                yield records.parse(opcode, body)
                continue
            try:
                contents = records.chunk_contents(records.decompressed_records(body))
            except Exception as error:  # noqa: BLE001 - zstd/lz4/CRC/struct errors: a damaged chunk
                if damage is None:
                    raise TugwarInputError(f"{path}: corrupted MCAP data ({type(error).__name__}: {error}); "
                                           f"{_recover_hint(path)}") from None
                damage.damaged_chunks += 1
                damage.uncounted_chunks += 1  # no index to count its messages from
                continue
            yield from contents
    except TugwarInputError:
        raise
    except Exception as error:  # noqa: BLE001 - a top-level record that does not parse
        raise TugwarInputError(f"{path}: corrupted MCAP data ({type(error).__name__}: {error}); "
                               f"{_recover_hint(path)}") from None


def _message_before_channel(path, channel_id: int) -> TugwarInputError:
    """The MCAP specification: a Channel record must occur in the file before any message on it."""
    return TugwarInputError(f"{path}: corrupted MCAP data (message on channel {channel_id} before its Channel "
                            f"record; allowed: a Channel record first); {_recover_hint(path)}")


def _scan(path: Path, stream, known_channels=()) -> _Scan:
    """Counts, channels and names front to back; a message on a channel neither in ``known_channels``
    (the summary's, which the indexed message path also uses) nor earlier in the file is refused."""
    from mcap.records import Channel, Message, Metadata, Schema

    scan = _Scan()
    first, last = None, None
    for record in _stream_records(path, stream):
        if isinstance(record, Message):
            if record.channel_id not in scan.channels and record.channel_id not in known_channels:
                # what iter_messages refuses is not counted either
                raise _message_before_channel(path, record.channel_id)
            scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
            first = record.log_time if first is None else min(first, record.log_time)
            last = record.log_time if last is None else max(last, record.log_time)
        elif isinstance(record, Channel):
            scan.channels.setdefault(record.id, record)
        elif isinstance(record, Schema):
            scan.schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            scan.metadata_names.append(record.name)
        elif isinstance(record, records.AttachmentHead):
            scan.attachment_names.append(record.name)
    scan.start_time, scan.end_time = first or 0, last or 0
    return scan


def _index_counts(stream, summary) -> dict[int, int] | None:
    """Messages per channel from the chunks' MessageIndex records; None if a chunk has none."""
    counts: dict[int, int] = {}
    for index in summary.chunk_indexes:
        if not index.message_index_offsets:
            return None
        for channel_id, offset in index.message_index_offsets.items():
            stream.seek(offset)
            head = stream.read(9 + 2 + 4)
            if len(head) < 15 or head[0] != records.MESSAGE_INDEX:
                return None
            _, _, entries_length = struct.unpack_from("<QHI", head, 1)
            counts[channel_id] = counts.get(channel_id, 0) + entries_length // 16
    return counts


def _top_level_names(stream, opcode: int) -> list[str]:
    """Names of the top-level Metadata or Attachment records (headers read, other bodies skipped)."""
    names = []
    size = os.fstat(stream.fileno()).st_size
    for _, offset, length in records.top_level_records(stream, len(MAGIC), size - len(MAGIC), {opcode}):
        skip = 8 + 8 if opcode == records.ATTACHMENT else 0  # an attachment's log and create times
        stream.seek(offset + 9 + skip)
        head = stream.read(4)
        (name_length,) = struct.unpack("<I", head) if len(head) == 4 else (length + 1,)
        if skip + 4 + name_length > length:
            raise ValueError(f"record at byte {offset}: name longer than the record")
        names.append(stream.read(name_length).decode("utf-8", "replace"))
    return names


def read_summary(path) -> RecordingSummary:
    """The recording's topics, counts, times and metadata names.

    From the summary section when it has them; counts and times from its Statistics record, else
    from the chunks' message indexes, else from a scan of the file (``count_source`` says which);
    channels and schemas that the summary does not repeat are read from the data section."""
    path = check_file(path)
    with open(path, "rb") as stream:
        header, summary = _layout(path, stream)
        schemas = dict(summary.schemas) if summary else {}
        channels = dict(summary.channels) if summary else {}
        statistics = summary.statistics if summary else None
        counts, source, scan = None, CountSource.SCAN, None
        start_time = end_time = 0
        size = os.fstat(stream.fileno()).st_size
        statistics_refused = _unbelievable_statistics(statistics, summary, size) if statistics is not None else ""
        if statistics_refused:
            statistics = None  # counted from the indexes or a scan instead, and the report says why
        if statistics is not None:
            counts, source = dict(statistics.channel_message_counts), CountSource.STATISTICS
            start_time, end_time = statistics.message_start_time, statistics.message_end_time
        elif _indexed(summary):
            try:
                counts = _index_counts(stream, summary)
            except OSError:
                counts = None
            if counts is not None:
                source = CountSource.MESSAGE_INDEXES
                timed = [index for index in summary.chunk_indexes
                         if any(counts.get(channel_id) for channel_id in index.message_index_offsets)]
                start_time = min((index.message_start_time for index in timed), default=0)
                end_time = max((index.message_end_time for index in timed), default=0)
        missing_channels = counts is None or any(channel_id not in channels for channel_id in counts) or (
            statistics is not None and statistics.channel_count > len(channels))
        if missing_channels or any(c.schema_id and c.schema_id not in schemas for c in channels.values()):
            scan = _scan(path, stream, channels if _indexed(summary) else ())
            for channel_id, channel in scan.channels.items():
                channels.setdefault(channel_id, channel)
            for schema_id, schema in scan.schemas.items():
                schemas.setdefault(schema_id, schema)
            if counts is None:
                counts, start_time, end_time = scan.counts, scan.start_time, scan.end_time
        try:
            metadata_names = ([index.name for index in summary.metadata_indexes] if summary and summary.metadata_indexes
                              else scan.metadata_names if scan else _top_level_names(stream, records.METADATA))
            attachment_names = ([index.name for index in summary.attachment_indexes]
                                if summary and summary.attachment_indexes
                                else scan.attachment_names if scan else _top_level_names(stream, records.ATTACHMENT))
        except (OSError, ValueError, struct.error) as error:
            raise TugwarInputError(f"{path}: corrupted MCAP data ({error}); {_recover_hint(path)}") from None
    topics = []
    for channel_id, channel in sorted(channels.items()):
        schema = schemas.get(channel.schema_id)
        topics.append(TopicSummary(
            topic=channel.topic, type_name=schema.name if schema else "", message_count=int(counts.get(channel_id, 0)),
            channel_id=channel_id, schema_encoding=schema.encoding if schema else "",
            message_encoding=channel.message_encoding,
            offered_qos_profiles=channel.metadata.get("offered_qos_profiles", ""),
            topic_type_hash=channel.metadata.get("topic_type_hash", ""), schema_data=schema.data if schema else b""))
    chunk_indexes = summary.chunk_indexes if summary else []
    compressions = sorted({index.compression or "none" for index in chunk_indexes})
    return RecordingSummary(
        path=path, size_bytes=path.stat().st_size, profile=header.profile, library=header.library,
        message_count=statistics.message_count if statistics else sum(int(n) for n in counts.values()),
        start_time=start_time, end_time=end_time,
        chunk_count=statistics.chunk_count if statistics else len(chunk_indexes),
        compression=",".join(compressions) or "none",
        topics=topics, metadata_names=metadata_names, attachment_names=attachment_names, count_source=source,
        statistics_refused=statistics_refused)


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


def _indexed_count(stream, index, channel_ids, start_time, end_time) -> int | None:
    """Messages of ``channel_ids`` in [start, end) per the chunk's MessageIndex records; None if unreadable."""
    if not index.message_index_offsets:
        return None
    total = 0
    for channel_id, offset in index.message_index_offsets.items():
        if channel_ids is not None and channel_id not in channel_ids:
            continue
        stream.seek(offset)
        head = stream.read(9 + 2 + 4)
        if len(head) < 15 or head[0] != records.MESSAGE_INDEX:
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


def _in_window(log_time: int, start_time, end_time) -> bool:
    return (start_time is None or log_time >= start_time) and (end_time is None or log_time < end_time)


def iter_messages(path, topics=None, start_time: int | None = None, end_time: int | None = None,
                  damage: ReadDamage | None = None) -> Iterator[RecordedMessage]:
    """Stream the recording's messages, one chunk in memory at a time.

    ``topics``: names to keep, as recorded (None: all); ``start_time``/``end_time``: log-time
    bounds (ns, end exclusive).  A file whose summary indexes its chunks is read through the index
    in log-time order (the order of the ``mcap`` library's seeking reader); any other file (no
    summary, no chunk index, messages outside chunks) is read front to back in file order, with
    channels and schemas learned as they come.  A damaged chunk (bad CRC, bad compressed data, bad
    records) stops the iteration with a TugwarInputError, unless ``damage`` is given: then it is
    skipped and its messages are counted in ``damage`` (from the chunk's message index, when it has
    one), so the caller can say how many were unreadable.
    """
    path = check_file(path)
    wanted = None if topics is None else set(topics)
    with open(path, "rb") as stream:
        _, summary = _layout(path, stream)
        if _indexed(summary):
            yield from _indexed_messages(path, stream, summary, wanted, start_time, end_time, damage)
        else:
            yield from _streamed_messages(path, stream, wanted, start_time, end_time, damage)


def _streamed_messages(path, stream, wanted, start_time, end_time, damage):
    from mcap.records import Channel, Message, Schema

    schemas, channels = {}, {}
    for record in _stream_records(path, stream, damage):
        if isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                raise _message_before_channel(path, record.channel_id)
            if (wanted is None or channel.topic in wanted) and _in_window(record.log_time, start_time, end_time):
                schema = schemas.get(channel.schema_id)
                yield RecordedMessage(channel.topic, schema.name if schema else "", record.log_time,
                                      record.publish_time, record.data, record.sequence, record.channel_id)
        elif isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, Schema):
            schemas.setdefault(record.id, record)


def _indexed_messages(path, stream, summary, wanted, start_time, end_time, damage):
    """Through the summary's chunk indexes in log-time order; channels the summary does not repeat
    are taken from the chunks' own Channel records."""
    import heapq

    schemas, channels = dict(summary.schemas), dict(summary.channels)

    def wanted_ids():
        return None if wanted is None else {cid for cid, channel in channels.items() if channel.topic in wanted}

    def may_hold_wanted(index) -> bool:  # chunks whose message index shows only other topics are not opened
        if wanted is None or not index.message_index_offsets:
            return True
        return any(cid not in channels or channels[cid].topic in wanted for cid in index.message_index_offsets)

    indexes = sorted((index for index in summary.chunk_indexes
                      if (end_time is None or index.message_start_time < end_time)
                      and (start_time is None or index.message_end_time >= start_time) and may_hold_wanted(index)),
                     key=lambda index: (index.message_start_time, index.chunk_start_offset))

    def load(index):  # messages as (log time, chunk offset, position, ...): the mcap library's order
        stream.seek(index.chunk_start_offset)
        raw = stream.read(index.chunk_length)
        try:
            if len(raw) != index.chunk_length or raw[0] != records.CHUNK:
                raise ValueError("no chunk record at the indexed offset")
            messages = []
            keep = wanted_ids()  # the loop runs once per message: names bound locally, channel ids not topics
            unpack, fixed = records.MESSAGE_FIXED.unpack_from, records.MESSAGE_FIXED.size
            message_opcode = records.MESSAGE
            for opcode, body in records.inner_records(records.decompressed_records(raw[9:])):
                if opcode == message_opcode:
                    channel_id, sequence, log_time, publish_time = unpack(body, 0)
                    if channel_id not in channels:
                        raise ValueError(f"message on unknown channel {channel_id}")
                    if ((keep is None or channel_id in keep) and (start_time is None or log_time >= start_time)
                            and (end_time is None or log_time < end_time)):
                        messages.append((log_time, index.chunk_start_offset, len(messages), channel_id, publish_time,
                                         sequence, body[fixed:]))
                elif opcode == records.CHANNEL:
                    record = records.parse(opcode, body)
                    channels.setdefault(record.id, record)
                    keep = wanted_ids()
                elif opcode == records.SCHEMA:
                    record = records.parse(opcode, body)
                    schemas.setdefault(record.id, record)
            return messages
        except Exception as error:  # noqa: BLE001 - zstd/lz4/CRC/struct errors: a damaged chunk
            if damage is None:
                raise TugwarInputError(f"{path}: corrupted MCAP data ({type(error).__name__}: {error}); "
                                       f"{_recover_hint(path)}") from None
            damage.damaged_chunks += 1
            count = _indexed_count(stream, index, wanted_ids(), start_time, end_time)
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
            schema = schemas.get(channel.schema_id)
            yield RecordedMessage(channel.topic, schema.name if schema else "", log_time, publish_time,
                                  bytes(data), sequence, channel_id)


def _read_records(path, kind: str, opcode: int, from_index, from_record):
    """Every top-level Metadata record, through the summary's index when it has one, else by walking
    the file's top-level records; one-line errors for a damaged ``kind``."""
    from mcap.reader import SeekingReader

    path = check_file(path)
    with open(path, "rb") as stream:
        _, summary = _layout(path, stream)
        try:
            if summary is not None and (summary.metadata_indexes if opcode == records.METADATA
                                        else summary.attachment_indexes):
                return from_index(SeekingReader(stream, validate_crcs=True))
            size = os.fstat(stream.fileno()).st_size
            found = []
            for _, offset, length in records.top_level_records(stream, len(MAGIC), size - len(MAGIC), {opcode}):
                stream.seek(offset + 9)
                found.append(records.parse(opcode, stream.read(length)))
            return from_record(found)
        except Exception as error:  # noqa: BLE001 - CRC/struct/decompression errors: a damaged record
            raise TugwarInputError(f"{path}: corrupted {kind} record ({type(error).__name__}: {error})") from None


def read_metadata(path) -> dict[str, dict[str, str]]:
    """Every Metadata record by name (a later record of the same name replaces an earlier one)."""
    def collect(found) -> dict[str, dict[str, str]]:
        return {record.name: dict(record.metadata) for record in found}

    return _read_records(path, "metadata", records.METADATA, lambda reader: collect(reader.iter_metadata()), collect)


def read_attachments(path, prefixes: tuple[str, ...] | None = None) -> dict[str, bytes]:
    """Every Attachment by name: the lab file, the motor files and anything else saved.  A name that
    two attachments share is left out (which of them is meant cannot be told).

    Only names starting with one of ``prefixes`` are read (None: all); an attachment larger than
    ``MAX_ATTACHMENT_BYTES`` (the most a recording attaches) is left out unread.  The others are
    read one at a time, their CRC checked: an attachment is never read to be skipped."""
    from tugwar_ros.recording.metadata import MAX_ATTACHMENT_BYTES

    path = check_file(path)
    with open(path, "rb") as stream:
        _, summary = _layout(path, stream)
        descriptor = stream.fileno()

        def read_at(offset: int, size: int) -> bytes:
            return os.pread(descriptor, size, offset)

        try:
            size = os.fstat(descriptor).st_size
            if summary is not None and summary.attachment_indexes:
                offsets = [index.offset for index in summary.attachment_indexes]
            else:
                offsets = [offset for _, offset, _ in records.top_level_records(
                    stream, len(MAGIC), size - len(MAGIC), {records.ATTACHMENT})]
            found, shared = {}, set()
            for offset in offsets:
                head_bytes = read_at(offset, 9)
                if len(head_bytes) != 9 or head_bytes[0] != records.ATTACHMENT:
                    raise ValueError(f"no attachment record at byte {offset}")
                length = records.RECORD_HEADER.unpack(head_bytes)[1]
                if offset + 9 + length > size:
                    raise ValueError(f"attachment at byte {offset} overruns the file")
                head = records.attachment_head(read_at, offset + 9, length)
                if prefixes is not None and not head.name.startswith(prefixes):
                    continue
                if head.name in found:
                    shared.add(head.name)
                if head.data_size > MAX_ATTACHMENT_BYTES:
                    found[head.name] = None
                    continue
                records.check_attachment_crc(read_at, head)
                found[head.name] = b"".join(records.attachment_pieces(read_at, head))
        except Exception as error:  # noqa: BLE001 - CRC/struct errors: a damaged record
            raise TugwarInputError(f"{path}: corrupted attachment record ({type(error).__name__}: {error})") from None
    return {name: data for name, data in found.items() if name not in shared and data is not None}
