"""Every layout of the MCAP conformance suite (416 variants, generated in mcap_variants.py), each
checked against the records it was written from: reader, summary counts, metadata, attachments,
recover and the report's summary."""

import sys
from pathlib import Path

import pytest

from tugwar_ros.recording import reader
from tugwar_ros.recording.recover import recover

sys.path.insert(0, str(Path(__file__).parent))
import mcap_variants as variants  # noqa: E402
from mcap.records import Attachment, Channel, Message, Metadata, Schema  # noqa: E402

ALL = list(variants.variants())
COMPRESSED = [variant for compression in ("zstd", "lz4") for variant in variants.variants(compression=compression)
              if variant.name.startswith("TenMessages") and variants.CHUNKED in variant.features]


def written(tmp_path, variant) -> Path:
    path = tmp_path / f"{variant.name}.mcap"
    path.write_bytes(variants.generate(variant))
    return path


def read_all(path) -> list[tuple]:
    return [(m.topic, m.log_time, m.publish_time, m.data, m.sequence) for m in reader.iter_messages(path)]


def expected_source(variant) -> reader.CountSource:
    if variants.STATISTICS in variant.features:
        return reader.CountSource.STATISTICS
    if {variants.CHUNK_INDEX, variants.MESSAGE_INDEX} <= variant.features:
        return reader.CountSource.MESSAGE_INDEXES
    return reader.CountSource.SCAN


def of(variant, kind) -> list:
    return [record for record in variant.records if isinstance(record, kind)]


@pytest.mark.parametrize("variant", ALL + COMPRESSED, ids=lambda variant: f"{variant.name}.{variant.compression}")
def test_variant_reads_exactly(tmp_path, variant):
    path = written(tmp_path, variant)
    assert read_all(path) == variants.expected_messages(variant)
    topics = {channel.topic for channel in of(variant, Channel)}
    if topics:  # a topic filter, by the name as recorded
        assert read_all(path) == [m for m in variants.expected_messages(variant) if m[0] in topics]
        assert list(reader.iter_messages(path, topics=["other"])) == []
    messages = of(variant, Message)
    summary = reader.read_summary(path)
    assert summary.count_source == expected_source(variant)
    assert summary.message_count == len(messages)
    schemas = {schema.id: schema for schema in of(variant, Schema)}
    assert [(t.topic, t.type_name, t.message_encoding, t.message_count) for t in summary.topics] == [
        (c.topic, schemas[c.schema_id].name if c.schema_id else "", c.message_encoding,
         sum(m.channel_id == c.id for m in messages)) for c in of(variant, Channel)]
    if messages:
        assert (summary.start_time, summary.end_time) == (min(m.log_time for m in messages),
                                                          max(m.log_time for m in messages))
    assert summary.metadata_names == [record.name for record in of(variant, Metadata)]
    assert summary.attachment_names == [record.name for record in of(variant, Attachment)]
    assert reader.read_metadata(path) == {record.name: record.metadata for record in of(variant, Metadata)}
    assert reader.read_attachments(path) == {record.name: record.data for record in of(variant, Attachment)}


def _records_of(path) -> dict:
    """Every record of a file as the mcap library's stream reader sees it, by kind (a schema or
    channel that the summary repeats counted once)."""
    from mcap.records import Header
    from mcap.stream_reader import StreamReader

    found = {kind: [] for kind in (Header, Schema, Channel, Message, Attachment, Metadata)}
    seen = set()
    for record in StreamReader(str(path)).records:
        if isinstance(record, (Schema, Channel)):
            if (type(record), record.id) in seen:
                continue
            seen.add((type(record), record.id))
        if type(record) in found:
            found[type(record)].append(record)
    return found


@pytest.mark.parametrize("variant", ALL, ids=lambda variant: variant.name)
def test_variant_recovers_whole(tmp_path, variant):
    """An intact file of any layout: 'complete', nothing unreadable, every record and field kept."""
    from mcap.records import Header

    path = written(tmp_path, variant)
    out = tmp_path / "out.mcap"
    report = recover(path, out)
    assert (report.had_footer, report.damage(), report.skipped_bytes) == (True, "", 0)
    assert report.messages == len(of(variant, Message))
    assert report.channels == len(of(variant, Channel))
    assert (report.metadata, report.attachments) == (len(of(variant, Metadata)), len(of(variant, Attachment)))
    copied = _records_of(out)
    assert [(h.profile, h.library) for h in copied[Header]] == [("", "(recovered)")]
    assert [(s.name, s.encoding, s.data) for s in copied[Schema]] == [
        (s.name, s.encoding, s.data) for s in of(variant, Schema)]
    assert [(c.topic, c.message_encoding, c.metadata, bool(c.schema_id)) for c in copied[Channel]] == [
        (c.topic, c.message_encoding, c.metadata, bool(c.schema_id)) for c in of(variant, Channel)]
    def fields(message):
        return message.log_time, message.publish_time, message.sequence, message.data

    assert sorted(map(fields, copied[Message])) == sorted(map(fields, of(variant, Message)))
    assert copied[Metadata] == of(variant, Metadata)
    assert copied[Attachment] == of(variant, Attachment)  # log_time and create_time kept
    assert read_all(out) == sorted(variants.expected_messages(variant), key=lambda m: m[1])


@pytest.mark.parametrize("variant", [v for v in ALL if v.name.startswith("TenMessages")][::7], ids=lambda v: v.name)
def test_report_names_the_count_source(tmp_path, variant):
    from tugwar_ros.report.summary import summary_text

    text = summary_text(reader.read_summary(written(tmp_path, variant)))
    assert "Messages:          10 (from " + expected_source(variant).value + ")" in text
    assert "  example |  | count 10" not in text and "  example | Example | count 10" in text
