"""ROS 2 over DDS with Cyclone DDS's Python binding, as ``rmw_cyclonedds_cpp`` does it.

What a ROS 2 Jazzy node on ``rmw_cyclonedds_cpp`` puts on the wire, and what this
module reproduces:

- a ROS topic ``/a/b`` is the DDS topic ``rt/a/b``; its type is named
  ``pkg::msg::dds_::Type_`` and carried in XCDR1 (classic CDR), the only data
  representation rmw_cyclonedds_cpp's type support allows;
- every reader and writer carries ``typehash=RIHS01_<hex>;`` in its USER_DATA, the
  participant ``enclave=/;``;
- writers do not dispose on unregister (``autodispose`` off), as rmw's;
- samples are written as the message layer encodes them (:mod:`vtt.core.cdr`);
- the node's name and its readers' and writers' GIDs are announced on
  ``ros_discovery_info`` (``rmw_dds_common/msg/ParticipantEntitiesInfo``): a GID is
  the entity's 16-byte DDS GUID (rmw_cyclonedds_cpp's ``convert_guid_to_gid``).

The DDS types are built from the message layer's definitions
(:mod:`vtt.core.ros2msg`), the hashes are the message layer's
(:mod:`vtt.core.typehash`). Messages go in and out as the message layer's plain
mappings.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import Any

from cyclonedds._clayer import ddspy_write
from cyclonedds.core import DDSException
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct, make_idl_struct
from cyclonedds.idl import types as idl
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from vtt.core import cdr
from vtt.core.ros2msg import dds_type_name, message_type
from vtt.core.typehash import type_hash
from vtt.errors import VttError
from vtt.ros2.qos import DISCOVERY, Profile

#: IDL types of the ``.msg`` primitives (rosidl: ``char`` is an IDL uint8, ``byte`` an octet).
_PRIMITIVES: Mapping[str, Any] = {
    "bool": bool,
    "byte": idl.byte,
    "char": idl.uint8,
    "int8": idl.int8,
    "uint8": idl.uint8,
    "int16": idl.int16,
    "uint16": idl.uint16,
    "int32": idl.int32,
    "uint32": idl.uint32,
    "int64": idl.int64,
    "uint64": idl.uint64,
    "float32": idl.float32,
    "float64": idl.float64,
    "string": str,
}

#: The topic of the ROS 2 graph announcements (no ``rt/`` prefix: not a ROS topic).
DISCOVERY_TOPIC = "ros_discovery_info"
DISCOVERY_TYPE = "rmw_dds_common/msg/ParticipantEntitiesInfo"

#: How long a reliable write may block on a full peer [s] before it fails.
MAX_BLOCKING = 0.1


class DdsError(VttError, RuntimeError):
    """The DDS layer failed (a participant, topic, reader or writer could not be made)."""


def dds_topic_name(ros_topic: str) -> str:
    """The DDS topic of ROS topic ``ros_topic`` (``/vtt/stop`` -> ``rt/vtt/stop``)."""
    if not ros_topic.startswith("/"):
        raise DdsError(f"ROS topic {ros_topic!r} must be absolute (start with '/')")
    return "rt" + ros_topic


@functools.cache
def idl_type(name: str) -> type[IdlStruct]:
    """The Cyclone DDS type of message ``name`` (``pkg/msg/Type``), named as ROS 2 names it."""
    fields: dict[str, Any] = {}
    for field in message_type(name).fields:
        ftype = field.type
        if ftype.is_primitive:
            element = (
                idl.bounded_str[ftype.string_capacity]  # type: ignore[misc]  # runtime generic
                if ftype.string_capacity
                else _PRIMITIVES[ftype.base]
            )
        else:
            element = idl_type(ftype.base)
        if ftype.array is None:
            fields[field.name] = element
        elif ftype.is_sequence:
            fields[field.name] = idl.sequence[element]  # type: ignore[misc]  # runtime generic
        else:
            fields[field.name] = idl.array[element, ftype.array]  # type: ignore[misc]  # ditto
    return make_idl_struct(name.rsplit("/", 1)[1] + "_", dds_type_name(name), fields)


def from_sample(sample: Any) -> Any:
    """A DDS sample as the message layer's plain mapping (lists for arrays)."""
    if dataclasses.is_dataclass(sample) and not isinstance(sample, type):
        return {f.name: from_sample(getattr(sample, f.name)) for f in dataclasses.fields(sample)}
    if isinstance(sample, list | tuple):
        return [from_sample(x) for x in sample]
    return sample


def qos(profile: Profile, user_data: bytes = b"") -> Qos:
    """The DDS QoS of ``profile`` for a reader or writer, in XCDR1, with ``user_data``."""
    policies: list[Any] = [
        Policy.Reliability.Reliable(duration(seconds=MAX_BLOCKING))
        if profile.reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(profile.depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.WriterDataLifecycle(autodispose=False),
    ]
    if profile.transient_local:
        policies += [
            Policy.Durability.TransientLocal,
            Policy.DurabilityService(
                cleanup_delay=0,
                history=Policy.History.KeepLast(profile.depth),
                max_samples=-1,
                max_instances=-1,
                max_samples_per_instance=-1,
            ),
        ]
    else:
        policies.append(Policy.Durability.Volatile)
    if user_data:
        policies.append(Policy.Userdata(user_data))
    return Qos(*policies)


def _write_cdr(writer: DataWriter, data: bytes) -> None:
    """Write ``data``, a sample already in XCDR1 (with its header), on ``writer``.

    ``DataWriter.write`` serialises an IDL sample and hands the bytes to this same
    call; the message layer's encoder gives those bytes directly (equal to the
    derived type's own, tested) and six times faster, which keeps a tick's dozen
    messages well inside the control period.
    """
    padded = data + bytes(-len(data) % 4)  # as DataWriter.write pads them
    if ddspy_write(writer._ref, padded) < 0:
        raise DdsError(f"writing on {writer.topic.name} failed")


def type_hash_user_data(name: str) -> bytes:
    """The USER_DATA of an endpoint of type ``name``: ``typehash=RIHS01_<hex>;``."""
    return f"typehash={type_hash(name)};".encode()


def gid(guid_bytes: bytes) -> dict[str, Any]:
    """A ``rmw_dds_common/msg/Gid`` of a 16-byte DDS GUID."""
    if len(guid_bytes) != 16:
        raise DdsError(f"a DDS GUID has 16 bytes, got {len(guid_bytes)}")
    return {"data": list(guid_bytes)}


class Graph:
    """One DDS participant as one ROS 2 node: its writers and readers, announced.

    Args:
        node: The node's name (``ros2 node list`` shows ``/<node>``).
        domain: The DDS domain (ROS_DOMAIN_ID).
        namespace: The node's namespace.
    """

    def __init__(self, node: str, domain: int = 0, namespace: str = "/") -> None:
        if not 0 <= domain <= 232:
            raise DdsError(f"ROS domain {domain} is outside 0..232")
        self.node, self.namespace, self.domain = node, namespace, domain
        try:
            self.participant = DomainParticipant(domain, qos=Qos(Policy.Userdata(b"enclave=/;")))
            self._announcer = DataWriter(
                self.participant,
                Topic(self.participant, DISCOVERY_TOPIC, idl_type(DISCOVERY_TYPE)),
                qos=qos(DISCOVERY, type_hash_user_data(DISCOVERY_TYPE)),
            )
        except DDSException as exc:
            raise DdsError(f"cannot join DDS domain {domain}: {exc}") from exc
        self._topics: dict[str, Topic] = {}
        self._writers: dict[str, tuple[str, Any]] = {}
        self._readers: dict[str, tuple[str, Any]] = {}
        self.closed = False

    @property
    def gid(self) -> bytes:
        """The participant's GID: its 16-byte GUID."""
        return self.participant.guid.bytes

    def _topic(self, ros_topic: str, type_name: str) -> Topic:
        topic = self._topics.get(ros_topic)
        if topic is None:
            topic = Topic(self.participant, dds_topic_name(ros_topic), idl_type(type_name))
            self._topics[ros_topic] = topic
        return topic

    def writer(self, ros_topic: str, type_name: str, profile: Profile) -> DataWriter:
        """The writer of ``ros_topic`` (made and announced the first time)."""
        return self._endpoint(self._writers, DataWriter, ros_topic, type_name, profile)

    def reader(self, ros_topic: str, type_name: str, profile: Profile) -> DataReader:
        """The reader of ``ros_topic`` (made and announced the first time)."""
        return self._endpoint(self._readers, DataReader, ros_topic, type_name, profile)

    def _endpoint(
        self,
        endpoints: dict[str, tuple[str, Any]],
        kind: Any,
        ros_topic: str,
        type_name: str,
        profile: Profile,
    ) -> Any:
        if ros_topic not in endpoints:
            topic = self._topic(ros_topic, type_name)
            endpoint = kind(
                self.participant, topic, qos=qos(profile, type_hash_user_data(type_name))
            )
            endpoints[ros_topic] = (type_name, endpoint)
            self.announce()
        known, endpoint = endpoints[ros_topic]
        if known != type_name:
            raise DdsError(f"{ros_topic} carries {known}, not {type_name}")
        return endpoint

    def publish(self, ros_topic: str, type_name: str, message: Mapping[str, Any]) -> None:
        """Write ``message`` (a ``type_name`` mapping) on ``ros_topic`` (its writer made before)."""
        _, writer = self._writers[ros_topic]
        _write_cdr(writer, cdr.encode(type_name, message))

    def take(self, ros_topic: str, limit: int = 64) -> list[dict[str, Any]]:
        """The messages received on ``ros_topic`` since the last call, oldest first.

        Only data: the notice DDS gives when a publisher leaves (an invalid sample,
        no message) is dropped, so that a ``ros2 topic pub --once`` ending is not
        taken for a second message."""
        type_name, reader = self._readers[ros_topic]
        kind = idl_type(type_name)
        return [from_sample(s) for s in reader.take(limit) if isinstance(s, kind)]

    def entities_info(self) -> dict[str, Any]:
        """This participant's ``ParticipantEntitiesInfo``: the node and its endpoints' GIDs."""
        return {
            "gid": gid(self.gid),
            "node_entities_info_seq": [
                {
                    "node_namespace": self.namespace,
                    "node_name": self.node,
                    "reader_gid_seq": [gid(r.guid.bytes) for _, r in self._readers.values()],
                    "writer_gid_seq": [gid(w.guid.bytes) for _, w in self._writers.values()],
                }
            ],
        }

    def announce(self) -> None:
        """Publish :meth:`entities_info` on ``ros_discovery_info`` (rmw does at each change)."""
        _write_cdr(self._announcer, cdr.encode(DISCOVERY_TYPE, self.entities_info()))

    def close(self) -> None:
        """Leave the graph: announce no node (the participant goes with the process or GC)."""
        if self.closed:
            return
        self.closed = True
        goodbye = {"gid": gid(self.gid), "node_entities_info_seq": []}
        _write_cdr(self._announcer, cdr.encode(DISCOVERY_TYPE, goodbye))
