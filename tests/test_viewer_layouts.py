"""The shipped rviz2 config and Foxglove layout name topics, types, frames and members that a
grasp run's log really has, as an MCAP reader that is not the project's decodes it."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from vtt.control.config import CONTROL_PERIOD, ControllerConfig
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.runlog import LogLayout, RunLog
from vtt.core.runner import run
from vtt.sim.backend import SimBackend
from vtt.sim.scene import Scene
from vtt.truss.library import GRASP_NODES, configuration
from vtt.viewer.layouts import FOXGLOVE_LAYOUT, RVIZ_CONFIG

#: The message type each rviz2 display class shows.
RVIZ_TYPES = {
    "rviz_default_plugins/MarkerArray": "visualization_msgs/msg/MarkerArray",
    "rviz_default_plugins/PointStamped": "geometry_msgs/msg/PointStamped",
    "rviz_default_plugins/Wrench": "geometry_msgs/msg/WrenchStamped",
}


@pytest.fixture(scope="module")
def log_topics(tmp_path_factory: pytest.TempPathFactory):
    """Topic -> (type, first decoded message) of the log of the grasp nodes of the double
    tetrahedron pressing inwards for 0.3 s on the twin, streamed by the runner."""
    truss = configuration("double_tetrahedron")
    nodes = GRASP_NODES["double_tetrahedron"]
    controller = make_controller("paper", truss, ControllerConfig(controlled_nodes=nodes))
    start = {n: truss.positions[truss.node_index(n)].copy() for n in nodes}
    squeeze = {nodes[0]: np.array([0.0, 5.0, 0.0]), nodes[1]: np.array([0.0, -5.0, 0.0])}
    path = tmp_path_factory.mktemp("log") / "grasp.mcap"
    log = RunLog(path, LogLayout.of_truss(truss, nodes))
    backend = SimBackend(Scene(truss), seed=0)
    run(controller, backend, lambda t: Reference(start, squeeze), 0.3, CONTROL_PERIOD, sinks=[log])
    topics: dict[str, tuple[str, object]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, (schema.name, decoded))
    return topics


def test_the_rviz_config_shows_topics_of_the_log_with_their_types(log_topics):
    config = yaml.safe_load(RVIZ_CONFIG.read_text())
    manager = config["Visualization Manager"]
    tf_type, tf = log_topics["/tf"]
    assert tf_type == "tf2_msgs/msg/TFMessage"
    assert manager["Global Options"]["Fixed Frame"] == tf.transforms[0].header.frame_id
    shown = 0
    for display in manager["Displays"]:
        topic = display.get("Topic", {}).get("Value")
        if topic is None:
            continue
        assert topic in log_topics, f"{display['Name']}: {topic} is not in the log"
        assert log_topics[topic][0] == RVIZ_TYPES[display["Class"]]
        # every topic the log writes is reliable, volatile, keep-last (ROS 2's defaults)
        assert display["Topic"]["Reliability Policy"] == "Reliable"
        assert display["Topic"]["Durability Policy"] == "Volatile"
        shown += 1
    assert shown >= 3
    markers = log_topics["/vtt/markers"][1]
    namespaces = {marker.ns for marker in markers.markers}
    display = next(d for d in manager["Displays"] if d["Class"].endswith("MarkerArray"))
    assert set(display["Namespaces"]) == namespaces


def _topic_of(message_path: str) -> str:
    return re.match(r"^(/[^.{\[]+)", message_path).group(1)


def test_the_foxglove_layout_plots_topics_fields_and_members_of_the_log(log_topics):
    layout = json.loads(FOXGLOVE_LAYOUT.read_text())
    panels = layout["configById"]
    placed = re.findall(r'"([A-Za-z0-9]+![A-Za-z_0-9]+)"', json.dumps(layout["layout"]))
    assert sorted(placed) == sorted(panels)  # every panel placed once, none missing
    states = log_topics["/vtt/member_states"][1]
    frames = {t.child_frame_id for t in log_topics["/tf"][1].transforms}
    for panel_id, panel in panels.items():
        for topic in panel.get("topics", {}):
            assert topic in log_topics, f"{panel_id}: {topic}"
        if "topicToRender" in panel:
            assert log_topics[panel["topicToRender"]][0] == "diagnostic_msgs/msg/DiagnosticArray"
        if "topicPath" in panel:
            assert panel["topicPath"] in log_topics
        for entry in panel.get("paths", []):
            value = entry["value"]
            topic = _topic_of(value)
            assert topic in log_topics, f"{panel_id}: {value}"
            message = log_topics[topic][1]
            if (index := re.search(r"\.effort\[(\d+)\]$", value)) is not None:
                assert states.name[int(index.group(1))] == entry["label"]
                continue
            if (frame := re.search(r'child_frame_id=="([^"]+)"', value)) is not None:
                assert frame.group(1) in frames
                message = next(t for t in message.transforms if t.child_frame_id == frame.group(1))
                value = value.split("}", 1)[1]
            else:
                value = value[len(topic) :]
            for field in value.strip(".").split("."):
                message = getattr(message, field)  # the field exists in the decoded message
            assert isinstance(message, float)
    assert panels["3D!truss"]["followTf"] == log_topics["/tf"][1].transforms[0].header.frame_id
