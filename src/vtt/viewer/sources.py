"""What the viewer shows: a task about to run, an MCAP run log, or a saved ``.npz`` recording.

A task gives the whole layout (its truss, controlled nodes and scene objects with
their sizes). A log names its robot (nodes, members, which nodes each member
joins, the controlled nodes) and holds every recorded column; a recording holds
the columns only, so its truss is given (a library name or a file) unless its
metadata names one. In a log or a recording, objects are found by their
``box_<name>_position`` columns; neither gives their sizes, so they are drawn as
their names.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vtt.core.recorder import Recording
from vtt.core.runlog import read_log
from vtt.errors import DisplayError
from vtt.tasks.preflight import task_truss
from vtt.tasks.scene import task_scene, twin_params
from vtt.tasks.spec import Task
from vtt.truss.library import CONFIGURATIONS, configuration
from vtt.truss.model import Truss
from vtt.viewer.frames import BoxShape, Frame, Layout, frames_from_recording

_BOX_COLUMN = re.compile(r"^box_(.+)_position$")

#: Columns that place the nodes, best first (the twin's truth, then the measured pose).
_POSE_COLUMNS = ("true_node_positions", "node_positions")


@dataclass(frozen=True)
class Source:
    """A run to show: its layout, its frames and its metadata."""

    layout: Layout
    frames: list[Frame]
    metadata: dict[str, Any]
    complete: bool = True


def boxes_in(signals: Mapping[str, Any]) -> tuple[BoxShape, ...]:
    """The objects whose positions the columns hold (sizes unknown)."""
    names = [m.group(1) for key in signals if (m := _BOX_COLUMN.match(key))]
    return tuple(BoxShape(name) for name in sorted(names))


def layout_of_task(task: Task) -> Layout:
    """The layout of ``task``: its truss, its controlled nodes, its scene's objects."""
    truss = task_truss(task)
    scene = task_scene(task, truss, twin_params(task))
    boxes = tuple(BoxShape(b.name, b.size, b.position, b.quat) for b in scene.boxes)
    return Layout.of_truss(truss, task.controlled_nodes, boxes)


def _start_positions(signals: Mapping[str, np.ndarray], n: int, what: str) -> np.ndarray:
    for column in _POSE_COLUMNS:
        if column in signals and len(signals[column]):
            return np.asarray(signals[column][0], dtype=float).reshape(n, 3)
    raise DisplayError(f"{what} holds no node positions ({', '.join(_POSE_COLUMNS)})")


def load_log(path: str | Path, truss: Truss | None = None) -> Source:
    """A run log (``.mcap``, finished or cut short) as frames."""
    log = read_log(path)
    layout_of_log = log.layout
    signals = log.signals
    n = len(layout_of_log.nodes)
    if truss is not None:
        if tuple(truss.member_names) != tuple(layout_of_log.members):
            raise DisplayError(
                f"truss '{truss.name}' has members {list(truss.member_names)}; the log "
                f"{path} has {list(layout_of_log.members)}"
            )
        positions = truss.positions
    else:
        positions = _start_positions(signals, n, f"log {path}")
    layout = Layout(
        name=str(log.metadata.get("task", log.metadata.get("truss", Path(path).stem))),
        node_names=layout_of_log.nodes,
        member_names=layout_of_log.members,
        member_nodes=np.array(layout_of_log.member_nodes, dtype=int).reshape(-1, 2),
        positions=positions,
        target_nodes=layout_of_log.controlled_nodes,
        boxes=boxes_in(signals),
        truss=truss,
    )
    return Source(layout, frames_from_recording(layout, signals), log.metadata, log.complete)


def load_recording(
    path: str | Path, truss: Truss | None = None, target_nodes: Sequence[str] | None = None
) -> Source:
    """A saved recording (``.npz``) as frames; ``truss`` unless its metadata names a library one.

    ``target_nodes`` (the controlled nodes, the order of its ``P_des``) default to
    its metadata's ``controlled_nodes``.
    """
    recording = Recording.load(path)
    if truss is None:
        named = recording.metadata.get("truss")
        if named not in CONFIGURATIONS:
            raise DisplayError(
                f"recording {path} does not name a library truss; give its truss "
                "(--truss NAME|FILE)"
            )
        truss = configuration(named)
    if tuple(truss.member_names) != tuple(recording.members):
        raise DisplayError(
            f"truss '{truss.name}' has members {list(truss.member_names)}; the recording "
            f"{path} has {list(recording.members)}"
        )
    if target_nodes is None:
        target_nodes = tuple(recording.metadata.get("controlled_nodes", ()))
    layout = Layout.of_truss(truss, target_nodes, boxes_in(recording.signals))
    return Source(layout, frames_from_recording(layout, recording.signals), recording.metadata)
