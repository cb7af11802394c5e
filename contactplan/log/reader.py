"""Read run.mcap files, finished or not, and repair unfinished ones.

mcap's default reader seeks to the summary at the end of the file, which a killed process never
wrote. This reader scans the file front to back instead and keeps every *complete* record: a
truncated tail (a half-written chunk) ends the scan without an error, and `inspect_log` says how
much was recovered. The record layout is the MCAP spec's; record bodies are parsed with the
`mcap` package's record classes, message records (the hot path) directly.
"""

from __future__ import annotations

import heapq
import io
import itertools
import os
import struct
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import orjson
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Metadata, Schema
from mcap.writer import Writer

MAGIC = bytes([0x89, ord("M"), ord("C"), ord("A"), ord("P"), ord("0"), 0x0D, 0x0A])
_RECORD_PREFIX = struct.Struct("<BQ")  # opcode, body length
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


class LogFormatError(ValueError):
    """The file is not an MCAP file."""


class LoggedMessage(NamedTuple):
    topic: str
    log_time_s: float
    message: dict[str, Any]


@dataclass(frozen=True)
class LoggedAttachment:
    name: str
    media_type: str
    data: bytes
    log_time_s: float


@dataclass
class LogInfo:
    """What a scan found: `finished` is False for a file whose writer never called finish()."""

    path: str
    file_bytes: int = 0
    valid_bytes: int = 0  # length of the prefix made of complete, sound records
    finished: bool = False
    chunks: int = 0
    messages: int = 0
    topics: Counter[str] = field(default_factory=Counter)
    attachments: int = 0
    metadata: int = 0
    problem: str | None = None  # why the scan stopped early, if it did
    header: Header | None = None

    @property
    def truncated(self) -> bool:
        return not self.finished


class _RawMessage(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


def _body_stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk size does not match its header")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _message(body: bytes | memoryview) -> _RawMessage:
    channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(body)
    return _RawMessage(channel_id, sequence, log_time, publish_time, bytes(body[22:]))


def _chunk_records(data: bytes) -> Iterator[Schema | Channel | _RawMessage]:
    view = memoryview(data)
    pos = 0
    while pos < len(data):
        opcode, length = _RECORD_PREFIX.unpack_from(data, pos)
        start = pos + _RECORD_PREFIX.size
        end = start + length
        if end > len(data):
            raise ValueError("record overruns its chunk")
        if opcode == Opcode.MESSAGE:
            yield _message(view[start:end])
        elif opcode == Opcode.SCHEMA:
            yield Schema.read(_body_stream(data[start:end]))
        elif opcode == Opcode.CHANNEL:
            yield Channel.read(_body_stream(data[start:end]))
        pos = end


Record = Header | Schema | Channel | _RawMessage | Chunk | Attachment | Metadata


def _parse(opcode: int, body: bytes) -> Iterator[Record]:
    """The records of one complete top-level record (a chunk yields itself then its content)."""
    if opcode == Opcode.MESSAGE:
        yield _message(body)
    elif opcode == Opcode.CHUNK:
        chunk = Chunk.read(_body_stream(body))
        inner = list(_chunk_records(_decompress(chunk)))  # whole chunk or nothing
        yield chunk
        yield from inner
    elif opcode == Opcode.SCHEMA:
        yield Schema.read(_body_stream(body))
    elif opcode == Opcode.CHANNEL:
        yield Channel.read(_body_stream(body))
    elif opcode == Opcode.ATTACHMENT:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc and zlib.crc32(body[:-4]) != crc:
            raise ValueError("attachment CRC mismatch")
        yield Attachment.read(_body_stream(body))
    elif opcode == Opcode.METADATA:
        yield Metadata.read(_body_stream(body))
    elif opcode == Opcode.HEADER:
        yield Header.read(_body_stream(body))


def _scan(path: str | os.PathLike[str], info: LogInfo) -> Iterator[Record]:
    """Complete records of the data section in file order; fills `info` as it goes."""
    with open(path, "rb") as f:
        info.file_bytes = os.fstat(f.fileno()).st_size
        magic = f.read(len(MAGIC))
        if magic != MAGIC[: len(magic)]:
            raise LogFormatError(f"{info.path}: not an MCAP file")
        if len(magic) < len(MAGIC):
            info.problem = "file ends inside the magic bytes"
            return
        offset = info.valid_bytes = len(MAGIC)
        in_data_section = True
        while True:
            prefix = f.read(_RECORD_PREFIX.size)
            if len(prefix) < _RECORD_PREFIX.size:
                info.problem = "file ends without a footer (writer did not finish)"
                return
            opcode, length = _RECORD_PREFIX.unpack(prefix)
            if offset + _RECORD_PREFIX.size + length > info.file_bytes:
                info.problem = f"incomplete record (opcode {opcode:#04x}) at byte {offset}"
                return
            body = f.read(length)
            if opcode == Opcode.FOOTER:
                info.finished = f.read(len(MAGIC)) == MAGIC
                if not info.finished:
                    info.problem = "footer is not followed by the closing magic bytes"
                else:
                    info.valid_bytes = info.file_bytes
                return
            if opcode == Opcode.DATA_END:
                in_data_section = False  # the summary only repeats what was read
            elif in_data_section:
                try:
                    records = list(_parse(opcode, body))
                except Exception as error:  # corrupt record: keep what came before it
                    info.problem = f"corrupt record ({opcode:#04x}) at byte {offset}: {error}"
                    return
                yield from records
            offset += _RECORD_PREFIX.size + length
            info.valid_bytes = offset


Event = Schema | Channel | tuple[Channel, _RawMessage] | Chunk | Attachment | Metadata


def _events(path: str | os.PathLike[str], info: LogInfo) -> Iterator[Event]:
    """Records in file order, each message paired with its channel; counts into `info`."""
    channels: dict[int, Channel] = {}
    for record in _scan(path, info):
        if isinstance(record, _RawMessage):
            channel = channels.get(record.channel_id)
            if channel is None:
                info.problem = f"message on unknown channel {record.channel_id}"
                return
            info.messages += 1
            info.topics[channel.topic] += 1
            yield channel, record
            continue
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Chunk):
            info.chunks += 1
        elif isinstance(record, Attachment):
            info.attachments += 1
        elif isinstance(record, Metadata):
            info.metadata += 1
        elif isinstance(record, Header):
            info.header = record
            continue
        yield record


def _decode(channel: Channel, data: bytes) -> dict[str, Any]:
    if channel.message_encoding != "json":
        raise ValueError(
            f"{channel.topic}: message encoding {channel.message_encoding!r}, expected json"
        )
    return orjson.loads(data)


class LogPass:
    """One scan of a log: `messages()` yields its messages (of `topics`, or all) in log-time
    order, and fills, as the scan goes, `info` (what `inspect_log` says), `metadata` (by
    name, a later record of the same name wins) and `attachments` (in file order). A reader
    that wants all of them (the replay) scans the file once instead of once each.

    Message order is exact when chunks start at non-decreasing times, which `RunLogger`
    guarantees for non-decreasing simulated time; ties keep file order. Memory holds about
    two chunks (plus the attachments).
    """

    def __init__(self, path: str | os.PathLike[str],
                 topics: str | Iterable[str] | None = None) -> None:
        self.path = path
        self.wanted = None if topics is None else {topics} if isinstance(topics, str) \
            else set(topics)
        self.info = LogInfo(os.fspath(path))
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[LoggedAttachment] = []

    def messages(self) -> Iterator[LoggedMessage]:
        pending: list[tuple[int, int, str, bytes, Channel]] = []
        counter = 0
        wanted = self.wanted

        def release(before_ns: int | None) -> Iterator[LoggedMessage]:
            while pending and (before_ns is None or pending[0][0] < before_ns):
                log_time, _, topic, data, channel = heapq.heappop(pending)
                yield LoggedMessage(topic, log_time / 1e9, _decode(channel, data))

        for event in _events(self.path, self.info):
            if isinstance(event, tuple):
                channel, raw = event
                if wanted is None or channel.topic in wanted:
                    heapq.heappush(pending, (raw.log_time, counter, channel.topic, raw.data,
                                             channel))
                    counter += 1
            elif isinstance(event, Chunk):
                # Later chunks start no earlier than this one: what precedes its start is final.
                yield from release(event.message_start_time)
            elif isinstance(event, Attachment):
                self.attachments.append(LoggedAttachment(event.name, event.media_type,
                                                         event.data, event.log_time / 1e9))
            elif isinstance(event, Metadata):
                self.metadata[event.name] = event.metadata
        yield from release(None)

    def run(self) -> LogPass:
        """Scan to the end without keeping any message (for info, metadata, attachments)."""
        self.wanted = set()
        for _ in self.messages():
            pass
        return self


def inspect_log(path: str | os.PathLike[str]) -> LogInfo:
    """Scan the whole file: finished or not, how much is recoverable, messages per topic."""
    return LogPass(path).run().info


def read_messages(
    path: str | os.PathLike[str], topics: str | Iterable[str] | None = None
) -> Iterator[LoggedMessage]:
    """(topic, log_time_s, message) of every recoverable message, in log-time order
    (`LogPass`)."""
    return LogPass(path, topics).messages()


def read_attachments(path: str | os.PathLike[str]) -> list[LoggedAttachment]:
    """Every complete attachment (task, robot, environment files, plan)."""
    return LogPass(path).run().attachments


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Every complete metadata record, by name (a later record of the same name wins)."""
    return LogPass(path).run().metadata


def repair(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str]) -> LogInfo:
    """Write a finished, indexed copy of everything recoverable from `in_path`.

    Messages keep their log time, publish time, sequence and bytes; schemas, channels,
    attachments and metadata are copied. Returns what the scan of `in_path` found.
    """
    if os.path.exists(out_path) and os.path.samefile(in_path, out_path):
        raise ValueError("repair needs a separate output file")
    info = LogInfo(os.fspath(in_path))
    events = _events(in_path, info)
    first = next(events, None)  # the scan reads the header record first
    schemas: dict[int, Schema] = {}
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}
    with open(out_path, "wb") as out:
        writer = Writer(out)
        if info.header is None:
            writer.start()
        else:
            writer.start(profile=info.header.profile, library=info.header.library)
        for event in itertools.chain([] if first is None else [first], events):
            if isinstance(event, Schema):
                schemas[event.id] = event
            elif isinstance(event, Channel):
                if event.id in new_channel:
                    continue
                schema = schemas.get(event.schema_id)
                if schema is not None and schema.id not in new_schema:
                    new_schema[schema.id] = writer.register_schema(
                        schema.name, schema.encoding, schema.data
                    )
                schema_id = 0 if schema is None else new_schema[schema.id]
                new_channel[event.id] = writer.register_channel(
                    event.topic, event.message_encoding, schema_id, dict(event.metadata)
                )
            elif isinstance(event, tuple):
                channel, raw = event
                writer.add_message(
                    new_channel[channel.id], raw.log_time, raw.data, raw.publish_time, raw.sequence
                )
            elif isinstance(event, Attachment):
                writer.add_attachment(
                    event.create_time, event.log_time, event.name, event.media_type, event.data
                )
            elif isinstance(event, Metadata):
                writer.add_metadata(event.name, event.metadata)
        writer.finish()
    return info
