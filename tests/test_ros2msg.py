"""The message layer against ROS 2 Jazzy: type hashes, .msg layouts and CDR bytes.

Independent references: literal RIHS01 hashes that rosidl generated for the ROS 2
Jazzy message packages (copied from the C type-support code built from them), and
the ``rosbags`` typestore for Jazzy (its own definitions, hashes and CDR codec).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from vtt.core import cdr
from vtt.core.ros2msg import MESSAGES, dds_type_name, default_value, message_type, parse_msg
from vtt.core.typehash import type_hash
from vtt.errors import MessageError

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

#: RIHS01 hashes (the hex after ``RIHS01_``) that rosidl generated for the Jazzy packages.
JAZZY_HASHES = dict(
    line.split()
    for line in """
builtin_interfaces/msg/Time b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197
builtin_interfaces/msg/Duration e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b
std_msgs/msg/Header f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01
std_msgs/msg/String df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
std_msgs/msg/Float64 705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
std_msgs/msg/ColorRGBA 77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8
geometry_msgs/msg/Vector3 cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d
geometry_msgs/msg/Point 6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881
geometry_msgs/msg/Quaternion 8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684
geometry_msgs/msg/Pose d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa
geometry_msgs/msg/Transform beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc
geometry_msgs/msg/TransformStamped 0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206
geometry_msgs/msg/Wrench 018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52
geometry_msgs/msg/WrenchStamped 8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
sensor_msgs/msg/JointState a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
sensor_msgs/msg/CompressedImage 15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a
tf2_msgs/msg/TFMessage e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
visualization_msgs/msg/Marker 45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0
visualization_msgs/msg/MeshFile 7710ece15a148fb7c9b546364cfb215bb06098087bd6394fe5b73a493508f8c4
visualization_msgs/msg/UVCoordinate f27f7ed21fe360c6066944f856b801a0c0d1e94e815b6886444b42d90b196a26
rosgraph_msgs/msg/Clock 692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
rmw_dds_common/msg/Gid ab6f21cfbb0a6dbb837161e1110c2051a2850ed9f9c53944d7115d9bcebedf71
rmw_dds_common/msg/NodeEntitiesInfo 8ffef65ee2d088c63b1e8fcd31e800ba9fc8dbe0ee15ca60d1676de5218087a7
""".splitlines()
    if line
)
#: A name too long for one line above.
JAZZY_HASHES["rmw_dds_common/msg/ParticipantEntitiesInfo"] = (
    "91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e"
)


@pytest.mark.parametrize("name", sorted(JAZZY_HASHES))
def test_type_hash_equals_the_one_rosidl_generated_for_jazzy(name: str) -> None:
    assert type_hash(name) == "RIHS01_" + JAZZY_HASHES[name]


#: Types whose .msg ``char`` fields rosbags hashes as FIELD_TYPE_CHAR, where rosidl (and the
#: literal hashes above) take the IDL ``uint8`` a .msg ``char`` maps to.
ROSBAGS_CHAR_HASH = {
    "rmw_dds_common/msg/Gid",
    "rmw_dds_common/msg/NodeEntitiesInfo",
    "rmw_dds_common/msg/ParticipantEntitiesInfo",
}


@pytest.mark.parametrize("name", sorted(set(MESSAGES) - ROSBAGS_CHAR_HASH))
def test_type_hash_equals_the_rosbags_jazzy_typestore_hash(name: str) -> None:
    assert type_hash(name) == TYPESTORE.hash_rihs01(name)


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_fields_match_the_rosbags_jazzy_definition(name: str) -> None:
    constants, fields = TYPESTORE.fielddefs[name]
    assert [f.name for f in message_type(name).fields] == [f[0] for f in fields]
    assert [(c.name, c.type) for c in message_type(name).constants] == [c[:2] for c in constants]


def _random_value(name: str, rng: np.random.Generator) -> dict[str, Any]:
    """A message of type ``name`` with random contents (sequences of 0 to 3 elements)."""
    out: dict[str, Any] = {}
    for field in message_type(name).fields:
        count = int(rng.integers(0, 4)) if field.type.is_sequence else field.type.array

        def one(base: str = field.type.base) -> Any:
            if base == "string":
                return "".join(rng.choice(list("abcxyz_/é"), size=int(rng.integers(0, 6))))
            if base == "bool":
                return bool(rng.integers(0, 2))
            if base.startswith("float"):
                value = float(rng.normal() * 100)
                return float(np.float32(value)) if base == "float32" else value
            if base == "byte":  # an octet; rosbags packs it signed, so stay below 128
                return int(rng.integers(0, 128))
            if base in ("char", "uint8", "int8", "int16", "uint16", "int32", "uint32"):
                bits = int(base[-2:]) if base[-2:].isdigit() else 8
                low = -(2 ** (bits - 1)) if base.startswith("int") else 0
                high = 2 ** (bits - 1) if base.startswith("int") else 2**bits
                return int(rng.integers(low, high))
            if base in MESSAGES:
                return _random_value(base, rng)
            return int(rng.integers(-(2**62), 2**62))

        out[field.name] = one() if count is None else [one() for _ in range(count)]
    return out


def _to_rosbags(name: str, value: dict[str, Any]) -> Any:
    kwargs = {}
    for field in message_type(name).fields:
        item = value[field.name]
        base = field.type.base
        if field.type.array is None:
            kwargs[field.name] = _to_rosbags(base, item) if base in MESSAGES else item
        elif base in MESSAGES:
            kwargs[field.name] = [_to_rosbags(base, x) for x in item]
        elif base == "string":
            kwargs[field.name] = list(item)
        else:
            kwargs[field.name] = np.array(item, dtype=cdr._DTYPE[base])
    return TYPESTORE.types[name](**kwargs)


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    if isinstance(a, list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_cdr_bytes_equal_rosbags_and_decode_back(name: str) -> None:
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(20):
        value = _random_value(name, rng)
        data = cdr.encode(name, value)
        assert data == bytes(TYPESTORE.serialize_cdr(_to_rosbags(name, value), name))
        assert _equal(cdr.decode(name, data), value)


def test_a_left_out_field_takes_its_msg_default() -> None:
    pose = cdr.decode("geometry_msgs/msg/Pose", cdr.encode("geometry_msgs/msg/Pose", {}))
    assert pose["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    assert default_value("std_msgs/msg/Empty") == {"structure_needs_at_least_one_member": 0}


def test_unknown_field_is_refused_with_the_valid_names() -> None:
    with pytest.raises(MessageError, match="no field 'positon'.*position"):
        cdr.encode("geometry_msgs/msg/Pose", {"positon": {}})


def test_value_out_of_range_names_the_field() -> None:
    with pytest.raises(MessageError, match="builtin_interfaces/msg/Time.nanosec"):
        cdr.encode("builtin_interfaces/msg/Time", {"sec": 0, "nanosec": -1})


def test_truncated_payload_is_a_message_error() -> None:
    data = cdr.encode("sensor_msgs/msg/JointState", {"name": ["a", "b"], "position": [1.0, 2.0]})
    for end in range(5, len(data), 3):
        with pytest.raises(MessageError):
            cdr.decode("sensor_msgs/msg/JointState", data[:end])


def test_unknown_type_lists_the_known_ones() -> None:
    with pytest.raises(MessageError, match="unknown message type.*sensor_msgs/msg/JointState"):
        message_type("sensor_msgs/msg/Imu")


def test_unsupported_msg_syntax_is_refused() -> None:
    for text in ("int32<=5 n\n", "int32[<=3] values\n", "wstring w\n", "float64 Bad\n"):
        with pytest.raises(MessageError):
            parse_msg("pkg/msg/T", text)


def test_a_bounded_string_is_a_string_on_the_wire_with_its_bound_in_the_type() -> None:
    bounded = parse_msg("pkg/msg/T", "string<=5 name\n").fields[0]
    assert (bounded.type.base, bounded.type.string_capacity) == ("string", 5)
    value = {"node_namespace": "/", "node_name": "vtt"}
    data = cdr.encode("rmw_dds_common/msg/NodeEntitiesInfo", value)
    assert data[4:] == b"\x02\x00\x00\x00/\x00\x00\x00\x04\x00\x00\x00vtt\x00" + bytes(8)


def test_dds_type_name_follows_ros2() -> None:
    assert dds_type_name("sensor_msgs/msg/JointState") == "sensor_msgs::msg::dds_::JointState_"


def test_tail_sequence_encoder_equals_encode() -> None:
    rng = np.random.default_rng(3)
    name = "std_msgs/msg/Float64MultiArray"
    for label in ("", "a", "axis0", "member"):  # every padding before the data
        fixed = {"layout": {"dim": [{"label": label, "size": 3, "stride": 3}], "data_offset": 0}}
        fast = cdr.tail_sequence_encoder(name, fixed)
        for size in (0, 1, 3, 12):
            values = rng.normal(size=size)
            assert fast(values) == cdr.encode(name, {**fixed, "data": values})
    joints = cdr.tail_sequence_encoder("sensor_msgs/msg/JointState", {"name": ["m0"]})
    assert joints(np.array([2.5])) == cdr.encode(
        "sensor_msgs/msg/JointState", {"name": ["m0"], "effort": [2.5]}
    )


def test_tail_sequence_encoder_needs_a_numeric_last_field() -> None:
    with pytest.raises(MessageError, match="not a numeric sequence"):
        cdr.tail_sequence_encoder("std_msgs/msg/Header", {})


@settings(max_examples=300, deadline=None)
@given(
    name=st.sampled_from(sorted(MESSAGES)),
    data=st.binary(min_size=0, max_size=96),
    damage=st.integers(min_value=0, max_value=95),
)
def test_any_bytes_decode_or_raise_a_message_error(name: str, data: bytes, damage: int) -> None:
    """What arrives from the network is untrusted: never another exception, never a hang."""
    rng = np.random.default_rng(damage)
    valid = bytearray(cdr.encode(name, _random_value(name, rng)))
    if damage < len(valid):
        valid[damage] ^= 0xFF  # one corrupt byte in a real message
    for payload in (bytes(valid), cdr.CDR_LE_HEADER + data):
        try:
            cdr.decode(name, payload)
        except MessageError:
            pass


def test_a_string_longer_than_the_buffer_is_refused_not_cut() -> None:
    data = cdr.encode("std_msgs/msg/String", {"data": "hello"})
    longer = data[:4] + (200).to_bytes(4, "little") + data[8:]
    with pytest.raises(MessageError, match="runs past"):
        cdr.decode("std_msgs/msg/String", longer)
