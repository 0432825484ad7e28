"""What the ROS 2 topics ask of the controller: targets, forces, stop, each checked first.

A node follows its task's reference until a target arrives on its
``target_position`` topic, and the target from then on. A target moves the
node's reference toward it no faster than the members' free speed allows:
with the node moving along the unit direction ê and the others still, the
member rates are :math:`\\dot L = J \\dot P` (eq. (3), J the rigidity matrix at
the reference pose), so the reference speed is
:math:`v_0 / \\max_i |(J e)_i|` for a module free speed :math:`v_0`. After
``/vtt/stop`` and ``/vtt/resume``, the references come back to the task's at
that same speed instead of jumping to where the task has gone meanwhile.

Bad input (NaN or infinite numbers, a frame other than the world's, a target
outside the members' strokes or the reachable set, forces the member force
limits cannot produce) raises :class:`InputRefused` and changes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vtt.control.grasp import grasp_axis, squeeze_forces
from vtt.control.reference import Reference
from vtt.errors import VttError
from vtt.truss.kinematics import lengths_from_positions, rigidity_matrix
from vtt.truss.model import Truss
from vtt.truss.rigidity import RANK_RTOL
from vtt.truss.statics import NodeStatics, weight_vector
from vttmod.hardware import FREE_SPEED

#: A target's straight path is checked at this many points (ends included): a path
#: across the workspace (~1 m) is checked every 5 cm, finer than any stroke is approached.
PATH_SAMPLES = 21

#: A reference this close to where it is going has arrived [m].
ARRIVED = 1e-6

#: Round-off allowed on a stroke or a force limit [m or N].
LIMIT_SLACK = 1e-9


class InputRefused(VttError, ValueError):
    """A message on a subscribed topic was refused; the message says why."""


def _finite_vector(value: Mapping[str, Any], what: str) -> np.ndarray:
    v = np.array([value["x"], value["y"], value["z"]], dtype=float)
    if not np.isfinite(v).all():
        raise InputRefused(f"{what}: {v.tolist()} is not finite")
    return v


@dataclass
class Inputs:
    """The topics' state between ticks, and the reference it makes of the task's.

    Attributes:
        truss: The truss (start pose, strokes, force limits).
        nodes: The controlled nodes, in the controller's order.
        frame: The frame every stamped input must be in.
        grasp: The two grasp nodes of a grasp task, or None.
        weight_compensation: Whether the controller adds the nodes' weight (eq. (5)).
        free_speed: Free extension speed of a module [m/s].
        stopped: True between ``/vtt/stop`` and ``/vtt/resume``.
    """

    truss: Truss
    nodes: tuple[str, ...]
    frame: str = "world"
    grasp: tuple[str, str] | None = None
    weight_compensation: bool = True
    free_speed: float = FREE_SPEED
    stopped: bool = False
    targets: dict[str, np.ndarray] = field(default_factory=dict)
    forces: dict[str, np.ndarray] = field(default_factory=dict)
    grasp_force: float | None = None
    _limited: dict[str, np.ndarray] = field(default_factory=dict)
    _given: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._index = {n: self.truss.node_index(n) for n in self.nodes}
        weights = weight_vector(self.truss).reshape(-1, 3)[[self._index[n] for n in self.nodes]]
        self._weights = weights if self.weight_compensation else np.zeros_like(weights)

    # --- the messages ----------------------------------------------------------------------
    def _check_frame(self, header: Mapping[str, Any], what: str) -> None:
        if header["frame_id"] != self.frame:
            raise InputRefused(
                f"{what}: frame_id {header['frame_id']!r}; the node takes '{self.frame}' only"
            )

    def _node(self, node: str, what: str) -> None:
        if node not in self._index:
            raise InputRefused(f"{what}: node '{node}' is not controlled; controlled: {self.nodes}")

    def target_position(self, node: str, message: Mapping[str, Any]) -> None:
        """Take a ``geometry_msgs/msg/PointStamped`` target for ``node`` (or refuse it)."""
        what = f"target_position of {node}"
        self._node(node, what)
        self._check_frame(message["header"], what)
        target = _finite_vector(message["point"], what)
        start = self._given.get(node, self.truss.positions[self._index[node]])
        P = self._pose(self._given)
        k = self._index[node]
        for s in np.linspace(0.0, 1.0, PATH_SAMPLES):
            P[k] = start + s * (target - start)
            problem = self._pose_problem(P)
            if problem:
                raise InputRefused(f"{what} {target.tolist()} m: {problem}")
        self.targets[node] = target

    def target_force(self, node: str, message: Mapping[str, Any]) -> None:
        """Take a ``geometry_msgs/msg/Vector3Stamped`` force set point for ``node``."""
        what = f"target_force of {node}"
        self._node(node, what)
        self._check_frame(message["header"], what)
        force = _finite_vector(message["vector"], what)
        problem = self._force_problem({**self._desired_forces(), node: force})
        if problem:
            raise InputRefused(f"{what} {force.tolist()} N: {problem}")
        self.forces[node] = force

    def set_grasp_force(self, message: Mapping[str, Any]) -> None:
        """Take a ``std_msgs/msg/Float64`` grasp force [N] (the sum of the two squeezes)."""
        value = float(message["data"])
        if self.grasp is None:
            raise InputRefused("grasp_force: the task has no two-node grasp")
        if not (math.isfinite(value) and value >= 0.0):
            raise InputRefused(f"grasp_force: {value} N must be finite and >= 0")
        problem = self._force_problem({**self._desired_forces(), **self._squeeze(value)})
        if problem:
            raise InputRefused(f"grasp_force {value} N: {problem}")
        self.grasp_force = value

    def stop(self) -> None:
        """``/vtt/stop``: hold every module until :meth:`resume`."""
        self.stopped = True

    def resume(self) -> None:
        """``/vtt/resume``: the references come back from where they stopped."""
        if self.stopped:
            self.stopped = False
            for node, position in self._given.items():
                self._limited.setdefault(node, position.copy())

    # --- the reference ---------------------------------------------------------------------
    def reference(self, reference: Reference, dt: float) -> Reference:
        """The task's ``reference`` with the topics' targets and forces, one tick of ``dt`` [s]."""
        positions = {n: np.asarray(p, dtype=float) for n, p in reference.positions.items()}
        velocities = dict(reference.velocities)
        for node in self.nodes:
            if node not in positions:
                continue
            goal = self.targets.get(node, positions[node])
            if node in self.targets:
                self._limited.setdefault(node, positions[node].copy())
            if node not in self._limited:
                continue
            current = self._limited[node]
            step, rate = self._step(node, current, goal, dt)
            current = current + step
            if node not in self.targets and np.linalg.norm(goal - current) <= ARRIVED:
                del self._limited[node]  # caught up with the task after a resume
            else:
                self._limited[node] = current
            positions[node] = current
            velocities[node] = rate
        forces = dict(reference.forces)
        if self.grasp_force is not None and self.grasp is not None:
            forces.update(self._squeeze(self.grasp_force, positions))
        forces.update(self.forces)
        self._given = {n: p.copy() for n, p in positions.items()}
        return replace(reference, positions=positions, velocities=velocities, forces=forces)

    def speed_limit(self, node: str, direction: np.ndarray) -> float:
        """Fastest speed [m/s] of ``node`` along unit ``direction`` with its members at
        their free speed, the other nodes still (eq. (3) at the current reference pose)."""
        P = self._pose(self._given)
        k = self._index[node]
        J = rigidity_matrix(self.truss, P)
        rates = np.abs(J[:, 3 * k : 3 * k + 3] @ direction)
        worst = float(rates.max()) if rates.size else 0.0
        return self.free_speed / worst if worst > 0 else self.free_speed

    def _step(
        self, node: str, current: np.ndarray, goal: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        delta = goal - current
        distance = float(np.linalg.norm(delta))
        if distance <= ARRIVED:
            return delta, np.zeros(3)
        direction = delta / distance
        speed = self.speed_limit(node, direction)
        travel = min(distance, speed * dt)
        return travel * direction, (travel / dt) * direction if travel < distance else np.zeros(3)

    # --- checks ----------------------------------------------------------------------------
    def _pose(self, positions: Mapping[str, np.ndarray]) -> np.ndarray:
        P = np.array(self.truss.positions, dtype=float)
        for node, p in positions.items():
            P[self._index[node]] = p
        return P

    def _pose_problem(self, P: np.ndarray) -> str:
        lengths = lengths_from_positions(self.truss, P)
        lo, hi = self.truss.length_limits.T
        outside = np.flatnonzero((lengths < lo - LIMIT_SLACK) | (lengths > hi + LIMIT_SLACK))
        if outside.size:
            i = int(outside[0])
            return (
                f"member '{self.truss.member_names[i]}' would be {lengths[i]:.4f} m, outside "
                f"its stroke [{lo[i]:g}, {hi[i]:g}] m"
            )
        B = NodeStatics(self.truss, [self._index[n] for n in self.nodes], P).matrix
        sigma = np.linalg.svd(B, compute_uv=False)
        rank = int(np.count_nonzero(sigma > RANK_RTOL * (sigma[0] if sigma.size else 0.0)))
        if rank < B.shape[0]:
            return (
                f"the members at {list(self.nodes)} could not push in every direction there "
                f"(rank {rank} of {B.shape[0]}): outside the reachable set"
            )
        return ""

    def _desired_forces(self) -> dict[str, np.ndarray]:
        forces: dict[str, np.ndarray] = {}
        if self.grasp_force is not None:
            forces.update(self._squeeze(self.grasp_force))
        forces.update(self.forces)
        return forces

    def _squeeze(
        self, value: float, positions: Mapping[str, np.ndarray] | None = None
    ) -> dict[str, np.ndarray]:
        assert self.grasp is not None
        P = self._pose(positions if positions is not None else self._given)
        g1, g2 = self.grasp
        f1, f2 = squeeze_forces(value, grasp_axis(P[self._index[g1]], P[self._index[g2]]))
        return {g1: f1, g2: f2}

    def _force_problem(self, forces: Mapping[str, np.ndarray]) -> str:
        P = self._pose(self._given)
        statics = NodeStatics(self.truss, [self._index[n] for n in self.nodes], P)
        F_des = np.array([forces.get(n, np.zeros(3)) for n in self.nodes], dtype=float)
        lam = statics.member_forces(F_des, self._weights)
        limits = self.truss.force_limits
        for i, f in zip(statics.members.tolist(), lam.tolist(), strict=True):
            f_lo, f_hi = limits[i]
            if not f_lo - LIMIT_SLACK <= f <= f_hi + LIMIT_SLACK:
                return (
                    f"member '{self.truss.member_names[i]}' would need {f:.1f} N, beyond its "
                    f"limits [{f_lo:g}, {f_hi:g}] N"
                )
        return ""
