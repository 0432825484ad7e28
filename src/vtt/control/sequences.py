"""Task sequences as data: a list of phases played one after another.

A :class:`TaskSequence` turns its phases into two references over time: the
object-centre reference (the grasp centre, where the object is or is to be
held) [m] and the grasp-force set point [N]. The centre moves only during
:class:`MoveBy` and :class:`MoveToPose` (a minimum-jerk segment over the phase),
the force only during :class:`Grasp` and :class:`Release` (a ramp at the
phase's rate), so both start and end every phase at rest.

Sequences round-trip through plain dicts (YAML- or JSON-friendly)::

    format: vtt-task/1
    name: octahedron_transfer
    start: [0.0, 0.0, 0.3]          # optional: centre reference before the first phase
    phases:
      - {type: move_to_pose, object_position: [0.0, 0.0, 0.3], duration: 30.0, control: length}
      - {type: grasp, force: 12.0, ramp_rate: 10.0}
      - {type: move_by, delta: [0.0, 0.0, 0.08], duration: 10.0}
      - {type: release, ramp_rate: 10.0}
      - {type: hold, duration: 5.0}

The paper's octahedron transfer is :func:`octahedron_transfer`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from types import MappingProxyType
from typing import ClassVar, NamedTuple

import numpy as np

from vtt.control.trajectories import (
    Constant,
    ForceRamp,
    MinimumJerk,
    Piecewise,
    Trajectory,
    _point,
    _positive,
)
from vtt.errors import ControlError

FORMAT = "vtt-task/1"
CONTROL_MODES = ("length", "position")  # how MoveToPose drives the nodes (pure length / position)
PAPER_FORCE_RAMP_RATE = 10.0  # [N/s] the paper's force ramps (its force-tracking experiments)


def _tuple3(value: object, what: str) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in _point(value, what))
    return (x, y, z)


class _Phase:
    """Common behaviour of the phases: their dict form and their two reference segments."""

    kind: ClassVar[str]

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        """Centre [m] and grasp-force [N] segments of this phase, from the state at its start."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"type": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, Mapping):
                value = {name: list(p) for name, p in value.items()}
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


@dataclass(frozen=True)
class MoveToPose(_Phase):
    """Move, not grasping, to a pose in ``duration`` [s].

    Attributes:
        object_position: Where the grasp centre goes [m] (the centre reference
            moves there along a minimum-jerk segment); ``None`` leaves it.
        duration: Phase time [s].
        control: ``"length"`` (pure length control to the pose's member lengths) or
            ``"position"`` (pure node position control), as the paper's sequence says.
        node_positions: Optional full pose, node name → position [m], for the
            executor (e.g. the member lengths of a pure length-control move).
    """

    kind: ClassVar[str] = "move_to_pose"
    object_position: Sequence[float] | None
    duration: float
    control: str = "length"
    node_positions: Mapping[str, Sequence[float]] | None = None

    def __post_init__(self) -> None:
        if self.object_position is None and self.node_positions is None:
            raise ControlError("move_to_pose needs an object_position, node_positions or both")
        if self.object_position is not None:
            position = _tuple3(self.object_position, "move_to_pose object_position")
            object.__setattr__(self, "object_position", position)
        if self.node_positions is not None:
            if not isinstance(self.node_positions, Mapping) or not self.node_positions:
                raise ControlError(
                    f"move_to_pose node_positions must map node names to [x, y, z], "
                    f"got {self.node_positions!r}"
                )
            pose = {
                str(k): _tuple3(v, f"node '{k}' position") for k, v in self.node_positions.items()
            }
            object.__setattr__(self, "node_positions", MappingProxyType(pose))
        object.__setattr__(self, "duration", _positive(self.duration, "move_to_pose duration"))
        if self.control not in CONTROL_MODES:
            raise ControlError(
                f"move_to_pose control {self.control!r} is unknown; valid: {list(CONTROL_MODES)}"
            )

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        if force != 0.0:
            raise ControlError(
                f"move_to_pose starts with a grasp force of {force} N; release the object first"
            )
        goal = center if self.object_position is None else np.array(self.object_position)
        moving = MinimumJerk(center, goal, self.duration)
        return moving, Constant(force, self.duration)


@dataclass(frozen=True)
class Grasp(_Phase):
    """Ramp the grasp force to ``force`` [N] at ``ramp_rate`` [N/s]; the centre stays."""

    kind: ClassVar[str] = "grasp"
    force: float
    ramp_rate: float = PAPER_FORCE_RAMP_RATE

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _positive(self.force, "grasp force"))
        object.__setattr__(self, "ramp_rate", _positive(self.ramp_rate, "grasp ramp_rate"))

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        ramp = ForceRamp(self.force, rate=self.ramp_rate, start=force)
        return Constant(center, ramp.duration), ramp


@dataclass(frozen=True)
class MoveBy(_Phase):
    """Move the object centre by ``delta`` [m] in ``duration`` [s] (minimum-jerk profile)."""

    kind: ClassVar[str] = "move_by"
    delta: Sequence[float]
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", _tuple3(self.delta, "move_by delta"))
        object.__setattr__(self, "duration", _positive(self.duration, "move_by duration"))

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        moving = MinimumJerk(center, center + np.array(self.delta), self.duration)
        return moving, Constant(force, self.duration)


@dataclass(frozen=True)
class Release(_Phase):
    """Ramp the grasp force down to zero at ``ramp_rate`` [N/s]; the centre stays."""

    kind: ClassVar[str] = "release"
    ramp_rate: float = PAPER_FORCE_RAMP_RATE

    def __post_init__(self) -> None:
        object.__setattr__(self, "ramp_rate", _positive(self.ramp_rate, "release ramp_rate"))

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        ramp = ForceRamp(0.0, rate=self.ramp_rate, start=force)
        return Constant(center, ramp.duration), ramp


@dataclass(frozen=True)
class Hold(_Phase):
    """Keep both references for ``duration`` [s] (e.g. to let a grasp settle)."""

    kind: ClassVar[str] = "hold"
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration", _positive(self.duration, "hold duration"))

    def _segments(self, center: np.ndarray, force: float) -> tuple[Trajectory, Trajectory]:
        return Constant(center, self.duration), Constant(force, self.duration)


Phase = MoveToPose | Grasp | MoveBy | Release | Hold
PHASE_TYPES: Mapping[str, type] = MappingProxyType(
    {cls.kind: cls for cls in (MoveToPose, Grasp, MoveBy, Release, Hold)}
)


class TaskReference(NamedTuple):
    """What a task sequence asks for at one time."""

    phase_index: int
    phase: Phase
    t_in_phase: float  # [s]
    object_position: np.ndarray  # object-centre reference [m]
    grasp_force: float  # grasp-force set point [N]


@dataclass(frozen=True, eq=False)
class TaskSequence:
    """Phases played one after another; see the module docstring.

    Attributes:
        phases: The phases, in order.
        start: Centre reference before the first phase [m]; ``None`` takes the
            first phase's ``object_position`` (the first phase must then be a
            :class:`MoveToPose` with one).
        name: A label.
        object_trajectory: The centre reference over the whole sequence [m].
        force_trajectory: The grasp-force set point over the whole sequence [N].
        starts: Start time of each phase, then the end of the last [s].
    """

    phases: tuple[Phase, ...]
    start: Sequence[float] | None = None
    name: str = "task"
    object_trajectory: Piecewise = field(init=False, repr=False)
    force_trajectory: Piecewise = field(init=False, repr=False)
    starts: np.ndarray = field(init=False, repr=False)
    _bounds: tuple[list[float], list[float]] = field(init=False, repr=False)  # starts, durations

    def __post_init__(self) -> None:
        phases = tuple(self.phases)
        if not phases:
            raise ControlError("a task sequence needs at least one phase")
        for i, phase in enumerate(phases):
            if not isinstance(phase, _Phase):
                raise ControlError(
                    f"phase {i} is {phase!r}, not a phase; valid: {sorted(PHASE_TYPES)}"
                )
        if self.start is None:
            first = phases[0]
            if not isinstance(first, MoveToPose) or first.object_position is None:
                raise ControlError(
                    "give the sequence a start position: its first phase is not a "
                    "move_to_pose with an object_position"
                )
            start = first.object_position
        else:
            start = _tuple3(self.start, "sequence start")
        center, force = np.array(start), 0.0
        centers, forces = [], []
        for i, phase in enumerate(phases):
            try:
                moving, ramping = phase._segments(center, force)
            except ControlError as exc:
                raise ControlError(f"phase {i} ({phase.kind}): {exc}") from exc
            centers.append(moving)
            forces.append(ramping)
            center = moving.position(moving.duration)
            force = float(ramping.position(ramping.duration))
        durations = [c.duration for c in centers]
        object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "start", None if self.start is None else start)
        object.__setattr__(self, "object_trajectory", Piecewise(tuple(centers)))
        object.__setattr__(self, "force_trajectory", Piecewise(tuple(forces)))
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        starts.setflags(write=False)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "_bounds", (starts.tolist(), np.diff(starts).tolist()))

    @property
    def duration(self) -> float:
        """Total time [s]."""
        return float(self.starts[-1])

    @property
    def durations(self) -> np.ndarray:
        """Each phase's duration [s] (a ramp's follows from its rate and the force before it)."""
        return np.diff(self.starts)

    def phase_at(self, t: float) -> tuple[int, Phase, float]:
        """``(index, phase, t_in_phase)`` at ``t`` [s].

        A phase covers ``[start, end)``: a boundary belongs to the later phase and
        zero-duration phases are never current. Times are clamped to
        ``[0, duration]``: past the end the last phase is current, at its end.
        """
        if not math.isfinite(t):
            raise ControlError(f"time must be finite, got {t!r}")
        starts, durations = self._bounds
        t = min(max(float(t), 0.0), starts[-1])
        index = bisect.bisect_right(starts, t, 1) - 1  # the phases that started by t
        index = min(index, len(self.phases) - 1)
        while index > 0 and durations[index] == 0.0:  # the end: last phase with a duration
            index -= 1
        return index, self.phases[index], t - starts[index]

    def reference(self, t: float) -> TaskReference:
        """Phase, object-centre reference [m] and grasp-force set point [N] at ``t`` [s]."""
        index, phase, t_in_phase = self.phase_at(t)
        return TaskReference(
            index,
            phase,
            t_in_phase,
            self.object_trajectory.position(t),
            float(self.force_trajectory.position(t)),
        )

    def to_dict(self) -> dict[str, object]:
        """Plain-dict form (see the module docstring); :meth:`from_dict` reads it back."""
        out: dict[str, object] = {"format": FORMAT, "name": self.name}
        if self.start is not None:
            out["start"] = list(self.start)
        out["phases"] = [phase.to_dict() for phase in self.phases]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> TaskSequence:
        """Build from the plain-dict form; unknown types or keys raise :class:`ControlError`."""
        if not isinstance(data, Mapping):
            raise ControlError(f"a task sequence must be a mapping, got {type(data).__name__}")
        _check_keys(data, {"format", "name", "start", "phases"}, "task sequence")
        if data.get("format", FORMAT) != FORMAT:
            raise ControlError(f"task format {data.get('format')!r} is unknown; valid: {FORMAT!r}")
        raw = data.get("phases")
        if not isinstance(raw, Sequence) or isinstance(raw, str):
            raise ControlError(f"task 'phases' must be a list of phases, got {raw!r}")
        phases = tuple(_phase_from_dict(entry, i) for i, entry in enumerate(raw))
        start = data.get("start")
        return cls(
            phases,
            None if start is None else _tuple3(start, "sequence start"),
            str(data.get("name", "task")),
        )


def _check_keys(entry: Mapping[str, object], valid: set[str], what: str) -> None:
    unknown = sorted(set(map(str, entry)) - valid)
    if unknown:
        raise ControlError(f"{what} has unknown key(s) {unknown}; valid: {sorted(valid)}")


def _phase_from_dict(entry: object, index: int) -> Phase:
    if not isinstance(entry, Mapping):
        raise ControlError(f"phase {index} must be a mapping with a 'type', got {entry!r}")
    kind = entry.get("type")
    if not isinstance(kind, str) or kind not in PHASE_TYPES:
        raise ControlError(f"phase {index} has unknown type {kind!r}; valid: {sorted(PHASE_TYPES)}")
    cls = PHASE_TYPES[kind]
    names = {f.name for f in fields(cls)}
    what = f"phase {index} ({kind})"
    _check_keys(entry, names | {"type"}, what)
    required = sorted(
        f.name
        for f in fields(cls)
        if f.default is MISSING and f.default_factory is MISSING and f.name not in entry
    )
    if required:
        raise ControlError(f"{what} is missing key(s) {required}")
    kwargs = {k: v for k, v in entry.items() if k != "type"}
    try:
        return cls(**kwargs)
    except ControlError as exc:
        raise ControlError(f"{what}: {exc}") from exc


# --- the paper's octahedron transfer (its "Octahedral Configuration" section) ----------------

OCTAHEDRON_GRASP_FORCE = 12.0  # [N] the paper's grasp force for the 309 g boxes

#: Times the paper's octahedron sequence does not state [s]. The whole run takes about
#: 4 min 50 s (docs/design.md; the paper's last snapshot, Fig. 16, is at 4:40); the stated moves
#: and the four 1.2 s force ramps (12 N at 10 N/s) take 170.3 s. The rest is chosen as:
#: approach 30 s (from the start pose into the first grasp pose, under length control);
#: return 70 s (back about 0.5 m in y and a few cm in z at the paper's 0.01 m/s);
#: settle 5 s after each grasp and release (lets the squeeze build before lifting and the
#: nodes come off the box before moving). Total 290.3 s.
OCTAHEDRON_UNSTATED_TIMES = MappingProxyType({"approach": 30.0, "return": 70.0, "settle": 5.0})


def octahedron_transfer(
    first_grasp: Sequence[float],
    second_grasp: Sequence[float],
    *,
    start: Sequence[float] | None = None,
    first_pose: Mapping[str, Sequence[float]] | None = None,
    second_pose: Mapping[str, Sequence[float]] | None = None,
) -> TaskSequence:
    """The paper's two-box transfer with the octahedron, its timings as in the paper.

    ``first_grasp`` and ``second_grasp`` are the object-centre positions [m] where
    the first and second boxes are grasped (the scene's); the optional poses are
    the full node positions there, for the executor. ``start`` is the centre
    reference before the approach (default: ``first_grasp``). Moves, grasp
    force and ramp rate are the paper's; the unstated times are
    :data:`OCTAHEDRON_UNSTATED_TIMES`.
    """
    times = OCTAHEDRON_UNSTATED_TIMES
    settle = Hold(times["settle"])
    grasp = Grasp(OCTAHEDRON_GRASP_FORCE, PAPER_FORCE_RAMP_RATE)
    release = Release(PAPER_FORCE_RAMP_RATE)
    phases = (
        MoveToPose(first_grasp, times["approach"], "length", first_pose),
        grasp,
        settle,
        MoveBy((0.0, 0.0, 0.08), 10.0),
        MoveBy((0.0, 0.5, 0.0), 52.0),
        MoveBy((0.0, 0.0, -0.4), 42.5),
        release,
        settle,
        MoveToPose(second_grasp, times["return"], "position", second_pose),
        grasp,
        settle,
        MoveBy((0.0, 0.0, 0.1), 8.5),
        MoveBy((0.0, 0.5, 0.0), 52.5),
        release,
        settle,
    )
    return TaskSequence(
        phases, None if start is None else _tuple3(start, "start"), "octahedron_transfer"
    )
