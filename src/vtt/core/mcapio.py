"""MCAP files, written as a stream that survives a kill, read back, and recovered.

MCAP (https://mcap.dev/spec) is a sequence of records (opcode, length, content)
between two magic strings. :class:`McapWriter` writes the header, every schema,
channel and metadata record straight into the file when it is declared, and
messages in chunks (zstd-compressed, each followed by its message indexes), closed
after ``chunk_seconds`` of message time (or of wall time, whichever comes first;
never between two messages of the same time) and flushed at once: a process
killed with SIGKILL loses at most that much data, and every chunk before it reads
with any streaming MCAP reader. :meth:`finish`
adds the data-end record, the summary (schemas, channels, statistics, chunk and
metadata indexes, summary offsets) and the footer that make a finished,
indexed file.

:func:`read_records` reads a file in order, finished or cut short, stopping at
the first incomplete record; :func:`recover` rewrites what it finds as a finished
file.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from vtt.errors import LogFileError

try:  # the standard library's from Python 3.14, its backport before
    from compression import zstd  # type: ignore[import-not-found,unused-ignore]
except ImportError:  # pragma: no cover - depends on the Python version
    from backports import zstd  # type: ignore[import-not-found,no-redef,unused-ignore]

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

#: Longest span of message time [s] a chunk holds: the data a SIGKILL can lose.
CHUNK_SECONDS = 1.0

_RECORD = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return _U32.pack(len(data)) + data


def _string_map(mapping: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in sorted(mapping.items()))
    return _U32.pack(len(body)) + body


def _record(opcode: int, content: bytes) -> bytes:
    return _RECORD.pack(opcode, len(content)) + content


@dataclass(frozen=True)
class Schema:
    """An MCAP schema: ``name`` (a message type), ``encoding`` (``ros2msg``), ``data``."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    """An MCAP channel: a topic with its schema, message encoding and metadata."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Message:
    """One message: its channel, sequence number, times [ns] and payload."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


def _schema_record(schema: Schema) -> bytes:
    return _record(
        OP_SCHEMA,
        _U16.pack(schema.id)
        + _string(schema.name)
        + _string(schema.encoding)
        + _U32.pack(len(schema.data))
        + schema.data,
    )


def _channel_record(channel: Channel) -> bytes:
    return _record(
        OP_CHANNEL,
        _U16.pack(channel.id)
        + _U16.pack(channel.schema_id)
        + _string(channel.topic)
        + _string(channel.message_encoding)
        + _string_map(channel.metadata),
    )


class McapWriter:
    """Write an MCAP file as a stream (see the module's docstring).

    Args:
        stream: A binary file open for writing, at its start.
        profile: The MCAP profile (``ros2`` for ROS 2 ``cdr`` messages).
        chunk_seconds: Longest span of message time, and of wall time, in one chunk [s].
    """

    def __init__(
        self,
        stream: BinaryIO,
        profile: str = "ros2",
        library: str = "vtt",
        chunk_seconds: float = CHUNK_SECONDS,
    ) -> None:
        if not chunk_seconds > 0:
            raise LogFileError(f"chunk_seconds must be positive, got {chunk_seconds}")
        self._stream = stream
        self._chunk_ns = int(chunk_seconds * 1e9)
        self._chunk_wall = chunk_seconds
        self._offset = 0
        self._crc = 0
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}
        self._sequence: dict[int, int] = {}
        self._counts: dict[int, int] = {}
        self._metadata_index: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._chunk = bytearray()
        self._chunk_messages: dict[int, list[tuple[int, int]]] = {}
        self._chunk_start = self._chunk_end = 0
        self._chunk_opened = 0.0
        self._start_time: int | None = None
        self._end_time = 0
        self._finished = False
        self._put(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))
        self._stream.flush()

    # --- declarations ---------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Id of the schema (written now, once per distinct schema)."""
        key = (name, encoding, data)
        if key not in self._schema_ids:
            schema = Schema(len(self.schemas) + 1, name, encoding, data)
            self.schemas[schema.id] = schema
            self._schema_ids[key] = schema.id
            self._put(_schema_record(schema))
            self._stream.flush()
        return self._schema_ids[key]

    def add_channel(
        self,
        topic: str,
        schema_id: int,
        message_encoding: str = "cdr",
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Id of a new channel on ``topic`` (written now)."""
        if schema_id not in self.schemas:
            raise LogFileError(f"channel {topic!r}: unknown schema id {schema_id}")
        channel = Channel(
            len(self.channels) + 1, schema_id, topic, message_encoding, dict(metadata or {})
        )
        self.channels[channel.id] = channel
        self._sequence[channel.id] = 0
        self._counts[channel.id] = 0
        self._put(_channel_record(channel))
        self._stream.flush()
        return channel.id

    def add_metadata(self, name: str, metadata: Mapping[str, str]) -> None:
        """A metadata record (written now, indexed in the summary)."""
        record = _record(OP_METADATA, _string(name) + _string_map(metadata))
        self._metadata_index.append(
            _record(
                OP_METADATA_INDEX,
                _U64.pack(self._offset) + _U64.pack(len(record)) + _string(name),
            )
        )
        self._put(record)
        self._stream.flush()

    # --- messages -------------------------------------------------------------------------
    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int = -1) -> None:
        """Add one message at ``log_time`` [ns] (``publish_time`` defaults to it)."""
        if self._finished:
            raise LogFileError("the MCAP file is finished: no message can follow its summary")
        if channel_id not in self.channels:
            raise LogFileError(f"unknown channel id {channel_id}")
        # Only between messages of different times, so that the messages of one instant
        # (a control tick) share a chunk: a kill never leaves half a tick.
        if (
            self._chunk
            and log_time != self._chunk_end
            and (
                log_time - self._chunk_start >= self._chunk_ns
                or time.monotonic() - self._chunk_opened >= self._chunk_wall
            )
        ):
            self.close_chunk()
        if not self._chunk:
            self._chunk_start = self._chunk_end = log_time
            self._chunk_opened = time.monotonic()
        sequence = self._sequence[channel_id]
        self._sequence[channel_id] = sequence + 1
        self._counts[channel_id] += 1
        self._chunk_messages.setdefault(channel_id, []).append((log_time, len(self._chunk)))
        self._chunk += _record(
            OP_MESSAGE,
            _MESSAGE.pack(
                channel_id, sequence, log_time, log_time if publish_time < 0 else publish_time
            )
            + data,
        )
        self._chunk_start = min(self._chunk_start, log_time)
        self._chunk_end = max(self._chunk_end, log_time)
        self._start_time = log_time if self._start_time is None else min(self._start_time, log_time)
        self._end_time = max(self._end_time, log_time)

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes, and flush them to the file."""
        if not self._chunk:
            return
        records = bytes(self._chunk)
        compressed = zstd.compress(records)
        chunk = _record(
            OP_CHUNK,
            _CHUNK_HEAD.pack(self._chunk_start, self._chunk_end, len(records), zlib.crc32(records))
            + _string("zstd")
            + _U64.pack(len(compressed))
            + compressed,
        )
        chunk_offset = self._offset
        self._put(chunk)
        index_offset = self._offset
        offsets = bytearray()
        for channel_id, entries in sorted(self._chunk_messages.items()):
            offsets += _U16.pack(channel_id) + _U64.pack(self._offset)
            body = b"".join(_U64.pack(t) + _U64.pack(o) for t, o in entries)
            self._put(_record(OP_MESSAGE_INDEX, _U16.pack(channel_id) + _string_bytes(body)))
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                _U64.pack(self._chunk_start)
                + _U64.pack(self._chunk_end)
                + _U64.pack(chunk_offset)
                + _U64.pack(len(chunk))
                + _U32.pack(len(offsets))
                + bytes(offsets)
                + _U64.pack(self._offset - index_offset)
                + _string("zstd")
                + _U64.pack(len(compressed))
                + _U64.pack(len(records)),
            )
        )
        self._stream.flush()
        self._chunk = bytearray()
        self._chunk_messages = {}

    def finish(self) -> None:
        """Close the last chunk and write the summary and footer: a finished file."""
        if self._finished:
            return
        self.close_chunk()
        self._put(_record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self._offset
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(map(_schema_record, self.schemas.values()))),
            (OP_CHANNEL, b"".join(map(_channel_record, self.channels.values()))),
            (OP_STATISTICS, self._statistics()),
            (OP_CHUNK_INDEX, b"".join(self._chunk_indexes)),
            (OP_METADATA_INDEX, b"".join(self._metadata_index)),
        ]
        summary = bytearray()
        offsets = bytearray()
        for opcode, data in groups:
            if data:
                offsets += _record(
                    OP_SUMMARY_OFFSET,
                    bytes([opcode])
                    + _U64.pack(summary_start + len(summary))
                    + _U64.pack(len(data)),
                )
                summary += data
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = _RECORD.pack(OP_FOOTER, 20) + _U64.pack(summary_start)
        footer_head += _U64.pack(summary_offset_start)
        crc = zlib.crc32(bytes(summary) + footer_head)
        self._put(bytes(summary) + footer_head + _U32.pack(crc) + MAGIC)
        self._stream.flush()
        self._finished = True

    # --- helpers --------------------------------------------------------------------------
    def _statistics(self) -> bytes:
        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in sorted(self._counts.items()))
        return _record(
            OP_STATISTICS,
            _U64.pack(sum(self._counts.values()))
            + _U16.pack(len(self.schemas))
            + _U32.pack(len(self.channels))
            + _U32.pack(0)  # attachments
            + _U32.pack(len(self._metadata_index))
            + _U32.pack(len(self._chunk_indexes))
            + _U64.pack(self._start_time or 0)
            + _U64.pack(self._end_time)
            + _U32.pack(len(counts))
            + counts,
        )

    def _put(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        if not self._finished:
            self._crc = zlib.crc32(data, self._crc)


def _string_bytes(data: bytes) -> bytes:
    return _U32.pack(len(data)) + data


# --- reading ------------------------------------------------------------------------------
@dataclass
class McapContents:
    """What a file holds, in file order; ``complete`` is False for a file cut short."""

    profile: str
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    metadata: dict[str, dict[str, str]]
    messages: list[Message]
    complete: bool


class _Cursor:
    def __init__(self, data: bytes | memoryview, pos: int = 0) -> None:
        self.data = memoryview(data)
        self.pos = pos

    def take(self, size: int) -> memoryview:
        if self.pos + size > len(self.data):
            raise LogFileError("record ends early")
        out = self.data[self.pos : self.pos + size]
        self.pos += size
        return out

    def u16(self) -> int:
        return int(_U16.unpack(self.take(2))[0])

    def u32(self) -> int:
        return int(_U32.unpack(self.take(4))[0])

    def u64(self) -> int:
        return int(_U64.unpack(self.take(8))[0])

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode("utf-8")

    def string_map(self) -> dict[str, str]:
        inner = _Cursor(self.take(self.u32()))
        out = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            out[key] = inner.string()
        return out


def _iter_records(data: memoryview, pos: int) -> Iterator[tuple[int, memoryview, int]]:
    """(opcode, content, end) of each complete record from ``pos``; stops at a cut one."""
    while pos + _RECORD.size <= len(data):
        opcode, length = _RECORD.unpack_from(data, pos)
        end = pos + _RECORD.size + length
        if end > len(data):
            return
        yield opcode, data[pos + _RECORD.size : end], end
        pos = end


def _message(content: memoryview) -> Message:
    channel_id, sequence, log_time, publish_time = _MESSAGE.unpack_from(content)
    return Message(channel_id, sequence, log_time, publish_time, bytes(content[_MESSAGE.size :]))


def _chunk_messages(content: memoryview) -> list[Message] | None:
    """The messages of a chunk record; None if it is corrupt (a torn write)."""
    cursor = _Cursor(content)
    try:
        _start, _end, size, crc = _CHUNK_HEAD.unpack(cursor.take(_CHUNK_HEAD.size))
        compression = cursor.string()
        payload = bytes(cursor.take(cursor.u64()))
        if compression == "zstd":
            records = zstd.decompress(payload)
        elif compression == "":
            records = payload
        else:
            raise LogFileError(f"chunk compression {compression!r} is not supported")
    except (LogFileError, zstd.ZstdError):
        return None
    if len(records) != size or (crc and zlib.crc32(records) != crc):
        return None
    return [_message(c) for op, c, _ in _iter_records(memoryview(records), 0) if op == OP_MESSAGE]


def read_records(path: str | Path) -> McapContents:
    """Everything in the MCAP file ``path``, read in file order.

    A file cut short (by a kill, a full disk) reads up to its last complete
    record; a chunk that is incomplete or fails its CRC is left out.
    """
    data = memoryview(Path(path).read_bytes())
    if bytes(data[: len(MAGIC)]) != MAGIC:
        raise LogFileError(f"{path}: not an MCAP file (no MCAP magic at its start)")
    contents = McapContents("", {}, {}, {}, [], False)
    for opcode, content, _end in _iter_records(data, len(MAGIC)):
        cursor = _Cursor(content)
        if opcode == OP_HEADER:
            contents.profile = cursor.string()
        elif opcode == OP_SCHEMA:
            schema_id, name, encoding = cursor.u16(), cursor.string(), cursor.string()
            contents.schemas[schema_id] = Schema(
                schema_id, name, encoding, bytes(cursor.take(cursor.u32()))
            )
        elif opcode == OP_CHANNEL:
            channel = Channel(
                cursor.u16(), cursor.u16(), cursor.string(), cursor.string(), cursor.string_map()
            )
            contents.channels[channel.id] = channel
        elif opcode == OP_METADATA:
            name = cursor.string()
            contents.metadata[name] = cursor.string_map()
        elif opcode == OP_MESSAGE:
            contents.messages.append(_message(content))
        elif opcode == OP_CHUNK:
            messages = _chunk_messages(content)
            if messages is not None:
                contents.messages.extend(messages)
        elif opcode == OP_DATA_END:
            contents.complete = True
            break
    return contents


def recover(path: str | Path, out: str | Path | None = None) -> McapContents:
    """Rewrite the MCAP file ``path`` (cut short or not) as a finished file at ``out``.

    ``out`` defaults to ``path`` itself, replaced atomically. Returns what was kept.
    """
    source = Path(path)
    contents = read_records(source)
    target = Path(out) if out is not None else source
    temporary = target.with_name(target.name + ".recovering")
    with temporary.open("wb") as stream:
        writer = McapWriter(stream, profile=contents.profile or "ros2")
        schema_ids = {
            s.id: writer.add_schema(s.name, s.encoding, s.data) for s in contents.schemas.values()
        }
        channel_ids = {
            c.id: writer.add_channel(
                c.topic, schema_ids[c.schema_id], c.message_encoding, c.metadata
            )
            for c in contents.channels.values()
        }
        for name, metadata in contents.metadata.items():
            writer.add_metadata(name, metadata)
        for message in contents.messages:
            writer.write(
                channel_ids[message.channel_id],
                message.log_time,
                message.data,
                message.publish_time,
            )
        writer.finish()
    os.replace(temporary, target)
    return contents
