"""Reading recordings: validation, summary, streamed messages, metadata and attachments.

Every failure a user can cause (missing file, not MCAP, truncated, corrupted chunk, unknown
schema) is a :class:`TugwarInputError` with a one-line message; for a file without its summary
(recorder killed, disk full, power loss) the message says to run ``tugwar recover``.
Messages are streamed chunk by chunk (the ``mcap`` SeekingReader), never loaded whole.
"""

from __future__ import annotations

import io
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
