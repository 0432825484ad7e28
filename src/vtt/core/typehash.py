"""RIHS01 type hashes of the messages of :mod:`vtt.core.ros2msg` (ROS REP 2011).

A ROS 2 (Jazzy and later) endpoint announces ``RIHS01_<sha256>`` of its type's
description, and peers match types by it. The description is a
``type_description_interfaces/msg/TypeDescription``: the type's fields (name,
type id, capacity, string capacity, nested type name) and the same for every
type it references, sorted by name. The hash is SHA-256 of that description as
compact JSON (keys in that order, ``", "`` and ``": "`` separators, default
values left out), as rosidl computes it when it builds a message package.
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any

from vtt.core.ros2msg import Field, message_type

RIHS01_PREFIX = "RIHS01_"

#: ``type_description_interfaces/msg/FieldType`` ids of the primitive types. A ``.msg``
#: ``char`` is an IDL ``uint8`` and a ``byte`` an ``octet`` (rosidl's mapping).
FIELD_TYPE_IDS = {
    "int8": 2,
    "uint8": 3,
    "char": 3,
    "int16": 4,
    "uint16": 5,
    "int32": 6,
    "uint32": 7,
    "int64": 8,
    "uint64": 9,
    "float32": 10,
    "float64": 11,
    "bool": 15,
    "byte": 16,
    "string": 17,
}
#: Id of a nested message type, and of a bounded ``string<=N``.
NESTED_TYPE_ID = 1
BOUNDED_STRING_ID = 21
#: Added to the element's id for a fixed-size array / an unbounded sequence.
ARRAY_OFFSET = 48
SEQUENCE_OFFSET = 144


def _field_description(field: Field) -> dict[str, Any]:
    ftype = field.type
    type_id = FIELD_TYPE_IDS[ftype.base] if ftype.is_primitive else NESTED_TYPE_ID
    if ftype.string_capacity:
        type_id = BOUNDED_STRING_ID
    capacity = 0
    if ftype.is_sequence:
        type_id += SEQUENCE_OFFSET
    elif ftype.array is not None:
        type_id += ARRAY_OFFSET
        capacity = ftype.array
    return {
        "name": field.name,
        "type": {
            "type_id": type_id,
            "capacity": capacity,
            "string_capacity": ftype.string_capacity,
            "nested_type_name": "" if ftype.is_primitive else ftype.base,
        },
    }


def individual_description(name: str) -> dict[str, Any]:
    """The ``IndividualTypeDescription`` of ``name`` (without default values)."""
    return {
        "type_name": name,
        "fields": [_field_description(f) for f in message_type(name).fields],
    }


def type_description(name: str) -> dict[str, Any]:
    """The ``TypeDescription`` of ``name``: its own and every referenced type's, by name."""
    referenced: set[str] = set()
    pending = list(message_type(name).dependencies)
    while pending:
        other = pending.pop()
        if other not in referenced:
            referenced.add(other)
            pending.extend(message_type(other).dependencies)
    return {
        "type_description": individual_description(name),
        "referenced_type_descriptions": [individual_description(t) for t in sorted(referenced)],
    }


@functools.cache
def type_hash(name: str) -> str:
    """``RIHS01_<64 hex>``: the ROS 2 type hash of message type ``name`` (``pkg/msg/Type``)."""
    text = json.dumps(
        type_description(name),
        ensure_ascii=True,
        allow_nan=False,
        indent=None,
        separators=(", ", ": "),
        sort_keys=False,
    )
    return RIHS01_PREFIX + hashlib.sha256(text.encode("utf-8")).hexdigest()
