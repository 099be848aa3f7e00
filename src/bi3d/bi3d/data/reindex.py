"""``bi3d_bag_reindex BAG...``: completes bags whose writer died, like ``ros2 bag reindex``.

A rosbag2 MCAP bag is readable only once its writer has closed it: the MCAP summary and
footer at the end of the file and ``metadata.yaml`` beside it are written last. After
``kill -9``, an OOM kill or a power loss the directory holds an MCAP without them (and no
metadata.yaml), which rosbags refuses. This tool scans such a file record by record from
the start, keeps every record that was written whole (chunks, and inside an uncompressed
chunk cut short, the message records written whole before the cut), stops at the first
record that is cut off or unreadable, and rewrites what it found as a complete bag
(rosbags' writer: chunks, summary, footer, metadata.yaml). The custom data (task, seed,
episode id ...) comes from the file ``BagWriter`` keeps beside an open bag
(``custom_data.unfinished.yaml``), else from the rosbag2 metadata record in the MCAP.

    bi3d_bag_reindex bags/20260101_120000/ep-3          # one bag
    bi3d_bag_reindex bags/20260101_120000               # every unfinished bag in a folder

Which messages survive a crash depends on how often the writer flushed: bi3d's recorder
flushes at least every ``flush_period`` s (``bi3d.data.bags.BagWriter``).

The result of each bag is a ``ReindexReport`` with a ``ReindexCode``; the scan's end is a
``ScanStop``. A bag another process is still writing (its writer holds an ``flock`` on the
MCAP) is left alone (``IN_USE``). The rewritten file replaces the original only after
rosbags has read it back with the expected message count; ``--keep-original`` keeps the
unfinished file as ``<name>.mcap.unfinished``.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import shutil
import sys
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from bi3d.data.bags import UNFINISHED_CUSTOM_DATA, bi3d_typestore

MAGIC = b"\x89MCAP0\r\n"
METADATA_FILE = "metadata.yaml"
WORK_DIR = ".reindex"  # inside the bag: the rewrite happens here, then moves into place
FOOTER_LENGTH = 1 + 8 + 20  # opcode, record length, summary_start + summary_offset + crc

# MCAP record opcodes (https://mcap.dev/spec) that the scan reads; others are skipped.
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
OP_METADATA, OP_DATA_END = 0x0C, 0x0F


class ReindexCode(IntEnum):
    """What ``reindex`` did with one bag (the CLI's exit code is 0 only for the first two)."""

    RECOVERED = 0  # an unfinished bag, rewritten complete
    ALREADY_COMPLETE = 1  # footer and metadata.yaml present: left as it was
    NO_MCAP = 2  # the path holds no .mcap file, or more than one
    NOT_MCAP = 3  # the file does not start with the MCAP magic
    IN_USE = 4  # a live writer holds the bag's lock: not touched
    FAILED = 5  # rewriting or reading back failed (disk full, ...): original kept


class ScanStop(IntEnum):
    """Where the record scan of an MCAP file ended."""

    DATA_END = 0  # the DataEnd record (or the footer): the data section is whole
    END_OF_FILE = 1  # the file ends exactly after a whole record
    TRUNCATED = 2  # the last record is cut off (a write the crash interrupted)
    CORRUPT = 3  # a record that does not parse (bad length, CRC, compression)


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str  # ros2msg | ros2idl
    data: str


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    channel_id: int
    log_time: int
    data: bytes
    end: int  # file offset just past the message's record (inside its chunk's bytes)


class _CorruptError(Exception):
    """A record whose fields do not parse."""


class _Fields:
    """Little-endian MCAP field reader over one record body; _CorruptError past its end."""

    def __init__(self, data: bytes | memoryview, pos: int = 0) -> None:
        self.data, self.pos = data, pos

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise _CorruptError(f"field of {n} bytes runs past its record")
        out = bytes(self.data[self.pos:self.pos + n])
        self.pos += n
        return out

    def uint(self, size: int) -> int:
        return int.from_bytes(self.take(size), "little")

    def string(self) -> str:
        try:
            return self.take(self.uint(4)).decode()
        except UnicodeDecodeError as err:
            raise _CorruptError(f"string is not UTF-8: {err}") from None

    def string_map(self) -> dict[str, str]:
        inner = _Fields(self.take(self.uint(4)))
        out = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            out[key] = inner.string()
        return out


@dataclass
class McapScan:
    """Every whole record of an MCAP file, in file order; ``messages()`` runs the scan.

    Afterwards ``stop`` says why it ended, ``good_bytes`` how far the whole records reach
    (the rest, ``dropped_bytes``, is the cut-off or unreadable record and anything after
    it) and ``detail`` names that record for people.
    """

    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    rosbag2_metadata_text: str = ""  # YAML, parsed on demand (rosbag2_metadata())
    orphans: int = 0  # messages whose channel record never came (not recoverable)
    stop: ScanStop | None = None
    good_bytes: int = 0
    size: int = 0
    detail: str = ""

    @property
    def dropped_bytes(self) -> int:
        return self.size - self.good_bytes

    def _end(self, stop: ScanStop, good: int, detail: str = "") -> None:
        self.stop, self.good_bytes, self.detail = stop, good, detail

    def messages(self, stream: BinaryIO | None = None) -> Iterator[Message]:
        """Yield every whole message record (channels and schemas are collected on the
        way, always before their first message). Never raises over the file's content.
        stream: read this (seekable, at its start) instead of opening ``path``."""
        if stream is not None:
            self.size = stream.seek(0, os.SEEK_END)
            stream.seek(0)
            yield from self._scan(stream)
            return
        with self.path.open("rb") as f:
            self.size = os.fstat(f.fileno()).st_size
            yield from self._scan(f)

    def _scan(self, f: BinaryIO) -> Iterator[Message]:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            # A file cut inside its magic is an MCAP that got no record written.
            stop = ScanStop.TRUNCATED if MAGIC.startswith(head) else ScanStop.CORRUPT
            self._end(stop, 0, "no MCAP magic" if stop == ScanStop.CORRUPT else
                      "the magic cut off")
            return
        pos = len(MAGIC)
        while True:
            header = f.read(9)
            if not header:
                self._end(ScanStop.END_OF_FILE, pos)
                return
            if len(header) < 9:
                self._end(ScanStop.TRUNCATED, pos, f"record header at byte {pos} cut off")
                return
            op, length = header[0], int.from_bytes(header[1:], "little")
            available = self.size - pos - 9
            if length > available:
                if op == OP_CHUNK:  # what of the chunk reached the disk may hold messages
                    yield from self._chunk(f.read(available), pos, whole=False)
                self._end(ScanStop.TRUNCATED, pos,
                          f"record 0x{op:02x} at byte {pos} cut off "
                          f"({available} of {length} bytes)")
                return
            body = f.read(length)
            try:
                if op == OP_CHUNK:
                    yield from self._chunk(body, pos, whole=True)
                elif op in (OP_DATA_END, OP_FOOTER):
                    self._end(ScanStop.DATA_END, pos)
                    return
                else:
                    message = self._record(op, body, pos + 9 + length)
                    if message is not None:
                        yield message
            except _CorruptError as err:
                self._end(ScanStop.CORRUPT, pos, f"record 0x{op:02x} at byte {pos}: {err}")
                return
            pos += 9 + length

    def _record(self, op: int, body: bytes, end: int) -> Message | None:
        """Parse one schema, channel, message or metadata record; None unless a message."""
        r = _Fields(body)
        if op == OP_SCHEMA:
            schema = Schema(r.uint(2), r.string(), r.string(), r.take(r.uint(4)).decode(
                errors="replace"))
            self.schemas.setdefault(schema.id, schema)
        elif op == OP_CHANNEL:
            channel = Channel(r.uint(2), r.uint(2), r.string(), r.string(), r.string_map())
            self.channels.setdefault(channel.id, channel)
        elif op == OP_MESSAGE:
            channel_id, _sequence, log_time, _publish = r.uint(2), r.uint(4), r.uint(8), r.uint(8)
            if channel_id not in self.channels:
                self.orphans += 1
                return None
            return Message(channel_id, log_time, bytes(body[r.pos:]), end)
        elif op == OP_METADATA:
            name, values = r.string(), r.string_map()
            if name == "rosbag2" and "serialized_metadata" in values:
                self.rosbag2_metadata_text = values["serialized_metadata"]
        return None

    def rosbag2_metadata(self) -> dict[str, Any]:
        """The bag information a closed rosbag2 MCAP carries in its metadata record (as in
        metadata.yaml); empty if none was found or it does not parse."""
        try:
            info = yaml.safe_load(self.rosbag2_metadata_text)
        except yaml.YAMLError:
            return {}
        return info if isinstance(info, dict) else {}

    def _chunk(self, body: bytes, pos: int, whole: bool) -> Iterator[Message]:
        """Messages of a chunk record at ``pos``. A whole chunk must parse and decompress
        (else _CorruptError); of a cut-off one, the whole records at its start are kept when it
        is uncompressed (its bytes are the records), nothing when it is compressed."""
        r = _Fields(body)
        try:
            r.take(16)  # message start and end time
            uncompressed_size, crc = r.uint(8), r.uint(4)
            compression = r.string()
            records_length = r.uint(8)
        except _CorruptError:
            if whole:
                raise
            return
        start = pos + 9 + r.pos  # file offset of the chunk's records
        records = memoryview(body)[r.pos:]
        if whole:
            if records_length != len(records):
                raise _CorruptError(f"chunk records of {records_length} bytes in a record "
                               f"that holds {len(records)}")
            records = _decompress(bytes(records), compression, uncompressed_size)
            if crc and zlib.crc32(records) != crc:
                raise _CorruptError("chunk CRC mismatch")
        elif compression:
            return
        offset = 0
        while offset + 9 <= len(records):
            op = records[offset]
            length = int.from_bytes(records[offset + 1:offset + 9], "little")
            if offset + 9 + length > len(records):
                if whole:
                    raise _CorruptError(f"record 0x{op:02x} inside the chunk runs past it")
                return
            end = start + offset + 9 + length if not compression else pos + 9 + len(body)
            message = self._record(op, records[offset + 9:offset + 9 + length], end)
            if message is not None:
                yield message
            offset += 9 + length
        if whole and offset != len(records):
            raise _CorruptError("chunk ends inside a record header")


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    try:
        if compression == "":
            out = data
        elif compression == "zstd":
            if sys.version_info >= (3, 14):
                from compression import zstd
            else:
                from backports import zstd
            out = zstd.decompress(data)
        elif compression == "lz4":
            import lz4.frame

            out = lz4.frame.decompress(data)
        else:
            raise _CorruptError(f"chunk compression {compression!r} is not supported")
    except _CorruptError:
        raise
    except Exception as err:  # each codec raises its own error type on bad input
        raise _CorruptError(f"{compression} chunk does not decompress: {err}") from None
    if len(out) != size:
        raise _CorruptError(f"chunk decompresses to {len(out)} bytes, header says {size}")
    return out


@dataclass
class ReindexReport:
    """The outcome for one bag: ``code``, what was recovered and what was dropped."""

    path: Path
    code: ReindexCode
    messages: int = 0  # recovered and written into the rewritten bag
    topics: dict[str, int] = field(default_factory=dict)
    stop: ScanStop | None = None
    dropped_bytes: int = 0  # the cut-off or unreadable record and anything after it
    orphans: int = 0  # message records without a channel, or of a channel not rewritable
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.code in (ReindexCode.RECOVERED, ReindexCode.ALREADY_COMPLETE)

    def describe(self) -> str:
        """One line for people (logs, the CLI)."""
        if self.code != ReindexCode.RECOVERED:
            return f"{self.path}: {self.code.name}" + (f" ({self.detail})" if self.detail else "")
        assert self.stop is not None
        text = f"{self.path}: RECOVERED {self.messages} messages on {len(self.topics)} topics"
        if self.dropped_bytes:
            text += f"; dropped {self.dropped_bytes} bytes ({self.stop.name}: {self.detail})"
        if self.orphans:
            text += f"; {self.orphans} messages without a usable channel dropped"
        return text


def mcap_file(bag: Path) -> Path | None:
    """The bag's one ``.mcap`` file, None if it has none or several."""
    files = sorted(bag.glob("*.mcap"))
    return files[0] if len(files) == 1 else None


def is_complete(bag: Path) -> bool:
    """metadata.yaml is there and the MCAP ends in a footer and the magic."""
    mcap = mcap_file(bag)
    if mcap is None or not (bag / METADATA_FILE).is_file():
        return False
    with mcap.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < len(MAGIC) * 2 + FOOTER_LENGTH:
            return False
        f.seek(size - len(MAGIC) - FOOTER_LENGTH)
        tail = f.read()
    return (tail[-len(MAGIC):] == MAGIC and tail[0] == OP_FOOTER
            and int.from_bytes(tail[1:9], "little") == FOOTER_LENGTH - 9)


def _read_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None


def _custom_data(bag: Path, scan: McapScan) -> dict[str, str]:
    """Custom data from, in rising priority: an old metadata.yaml, the MCAP's rosbag2
    metadata record, the writer's unfinished-bag file."""
    out: dict[str, str] = {}
    old = _read_yaml(bag / METADATA_FILE)
    sources = [old.get("rosbag2_bagfile_information") if isinstance(old, dict) else None,
               scan.rosbag2_metadata(), None]
    side = _read_yaml(bag / UNFINISHED_CUSTOM_DATA)
    sources[2] = {"custom_data": side} if isinstance(side, dict) else None
    for source in sources:
        data = source.get("custom_data") if isinstance(source, dict) else None
        if isinstance(data, dict):
            out.update({str(k): str(v) for k, v in data.items()})
    return out


def _type_hash(schema: Schema) -> str:
    """RIHS01 hash of a schema's type, computed from the definition in the file (which
    holds every nested type), else from the bi3d typestore; ValueError if neither can."""
    try:
        parse = get_types_from_idl if schema.encoding == "ros2idl" else get_types_from_msg
        types = (parse(schema.data) if schema.encoding == "ros2idl"
                 else parse(schema.data, schema.name))
        store = get_typestore(Stores.EMPTY)
        store.register(types)
        return store.hash_rihs01(schema.name)
    except Exception:  # any parse failure: try the shipped definitions
        try:
            return bi3d_typestore().hash_rihs01(schema.name)
        except Exception as err:
            raise ValueError(f"cannot hash type {schema.name!r}: {err}") from None


class _Rewriter:
    """Adds the scanned channels to a rosbags writer as their first message arrives."""

    def __init__(self, writer: Writer, scan: McapScan) -> None:
        self.writer, self.scan = writer, scan
        self.connections: dict[int, Any] = {}  # channel id -> connection (None: unusable)
        self.topics: dict[str, int] = {}
        self.messages = 0
        self.unusable = 0

    def _connection(self, channel_id: int) -> Any:
        if channel_id in self.connections:
            return self.connections[channel_id]
        channel = self.scan.channels[channel_id]
        schema = self.scan.schemas.get(channel.schema_id)
        conn = None
        if schema is not None:
            try:
                qos = parse_qos(channel.metadata.get("offered_qos_profiles", ""))
            except Exception:  # QoS is informational: keep the messages
                qos = []
            try:
                conn = self.writer.add_connection(
                    channel.topic, schema.name, msgdef=schema.data,
                    rihs01=_type_hash(schema), serialization_format=channel.message_encoding,
                    offered_qos_profiles=qos)
            except ValueError:
                conn = None
            except Exception:  # e.g. the same topic+type under two ids
                conn = next((c for c in self.writer.connections if c.topic == channel.topic
                             and c.msgtype == schema.name), None)
        self.connections[channel_id] = conn
        return conn

    def write(self, message: Message) -> None:
        conn = self._connection(message.channel_id)
        if conn is None:
            self.unusable += 1
            return
        self.writer.write(conn, message.log_time, message.data)
        self.messages += 1
        self.topics[conn.topic] = self.topics.get(conn.topic, 0) + 1


def reindex(bag: Path | str, keep_original: bool = False, force: bool = False) -> ReindexReport:
    """Make ``bag`` (a rosbag2 directory with one MCAP) complete; see the module doc.

    force: rewrite a bag that is already complete too. Never raises over the bag's
    content; OS errors while rewriting give ``FAILED`` with the original untouched.
    """
    bag = Path(bag)
    mcap = mcap_file(bag) if bag.is_dir() else None
    if mcap is None:
        return ReindexReport(bag, ReindexCode.NO_MCAP, detail="no single .mcap file in it")
    if not force and is_complete(bag):
        return ReindexReport(bag, ReindexCode.ALREADY_COMPLETE)
    with mcap.open("rb") as locked:
        try:
            fcntl.flock(locked.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return ReindexReport(bag, ReindexCode.IN_USE,
                                 detail="a writer still has the bag open")
        return _rewrite(bag, mcap, keep_original)


def _rewrite(bag: Path, mcap: Path, keep_original: bool) -> ReindexReport:
    work = bag / WORK_DIR
    shutil.rmtree(work, ignore_errors=True)  # a rewrite that died half-way
    scan = McapScan(mcap)
    new_bag = work / bag.name
    try:
        messages = scan.messages()
        first = next(messages, None)
        if scan.stop == ScanStop.CORRUPT and scan.good_bytes == 0 and first is None:
            return ReindexReport(bag, ReindexCode.NOT_MCAP, stop=scan.stop,
                                 dropped_bytes=scan.dropped_bytes, detail=scan.detail)
        writer = Writer(new_bag, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        rewriter = _Rewriter(writer, scan)
        try:
            if first is not None:
                rewriter.write(first)
            for message in messages:
                rewriter.write(message)
            assert scan.stop is not None
            custom = _custom_data(bag, scan)
            custom["reindexed"] = (f"bi3d_bag_reindex: {rewriter.messages} messages, "
                                   f"{scan.dropped_bytes} bytes dropped ({scan.stop.name})")
            for key, value in custom.items():
                writer.set_custom_data(key, value)
        finally:
            writer.close()
        with Reader(new_bag) as reader:  # read back before replacing anything
            if reader.message_count != rewriter.messages:
                raise OSError(f"the rewritten bag reads back {reader.message_count} "
                              f"messages, not {rewriter.messages}")
        target = bag / f"{bag.name}.mcap"
        if keep_original:
            keep = mcap.with_name(mcap.name + ".unfinished")
            keep.unlink(missing_ok=True)
            os.link(mcap, keep)
        os.replace(new_bag / f"{bag.name}.mcap", target)  # the MCAP first: if this dies
        if mcap != target:  # here, a complete MCAP without metadata is reindexed again
            mcap.unlink()
        os.replace(new_bag / METADATA_FILE, bag / METADATA_FILE)
        (bag / UNFINISHED_CUSTOM_DATA).unlink(missing_ok=True)
    except Exception as err:  # disk full, permissions, a rosbags refusal
        return ReindexReport(bag, ReindexCode.FAILED, stop=scan.stop,
                             detail=f"{type(err).__name__}: {err}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return ReindexReport(bag, ReindexCode.RECOVERED, rewriter.messages, rewriter.topics,
                         scan.stop, scan.dropped_bytes, scan.orphans + rewriter.unusable,
                         scan.detail)


def candidate_bags(path: Path) -> list[Path]:
    """``path`` if it is a bag (holds a .mcap), else its sub-directories that are."""
    if any(path.glob("*.mcap")) or not path.is_dir():
        return [path]
    return sorted(d for d in path.iterdir() if d.is_dir() and any(d.glob("*.mcap")))


def reindex_unfinished(folder: Path | str) -> list[ReindexReport]:
    """Reindex every unfinished bag in ``folder`` (complete ones are not reported)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    reports = []
    for bag in candidate_bags(folder):
        if not is_complete(bag):
            reports.append(reindex(bag))
    return reports


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bags", nargs="+", type=Path,
                        help="bag directories, or folders of bags")
    parser.add_argument("--keep-original", action="store_true",
                        help="keep the unfinished MCAP as <name>.mcap.unfinished")
    parser.add_argument("--force", action="store_true",
                        help="rewrite complete bags too (e.g. to regenerate metadata.yaml)")
    args = parser.parse_args(argv)
    failed = 0
    for path in args.bags:
        bags = candidate_bags(path)
        if not bags:
            print(f"{path}: {ReindexCode.NO_MCAP.name} (no bags in it)", file=sys.stderr)
            failed += 1
        for bag in bags:
            report = reindex(bag, keep_original=args.keep_original, force=args.force)
            print(report.describe(), file=sys.stdout if report.ok else sys.stderr)
            failed += not report.ok
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
