"""MCAP record walking shared by the reader and ``recover``: opcodes, chunk bodies, inner records.

Records are parsed by their known fields with the ``mcap`` library's record classes; bytes after
the known fields are ignored, as the specification asks of readers ("Readers should ignore any
unknown fields"), so files written with padding or by a newer writer read exactly.  What is ours
is the hostile-input checking: a decompressed chunk is capped (``MAX_CHUNK_BYTES``), lengths must
fit, a CRC is checked when present, and every failure is a ``ValueError`` for the caller to turn
into its one line or its damage count.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT = range(1, 10)
ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = range(0x0A, 0x10)
KNOWN_OPCODES = frozenset(range(0x01, 0x10))
COMPRESSIONS = ("", "zstd", "lz4")
MAX_CHUNK_BYTES = 1 << 30  # decompressed size of one chunk: a corrupted size field cannot ask for more
RECORD_HEADER = struct.Struct("<BQ")  # opcode, length
MESSAGE_FIXED = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
FOOTER_RECORD_SIZE = RECORD_HEADER.size + 20
MESSAGE_RECORD_MIN_BYTES = RECORD_HEADER.size + MESSAGE_FIXED.size  # a Message record with no data: 31 bytes
COPIED_KINDS = (HEADER, SCHEMA, CHANNEL, MESSAGE, METADATA, ATTACHMENT)  # what a file's content is made of


MAX_NAME_BYTES = 1 << 16  # an attachment's name or media type: longer is not a name but damage
PIECE_BYTES = 1 << 20  # an attachment's data is checked and copied this much at a time, never held whole


class DamagedAttachment(ValueError):
    """An attachment whose CRC does not match its bytes."""


@dataclass(frozen=True)
class AttachmentHead:
    """An Attachment record's fields but its data, and where its data and CRC lie in the file."""
    log_time: int
    create_time: int
    name: str
    media_type: str
    fields_offset: int  # where log_time starts: the CRC covers fields_offset .. data_offset + data_size
    data_offset: int
    data_size: int
    crc: int


def attachment_head(read_at: Callable[[int, int], bytes], start: int, length: int) -> AttachmentHead:
    """The fields of the Attachment record whose body is ``length`` bytes at ``start``, its data not
    read; ``read_at(offset, size)`` reads the file.  ValueError when the fields do not fit."""
    end = start + length
    log_time, create_time, name_length = struct.unpack("<QQI", read_at(start, 20))
    if name_length > MAX_NAME_BYTES or start + 20 + name_length + 4 > end:
        raise ValueError("attachment name does not fit")
    name = read_at(start + 20, name_length).decode("utf-8")
    offset = start + 20 + name_length
    (media_length,) = struct.unpack("<I", read_at(offset, 4))
    if media_length > MAX_NAME_BYTES or offset + 4 + media_length + 8 > end:
        raise ValueError("attachment media type does not fit")
    media_type = read_at(offset + 4, media_length).decode("utf-8")
    offset += 4 + media_length
    (data_size,) = struct.unpack("<Q", read_at(offset, 8))
    data_offset = offset + 8
    if data_offset + data_size + 4 > end:  # bytes after the CRC would be unknown fields
        raise ValueError("attachment data does not fit")
    (crc,) = struct.unpack("<I", read_at(data_offset + data_size, 4))
    return AttachmentHead(log_time, create_time, name, media_type, start, data_offset, data_size, crc)


def attachment_pieces(read_at: Callable[[int, int], bytes], head: AttachmentHead) -> Iterator[bytes]:
    """The attachment's data, ``PIECE_BYTES`` at a time."""
    for offset in range(head.data_offset, head.data_offset + head.data_size, PIECE_BYTES):
        yield read_at(offset, min(PIECE_BYTES, head.data_offset + head.data_size - offset))


def check_attachment_crc(read_at: Callable[[int, int], bytes], head: AttachmentHead) -> None:
    """Raise :class:`DamagedAttachment` if the CRC (when set) does not match, reading piece by piece."""
    if not head.crc:
        return
    crc = zlib.crc32(read_at(head.fields_offset, head.data_offset - head.fields_offset))
    for piece in attachment_pieces(read_at, head):
        crc = zlib.crc32(piece, crc)
    if crc != head.crc:
        raise DamagedAttachment("attachment CRC mismatch")


def footer_problem(read_at: Callable[[int, int], bytes], footer_offset: int, body: bytes) -> str:
    """What is wrong with the Footer record at ``footer_offset`` (its ``body`` the 20 bytes of known
    fields), or '' for a sound one: the summary must start after the magic and before the footer,
    its offsets group within the summary, and a nonzero summary CRC must match (the specification's
    CRC of the summary section through the footer's summary_offset_start)."""
    summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", body)
    if summary_start == 0:
        return "" if summary_offset_start == 0 else (
            f"summary offsets start at {summary_offset_start} but the summary start is 0, no summary")
    if not 8 <= summary_start <= footer_offset:
        return f"summary start {summary_start} is outside the file; allowed: 8 to the footer's byte {footer_offset}"
    if summary_offset_start and not summary_start <= summary_offset_start <= footer_offset:
        return (f"summary offsets start {summary_offset_start} is outside the summary; allowed: "
                f"{summary_start} to {footer_offset}")
    if summary_crc:
        covered = read_at(summary_start, footer_offset + RECORD_HEADER.size + 16 - summary_start)
        if zlib.crc32(covered) != summary_crc:
            return "summary CRC does not match its bytes"
    return ""


def decompressed_records(body) -> bytes:
    """The records inside one Chunk record body, CRC-checked; raises ValueError on any damage.

    Bytes after the chunk's records field would be unknown fields: the records field's own length
    says where the records end."""
    if len(body) < 8 + 8 + 8 + 4 + 4:
        raise ValueError("chunk too short")
    _, _, size, crc, name_length = struct.unpack_from("<QQQII", body, 0)
    offset = 32
    if name_length > 16 or offset + name_length + 8 > len(body):
        raise ValueError("bad compression field")
    compression = bytes(body[offset: offset + name_length]).decode("ascii", "replace")
    offset += name_length
    (records_length,) = struct.unpack_from("<Q", body, offset)
    offset += 8
    if offset + records_length > len(body):
        raise ValueError("chunk length fields disagree")
    return decompress(compression, size, crc, bytes(body[offset: offset + records_length]))


def decompress(compression: str, size: int, crc: int, data: bytes) -> bytes:
    """A chunk's records from its compressed bytes: at most ``size`` (capped) bytes, CRC-checked."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"unknown compression {compression!r}")
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"uncompressed size {size} over the cap of {MAX_CHUNK_BYTES}")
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


def inner_records(data: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of every record inside a decompressed chunk; raises ValueError on an overrun.
    (Bodies are bytes slices: for records of a few dozen bytes that is faster than memoryviews.)"""
    offset = 0
    while offset < len(data):
        if offset + RECORD_HEADER.size > len(data):
            raise ValueError("record header overruns chunk")
        opcode, length = RECORD_HEADER.unpack_from(data, offset)
        start = offset + RECORD_HEADER.size
        if start + length > len(data):
            raise ValueError("record overruns chunk")
        yield opcode, data[start: start + length]
        offset = start + length


def parse(opcode: int, body):
    """The mcap record of ``body`` read by its known fields (trailing unknown fields ignored).

    Raises ValueError (or the library's struct/EOF errors) when the known fields do not fit;
    an attachment whose CRC does not match is a :class:`DamagedAttachment`."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

    if opcode == MESSAGE:  # its data runs to the end of the record: no room for unknown fields
        channel_id, sequence, log_time, publish_time = MESSAGE_FIXED.unpack_from(body, 0)
        return Message(channel_id=channel_id, sequence=sequence, log_time=log_time, publish_time=publish_time,
                       data=bytes(body[MESSAGE_FIXED.size:]))
    kinds = {HEADER: Header, SCHEMA: Schema, CHANNEL: Channel, METADATA: Metadata, ATTACHMENT: Attachment}
    raw = bytes(body)
    stream = ReadDataStream(io.BytesIO(raw))
    record = kinds[opcode].read(stream)
    if stream.count > len(raw):
        raise ValueError("record longer than its length")
    if opcode == ATTACHMENT:
        known = stream.count  # the CRC covers every field before it
        (crc,) = struct.unpack_from("<I", raw, known - 4)
        if crc and zlib.crc32(raw[:known - 4]) != crc:
            raise DamagedAttachment("attachment CRC mismatch")
    return record


def chunk_contents(data: bytes) -> list:
    """The schemas, channels and messages of a chunk's decompressed records, in order; ValueError on damage."""
    return [parse(opcode, inner) for opcode, inner in inner_records(data)
            if opcode in (SCHEMA, CHANNEL, MESSAGE)]


def top_level_records(stream, start: int, end: int, wanted) -> Iterator[tuple[int, int, int]]:
    """(opcode, offset, length) of the top-level records in [start, end) of a seekable ``stream``,
    reading only record headers (bodies are skipped by seeking); stops at a footer or a record
    that does not fit.  ``wanted``: opcodes to yield."""
    position = start
    while position + RECORD_HEADER.size <= end:
        stream.seek(position)
        head = stream.read(RECORD_HEADER.size)
        if len(head) < RECORD_HEADER.size:
            return
        opcode, length = RECORD_HEADER.unpack(head)
        if position + RECORD_HEADER.size + length > end:
            raise ValueError(f"record at byte {position} overruns the file")
        if opcode in wanted:
            yield opcode, position, length
        if opcode == FOOTER:
            return
        position += RECORD_HEADER.size + length


def top_level_bodies(stream, start: int, end: int, wanted, headed=frozenset()) -> Iterator[tuple[int, int, bytes]]:
    """(opcode, offset, body) of the top-level records in [start, end) whose opcode is in ``wanted``,
    read front to back, and (opcode, offset, None) for those in ``headed`` (their bodies unread, as
    all others: skipped by seeking).  Stops at a footer; ValueError on a record that does not fit."""
    position = start
    stream.seek(position)
    while position + RECORD_HEADER.size <= end:
        head = stream.read(RECORD_HEADER.size)
        if len(head) < RECORD_HEADER.size:
            return
        opcode, length = RECORD_HEADER.unpack(head)
        body_start = position + RECORD_HEADER.size
        if body_start + length > end:
            raise ValueError(f"record at byte {position} overruns the file")
        if opcode in wanted:
            body = stream.read(length)
            if len(body) != length:
                raise ValueError(f"record at byte {position} cut short")
            yield opcode, position, body
        else:
            if opcode in headed:
                yield opcode, position, None
            stream.seek(body_start + length)
        if opcode == FOOTER:
            return
        position = body_start + length
