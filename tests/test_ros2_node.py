"""``vtt ros2`` on the loopback interface, seen by an independent DDS participant.

The participant's types are built from the ``rosbags`` Jazzy typestore's own
definitions of the ROS 2 messages (not from the project's message layer), named
and encoded as ROS 2 on ``rmw_cyclonedds_cpp`` does (``rt/`` topics,
``pkg::msg::dds_::Type_``, XCDR1). It reads the endpoints' USER_DATA type hashes
from DDS discovery and compares them with rosbags' RIHS01 hashes and literal hashes
of the Jazzy packages. The node runs as ``vtt ros2`` in a subprocess, every loop
bounded in time.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

cyclonedds = pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

# The imports below come after the importorskip calls on purpose (hence E402).
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import make_idl_struct  # noqa: E402
from cyclonedds.idl import types as idl  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from vtt.truss.library import configuration  # noqa: E402
from vttmod.hardware import FREE_SPEED  # noqa: E402

TYPESTORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
Nodetype = rosbags_typesys.base.Nodetype

#: Literal RIHS01 hashes of the ROS 2 Jazzy packages (rosidl's generated type support).
JAZZY = {
    "sensor_msgs/msg/JointState": (
        "a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    ),
    "tf2_msgs/msg/TFMessage": "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "geometry_msgs/msg/WrenchStamped": (
        "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77"
    ),
    "rosgraph_msgs/msg/Clock": "692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "rmw_dds_common/msg/ParticipantEntitiesInfo": (
        "91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e"
    ),
}

CONTROL_PERIOD = 0.02  # s, the task runner's
MODE_HOLD = 0  # vttmod.modes, as the diagnostics name it: "hold"

#: Cyclone DDS on the loopback interface only, unicast discovery of local peers.
LOOPBACK = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>"
    "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

_BASES: dict[str, Any] = {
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
}
_TYPES: dict[str, Any] = {}


def rosbags_type(name: str) -> Any:
    """A Cyclone DDS type of ``name`` built from the rosbags typestore's field definitions."""
    if name in _TYPES:
        return _TYPES[name]

    def element(node: Any) -> Any:
        kind, spec = node
        if kind == Nodetype.BASE:
            base, bound = spec
            if base == "string":
                return idl.bounded_str[bound] if bound else str
            return _BASES[base]
        if kind == Nodetype.NAME:
            return rosbags_type(spec)
        inner, size = spec
        if kind == Nodetype.ARRAY:
            return idl.array[element(inner), size]
        return idl.sequence[element(inner)]

    _, fields = TYPESTORE.fielddefs[name]
    pkg, sub, short = name.split("/")
    _TYPES[name] = make_idl_struct(
        f"{short}_", f"{pkg}::{sub}::dds_::{short}_", {f: element(node) for f, node in fields}
    )
    return _TYPES[name]


def dds_qos(reliable: bool = True, depth: int = 10, transient_local: bool = False) -> Qos:
    return Qos(
        Policy.Reliability.Reliable(duration(seconds=1))
        if reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth),
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


class Peer:
    """The independent participant: readers that keep every sample with its arrival time."""

    def __init__(self, domain: int) -> None:
        self.dp = DomainParticipant(domain)
        self.readers: dict[str, DataReader] = {}
        self.samples: dict[str, list[tuple[float, Any]]] = {}
        self.writers: dict[str, DataWriter] = {}
        self.publications = BuiltinDataReader(self.dp, BuiltinTopicDcpsPublication)
        self.endpoints: list[Any] = []

    def subscribe(self, topic: str, type_name: str, **qos: Any) -> None:
        dds_topic = topic if topic == "ros_discovery_info" else "rt" + topic
        self.readers[topic] = DataReader(
            self.dp, Topic(self.dp, dds_topic, rosbags_type(type_name)), qos=dds_qos(**qos)
        )
        self.samples[topic] = []

    def publisher(self, topic: str, type_name: str) -> Callable[..., None]:
        writer = DataWriter(
            self.dp, Topic(self.dp, "rt" + topic, rosbags_type(type_name)), qos=dds_qos()
        )
        self.writers[topic] = writer
        return lambda **fields: writer.write(rosbags_type(type_name)(**fields))

    def pump(self) -> None:
        now = time.monotonic()
        for topic, reader in self.readers.items():
            kind = reader.topic.data_type
            # (a writer leaving gives an invalid sample: no data)
            self.samples[topic].extend((now, s) for s in reader.take(256) if isinstance(s, kind))
        self.endpoints.extend(e for e in self.publications.take(64) if e.topic_name)

    def wait(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump()
            if condition():
                return
            time.sleep(0.005)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def latest(self, topic: str) -> Any:
        return self.samples[topic][-1][1]


def seconds(time_msg: Any) -> float:
    return time_msg.sec + 1e-9 * time_msg.nanosec


def stamp(header: Any) -> float:
    return seconds(header.stamp)


def header(frame: str = "world") -> Any:
    Time = rosbags_type("builtin_interfaces/msg/Time")
    return rosbags_type("std_msgs/msg/Header")(stamp=Time(sec=0, nanosec=0), frame_id=frame)


@pytest.fixture(scope="module")
def domain() -> Any:
    """A domain of its own on loopback (Cyclone reads CYCLONEDDS_URI at its first participant)."""
    previous = os.environ.get("CYCLONEDDS_URI")
    os.environ["CYCLONEDDS_URI"] = LOOPBACK
    yield 100 + os.getpid() % 100
    if previous is None:
        os.environ.pop("CYCLONEDDS_URI")
    else:
        os.environ["CYCLONEDDS_URI"] = previous


def start_node(task: str, domain: int, *args: str) -> subprocess.Popen[str]:
    env = dict(os.environ, CYCLONEDDS_URI=LOOPBACK)
    env.pop("ROS_DOMAIN_ID", None)
    command = [sys.executable, "-m", "vtt.cli", "ros2", task, "--domain", str(domain), *args]
    return subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def finish(node: subprocess.Popen[str], timeout: float = 60.0) -> tuple[int, str, str]:
    try:
        out, err = node.communicate(timeout=timeout)
    finally:
        if node.poll() is None:
            node.kill()
            node.communicate()
    return node.returncode, out, err


PUBLISHED = {
    "/vtt/member_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/vtt/markers": "visualization_msgs/msg/MarkerArray",
    "/vtt/nodes/n3/wrench": "geometry_msgs/msg/WrenchStamped",
    "/vtt/nodes/n7/wrench": "geometry_msgs/msg/WrenchStamped",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def test_every_topic_reaches_an_independent_participant_with_ros2_type_hashes(domain) -> None:
    peer = Peer(domain)
    for topic, type_name in PUBLISHED.items():
        if topic == "/clock":
            peer.subscribe(topic, type_name, reliable=False, depth=1)
        elif topic == "/tf":
            peer.subscribe(topic, type_name, depth=100)
        else:
            peer.subscribe(topic, type_name, depth=100)
    peer.subscribe(
        "ros_discovery_info",
        "rmw_dds_common/msg/ParticipantEntitiesInfo",
        depth=1,
        transient_local=True,
    )
    node = start_node("grasp_xy_circle", domain, "--duration", "3", "--json")
    try:
        peer.wait(
            lambda: all(peer.samples[t] for t in PUBLISHED) and peer.samples["ros_discovery_info"],
            60.0,
            "a message on every topic",
        )
        peer.wait(lambda: node.poll() is not None, 60.0, "the end of the run")
        code, out, err = finish(node)
    finally:
        if node.poll() is None:
            node.kill()
    peer.pump()
    assert code == 0, err

    truss = configuration("double_tetrahedron")
    states = [s for _, s in peer.samples["/vtt/member_states"]]
    assert list(states[0].name) == list(truss.member_names)
    # at the control rate: one message a tick, stamped with the tick (a reliable keep-last
    # 10 writer may drop a sample for a reader that falls behind on a loaded machine, as in
    # ROS 2: nearly all ticks arrive, in order, each a whole number of periods apart)
    stamps = np.array([stamp(s.header) for s in states])
    ticks = np.diff(stamps) / CONTROL_PERIOD
    assert np.allclose(ticks, np.round(ticks), atol=1e-6) and (np.round(ticks) >= 1).all()
    assert np.median(ticks) == pytest.approx(1.0)
    assert len(states) >= 0.9 * (stamps[-1] - stamps[0]) / CONTROL_PERIOD
    # /tf agrees with the member lengths: |p_a - p_b| of the frames is each member's length
    tf = peer.samples["/tf"][-1][1]
    frames = {t.child_frame_id: t.transform.translation for t in tf.transforms}
    assert set(frames) == set(truss.node_names)
    assert {t.header.frame_id for t in tf.transforms} == {"world"}
    last = next(s for s in states if stamp(s.header) == stamp(tf.transforms[0].header))
    for (a, b), length in zip(truss.member_nodes, last.position, strict=True):
        pa, pb = (frames[truss.node_names[k]] for k in (a, b))
        distance = math.dist((pa.x, pa.y, pa.z), (pb.x, pb.y, pb.z))
        assert distance == pytest.approx(length, abs=2e-3)
    # the grasp squeezes: the two grasp nodes push against each other along y
    n3 = peer.latest("/vtt/nodes/n3/wrench").wrench.force
    n7 = peer.latest("/vtt/nodes/n7/wrench").wrench.force
    assert n3.y - n7.y > 20.0
    markers = peer.latest("/vtt/markers").markers
    assert {m.ns for m in markers} >= {"members", "nodes", "labels"}
    status = peer.latest("/diagnostics").status
    assert {s.hardware_id for s in status} == set(truss.member_names)
    clocks = [seconds(c.clock) for _, c in peer.samples["/clock"]]
    assert all(0 <= c <= 3.0 for c in clocks)
    # paced at --speed 1: the member states of 3 simulated s arrive over about 3 wall s
    arrivals = [t for t, _ in peer.samples["/vtt/member_states"]]
    assert arrivals[-1] - arrivals[0] >= 0.9 * (stamps[-1] - stamps[0])
    # the node in the ROS 2 graph, its endpoints' GIDs among the DDS publications
    info = peer.latest("ros_discovery_info")
    assert [(n.node_namespace, n.node_name) for n in info.node_entities_info_seq] in (
        [("/", "vtt")],
        [],  # its goodbye, when the last sample is the one sent on leaving
    )
    announced = [s for _, s in peer.samples["ros_discovery_info"] if s.node_entities_info_seq][
        -1
    ].node_entities_info_seq[0]  # the last announcement, with every writer made
    writers = {bytes(g.data) for g in announced.writer_gid_seq}
    node_endpoints = [e for e in peer.endpoints if e.key.bytes in writers]
    assert {e.topic_name for e in node_endpoints} >= {"rt" + t for t in PUBLISHED}
    assert bytes(info.gid.data) == node_endpoints[0].participant_key.bytes
    # every endpoint's USER_DATA: typehash=RIHS01_<hex>; equal to rosbags' and Jazzy's
    by_topic = {t: n for t, n in PUBLISHED.items()}
    for endpoint in node_endpoints:
        ros_topic = endpoint.topic_name.removeprefix("rt")
        type_name = by_topic.get(ros_topic)
        if type_name is None:
            continue
        pkg, _, short = type_name.split("/")
        assert endpoint.type_name == f"{pkg}::msg::dds_::{short}_"
        user_data = endpoint.qos[Policy.Userdata].data.decode()
        assert user_data == f"typehash={TYPESTORE.hash_rihs01(type_name)};"
        if type_name in JAZZY:
            assert user_data == f"typehash=RIHS01_{JAZZY[type_name]};"
    discovery = [e for e in peer.endpoints if e.topic_name == "ros_discovery_info"]
    assert discovery and discovery[0].qos[Policy.Userdata].data.decode() == (
        "typehash=RIHS01_" + JAZZY["rmw_dds_common/msg/ParticipantEntitiesInfo"] + ";"
    )


HOLD_TASK = """\
format: vtt-task/2
name: tetrahedron_hold_n3
truss: tetrahedron
controller: length
reference: {type: node_motion, node: n3, motion: {type: hold, duration: 30.0}}
"""


def node_position(peer: Peer, node: str = "n3") -> np.ndarray:
    for t in peer.latest("/tf").transforms:
        if t.child_frame_id == node:
            p = t.transform.translation
            return np.array([p.x, p.y, p.z])
    raise AssertionError(f"no frame {node}")


def refusals(peer: Peer) -> list[str]:
    return [
        s.message
        for _, array in peer.samples["/diagnostics"]
        for s in array.status
        if s.name == "vtt/inputs"
    ]


def test_targets_move_the_node_stop_holds_and_bad_input_is_refused(domain, tmp_path: Path):
    task = tmp_path / "hold.yaml"
    task.write_text(HOLD_TASK)
    peer = Peer(domain)
    peer.subscribe("/tf", "tf2_msgs/msg/TFMessage", depth=100)
    peer.subscribe("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", depth=100)
    peer.subscribe("/clock", "rosgraph_msgs/msg/Clock", reliable=False, depth=1)
    peer.subscribe("/vtt/nodes/n3/reference_position", "geometry_msgs/msg/PointStamped", depth=100)
    Point = rosbags_type("geometry_msgs/msg/Point")
    target = peer.publisher("/vtt/nodes/n3/target_position", "geometry_msgs/msg/PointStamped")
    stop = peer.publisher("/vtt/stop", "std_msgs/msg/Empty")
    resume = peer.publisher("/vtt/resume", "std_msgs/msg/Empty")
    node = start_node(str(task), domain, "--duration", "9", "--speed", "0.5")
    try:
        peer.wait(lambda: bool(peer.samples["/tf"]), 60.0, "the node's /tf")
        # the subscriptions matched (the node makes them before it runs)
        peer.wait(
            lambda: all(w.get_matched_subscriptions() for w in peer.writers.values()),
            10.0,
            "the node's subscriptions",
        )
        start = node_position(peer)

        # a NaN target and one in another frame are refused, and nothing moves
        target(header=header(), point=Point(x=math.nan, y=0.0, z=1.0))
        target(header=header("map"), point=Point(x=0.0, y=0.0, z=1.05))
        peer.wait(lambda: len(refusals(peer)) >= 2, 10.0, "two refusals")
        assert "not finite" in refusals(peer)[0]
        assert "frame_id 'map'" in refusals(peer)[1]
        time.sleep(0.3)
        peer.pump()
        assert np.linalg.norm(node_position(peer) - start) < 2e-3

        # a target 5 cm up moves the node there, its reference no faster than free speed
        goal = start + np.array([0.0, 0.0, 0.05])
        target(header=header(), point=Point(x=goal[0], y=goal[1], z=goal[2]))
        peer.wait(
            lambda: np.linalg.norm(node_position(peer) - goal) < 0.01, 20.0, "the node at its goal"
        )
        refs = [
            (stamp(r.header), r.point) for _, r in peer.samples["/vtt/nodes/n3/reference_position"]
        ]
        t_ref = np.array([t for t, _ in refs])
        p_ref = np.array([[p.x, p.y, p.z] for _, p in refs])
        speed = np.linalg.norm(np.diff(p_ref, axis=0), axis=1) / np.diff(t_ref)
        # n3's members are m03, m13, m23: |L̇_i| = |u_i · Ṗ| <= free speed for each
        truss = configuration("tetrahedron")
        feet = truss.positions[:3]
        u = (start - feet) / np.linalg.norm(start - feet, axis=1)[:, None]
        fastest = FREE_SPEED / np.abs(u @ np.array([0.0, 0.0, 1.0])).max()
        assert speed.max() <= fastest * 1.05
        assert speed.max() >= 0.5 * fastest  # it does move at about that speed

        # /vtt/stop: every module reports hold within 3 control periods of the stop
        peer.pump()
        stopped_at = seconds(peer.latest("/clock").clock)
        sent = len(peer.samples["/diagnostics"])
        stop(structure_needs_at_least_one_member=0)

        def all_hold() -> bool:
            for _, array in peer.samples["/diagnostics"][sent:]:
                modes = {v.value for s in array.status for v in s.values if v.key == "mode"}
                if modes == {"hold"}:
                    return True
            return False

        peer.wait(all_hold, 10.0, "every module in hold")
        later = [a for _, a in peer.samples["/diagnostics"][sent:]]
        held = next(
            stamp(a.header)
            for a in later
            if {v.value for s in a.status for v in s.values if v.key == "mode"} == {"hold"}
        )
        # the node says which tick took the stop: a tick or two after the last /clock seen
        taken = next(stamp(a.header) for a in later if a.status[0].name == "vtt/stop")
        assert stopped_at <= taken <= stopped_at + 0.2
        assert taken <= held <= taken + 3 * CONTROL_PERIOD + 1e-9
        # latched: still held a while later, the node where it stopped
        frozen = node_position(peer)
        time.sleep(0.5)
        peer.pump()
        assert np.linalg.norm(node_position(peer) - frozen) < 2e-3
        resume(structure_needs_at_least_one_member=0)
        code, _, err = finish(node)
    finally:
        if node.poll() is None:
            node.kill()
    assert code == 0, err
    assert "refused a message on /vtt/nodes/n3/target_position" in err
