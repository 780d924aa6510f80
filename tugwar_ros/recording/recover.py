"""``tugwar recover``: rewrite a truncated or damaged MCAP recording into a valid, indexed file.

The input is scanned record by record.  A record is taken only if it is plausible: a known
opcode, a length that fits in the file, known fields that fit in that length (bytes after them
are unknown fields, ignored as the MCAP specification asks), and for a chunk a valid CRC of its
decompressed records (for an attachment, a valid CRC of the attachment, checked a piece at a
time).  A record of an unknown kind followed by a plausible record is skipped (``unknown_records``).
Where a record is not plausible (a length of 2^63, a zeroed chunk, a cut), the scan resynchronizes:
it looks for the next offset where a plausible record starts (the footer too) and goes on from
there, counting the bytes it skipped.  Every schema, channel, metadata record, intact attachment
and every message of every intact chunk or outside chunks is copied with every field (the header's
profile, and its library with " (recovered)"); damaged chunks and attachments are counted, never
copied.

The output is never the input (not even through a link), never a device or other non-regular
file, and an existing file is replaced only with ``force``; it is written to a temporary file in
the same directory and renamed into place once complete.
"""

from __future__ import annotations

import mmap
import os
import re
import stat
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import checked_path, replaced_file_mode
from tugwar_ros.recording import records, rosbag2
from tugwar_ros.recording.records import DamagedAttachment, decompressed_records, inner_records, parse
from tugwar_ros.recording.writer import MAGIC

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
    unknown_records: int = 0  # records of kinds this reader does not know (skipped, as the spec asks)
    skipped_bytes: int = 0  # bytes the scan passed over to resynchronize
    skipped_regions: int = 0
    had_footer: bool = False
    footer_damage: str = ""  # what was wrong with the footer found (its summary is rebuilt either way)
    stopped_at: int = 0
    file_size: int = 0
    reason: str = ""

    @property
    def complete(self) -> bool:
        """True if the input ended with a sound footer (its summary was there to be rebuilt)."""
        return self.had_footer and not self.footer_damage

    def state(self) -> str:
        """``it was complete``, ``its footer/summary was damaged (...)`` or ``it was cut short (...)``."""
        if self.footer_damage:
            return f"its footer/summary was damaged ({self.footer_damage}); the summary was rebuilt"
        return "it was complete" if self.had_footer else f"it was cut short ({self.reason})"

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


class _Scanner:
    """Plausible top-level records of a memory-mapped MCAP file, resynchronizing past damage."""

    def __init__(self, data, report: RecoveryReport, read_at):
        self.data = data
        self.size = len(data)
        self.report = report
        self.read_at = read_at  # (offset, size) -> bytes, by pread: an attachment's data is never mapped whole

    def _header_fits(self, position: int) -> bool:
        """A plausible record header (or the end of the file, or the closing magic) at ``position``."""
        if position == self.size or (position + len(MAGIC) == self.size and self.data[position:] == MAGIC):
            return True
        if position + 9 > self.size or self.data[position] not in records.KNOWN_OPCODES:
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
        if position + 9 + length > self.size:
            return None
        end = position + 9 + length
        if opcode not in records.KNOWN_OPCODES:  # a record kind this reader does not know: skipped, as the spec asks
            if strict or opcode == 0 or not self._header_fits(end):  # 0 (reserved) is what zeroed damage reads as
                return None
            self.report.unknown_records += 1
            return opcode, length, None
        if opcode == records.ATTACHMENT:  # its fields parsed and its CRC checked piece by piece, never held whole
            try:
                head = records.attachment_head(self.read_at, position + 9, length)
                records.check_attachment_crc(self.read_at, head)
            except DamagedAttachment:
                if not strict and self._header_fits(end):
                    self.report.damaged_attachments += 1
                    return opcode, length, None
                return None
            except Exception:  # noqa: BLE001 - fields that do not fit: not this record
                return None
            if strict and not self._header_fits(end):
                return None
            return opcode, length, head
        body = data[position + 9: end]
        if opcode == records.CHUNK:
            try:
                return opcode, length, decompressed_records(body)
            except Exception:  # noqa: BLE001 - zstd/lz4/struct errors: a damaged chunk
                if not strict and self._header_fits(end):  # the header is sound, its data is not
                    self.report.damaged_chunks += 1
                    return opcode, length, None
                return None
        if opcode in records.COPIED_KINDS:
            try:
                parsed = parse(opcode, body)
            except DamagedAttachment:
                if not strict and self._header_fits(end):
                    self.report.damaged_attachments += 1
                    return opcode, length, None
                return None
            except Exception:  # noqa: BLE001 - a body that does not parse: not this record
                return None
        else:
            parsed = None  # indexes, statistics, footer, data end: rebuilt, not copied
            known_size = {records.FOOTER: 20, records.DATA_END: 4}  # at least their known fields (more: unknown fields)
            if opcode in known_size and length < known_size[opcode]:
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
            if opcode == records.FOOTER:
                report.had_footer = True
                report.footer_damage = records.footer_problem(self.read_at, position - 9 - length,
                                                              self.data[position - length:position - length + 20])
                report.reason = f"damaged footer: {report.footer_damage}" if report.footer_damage else "complete file"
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


def _sync_file(path: Path) -> None:
    """Make the finished output durable (once, before the rename) rather than record by record."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


class RecoveryStopped(Exception):
    """``recover`` was asked to stop (a signal): nothing was written, the temporary file is gone."""


class _Copier:
    """Copies the records the scan finds into a new file: schemas when a channel needs them,
    channels once each, messages on known channels, metadata and attachments; counts them in
    the report.  The writer opens at the first record after the Header, whose profile and library
    the copy keeps."""

    def __init__(self, temporary: Path, report: RecoveryReport, read_at, writer_options: dict):
        self.temporary, self.report, self.read_at, self.writer_options = temporary, report, read_at, writer_options
        self.writer = None
        self.header = None
        self.schema_map: dict[int, int] = {}
        self.channel_map: dict[int, int] = {}
        self.pending_schemas: dict = {}

    def open_writer(self) -> None:
        from tugwar_ros.recording.writer import PROFILE, McapRecordingWriter

        if self.writer is not None:
            return
        header = self.header
        profile, library = (header.profile, header.library) if header is not None else (PROFILE, "tugwar_ros")
        # a ros2 file gets rosbag2's metadata record rebuilt with the counts it really holds; others get none.
        # No fsync per record (one per channel made a file of 60,000 channels take minutes): the temporary
        # is synced once, whole, before it is renamed into place
        self.writer = McapRecordingWriter(self.temporary, library=f"{library} (recovered)".lstrip(), profile=profile,
                                          rosbag2_metadata=profile == PROFILE, overwrite=True,  # its own temporary
                                          **{"fsync": False, **self.writer_options})

    def copy(self, opcode, record) -> None:
        if opcode == records.HEADER:
            if self.writer is None and self.header is None:
                self.header = record
            return
        self.open_writer()
        if opcode == records.SCHEMA:
            self.pending_schemas[record.id] = record
        elif opcode == records.CHANNEL:
            self.channel(record)
        elif opcode == records.MESSAGE:
            channel = self.channel_map.get(record.channel_id)
            if channel is None:
                self.report.orphan_messages += 1
                return
            self.writer.add_message(channel, record.log_time, record.publish_time, record.data, record.sequence)
            self.report.messages += 1
        elif opcode == records.METADATA:
            if record.name == rosbag2.METADATA_NAME and self.writer.rosbag2_metadata:
                return  # the recovered file gets its own, with the counts it really holds
            self.writer.add_metadata(record.name, dict(record.metadata))
            self.report.metadata += 1
        elif opcode == records.ATTACHMENT:
            self.attachment(record)

    def channel(self, record) -> None:
        if record.id in self.channel_map:
            return
        schema_id = 0
        if record.schema_id:
            if record.schema_id not in self.schema_map:
                schema = self.pending_schemas.get(record.schema_id)
                if schema is None:
                    return
                self.schema_map[record.schema_id] = self.writer.add_schema(schema.name, schema.encoding, schema.data)
            schema_id = self.schema_map[record.schema_id]
        self.channel_map[record.id] = self.writer.add_channel(record.topic, record.message_encoding, schema_id,
                                                              dict(record.metadata))
        self.report.channels += 1

    def attachment(self, record) -> None:
        if isinstance(record, records.AttachmentHead):  # top level: copied a piece at a time
            size, pieces = record.data_size, records.attachment_pieces(self.read_at, record)
        else:  # one found inside a chunk is already in memory
            size, pieces = len(record.data), [record.data]
        self.writer.add_attachment_pieces(record.name, record.media_type, record.create_time, record.log_time,
                                          size, pieces)
        self.report.attachments += 1

    def copy_chunk(self, chunk) -> None:
        try:
            contents = [(inner_opcode, parse(inner_opcode, inner)) for inner_opcode, inner in inner_records(chunk)
                        if inner_opcode in records.COPIED_KINDS]
        except Exception:  # noqa: BLE001 - a CRC-valid chunk whose records do not parse
            self.report.damaged_chunks += 1
            return
        self.report.chunks += 1
        for inner_opcode, record in contents:
            self.copy(inner_opcode, record)


def _mapped_source(source: Path) -> tuple[mmap.mmap, int]:
    """The source mapped read-only, and its size; one line if it is no MCAP file or an empty one."""
    with open(source, "rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        if stream.read(len(MAGIC)) != MAGIC:
            raise TugwarInputError(f"{source}: not an MCAP file (it does not start with the MCAP magic bytes)")
        if size <= len(MAGIC):
            raise TugwarInputError(f"{source}: nothing to recover (an MCAP file of {size} bytes)")
        return mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ), size


def _temporary_beside(destination: Path) -> Path:
    """An empty temporary file beside the output (renamed onto it at the end); a short prefix keeps
    its name legal."""
    try:
        descriptor, temporary_name = tempfile.mkstemp(prefix=f".{destination.name[:64]}.", suffix=".partial",
                                                      dir=destination.parent)
    except OSError as error:
        raise TugwarInputError(f"{destination}: cannot write ({error.strerror or error}); allowed: a path in a "
                               "writable directory") from None
    os.close(descriptor)
    return Path(temporary_name)


def recover(source, destination, *, force: bool = False, should_stop=None, **writer_options) -> RecoveryReport:
    """Rewrite ``source`` (truncated, killed mid-run, or with damaged records) into ``destination``.

    Returns what was copied and skipped; see the module docstring for the rules.  ``should_stop``
    (a callable) is asked between records; once it says True the work is abandoned, the temporary
    file removed and :class:`RecoveryStopped` raised.
    """
    source, destination = checked_path(source, "recording"), checked_path(destination, "output")
    _check_paths(source, destination, force)
    data, size = _mapped_source(source)
    report = RecoveryReport(file_size=size)
    try:
        temporary = _temporary_beside(destination)
    except BaseException:
        data.close()
        raise
    source_descriptor = os.open(source, os.O_RDONLY)

    def read_at(offset: int, size: int) -> bytes:
        return os.pread(source_descriptor, size, offset)

    copier = _Copier(temporary, report, read_at, writer_options)
    try:
        with data:
            for opcode, parsed in _Scanner(data, report, read_at).records():
                if should_stop is not None and should_stop():
                    raise RecoveryStopped()
                if parsed is None:
                    continue
                if opcode == records.CHUNK:
                    copier.copy_chunk(parsed)
                else:
                    copier.copy(opcode, parsed)
        if copier.writer is None and copier.header is None:
            raise TugwarInputError(f"{source}: nothing to recover (no readable MCAP record after the magic bytes)")
        copier.open_writer()  # a file of a header only (valid: no data) is copied as that
        copier.writer.close()
        _sync_file(temporary)
        os.chmod(temporary, replaced_file_mode(destination))  # not mkstemp's 0600
        os.replace(temporary, destination)
    except BaseException:
        if copier.writer is not None:
            copier.writer.abandon()
        temporary.unlink(missing_ok=True)
        raise
    finally:
        os.close(source_descriptor)
    return report
