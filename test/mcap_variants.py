"""MCAP files of every layout the format allows, with the records each was written from.

The record sets and feature switches follow the MCAP conformance suite (foxglove/mcap
``tests/conformance``: six inputs, ten switches, the same rules for which combinations make
sense).  Each record is serialized by the ``mcap`` library's record classes; the layout (chunk or
not, which indexes, which summary groups, padding) is assembled here by hand, since the library's
Writer cannot leave out a summary or add unknown trailing fields.  With ``pad`` every record but
Message (whose data runs to its end) and Footer (a fixed size at the end of the file) gets
unknown trailing bytes, inside the chunk too.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from mcap import records as mcap_records
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
CHUNKED, MESSAGE_INDEX, STATISTICS, REPEATED_SCHEMAS, REPEATED_CHANNELS = "ch", "mx", "st", "rsh", "rch"
ATTACHMENT_INDEX, METADATA_INDEX, CHUNK_INDEX, SUMMARY_OFFSETS, PADDING = "ax", "mdx", "chx", "sum", "pad"
FEATURES = (CHUNKED, MESSAGE_INDEX, STATISTICS, REPEATED_SCHEMAS, REPEATED_CHANNELS, ATTACHMENT_INDEX,
            METADATA_INDEX, CHUNK_INDEX, SUMMARY_OFFSETS, PADDING)
PAD = b"\xa5unknown-fields\x00"

_TEN_TIMES = (0, 2, 1, 3, 3, 5, 4, 7, 8, 9)  # out of log-time order on purpose, as in the suite
_SCHEMA = mcap_records.Schema(id=1, name="Example", encoding="c", data=bytes([4, 5, 6]))
_CHANNEL = mcap_records.Channel(id=1, topic="example", schema_id=1, message_encoding="a", metadata={"foo": "bar"})

INPUTS = {
    "NoData": [],
    "OneSchemalessMessage": [
        mcap_records.Channel(id=1, topic="example", schema_id=0, message_encoding="text", metadata={}),
        mcap_records.Message(channel_id=1, sequence=10, log_time=2, publish_time=1, data=bytes([1, 2, 3]))],
    "OneMessage": [_SCHEMA, _CHANNEL,
                   mcap_records.Message(channel_id=1, sequence=10, log_time=2, publish_time=1, data=bytes([1, 2, 3]))],
    "OneAttachment": [mcap_records.Attachment(name="myFile", media_type="application/octet-stream", log_time=2, create_time=1,
                                 data=bytes([1, 2, 3]))],
    "OneMetadata": [mcap_records.Metadata(name="myMetadata", metadata={"foo": "bar"})],
    "TenMessages": [_SCHEMA, _CHANNEL] + [
        mcap_records.Message(channel_id=1, sequence=index, log_time=time, publish_time=time, data=bytes([1, 2, 3]))
        for index, time in enumerate(_TEN_TIMES)],
}


@dataclass(frozen=True)
class Variant:
    name: str
    features: frozenset
    records: tuple
    compression: str = ""

    @property
    def indexed(self) -> bool:
        """Read through the summary's chunk index (log-time order) rather than front to back."""
        return CHUNK_INDEX in self.features


def sensible(features: frozenset, records) -> bool:
    """The suite's rules: a switch is only used where the records give it something to do."""
    kinds = {type(record) for record in records}
    if ATTACHMENT_INDEX in features and mcap_records.Attachment not in kinds:
        return False
    if METADATA_INDEX in features and mcap_records.Metadata not in kinds:
        return False
    if REPEATED_SCHEMAS in features and mcap_records.Schema not in kinds:
        return False
    if REPEATED_CHANNELS in features and mcap_records.Channel not in kinds:
        return False
    if not kinds & {mcap_records.Message, mcap_records.Channel, mcap_records.Schema} and features & {CHUNKED, CHUNK_INDEX, MESSAGE_INDEX}:
        return False
    if SUMMARY_OFFSETS in features and not features & {CHUNK_INDEX, REPEATED_SCHEMAS, REPEATED_CHANNELS,
                                                       METADATA_INDEX, ATTACHMENT_INDEX, STATISTICS}:
        return False
    return not (features & {CHUNK_INDEX, MESSAGE_INDEX} and CHUNKED not in features)


def variants(inputs=None, compression: str = ""):
    """Every sensible combination of the switches for every input record set."""
    for base, records in (inputs or INPUTS).items():
        for mask in range(1 << len(FEATURES)):
            features = frozenset(feature for bit, feature in enumerate(FEATURES) if mask >> bit & 1)
            if sensible(features, records):
                yield Variant("-".join([base, *sorted(features)]), features, tuple(records), compression)


def _serialized(record, pad: bool) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    raw = builder.end()
    if not pad or isinstance(record, (mcap_records.Message, mcap_records.Footer)):
        return raw
    opcode, length = struct.unpack_from("<BQ", raw)
    return struct.pack("<BQ", opcode, length + len(PAD)) + raw[9:] + PAD


def _compressed(data: bytes, compression: str) -> bytes:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress(data)
    return data


def generate(variant: Variant, header: mcap_records.Header | None = None) -> bytes:
    """The bytes of one variant's file."""
    features, pad = variant.features, PADDING in variant.features
    out = bytearray(MAGIC)

    def write(record) -> tuple[int, int]:
        offset = len(out)
        out.extend(_serialized(record, pad))
        return offset, len(out) - offset

    write(header or mcap_records.Header(profile="", library=""))
    chunk_records, message_positions = bytearray(), {}
    metadata_indexes, attachment_indexes, chunk_indexes = [], [], []
    messages = [record for record in variant.records if isinstance(record, mcap_records.Message)]
    counts: dict[int, int] = {}
    for record in variant.records:
        if isinstance(record, mcap_records.Message):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
        if isinstance(record, (mcap_records.Schema, mcap_records.Channel, mcap_records.Message)):
            if CHUNKED in features:
                if isinstance(record, mcap_records.Message):
                    message_positions.setdefault(record.channel_id, []).append((record.log_time, len(chunk_records)))
                chunk_records.extend(_serialized(record, pad))
            else:
                write(record)
        elif isinstance(record, mcap_records.Attachment):
            offset, length = write(record)
            if ATTACHMENT_INDEX in features:
                attachment_indexes.append(mcap_records.AttachmentIndex(
                    offset=offset, length=length, log_time=record.log_time, create_time=record.create_time,
                    data_size=len(record.data), name=record.name, media_type=record.media_type))
        elif isinstance(record, mcap_records.Metadata):
            offset, length = write(record)
            if METADATA_INDEX in features:
                metadata_indexes.append(mcap_records.MetadataIndex(offset=offset, length=length, name=record.name))
    start_time = min((message.log_time for message in messages), default=0)
    end_time = max((message.log_time for message in messages), default=0)
    if CHUNKED in features:
        records_bytes = bytes(chunk_records)
        data = _compressed(records_bytes, variant.compression)
        chunk_offset, chunk_length = write(mcap_records.Chunk(
            compression=variant.compression, data=data, message_start_time=start_time, message_end_time=end_time,
            uncompressed_crc=zlib.crc32(records_bytes), uncompressed_size=len(records_bytes)))
        index_offsets, index_length = {}, 0
        if MESSAGE_INDEX in features:
            for channel_id, entries in message_positions.items():
                index_offsets[channel_id], length = write(mcap_records.MessageIndex(channel_id=channel_id, records=entries))
                index_length += length
        if CHUNK_INDEX in features:
            chunk_indexes.append(mcap_records.ChunkIndex(
                chunk_start_offset=chunk_offset, chunk_length=chunk_length, compression=variant.compression,
                compressed_size=len(data), uncompressed_size=len(records_bytes), message_start_time=start_time,
                message_end_time=end_time, message_index_length=index_length, message_index_offsets=index_offsets))
    write(mcap_records.DataEnd(data_section_crc=zlib.crc32(out)))

    summary_start = len(out)
    groups = []

    def group(opcode: int, items) -> None:
        start = len(out)
        for item in items:
            write(item)
        if len(out) > start:
            groups.append(mcap_records.SummaryOffset(group_opcode=opcode, group_start=start, group_length=len(out) - start))

    group(Opcode.SCHEMA, [r for r in variant.records if isinstance(r, mcap_records.Schema)] if REPEATED_SCHEMAS in features else [])
    group(Opcode.CHANNEL, [r for r in variant.records if isinstance(r, mcap_records.Channel)] if REPEATED_CHANNELS in features else [])
    if STATISTICS in features:
        group(Opcode.STATISTICS, [mcap_records.Statistics(
            message_count=len(messages), schema_count=sum(isinstance(r, mcap_records.Schema) for r in variant.records),
            channel_count=sum(isinstance(r, mcap_records.Channel) for r in variant.records),
            attachment_count=sum(isinstance(r, mcap_records.Attachment) for r in variant.records),
            metadata_count=sum(isinstance(r, mcap_records.Metadata) for r in variant.records),
            chunk_count=int(CHUNKED in features), message_start_time=start_time, message_end_time=end_time,
            channel_message_counts=counts)])
    group(Opcode.METADATA_INDEX, metadata_indexes)
    group(Opcode.ATTACHMENT_INDEX, attachment_indexes)
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    has_summary = len(out) > summary_start
    summary_offset_start = 0
    if SUMMARY_OFFSETS in features:
        summary_offset_start = len(out)
        for offset in groups:
            write(offset)
    footer_start = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start if has_summary else 0, summary_offset_start)
    crc = zlib.crc32(footer_start, zlib.crc32(out[summary_start:]))
    write(mcap_records.Footer(summary_start=summary_start if has_summary else 0, summary_offset_start=summary_offset_start,
                 summary_crc=crc))
    out.extend(MAGIC)
    return bytes(out)


def expected_messages(variant: Variant) -> list[tuple]:
    """(topic, log time, publish time, data, sequence) in the order a reader yields them: log-time
    order through a chunk index (stable), file order otherwise."""
    channels = {record.id: record for record in variant.records if isinstance(record, mcap_records.Channel)}
    messages = [(channels[record.channel_id].topic, record.log_time, record.publish_time, bytes(record.data),
                 record.sequence) for record in variant.records if isinstance(record, mcap_records.Message)]
    return sorted(messages, key=lambda message: message[1]) if variant.indexed else messages
