"""The ROS 2 node's inputs without DDS: checks before use, the free-speed limit, stop and
resume, and the DDS types against the message layer's own encoding."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from vtt.cli.ros2 import ros_domain
from vtt.control.reference import Reference
from vtt.core import cdr
from vtt.core.ros2msg import MESSAGES
from vtt.errors import VttError
from vtt.ros2.inputs import InputRefused, Inputs
from vtt.ros2.qos import DEFAULT
from vtt.truss.library import configuration
from vttmod.hardware import FREE_SPEED

DT = 0.02


def point(x: float, y: float, z: float, frame: str = "world") -> dict:
    return {"header": {"frame_id": frame}, "point": {"x": x, "y": y, "z": z}}


def vector(x: float, y: float, z: float, frame: str = "world") -> dict:
    return {"header": {"frame_id": frame}, "vector": {"x": x, "y": y, "z": z}}


@pytest.fixture
def tetra() -> Inputs:
    return Inputs(configuration("tetrahedron"), ("n3",))


def task_reference(inputs: Inputs) -> Reference:
    start = inputs.truss.positions[inputs.truss.node_index("n3")]
    return Reference(positions={"n3": start.copy()}, forces={"n3": np.zeros(3)})


@pytest.mark.parametrize(
    "message, reason",
    [
        (point(math.nan, 0.0, 1.0), "not finite"),
        (point(0.0, math.inf, 1.0), "not finite"),
        (point(0.0, 0.0, 1.05, frame="map"), "frame_id 'map'"),
        (point(0.0, 0.0, 1.05, frame=""), "frame_id ''"),
        (point(0.0, 0.0, 2.5), "outside its stroke"),
        (point(0.0, 0.0, 0.0), "outside"),  # in the base plane: stroke or reachability
    ],
)
def test_a_bad_target_is_refused_and_changes_nothing(tetra: Inputs, message, reason) -> None:
    ref = task_reference(tetra)
    with pytest.raises(InputRefused, match=reason):
        tetra.target_position("n3", message)
    assert tetra.targets == {}
    given = tetra.reference(ref, DT)
    assert np.array_equal(given.positions["n3"], ref.positions["n3"])


def test_a_target_on_a_node_not_controlled_is_refused(tetra: Inputs) -> None:
    with pytest.raises(InputRefused, match="not controlled"):
        tetra.target_position("n0", point(0.0, 0.0, 1.0))


def test_a_force_the_members_cannot_make_is_refused_one_they_can_is_taken(tetra) -> None:
    with pytest.raises(InputRefused, match="beyond its limits"):
        tetra.target_force("n3", vector(0.0, 0.0, -1000.0))
    with pytest.raises(InputRefused, match="not finite"):
        tetra.target_force("n3", vector(math.nan, 0.0, 0.0))
    assert tetra.forces == {}
    tetra.target_force("n3", vector(10.0, 0.0, 0.0))
    given = tetra.reference(task_reference(tetra), DT)
    assert np.array_equal(given.forces["n3"], [10.0, 0.0, 0.0])


def test_grasp_force_is_refused_when_negative_nan_or_without_a_grasp(tetra: Inputs) -> None:
    with pytest.raises(InputRefused, match="no two-node grasp"):
        tetra.set_grasp_force({"data": 10.0})
    grasp = Inputs(configuration("double_tetrahedron"), ("n3", "n7"), grasp=("n3", "n7"))
    for bad in (-1.0, math.nan):
        with pytest.raises(InputRefused, match="finite and >= 0"):
            grasp.set_grasp_force({"data": bad})
    with pytest.raises(InputRefused, match="beyond its limits"):
        grasp.set_grasp_force({"data": 5000.0})
    grasp.set_grasp_force({"data": 40.0})
    P = grasp.truss.positions
    ref = Reference(positions={"n3": P[3].copy(), "n7": P[7].copy()})
    forces = grasp.reference(ref, DT).forces
    axis = (P[7] - P[3]) / np.linalg.norm(P[7] - P[3])
    # each node squeezes half of it toward the other
    assert np.allclose(forces["n3"], 20.0 * axis) and np.allclose(forces["n7"], -20.0 * axis)


def test_a_target_is_approached_at_the_members_free_speed(tetra: Inputs) -> None:
    truss = tetra.truss
    start = truss.positions[3].copy()
    goal = start + np.array([0.03, 0.0, 0.04])
    tetra.target_position("n3", point(*goal))
    # eq. (3) by hand: the members at n3 change length at u_i · v; the fastest of them
    # reaches the free speed
    direction = (goal - start) / np.linalg.norm(goal - start)
    feet = truss.positions[:3]
    u = (start - feet) / np.linalg.norm(start - feet, axis=1)[:, None]
    expected = FREE_SPEED / np.abs(u @ direction).max()
    ref = task_reference(tetra)
    first = tetra.reference(ref, DT).positions["n3"]
    assert np.linalg.norm(first - start) == pytest.approx(expected * DT, rel=1e-9)
    assert np.allclose((first - start) / np.linalg.norm(first - start), direction)
    trail = [first]
    for _ in range(200):
        trail.append(tetra.reference(ref, DT).positions["n3"])
    assert np.allclose(trail[-1], goal, atol=1e-12)
    steps = np.linalg.norm(np.diff(trail, axis=0), axis=1)
    assert steps.max() <= FREE_SPEED / np.abs(u @ direction).min() * DT * (1 + 1e-9)


def test_after_resume_the_reference_comes_back_to_the_task_at_bounded_speed(tetra) -> None:
    start = tetra.truss.positions[3].copy()
    tetra.reference(Reference(positions={"n3": start}), DT)
    tetra.stop()
    assert tetra.stopped
    moved_on = start + np.array([0.0, 0.0, 0.05])  # where the task went meanwhile
    tetra.resume()
    assert not tetra.stopped
    given = [tetra.reference(Reference(positions={"n3": moved_on}), DT).positions["n3"]]
    assert 0 < np.linalg.norm(given[0] - start) <= 2 * FREE_SPEED * DT
    for _ in range(100):
        given.append(tetra.reference(Reference(positions={"n3": moved_on}), DT).positions["n3"])
    assert np.allclose(given[-1], moved_on)
    # caught up: the task's reference passes through unchanged from then on
    later = moved_on + np.array([0.0, 0.01, 0.0])
    assert np.array_equal(
        tetra.reference(Reference(positions={"n3": later}), DT).positions["n3"], later
    )


def test_the_dds_types_encode_as_the_message_layer_does() -> None:
    dds = pytest.importorskip("vtt.ros2.dds")
    from test_ros2msg import _random_value

    for name in sorted(MESSAGES):
        rng = np.random.default_rng(sum(map(ord, name)))
        for _ in range(5):
            value = _random_value(name, rng)
            data = cdr.encode(name, value)
            kind = dds.idl_type(name)
            assert kind.__idl_typename__ == name.replace("/msg/", "::msg::dds_::") + "_"
            sample = kind.deserialize(data)  # the derived type reads the message layer's bytes
            assert sample.serialize(use_version_2=False) == data, name  # and writes them
            assert cdr.encode(name, dds.from_sample(sample)) == data


def test_ros_domain_comes_from_the_option_then_the_environment(monkeypatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert ros_domain(None) == 42
    assert ros_domain(7) == 7
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert ros_domain(None) == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(VttError, match="ROS_DOMAIN_ID"):
        ros_domain(None)


def test_a_publisher_leaving_is_not_taken_for_a_message() -> None:
    dds = pytest.importorskip("vtt.ros2.dds")
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    graph = dds.Graph("vtt_test", domain=200 + os.getpid() % 30)
    try:
        graph.reader("/vtt/stop", "std_msgs/msg/Empty", DEFAULT)
        kind = dds.idl_type("std_msgs/msg/Empty")
        topic = Topic(graph.participant, "rt/vtt/stop", kind)
        writer = DataWriter(graph.participant, topic, qos=dds.qos(DEFAULT))
        writer.write(kind(structure_needs_at_least_one_member=0))
        deadline = time.monotonic() + 5.0
        taken: list = []
        while not taken and time.monotonic() < deadline:
            taken = graph.take("/vtt/stop")
            time.sleep(0.01)
        assert taken == [{"structure_needs_at_least_one_member": 0}]
        writer.dispose(kind(structure_needs_at_least_one_member=0))  # a publisher leaving
        del writer
        time.sleep(0.1)
        assert graph.take("/vtt/stop") == []
    finally:
        graph.close()
