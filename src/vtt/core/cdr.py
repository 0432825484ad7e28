"""XCDR1 (classic CDR, little endian) encoding of the messages of :mod:`vtt.core.ros2msg`.

The wire format ROS 2 uses over DDS and in rosbag2/MCAP ``cdr`` messages: a 4-byte
encapsulation header (``00 01 00 00``: CDR, little endian), then the fields in
definition order, each primitive aligned to its own size (8-byte types to 8)
counted from the end of the header; a string is a ``uint32`` length including
its terminating NUL, the bytes and the NUL; a sequence is a ``uint32`` count and
its elements; a fixed array is its elements alone. Nested messages add no
alignment of their own.

Encoders and decoders are built once per type from its definition
(:func:`encoder`, :func:`decoder`). Decoded numeric arrays are numpy arrays,
strings ``str``, nested messages ``dict``.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from vtt.core.ros2msg import Field, default_value, message_type
from vtt.errors import MessageError

#: Encapsulation header of a little-endian plain CDR payload.
CDR_LE_HEADER = b"\x00\x01\x00\x00"

_STRUCT = {
    "bool": "?",
    "byte": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}
_DTYPE = {key: np.dtype("<" + code) for key, code in _STRUCT.items()}
_U32 = struct.Struct("<I")

Encode = Callable[[bytearray, Any], None]
Decode = Callable[[memoryview, int], tuple[Any, int]]


def _pad(buf: bytearray, size: int) -> None:
    """Pad ``buf`` so the next value (of ``size`` bytes) is aligned after the header."""
    misalign = (len(buf) - 4) % size
    if misalign:
        buf.extend(bytes(size - misalign))


def _aligned(pos: int, size: int) -> int:
    misalign = (pos - 4) % size
    return pos + (size - misalign if misalign else 0)


def _primitive_encoder(name: str, base: str) -> Encode:
    if base == "string":

        def encode_string(buf: bytearray, value: Any) -> None:
            if not isinstance(value, str):
                raise MessageError(f"{name}: expected a string, got {value!r}")
            data = value.encode("utf-8")
            _pad(buf, 4)
            buf.extend(_U32.pack(len(data) + 1))
            buf.extend(data)
            buf.append(0)

        return encode_string
    packer = struct.Struct("<" + _STRUCT[base])
    size = packer.size

    def encode_number(buf: bytearray, value: Any) -> None:
        _pad(buf, size)
        try:
            buf.extend(packer.pack(value))
        except struct.error as exc:
            raise MessageError(f"{name}: cannot encode {value!r} as {base}: {exc}") from None

    return encode_number


def _primitive_decoder(base: str) -> Decode:
    if base == "string":

        def decode_string(view: memoryview, pos: int) -> tuple[Any, int]:
            pos = _aligned(pos, 4)
            (length,) = _U32.unpack_from(view, pos)
            pos += 4
            end = pos + length
            if end > len(view):
                raise MessageError(f"a string of {length} bytes runs past the buffer's end")
            # the length counts the terminating NUL; tolerate 0 for an empty string
            return bytes(view[pos : max(pos, end - 1)]).decode("utf-8"), end

        return decode_string
    unpacker = struct.Struct("<" + _STRUCT[base])
    size = unpacker.size

    def decode_number(view: memoryview, pos: int) -> tuple[Any, int]:
        pos = _aligned(pos, size)
        return unpacker.unpack_from(view, pos)[0], pos + size

    return decode_number


def _field_encoder(owner: str, field: Field) -> Encode:
    name = f"{owner}.{field.name}"
    ftype = field.type
    if ftype.is_primitive:
        one = _primitive_encoder(name, ftype.base)
    else:
        one = _struct_encoder(ftype.base)
    if ftype.array is None:
        return one
    fixed = ftype.array if ftype.array > 0 else None
    numeric = ftype.is_primitive and ftype.base != "string"
    dtype = _DTYPE.get(ftype.base)

    def encode_array(buf: bytearray, value: Any) -> None:
        count = len(value)
        if fixed is None:
            _pad(buf, 4)
            buf.extend(_U32.pack(count))
        elif count != fixed:
            raise MessageError(f"{name}: expected {fixed} elements, got {count}")
        if numeric and count:
            assert dtype is not None
            _pad(buf, dtype.itemsize)
            if isinstance(value, bytes | bytearray):
                buf.extend(value)
            else:
                buf.extend(np.asarray(value, dtype=dtype).tobytes())
            return
        for item in value:
            one(buf, item)

    return encode_array


def _field_decoder(field: Field) -> Decode:
    ftype = field.type
    one = _primitive_decoder(ftype.base) if ftype.is_primitive else _struct_decoder(ftype.base)
    if ftype.array is None:
        return one
    fixed = ftype.array if ftype.array > 0 else None
    dtype = _DTYPE.get(ftype.base)

    def decode_array(view: memoryview, pos: int) -> tuple[Any, int]:
        if fixed is None:
            pos = _aligned(pos, 4)
            (count,) = _U32.unpack_from(view, pos)
            pos += 4
        else:
            count = fixed
        if dtype is not None:
            if count:
                pos = _aligned(pos, dtype.itemsize)
            end = pos + count * dtype.itemsize
            if end > len(view):
                raise MessageError(f"{field.name}: buffer ends inside an array of {count}")
            return np.frombuffer(view[pos:end], dtype=dtype).copy(), end
        if count > len(view) - pos:  # every element takes at least one byte
            raise MessageError(f"{field.name}: {count} elements cannot fit in the buffer")
        items = []
        for _ in range(count):
            item, pos = one(view, pos)
            items.append(item)
        return items, pos

    return decode_array


@functools.cache
def _struct_encoder(type_name: str) -> Encode:
    message = message_type(type_name)
    fields = [(f.name, _field_encoder(type_name, f)) for f in message.fields]
    names = frozenset(f.name for f in message.fields)
    defaults = default_value(type_name)

    def encode_struct(buf: bytearray, value: Any) -> None:
        if not isinstance(value, Mapping):
            raise MessageError(f"{type_name}: expected a mapping of fields, got {value!r}")
        if not names.issuperset(value):
            unknown = value.keys() - names
            raise MessageError(
                f"{type_name} has no field {sorted(unknown)[0]!r}; "
                f"fields: {', '.join(sorted(names))}"
            )
        get = value.get
        for name, encode in fields:
            encode(buf, get(name, defaults[name]))

    return encode_struct


@functools.cache
def _struct_decoder(type_name: str) -> Decode:
    fields = [(f.name, _field_decoder(f)) for f in message_type(type_name).fields]

    def decode_struct(view: memoryview, pos: int) -> tuple[Any, int]:
        out = {}
        for name, decode in fields:
            out[name], pos = decode(view, pos)
        return out, pos

    return decode_struct


def encode(type_name: str, value: Mapping[str, Any]) -> bytes:
    """The CDR payload (with its encapsulation header) of ``value``, a ``type_name`` message."""
    buf = bytearray(CDR_LE_HEADER)
    _struct_encoder(type_name)(buf, value)
    return bytes(buf)


def decode(type_name: str, data: bytes | memoryview) -> dict[str, Any]:
    """The ``type_name`` message in the CDR payload ``data`` (header included)."""
    view = memoryview(data)
    if len(view) < 4 or bytes(view[:2]) != CDR_LE_HEADER[:2]:
        raise MessageError(
            f"{type_name}: not a little-endian CDR payload (header {bytes(view[:4]).hex()})"
        )
    try:
        value, _ = _struct_decoder(type_name)(view, 4)
    except (struct.error, UnicodeDecodeError) as exc:
        raise MessageError(f"{type_name}: truncated or corrupt CDR payload: {exc}") from exc
    return value


def tail_sequence_encoder(
    type_name: str, fixed: Mapping[str, Any]
) -> Callable[[np.ndarray], bytes]:
    """A fast :func:`encode` of ``type_name`` messages that differ only in their last field.

    The last field must be a numeric sequence; every other field takes its value
    from ``fixed``. The bytes before the sequence are encoded once, so a message
    costs one copy of its numbers: what a log of a column per tick needs.
    """
    last = message_type(type_name).fields[-1]
    dtype = _DTYPE.get(last.type.base)
    if not last.type.is_sequence or dtype is None:
        raise MessageError(f"{type_name}.{last.name} is not a numeric sequence")
    if last.name in fixed:
        raise MessageError(f"{type_name}.{last.name} is the varying field, not a fixed one")
    prefix = encode(type_name, {**fixed, last.name: []})[:-4]  # less its count of 0
    pad = bytes(-len(prefix) % 4)
    head = prefix + pad
    data_pad = bytes(-len(head) % dtype.itemsize)  # the sequence's values (after the count)

    def encode_tail(values: np.ndarray) -> bytes:
        array = np.asarray(values, dtype=dtype).ravel()
        if not array.size:
            return head + _U32.pack(0)
        return head + _U32.pack(array.size) + data_pad + array.tobytes()

    return encode_tail
