"""The ROS 2 message types of the logs and the ROS 2 node, defined once as ``.msg`` text.

Each type is written here as the field lines of its ROS 2 Jazzy ``.msg`` file (the
interface, without the upstream comments) and parsed into :class:`MessageType`
records: field names and types in wire order. Everything else derives from these
records: the CDR encoding (:mod:`vtt.core.cdr`), the RIHS01 type hash
(:mod:`vtt.core.typehash`) and the ``ros2msg`` schema text that MCAP files carry
(:func:`schema_text`). The DDS type name ``<pkg>::msg::dds_::<Type>_`` is
:func:`dds_type_name`.

Message values are plain mappings from field name to value: a number, a ``str``,
a nested mapping, or for an array a sequence (numbers may come as a numpy array).
A field left out takes its default (zero, empty, or the ``.msg`` default value).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from vtt.errors import MessageError

#: Primitive ``.msg`` types (``string`` unbounded; no ``wstring``, no bounded types).
PRIMITIVES = frozenset(
    (
        "bool",
        "byte",
        "char",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "float32",
        "float64",
        "string",
    )
)

#: The member rosidl gives a message without fields (C and DDS need at least one).
EMPTY_MEMBER = "structure_needs_at_least_one_member"


@dataclass(frozen=True)
class FieldType:
    """The type of one field.

    Attributes:
        base: A primitive name (:data:`PRIMITIVES`) or a message type name
            ``pkg/msg/Type``.
        array: None for a single value, -1 for an unbounded sequence ``T[]``,
            N >= 1 for a fixed-size array ``T[N]``.
        string_capacity: For a bounded ``string<=N``, N (the bound is not on the wire,
            only in the type hash); 0 otherwise.
    """

    base: str
    array: int | None = None
    string_capacity: int = 0

    @property
    def is_primitive(self) -> bool:
        return self.base in PRIMITIVES

    @property
    def is_sequence(self) -> bool:
        return self.array == -1


@dataclass(frozen=True)
class Field:
    """One field: its name, type and ``.msg`` default value text ("" for none)."""

    name: str
    type: FieldType
    default: str = ""


@dataclass(frozen=True)
class Constant:
    """A ``.msg`` constant (``byte OK=0``): part of the text, not of the wire layout."""

    name: str
    type: str
    value: str


@dataclass(frozen=True)
class MessageType:
    """One message type: its name ``pkg/msg/Type``, fields in wire order, and its text.

    ``fields`` is what the wire and the type hash see: for a message without fields
    it is rosidl's single ``uint8`` :data:`EMPTY_MEMBER`.
    """

    name: str
    fields: tuple[Field, ...]
    constants: tuple[Constant, ...]
    text: str

    @property
    def package(self) -> str:
        return self.name.split("/", 1)[0]

    @property
    def dependencies(self) -> tuple[str, ...]:
        """Message types this one uses directly, in field order, each once."""
        seen: dict[str, None] = {}
        for field in self.fields:
            if not field.type.is_primitive:
                seen[field.type.base] = None
        return tuple(seen)


# The ROS 2 Jazzy interfaces (field lines of each package's .msg file).
_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/msg/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/msg/Empty": "",
    "std_msgs/msg/Float64": "float64 data\n",
    "std_msgs/msg/String": "string data\n",
    "std_msgs/msg/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/msg/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/msg/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
    ),
    "geometry_msgs/msg/Wrench": "Vector3 force\nVector3 torque\n",
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\nWrench wrench\n",
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\nPoint point\n",
    "geometry_msgs/msg/Vector3Stamped": "std_msgs/Header header\nVector3 vector\n",
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
    ),
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "diagnostic_msgs/msg/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/msg/DiagnosticStatus": (
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n"
    ),
    "diagnostic_msgs/msg/DiagnosticArray": "std_msgs/Header header\nDiagnosticStatus[] status\n",
    "visualization_msgs/msg/UVCoordinate": "float32 u\nfloat32 v\n",
    "visualization_msgs/msg/MeshFile": "string filename\nuint8[] data\n",
    "visualization_msgs/msg/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
        "std_msgs/ColorRGBA[] colors\nstring texture_resource\n"
        "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\n"
        "string mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n"
    ),
    "visualization_msgs/msg/MarkerArray": "Marker[] markers\n",
    "rosgraph_msgs/msg/Clock": "builtin_interfaces/Time clock\n",
    # The graph announcement of a ROS 2 participant's nodes (topic ros_discovery_info).
    "rmw_dds_common/msg/Gid": "char[16] data\n",
    "rmw_dds_common/msg/NodeEntitiesInfo": (
        "string<=256 node_namespace\nstring<=256 node_name\nGid[] reader_gid_seq\n"
        "Gid[] writer_gid_seq\n"
    ),
    "rmw_dds_common/msg/ParticipantEntitiesInfo": (
        "Gid gid\nNodeEntitiesInfo[] node_entities_info_seq\n"
    ),
}

_FIELD_LINE = re.compile(
    r"^(?P<type>[A-Za-z][\w/]*)(<=(?P<bound>\d+))?(?P<array>\[\d*\])?\s+(?P<name>[a-z]\w*)"
    r"(\s+(?P<default>\S.*))?$"
)
_CONSTANT_LINE = re.compile(
    r"^(?P<type>[a-z]\w*)\s+(?P<name>[A-Z][A-Z0-9_]*)\s*=\s*(?P<value>\S.*)$"
)


def parse_msg(name: str, text: str) -> MessageType:
    """Parse ``.msg`` ``text`` of type ``name`` (``pkg/msg/Type``).

    Supports what the project's types use: primitives, ``string`` and bounded
    ``string<=N``, fixed arrays ``T[N]``, unbounded sequences ``T[]``, nested types
    (``Type`` in the same package or ``pkg/Type``), default values and constants.
    Anything else is refused.
    """
    parts = name.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise MessageError(f"message type name {name!r} is not of the form pkg/msg/Type")
    package = parts[0]
    fields: list[Field] = []
    constants: list[Constant] = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        constant = _CONSTANT_LINE.match(line)
        if constant and constant["type"] in PRIMITIVES:
            constants.append(Constant(constant["name"], constant["type"], constant["value"]))
            continue
        match = _FIELD_LINE.match(line)
        if match is None:
            raise MessageError(f"{name} line {number}: cannot read {raw!r}")
        base = match["type"]
        if base not in PRIMITIVES:
            if "<" in base or base == "wstring":
                raise MessageError(f"{name} line {number}: type {base!r} is not supported")
            pkg, _, type_name = base.rpartition("/")
            base = f"{pkg or package}/msg/{type_name}"
        array: int | None = None
        if match["array"]:
            size = match["array"][1:-1]
            array = int(size) if size else -1
            if array == 0:
                raise MessageError(f"{name} line {number}: an array needs a size >= 1")
        bound = int(match["bound"]) if match["bound"] else 0
        if match["bound"] and (base != "string" or bound < 1):
            raise MessageError(f"{name} line {number}: only a string takes a bound >= 1")
        fields.append(Field(match["name"], FieldType(base, array, bound), match["default"] or ""))
    if not fields:
        fields.append(Field(EMPTY_MEMBER, FieldType("uint8")))
    return MessageType(name, tuple(fields), tuple(constants), text)


def _build_registry(definitions: Mapping[str, str]) -> Mapping[str, MessageType]:
    registry = {name: parse_msg(name, text) for name, text in definitions.items()}
    for message in registry.values():
        for dependency in message.dependencies:
            if dependency not in registry:
                raise MessageError(f"{message.name} uses {dependency}, which is not defined")
    return MappingProxyType(registry)


#: Every message type of the project, by name ``pkg/msg/Type``.
MESSAGES: Mapping[str, MessageType] = _build_registry(_DEFINITIONS)


def message_type(name: str) -> MessageType:
    """The definition of ``name`` (``pkg/msg/Type``); a clear error for an unknown one."""
    try:
        return MESSAGES[name]
    except KeyError:
        raise MessageError(
            f"unknown message type {name!r}; known: {', '.join(sorted(MESSAGES))}"
        ) from None


def closure(name: str) -> tuple[str, ...]:
    """Every type ``name`` depends on, directly or not, depth first, each once."""
    order: dict[str, None] = {}

    def visit(type_name: str) -> None:
        for dependency in message_type(type_name).dependencies:
            if dependency not in order:
                order[dependency] = None
                visit(dependency)

    visit(name)
    return tuple(order)


#: The separator line between definitions in a ``ros2msg`` schema (as rosbag2 writes it).
SCHEMA_SEPARATOR = "=" * 80


def schema_text(name: str) -> str:
    """The ``ros2msg`` schema of ``name``: its text, then each dependency's after a separator.

    This is the concatenated definition that rosbag2 stores and MCAP readers
    (Foxglove, ``mcap-ros2-support``, ``rosbags``) parse.
    """
    parts = [message_type(name).text.rstrip("\n")]
    for dependency in closure(name):
        pkg, _, type_name = dependency.split("/")
        body = message_type(dependency).text.rstrip("\n")
        parts.append(f"{SCHEMA_SEPARATOR}\nMSG: {pkg}/{type_name}\n{body}")
    return "\n".join(parts) + "\n"


def dds_type_name(name: str) -> str:
    """The DDS type name of ``name`` as ROS 2 uses it: ``pkg::msg::dds_::Type_``."""
    pkg, sub, type_name = message_type(name).name.split("/")
    return f"{pkg}::{sub}::dds_::{type_name}_"


def _default_primitive(field: Field) -> Any:
    base = field.type.base
    if base == "string":
        return field.default.strip("\"'") if field.default else ""
    if base == "bool":
        return field.default.lower() == "true" if field.default else False
    if base.startswith("float"):
        return float(field.default) if field.default else 0.0
    return int(field.default, 0) if field.default else 0


def default_value(name: str) -> dict[str, Any]:
    """A message of type ``name`` with every field at its default."""
    out: dict[str, Any] = {}
    for field in message_type(name).fields:
        ftype = field.type
        if ftype.is_sequence:
            out[field.name] = []
        elif ftype.array is not None:
            one = _default_primitive(field) if ftype.is_primitive else default_value(ftype.base)
            out[field.name] = [one] * ftype.array
        elif ftype.is_primitive:
            out[field.name] = _default_primitive(field)
        else:
            out[field.name] = default_value(ftype.base)
    return out
