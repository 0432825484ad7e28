"""Viewer configurations for labs on ROS 2 tools, for the topics of the run logs and the node.

- :data:`RVIZ_CONFIG`: ``rviz2 -d <path>`` (ROS 2 Jazzy);
- :data:`FOXGLOVE_LAYOUT`: the Foxglove app's Layouts menu, "Import from file".

Both show the grasp tasks' double tetrahedron (grasp nodes n3 and n7, members in
its file's order); docs/viewer.md says what to rename for another truss.
"""

from pathlib import Path

_HERE = Path(__file__).parent

RVIZ_CONFIG = _HERE / "vtt.rviz"
FOXGLOVE_LAYOUT = _HERE / "vtt.foxglove.json"
