"""An MCAP writer for recordings: chunked, compressed, indexed, with statistics, crash-safe.

The file is what rosbag2's MCAP storage writes (profile ``ros2``), so ``ros2 bag info``,
``ros2 bag play``, Foxglove and the ``mcap`` libraries read it:

* Header (profile ``ros2``), then Schema and Channel records written outside chunks the moment a
  topic is added, so a file cut short still knows every topic;
* messages collected in a chunk, closed when it holds ``chunk_size`` bytes or spans
  ``chunk_seconds`` of log time (or on ``flush_if_due()`` from a timer when the topic goes
  quiet), compressed (zstd by default), followed by its MessageIndex records; each closed chunk is
  flushed to the OS (and fsync'ed if asked) so that after a crash or SIGKILL every message up to
  the last completed chunk is on disk and ``tugwar recover`` can rewrite the file;
* metadata and attachments between chunks; on ``close()`` the summary: schemas, channels,
  statistics, chunk/attachment/metadata indexes, summary offsets and the footer.

The hot path (``add_message``) copies the serialized bytes into the open chunk buffer with one
``struct.pack``; nothing is decoded.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from tugwar_ros.errors import TugwarInputError

MAGIC = b"\x89MCAP0\r\n"


class RecordingWriteError(TugwarInputError):
    """A write to the recording failed (disk full, I/O error): one line naming the file and the cause."""
PROFILE = "ros2"
COMPRESSIONS = ("zstd", "lz4", "none")

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")   # opcode, record length, channel, sequence, log, publish
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")


def _compressor(name: str, level: int | None):
    if name == "zstd":
        import zstandard

        compressor = zstandard.ZstdCompressor(level=3 if level is None else level)
        return compressor.compress
    if name == "lz4":
        import lz4.frame

        return lambda data: lz4.frame.compress(data, compression_level=0 if level is None else level)
    if name in ("none", ""):
        return None
    raise TugwarInputError(f"compression = {name!r}; allowed: {', '.join(COMPRESSIONS)}")


@dataclass
class _OpenChunk:
    buffer: bytearray = field(default_factory=bytearray)
    index: dict = field(default_factory=dict)  # channel id -> list of (log time, offset)
    start_time: int = 0
    end_time: int = 0
    count: int = 0
    opened_monotonic: float = 0.0


class McapRecordingWriter:
    """Write one MCAP file. Not thread safe: call it from one thread (an executor's callbacks).

    Parameters: ``chunk_size`` bytes of uncompressed records per chunk, ``chunk_seconds`` of log
    time (and of wall time when ``flush_if_due`` is called) per chunk at most, ``compression``
    ``zstd``/``lz4``/``none``, ``fsync`` to make every closed chunk durable against power loss.
    An existing ``path`` is refused (a recording is never overwritten) unless ``overwrite``.
    """

    def __init__(self, path, *, chunk_size: int = 512 * 1024, chunk_seconds: float = 1.0,
                 compression: str = "zstd", compression_level: int | None = None, fsync: bool = True,
                 library: str = "", rosbag2_metadata: bool = True, overwrite: bool = False,
                 profile: str = PROFILE):
        if chunk_size < 1024:
            raise TugwarInputError(f"chunk_size = {chunk_size}; allowed: >= 1024 bytes")
        if not chunk_seconds > 0:
            raise TugwarInputError(f"chunk_seconds = {chunk_seconds}; allowed: > 0")
        self.path = Path(path)
        self.compression = "" if compression == "none" else compression
        self._compress = _compressor(compression, compression_level)
        self._chunk_size = int(chunk_size)
        self._chunk_nanoseconds = int(chunk_seconds * 1e9)
        self._chunk_seconds = float(chunk_seconds)
        self._fsync = bool(fsync)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # unbuffered: every record is one write, so a failed write (disk full) is seen at once and
            # the file can be cut back to the end of the last complete record
            self._file = open(self.path, "wb" if overwrite else "xb", buffering=0)
        except FileExistsError:
            raise TugwarInputError(f"{self.path}: already exists; allowed: a path that does not exist yet (a "
                                   "recording is never overwritten)") from None
        except OSError as error:
            raise TugwarInputError(f"cannot write {self.path}: {error.strerror or error}") from None
        self.failure = ""  # set once a write failed (disk full, I/O error): the file ends at its last good record
        self._schemas: dict[int, Schema] = {}
        self._schema_ids: dict[tuple, int] = {}
        self._channels: dict[int, Channel] = {}
        self._channel_counts: dict[int, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._chunk = _OpenChunk()
        self._closed = False
        self.bytes_written = 0
        self._write(MAGIC)
        builder = RecordBuilder()
        Header(profile=profile, library=library or "tugwar_ros").write(builder)
        self._write(builder.end())
        self._sync()
        self._rosbag2_metadata = bool(rosbag2_metadata)
        if self._rosbag2_metadata:  # as rosbag2 does when it opens a bag: no topics yet
            self._add_rosbag2_metadata()

    @property
    def rosbag2_metadata(self) -> bool:
        """True if the file gets rosbag2's own metadata record (at open and at close)."""
        return self._rosbag2_metadata

    def _add_rosbag2_metadata(self) -> None:
        """rosbag2's ``rosbag2`` Metadata record (its BagMetadata YAML) for this file as it stands."""
        from tugwar_ros.recording import rosbag2

        topics = []
        for channel_id, channel in self._channels.items():
            schema = self._schemas.get(channel.schema_id)
            metadata = channel.metadata
            topics.append((channel.topic, schema.name if schema else "", channel.message_encoding,
                           metadata.get("offered_qos_profiles", ""), metadata.get("topic_type_hash", ""),
                           self._channel_counts.get(channel_id, 0)))
        self.add_metadata(rosbag2.METADATA_NAME, rosbag2.serialized_metadata(
            self.path.name, topics, self._start_time, self._end_time, self._message_count))

    # -- low level -------------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        try:
            while view:
                written = self._file.write(view)
                view = view[written:]
        except OSError as error:
            self._fail(error)
        self.bytes_written += len(data)

    def _sync(self) -> None:
        if self._fsync:
            try:
                os.fsync(self._file.fileno())
            except OSError as error:
                self._fail(error)

    def _fail(self, error: OSError):
        """Cut the file back to the end of its last complete record and raise :class:`RecordingWriteError`."""
        if not self.failure:
            self.failure = (f"cannot write {self.path}: {error.strerror or error}; the file keeps "
                            f"{self._message_count} messages in completed chunks")
        try:
            os.ftruncate(self._file.fileno(), self.bytes_written)
        except OSError:
            pass
        raise RecordingWriteError(self.failure) from None

    def _write_record(self, record) -> int:
        """Write one record outside chunks; returns its offset."""
        builder = RecordBuilder()
        record.write(builder)
        offset = self.bytes_written
        self._write(builder.end())
        return offset

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return self._message_count

    # -- topics ----------------------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema (once per name/encoding/data) and return its id."""
        key = (name, encoding, bytes(data))
        if key in self._schema_ids:
            return self._schema_ids[key]
        self._check_open()
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, name=name, encoding=encoding, data=bytes(data))
        self._schemas[schema_id] = schema
        self._schema_ids[key] = schema_id
        self._write_record(schema)
        self._sync()
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict) -> int:
        """Register a channel and return its id (written and flushed at once)."""
        self._check_open()
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f"unknown schema id {schema_id}")
        channel_id = len(self._channels) + 1
        channel = Channel(id=channel_id, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata={str(k): str(v) for k, v in metadata.items()})
        self._channels[channel_id] = channel
        self._channel_counts[channel_id] = 0
        self._write_record(channel)
        self._sync()
        return channel_id

    # -- messages --------------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        """Append one serialized message to the open chunk (closing it when full or old)."""
        chunk = self._chunk
        buffer = chunk.buffer
        if chunk.count == 0:
            if self._closed:
                raise ValueError("writer is closed")
            if self.failure:
                raise RecordingWriteError(self.failure)
            if channel_id not in self._channels:
                raise ValueError(f"unknown channel id {channel_id}")
            chunk.start_time = chunk.end_time = log_time
            chunk.opened_monotonic = time.monotonic()
        elif log_time < chunk.start_time:
            chunk.start_time = log_time
        elif log_time > chunk.end_time:
            chunk.end_time = log_time
        entries = chunk.index.get(channel_id)
        if entries is None:
            if channel_id not in self._channels:
                raise ValueError(f"unknown channel id {channel_id}")
            entries = chunk.index[channel_id] = []
        entries.append(log_time)
        entries.append(len(buffer))
        buffer += _MESSAGE_HEAD.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                                     sequence & 0xFFFFFFFF, log_time, publish_time)
        buffer += data
        chunk.count += 1
        self._channel_counts[channel_id] += 1
        if len(buffer) >= self._chunk_size or chunk.end_time - chunk.start_time >= self._chunk_nanoseconds:
            self._close_chunk()

    def flush_if_due(self) -> bool:
        """Close the open chunk if it is older than ``chunk_seconds`` of wall time (call from a timer)."""
        chunk = self._chunk
        if chunk.count and time.monotonic() - chunk.opened_monotonic >= self._chunk_seconds:
            self._close_chunk()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk now, making every message so far durable."""
        if self._chunk.count:
            self._close_chunk()

    def _close_chunk(self) -> None:
        chunk = self._chunk
        self._chunk = _OpenChunk()
        records = bytes(chunk.buffer)
        compressed = self._compress(records) if self._compress else records
        chunk_record = Chunk(compression=self.compression, data=compressed,
                             message_start_time=chunk.start_time, message_end_time=chunk.end_time,
                             uncompressed_crc=zlib.crc32(records), uncompressed_size=len(records))
        builder = RecordBuilder()
        chunk_record.write(builder)
        chunk_bytes = builder.end()
        chunk_offset = self.bytes_written
        self._write(chunk_bytes)
        # the chunk is in the file from here on (a failed index write after it leaves it there, and
        # tugwar recover restores it): its messages count
        if self._message_count == 0:
            self._start_time, self._end_time = chunk.start_time, chunk.end_time
        else:
            self._start_time = min(self._start_time, chunk.start_time)
            self._end_time = max(self._end_time, chunk.end_time)
        self._message_count += chunk.count
        index_start = self.bytes_written
        offsets = {}
        pieces = []
        position = index_start
        for channel_id in sorted(chunk.index):
            entries = chunk.index[channel_id]
            head = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + 8 * len(entries), channel_id,
                                            8 * len(entries))
            body = struct.pack(f"<{len(entries)}Q", *entries)
            offsets[channel_id] = position
            pieces.append(head)
            pieces.append(body)
            position += len(head) + len(body)
        index_bytes = b"".join(pieces)
        self._write(index_bytes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start_time, message_end_time=chunk.end_time,
            chunk_start_offset=chunk_offset, chunk_length=len(chunk_bytes),
            message_index_offsets=offsets, message_index_length=len(index_bytes),
            compression=self.compression, compressed_size=len(compressed), uncompressed_size=len(records)))
        self._sync()

    # -- metadata and attachments ----------------------------------------------------------------
    def add_metadata(self, name: str, data: dict) -> None:
        """A Metadata record (string -> string), written between chunks and indexed."""
        self._check_open()
        self.flush()
        record = Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()})
        builder = RecordBuilder()
        record.write(builder)
        raw = builder.end()
        offset = self.bytes_written
        self._write(raw)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))
        self._sync()

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream",
                       create_time: int | None = None, log_time: int | None = None) -> None:
        """An Attachment record (a whole file), written between chunks and indexed; times default to now."""
        self.add_attachment_pieces(name, media_type, create_time, log_time, len(data), [bytes(data)])

    def add_attachment_pieces(self, name: str, media_type: str, create_time: int | None, log_time: int | None,
                              size: int, pieces) -> None:
        """An Attachment record of ``size`` bytes given as ``pieces`` (an iterable of bytes), written as they
        come: an attachment is never held whole (``recover`` copies one of any size this way)."""
        self._check_open()
        self.flush()
        now = time.time_ns()
        create_time = now if create_time is None else create_time
        log_time = now if log_time is None else log_time
        name_bytes, media_bytes = name.encode("utf-8"), media_type.encode("utf-8")
        fields = (struct.pack("<QQI", log_time, create_time, len(name_bytes)) + name_bytes
                  + struct.pack("<I", len(media_bytes)) + media_bytes + struct.pack("<Q", size))
        offset = self.bytes_written
        self._write(struct.pack("<BQ", Opcode.ATTACHMENT, len(fields) + size + 4) + fields)
        crc, written = zlib.crc32(fields), 0
        for piece in pieces:
            crc = zlib.crc32(piece, crc)
            written += len(piece)
            self._write(piece)
        if written != size:
            raise ValueError(f"attachment {name}: {written} bytes given for {size}")
        self._write(struct.pack("<I", crc))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=self.bytes_written - offset, create_time=create_time, log_time=log_time,
            data_size=size, name=name, media_type=media_type))
        self._sync()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError("writer is closed")
        if self.failure:
            raise RecordingWriteError(self.failure)

    # -- summary ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the last chunk and write the summary and footer. Safe to call twice.

        After a failed write (disk full) the summary is still tried, once, without the chunk that
        failed; if that fails too the file is left ending at its last complete record (``tugwar
        recover`` rewrites it) and :class:`RecordingWriteError` is raised.
        """
        if self._closed:
            return
        if self.failure:
            self._chunk = _OpenChunk()  # the chunk that could not be written is lost
        try:
            self.flush()
            if self._rosbag2_metadata and not self.failure:  # rosbag2 writes it again on close, with the counts
                self._add_rosbag2_metadata()
            self._closed = True
            self._write_summary()
        except RecordingWriteError:
            self._closed = True
            self._file.close()
            raise

    def _write_summary(self) -> None:
        builder = RecordBuilder()
        DataEnd(data_section_crc=0).write(builder)
        self._write(builder.end())
        summary_start = self.bytes_written
        summary = RecordBuilder()
        groups = []

        def group(opcode, records):
            start = summary.count
            for record in records:
                record.write(summary)
            if summary.count > start:
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                            group_length=summary.count - start))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=dict(self._channel_counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in groups:
            offset.write(summary)
        summary_bytes = summary.end()
        summary_crc = zlib.crc32(summary_bytes)
        summary_crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start),
                                 summary_crc)
        self._write(summary_bytes)
        builder = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=summary_crc).write(builder)
        self._write(builder.end())
        self._write(MAGIC)
        self._sync()
        self._file.close()

    def abandon(self) -> None:
        """Close the file without a summary (only for tests of crash recovery)."""
        if not self._closed:
            self._closed = True
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
