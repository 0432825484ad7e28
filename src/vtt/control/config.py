"""Gains and limits of the truss controllers, in one place, with units and reasoning."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

import numpy as np

from vtt.errors import ControlError

#: Host control period [s]. The paper's high-level loop runs in ROS 2 on the
#: host; it gives no rate. 50 Hz is well above the truss's quasi-static motion
#: (≤ 0.1 m/s) and below the load cells' 80 Hz, so every tick sees fresh forces.
CONTROL_PERIOD = 0.02

#: Eq. (6) stiffness gain k_pos [N/m]. Not given in the paper. Its Tables 1–2
#: show force RMSE of 5–14 N with position RMSE of 1–4 cm along the grasp axis,
#: which is what a stiffness of a few hundred N/m trades; 300 N/m.
K_POS = 300.0

#: Decoupled (Raibert–Craig) baseline: proportional gain on the node-force error in
#: the force-controlled directions [-], on top of the force feed-forward.
K_FORCE = 0.5

#: vtt-plus: integral gain on the task-space position error [N/(m·s)] and its clamp
#: [N] (anti-windup). Off by default: in the digital twin with the calibrated
#: parameters, the double-tetrahedron grasp goes unstable with it (the members'
#: PWM saturates and the cube drops about 20 s into the y line and the oblique
#: circle at 150 and 300 N/(m·s) across the grasp axis, and at 600 everywhere),
#: and 40 N/(m·s) raises both the position and the force RMSE. The steady error it
#: was meant to remove is mostly the carried object's weight (m g / (2 k_pos),
#: 1.5 cm for the 931 g cube), which vtt-plus now feeds forward instead (its grasp
#: reference carries the object's mass). The mechanism stays for a reference whose
#: steady load is unknown: give ``k_int`` (scalar or 3×3) in ControllerConfig.
K_INT = 0.0
INTEGRAL_LIMIT = 40.0

#: Length baseline: the grasp nodes are commanded this far into the object [m] on
#: each side, so the squeeze comes from the pads' compliance (no force feedback).
LENGTH_SQUEEZE = 0.004


def as_gain_matrix(value: float | np.ndarray, what: str) -> np.ndarray:
    """A scalar or 3×3 gain as a read-only 3×3 matrix; refuses non-finite values."""
    k = np.asarray(value, dtype=float)
    if k.shape == ():
        k = float(k) * np.eye(3)
    if k.shape != (3, 3):
        raise ControlError(f"{what} must be a scalar or a 3×3 matrix, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ControlError(f"{what} must be finite, got {value!r}")
    k = k.copy()
    k.setflags(write=False)
    return k


@dataclass(frozen=True)
class ControllerConfig:
    """Configuration of a truss controller.

    Attributes:
        controlled_nodes: Nodes whose force and position are controlled (eq. 6).
        k_pos: Stiffness gain of eq. (6), scalar or 3×3 [N/m].
        weight_compensation: Subtract the nodes' and members' weight W_k (eq. 5).
        force_members: Members to force-control; default every member attached to
            a controlled node. All other members hold their length.
        position_axes: Decoupled baseline only: per controlled node, the 3×3
            selection matrix S of the position-controlled directions (I − S are
            force-controlled). Default: position in every direction.
        k_force: Decoupled baseline: force-error feedback gain [-].
        k_int: vtt-plus: integral gain on the position error [N/(m·s)].
        integral_limit: vtt-plus: clamp of the integral term per axis [N].
        velocity_feedforward: vtt-plus: send the trajectory's member length rates
            (J Ṗ_des) to the modules as feed-forward.
        length_squeeze: Length baseline: commanded penetration of each grasp node [m].
        load_cell_nodes: Where each module's load cell sits, as the robot was assembled:
            member -> the node at that end of it. Given, the controller takes each cell's
            reading as the force at that end of a member with mass and sends its set
            points the same way (:func:`vtt.truss.statics.load_cell_bias`); members not
            named, and all when empty (the default), are read as eq. (4) does: the
            force in the member's middle.
    """

    controlled_nodes: tuple[str, ...]
    k_pos: float | np.ndarray = K_POS
    weight_compensation: bool = True
    force_members: tuple[str, ...] | None = None
    position_axes: Mapping[str, np.ndarray] = field(default_factory=dict)
    k_force: float = K_FORCE
    k_int: float | np.ndarray = K_INT
    integral_limit: float = INTEGRAL_LIMIT
    velocity_feedforward: bool = True
    length_squeeze: float = LENGTH_SQUEEZE
    load_cell_nodes: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nodes = tuple(self.controlled_nodes)
        if not nodes or not all(isinstance(n, str) for n in nodes):
            raise ControlError(
                f"controlled_nodes must be node names, got {self.controlled_nodes!r}"
            )
        object.__setattr__(self, "controlled_nodes", nodes)
        object.__setattr__(self, "k_pos", as_gain_matrix(self.k_pos, "k_pos"))
        object.__setattr__(self, "k_int", as_gain_matrix(self.k_int, "k_int"))
        axes = {
            n: as_gain_matrix(s, f"position_axes[{n!r}]") for n, s in self.position_axes.items()
        }
        for n in axes:
            if n not in nodes:
                raise ControlError(
                    f"position_axes names '{n}', not a controlled node {list(nodes)}"
                )
        object.__setattr__(self, "position_axes", axes)
        cells = dict(self.load_cell_nodes)
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in cells.items()):
            raise ControlError(
                f"load_cell_nodes must map member names to node names, got {cells!r}"
            )
        object.__setattr__(self, "load_cell_nodes", MappingProxyType(cells))
        for name in ("k_force", "integral_limit", "length_squeeze"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ControlError(f"{name} must be a finite number >= 0, got {value!r}")

    def replace(self, **changes: object) -> ControllerConfig:
        """A copy with some fields changed (unknown names are refused)."""
        valid = {f.name for f in fields(self)}
        for key in changes:
            if key not in valid:
                raise ControlError(f"unknown controller setting '{key}'; valid: {sorted(valid)}")
        current = {f.name: getattr(self, f.name) for f in fields(self)}
        return ControllerConfig(**{**current, **changes})  # type: ignore[arg-type]
