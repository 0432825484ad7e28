"""What the viewer draws, as typed records: a run's fixed layout and one frame per tick.

A :class:`Layout` is what does not change during a run (the truss, which nodes
have targets, the objects' names and sizes); a :class:`Frame` is one control
tick (time, node positions, member forces, targets, measured grasp points,
object poses). :func:`frame_from_signals` builds a frame from one tick's
signals under the recorder's names, so a saved recording
(:func:`frames_from_recording`) and a live run (:class:`vtt.viewer.live.LiveSink`)
go through the same code.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from vtt.errors import DisplayError, VttError
from vtt.truss.kinematics import forward_kinematics
from vtt.truss.model import Truss


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


class BoxShape(NamedTuple):
    """An object (a box) of the scene.

    Attributes:
        name: Its name; a recording holds its centre as ``box_<name>_position``.
        size: Full edge lengths (x, y, z) [m], or None when the source does not
            give them (the box is then drawn as its name at its centre).
        position: Centre [m] until a tick gives one (a pedestal keeps it).
        quat: Orientation (w, x, y, z) until a tick gives one.
    """

    name: str
    size: tuple[float, float, float] | None = None
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Layout:
    """What stays fixed during a run (arrays read-only).

    Attributes:
        name: The truss's name.
        node_names: Node names, in the order of the node positions.
        member_names: Member names, in the order of the per-member signals.
        member_nodes: Indices into ``node_names`` of each member's ends, shape (M, 2).
        positions: Where the nodes start, shape (N, 3) [m] (frames the first view).
        target_nodes: Nodes that follow a position target (the controlled nodes),
            in the order of the controller's ``P_des`` rows.
        boxes: The scene's objects.
        truss: The truss, when known: it places the nodes from measured lengths
            for a source that gives no node positions.
    """

    name: str
    node_names: tuple[str, ...]
    member_names: tuple[str, ...]
    member_nodes: np.ndarray
    positions: np.ndarray
    target_nodes: tuple[str, ...] = ()
    boxes: tuple[BoxShape, ...] = ()
    truss: Truss | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("node_names", "member_names", "target_nodes", "boxes"):
            set_(self, name, tuple(getattr(self, name)))
        n, m = len(self.node_names), len(self.member_names)
        ends = np.array(self.member_nodes, dtype=int).reshape(-1, 2)
        if len(ends) != m or (m and not (0 <= ends.min() and ends.max() < n)):
            raise DisplayError(
                f"member_nodes must give two node indices in 0..{n - 1} for each of {m} members"
            )
        set_(self, "member_nodes", _readonly(ends))
        set_(self, "positions", _readonly(_positions(self.positions, (n, 3), "start positions")))
        unknown = [name for name in self.target_nodes if name not in self.node_names]
        if unknown:
            raise DisplayError(
                f"target nodes {unknown} do not exist; available nodes: {list(self.node_names)}"
            )
        names = [box.name for box in self.boxes]
        if len(set(names)) != len(names):
            raise DisplayError(f"box names must be unique, got {names}")

    @classmethod
    def of_truss(
        cls, truss: Truss, target_nodes: Iterable[str] = (), boxes: Iterable[BoxShape] = ()
    ) -> Layout:
        """The layout of ``truss``, starting at its own node positions."""
        return cls(
            truss.name,
            truss.node_names,
            truss.member_names,
            truss.member_nodes,
            truss.positions,
            tuple(target_nodes),
            tuple(boxes),
            truss,
        )

    @property
    def target_indices(self) -> np.ndarray:
        """Node index of each target node, shape (K,)."""
        return np.array([self.node_names.index(n) for n in self.target_nodes], dtype=int)


@dataclass(frozen=True)
class Frame:
    """One control tick as the viewer draws it (arrays read-only).

    Attributes:
        time: Time since the start of the run [s].
        node_positions: Where the nodes are, shape (N, 3) [m]: the twin's true
            pose when the source has it, else the measured one.
        member_forces: Measured member forces, shape (M,) [N], compression positive.
        targets: Position target of each target node, shape (K, 3) [m] (K = 0
            when the source has no targets).
        grasp_points: Measured positions of the target nodes (forward kinematics
            of the measured lengths), shape (K, 3) [m].
        box_positions: Centre of each box, shape (B, 3) [m].
        box_orientations: Orientation of each box as a unit quaternion (w, x, y, z),
            shape (B, 4).
    """

    time: float
    node_positions: np.ndarray
    member_forces: np.ndarray
    targets: np.ndarray
    grasp_points: np.ndarray
    box_positions: np.ndarray
    box_orientations: np.ndarray

    def __post_init__(self) -> None:
        for name in (
            "node_positions",
            "member_forces",
            "targets",
            "grasp_points",
            "box_positions",
            "box_orientations",
        ):
            value = np.array(getattr(self, name), dtype=float)
            object.__setattr__(self, name, _readonly(value))
        object.__setattr__(self, "time", float(self.time))


def _positions(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise DisplayError(f"{what} has shape {array.shape}, expected {shape}")
    return array


def frame_from_signals(
    layout: Layout,
    time: float,
    signals: Mapping[str, Any],
    previous: Frame | None = None,
) -> Frame:
    """The frame of one tick from its signals, named as in a recording.

    Uses ``force`` (M,) [N] and, for the pose, ``true_node_positions`` (the
    twin's) or else ``node_positions`` (the controller's forward kinematics) or
    else the forward kinematics of ``length`` (M,) [m], warm-started at
    ``previous``; ``P_des`` (K, 3) [m] for the targets; ``box_<name>_position``
    (3,) [m] and ``box_<name>_quat`` (4,) for the objects (an object without a
    pose in this tick keeps ``previous``'s, or its layout's).
    """
    n, m, k = len(layout.node_names), len(layout.member_names), len(layout.target_nodes)
    if "force" not in signals:
        raise DisplayError("no member forces ('force') in the signals")
    forces = _positions(signals["force"], (m,), "member forces 'force'")
    measured = _measured_pose(layout, signals, previous)
    pose = signals.get("true_node_positions")
    nodes = measured if pose is None else _positions(pose, (n, 3), "'true_node_positions'")
    if k and "P_des" in signals:
        targets = _positions(signals["P_des"], (k, 3), "targets 'P_des'")
    else:
        targets = np.full((k, 3), math.nan)
    grasp = measured[layout.target_indices] if k else np.zeros((0, 3))
    positions, orientations = [], []
    for b, box in enumerate(layout.boxes):
        if previous is None:
            position, quat = box.position, box.quat
        else:
            position, quat = previous.box_positions[b], previous.box_orientations[b]
        position = signals.get(f"box_{box.name}_position", position)
        quat = signals.get(f"box_{box.name}_quat", quat)
        positions.append(_positions(position, (3,), f"box '{box.name}' position"))
        orientations.append(_positions(quat, (4,), f"box '{box.name}' orientation"))
    return Frame(
        time,
        nodes,
        forces,
        targets,
        grasp,
        np.reshape(positions, (len(layout.boxes), 3)),
        np.reshape(orientations, (len(layout.boxes), 4)),
    )


def _measured_pose(
    layout: Layout, signals: Mapping[str, Any], previous: Frame | None
) -> np.ndarray:
    """The measured node positions (N, 3) [m]: the controller's, or the FK of the lengths."""
    shape = (len(layout.node_names), 3)
    if "node_positions" in signals:
        pose = _positions(signals["node_positions"], shape, "'node_positions'")
        if np.isfinite(pose).all() or layout.truss is None:
            return pose  # (NaN on a tick the controller computed no pose)
    truss = layout.truss
    if "length" not in signals or truss is None:
        raise DisplayError(
            "no node positions in the signals: neither 'node_positions' nor member lengths "
            "('length') and the truss to compute them from"
        )
    lengths = _positions(signals["length"], (truss.num_members,), "member lengths 'length'")
    guess = None if previous is None else np.asarray(previous.node_positions)
    try:
        return forward_kinematics(truss, lengths, guess=guess).positions
    except VttError as exc:
        raise DisplayError(f"cannot place the nodes from the measured lengths: {exc}") from exc


def frames_from_recording(layout: Layout, signals: Mapping[str, np.ndarray]) -> list[Frame]:
    """One frame per row of a recording's ``signals`` (each array's first axis is time).

    ``signals`` needs ``time`` and ``force``; see :func:`frame_from_signals`.
    """
    if "time" not in signals:
        raise DisplayError("the recording has no 'time' signal")
    times = np.asarray(signals["time"], dtype=float)
    rows = len(times)
    if rows == 0:
        raise DisplayError("the recording is empty: no ticks to show")
    per_tick = {
        key: np.asarray(value)
        for key, value in signals.items()
        if np.ndim(value) >= 1 and len(value) == rows
    }
    frames: list[Frame] = []
    previous = None
    for i in range(rows):
        previous = frame_from_signals(
            layout, times[i], {key: value[i] for key, value in per_tick.items()}, previous
        )
        frames.append(previous)
    return frames
