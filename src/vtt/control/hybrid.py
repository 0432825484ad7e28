"""The paper's hierarchical hybrid position/force controller (eqs. 5–6) and its common frame.

Each tick: node positions from the measured member lengths (forward
kinematics, warm-started so it stays on its branch), one commanded force per
controlled node (eq. 6), member forces from the statics with weight
compensation (eq. 5, stacked over shared members), force limits applied by a
documented rule, and force-mode commands for the members at the controlled
nodes; every other member holds its length. The member loops (eq. 7) run on
the modules.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from vtt.compile import FastCall
from vtt.control.config import ControllerConfig
from vtt.control.reference import NodeVectors, Reference
from vtt.core.signals import (
    Command,
    ControllerDiagnostics,
    MemberCommand,
    MemberCommands,
    ModuleSettings,
    Observation,
    built,
    command_table,
)
from vtt.errors import ControlError, VttError, shorten
from vtt.truss.kinematics import lengths_from_positions
from vtt.truss.model import Truss
from vtt.truss.small import SmallNodeStatics, small_forward_kinematics, small_pose
from vtt.truss.statics import NodeStatics, load_cell_bias, weight_vector

#: Tolerance of the controller's forward kinematics [m RMS]: the tooth count
#: quantises lengths to about a millimetre, so measured lengths of an
#: over-constrained truss never agree exactly; 5 mm RMS flags real trouble only.
FK_TOLERANCE = 5e-3

#: The controller's forward kinematics stops after a step below this [m]. The
#: tooth count resolves 0.17 mm; Gauss–Newton's error after a step s is of order
#: s²/l, so on a determinate truss the pose is then exact to ~1e-14 m, at two or
#: three steps per tick instead of iterating down to round-off. (On an
#: over-constrained one no pose meets the counted lengths, and the least-squares
#: pose is flat to about 1e-10 m whatever the stopping rule.)
FK_STEP_TOLERANCE = 1e-7

_ZERO = np.zeros(3)
_ZERO.setflags(write=False)


def commanded_node_force(
    desired_force: np.ndarray,
    desired_position: np.ndarray,
    current_position: np.ndarray,
    k_pos: np.ndarray | float,
) -> np.ndarray:
    """Eq. (6) of the paper: F_cmd = F_des + k_pos (P_des − P_curr) [N].

    Args:
        desired_force: F_des, the force the node should apply to its environment [N].
        desired_position: P_des [m].
        current_position: P_curr [m].
        k_pos: Stiffness gain, 3×3 (or a scalar) [N/m].

    Each argument but ``k_pos`` is one node's 3-vector or a stack of them, (n, 3).
    """
    error = np.asarray(desired_position, float) - np.asarray(current_position, float)
    return np.asarray(desired_force, float) + np.dot(error, np.transpose(k_pos))  # k_pos @ error


def scale_into_limits(forces: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, float]:
    """Scale member forces uniformly so that each lies inside its [min, max] [N].

    The rule: multiply the whole vector by the largest factor s ≤ 1 that keeps
    every member inside its limits. Because the node forces are linear in the
    member forces, this keeps the direction of every commanded node force and
    only shortens it. Limits that exclude zero cannot be met by scaling; those
    members are clipped. Returns the forces (``forces`` itself when all are
    inside) and s.
    """
    s, inside = 1.0, True
    for force, (lo, hi) in zip(forces.tolist(), limits.tolist(), strict=True):
        if lo <= force <= hi:
            continue
        inside = False
        bound = hi if force > hi else lo
        factor = bound / force if force else math.inf  # scaling cannot move a zero force
        if 0.0 <= factor < s:  # a negative factor would flip the sign: clipped instead
            s = factor
    if inside:
        return forces, 1.0
    return np.clip(forces * s, limits[:, 0], limits[:, 1]), s


def paper_tick(
    B: np.ndarray,
    B_pinv: np.ndarray,
    forces: np.ndarray,
    members: np.ndarray,
    weights: np.ndarray,
    compensated: np.ndarray,
    P: np.ndarray,
    P_des: np.ndarray,
    F_des: np.ndarray,
    K: np.ndarray,
    limits: np.ndarray,
    measured: np.ndarray,
    F_cmd: np.ndarray,
    table: np.ndarray,
    hit: np.ndarray,
) -> float:
    """The per-tick math of :meth:`TrussController.step` for the paper's law, compiled.

    The same steps as its references, as loops over plain arrays (one call instead
    of a dozen numpy calls of a few microseconds each); the sums run in another
    order than numpy's BLAS, so results agree to round-off:

    - eq. (4), :meth:`vtt.truss.statics.NodeStatics.node_forces`: ``measured`` =
      B λ_E + W, with λ_E = ``forces[members]`` (n, 3) [N];
    - eq. (6), :func:`commanded_node_force`: ``F_cmd`` = F_des + K (P_des − P) [N];
    - eq. (5), :meth:`vtt.truss.statics.NodeStatics.member_forces`: λ_E = B⁺ (F_cmd − W_c);
    - :func:`scale_into_limits`, each member's force [N] into its row of the command
      ``table`` (column 1, :data:`~vtt.core.signals.COMMAND_FIELDS`' force); returns
      the factor s;
    - where s < 1, ``hit``: the members at a limit (``numpy.isclose``'s default test).

    ``B`` (3n × |E|) and ``B_pinv`` (|E| × 3n) are the pose's statics; ``limits``
    (|E|, 2) [N]; ``K`` the 3×3 gain [N/m]; ``table`` (M, 5) every member's command.
    """
    n = P.shape[0]
    rows, cols = B.shape
    for r in range(rows):
        s = 0.0
        for e in range(cols):
            s += B[r, e] * forces[members[e]]
        measured[r // 3, r % 3] = s + weights[r // 3, r % 3]
    for k in range(n):
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += K[i, j] * (P_des[k, j] - P[k, j])
            F_cmd[k, i] = F_des[k, i] + s
    for e in range(cols):
        s = 0.0
        for r in range(rows):
            s += B_pinv[e, r] * (F_cmd[r // 3, r % 3] - compensated[r // 3, r % 3])
        table[members[e], 1] = s
    scale = 1.0
    inside = True
    for e in range(cols):
        force = table[members[e], 1]
        lo = limits[e, 0]
        hi = limits[e, 1]
        if lo <= force <= hi:
            continue
        inside = False
        bound = hi if force > hi else lo
        factor = bound / force if force != 0.0 else math.inf
        if 0.0 <= factor < scale:
            scale = factor
    if inside:
        return 1.0
    for e in range(cols):
        lo = limits[e, 0]
        hi = limits[e, 1]
        force = min(max(table[members[e], 1] * scale, lo), hi)
        table[members[e], 1] = force
        hit[e] = _close(force, lo) or _close(force, hi)
    return scale


def _close(a: float, b: float) -> bool:
    """``numpy.isclose(a, b)`` with its default tolerances, for finite ``a``."""
    if not math.isfinite(b):
        return a == b
    return abs(a - b) <= 1e-8 + 1e-5 * abs(b)


_paper_tick = FastCall(paper_tick)


def cell_ends(truss: Truss, load_cell_nodes: Mapping[str, str]) -> tuple[np.ndarray, np.ndarray]:
    """Each member's load-cell end (0: its first node, 1: its second) and whether it is
    known, from ``load_cell_nodes`` (member -> node); ControlError naming a bad entry."""
    ends = np.zeros(truss.num_members, dtype=np.intp)
    known = np.zeros(truss.num_members, dtype=bool)
    for member, node in load_cell_nodes.items():
        if member not in truss.member_names:
            raise ControlError(f"load_cell_nodes names '{member}', not a member of the truss")
        i = truss.member_index(member)
        names = [truss.node_names[k] for k in truss.member_nodes[i]]
        if node not in names:
            raise ControlError(
                f"load_cell_nodes puts {member}'s cell at '{node}', not one of its nodes {names}"
            )
        ends[i], known[i] = names.index(node), True
    return ends, known


class _Pose:
    """What the controller derives from one set of measured lengths.

    The forward kinematics, the controlled nodes' positions and their statics at
    that pose (built when first needed); subclasses keep their own per-pose
    values in ``extra``.
    """

    __slots__ = ("lengths", "fk", "controlled", "_truss", "_nodes", "_statics", "extra")

    def __init__(
        self, lengths: list[float], fk, truss: Truss, nodes: list[int],
        statics: NodeStatics | None = None,
    ) -> None:  # fmt: skip
        self.lengths = lengths
        self.fk = fk
        self.controlled = fk.positions.take(nodes, axis=0)  # (faster than indexing rows)
        self._truss = truss
        self._nodes = nodes
        self._statics = statics
        self.extra: dict[str, object] = {}

    @property
    def statics(self) -> NodeStatics:
        if self._statics is None:
            self._statics = SmallNodeStatics(self._truss, self._nodes, self.fk.positions)
        return self._statics


class TrussController:
    """Common frame of the truss controllers; :class:`PaperController` is eqs. (5)–(6).

    Subclasses change how the commanded node forces (:meth:`node_force_commands`)
    and the member forces (:meth:`distribute`) are computed.
    """

    name = "base"
    #: Whether the controller reads each load cell where the robot's assembly puts it
    #: (:func:`~vtt.control.registry.make_controller` gives it the backend's record).
    reads_cell_ends = False
    #: Whether the controller takes each member's length as counted less its shortening
    #: under the measured force (F / its stiffness), for the forward kinematics.
    counts_loaded_lengths = False

    def __init__(self, truss: Truss, config: ControllerConfig) -> None:
        for node in config.controlled_nodes:
            k = truss.node_index(node)
            if truss.fixed[k].any():
                raise ControlError(
                    f"controlled node '{node}' is held by a support; pick a free node"
                )
        self.truss = truss
        self.config = config
        self._nodes = [truss.node_index(n) for n in config.controlled_nodes]
        at_nodes = sorted({i for k in self._nodes for i in truss.members_at(k)})
        if config.force_members is None:
            forced = at_nodes
        else:
            forced = sorted(truss.member_index(m) for m in config.force_members)
        self._force_members = np.array(forced, dtype=np.intp)
        # eq. (5) gives forces to the members at the controlled nodes: they must be these
        self._members_match = forced == at_nodes
        self._force_names = [truss.member_names[i] for i in forced]
        self._force_limits = truss.force_limits[self._force_members]
        self._at_nodes = np.zeros(truss.num_members, dtype=bool)
        self._at_nodes[at_nodes] = True
        held = set(range(truss.num_members)) - set(forced)  # every other member holds a length
        self._held_members = [(i, m) for i, m in enumerate(truss.member_names) if i in held]
        weights = weight_vector(truss).reshape(-1, 3)[self._nodes]
        self._weights = weights  # W_k of the controlled nodes, in eq. (4) [N]
        self._compensated = weights if config.weight_compensation else np.zeros_like(weights)
        self._no_rates = np.zeros(self._force_members.size)
        self._template = ControllerDiagnostics.empty(truss.num_nodes, len(self._nodes))
        # The paper's eqs. (4)-(6) and limit rule in one compiled call (paper_tick), where
        # the subclass keeps them; its own hooks otherwise.
        kind = type(self)
        self._compiled_tick = (
            self._members_match
            and kind.node_force_commands is TrussController.node_force_commands
            and kind.distribute is TrussController.distribute
        )
        self._k_pos = np.ascontiguousarray(config.k_pos, dtype=float)
        self._cell_ends, self._cell_known = cell_ends(truss, config.load_cell_nodes)
        self.reset()

    def reset(self) -> None:
        """Forget the state of the previous run (warm start, held lengths, integrators)."""
        self._pose: _Pose | None = None
        self._hold_lengths: np.ndarray | None = None
        self._hold_commands: dict[str, MemberCommand] = {}
        self._hold_table = np.zeros((0, 5))
        self._last: Command | None = None
        self._zero_forces: np.ndarray | None = None  # [N] each member's at the first tick

    def diagnostics_template(self) -> ControllerDiagnostics:
        """The diagnostics of a tick that computed nothing (all NaN), shaped as every tick's."""
        return self._template

    def module_settings(self) -> ModuleSettings:
        """Module-side settings this controller relies on (the runner applies them): none."""
        return ModuleSettings()

    # --- hooks ------------------------------------------------------------------------------
    def node_force_commands(
        self, P: np.ndarray, measured: np.ndarray, P_des: np.ndarray, F_des: np.ndarray, dt: float
    ) -> np.ndarray:
        """Commanded force of each controlled node, shape (n, 3) [N]: eq. (6).

        ``P``: the controlled nodes' positions, ``measured``: their forces (eq. 4),
        ``P_des``, ``F_des``: their reference, each (n, 3) [m, N].
        """
        return commanded_node_force(F_des, P_des, P, self.config.k_pos)

    def distribute(self, F_cmd: np.ndarray, pose: _Pose) -> tuple[np.ndarray, np.ndarray, float]:
        """Member forces for the commanded node forces: eq. (5), then the limit rule.

        Returns (member indices, forces [N], scale factor applied).
        """
        self._check_members()
        forces = pose.statics.member_forces(F_cmd, self._compensated)
        forces, scale = scale_into_limits(forces, self._force_limits)
        return self._force_members, forces, scale

    def member_rates(self, pose: _Pose, reference: Reference) -> np.ndarray:
        """Feed-forward extension rates of the force-controlled members [m/s]: the
        reference's planned ``rates`` where it gives them, else none (the paper's law)."""
        if not reference.rates:
            return self._no_rates
        return np.array([reference.rates.get(name, 0.0) for name in self._force_names])

    # --- the tick ---------------------------------------------------------------------------
    def step(self, observation: Observation, reference: Reference, dt: float) -> Command:
        """One control tick: module states and reference in, member commands out."""
        measurements = self._measurements(observation)
        if (
            measurements is None
            or not isinstance(reference, Reference)
            or not reference.is_finite()
        ):
            return self._hold("invalid observation or reference")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            return self._hold(f"invalid dt {dt!r}")
        nodes = self.config.controlled_nodes
        P_des = reference.positions.rows_of(nodes) if isinstance(
            reference.positions, NodeVectors) else None  # fmt: skip
        if P_des is None:
            missing = [n for n in nodes if n not in reference.positions]
            if missing:
                return self._hold(f"reference has no position for {missing}")
        if reference.lengths:
            strangers = [n for n in reference.lengths if n not in self.truss.member_names]
            if strangers:
                return self._hold(f"reference lengths for unknown members {shorten(strangers)}")
        lengths, forces = measurements
        loaded = self.counts_loaded_lengths and not reference.length_control
        try:
            # (under load the counted lengths' pose is needed only for the first tick's
            # cell bias: later ones take the slopes of the last tick's loaded pose)
            pose = self._pose if loaded and self._pose is not None else self._pose_of(lengths)
        except VttError as exc:  # unreachable lengths, a mechanism, a bad length
            return self._hold(f"forward kinematics failed: {exc}")
        P = pose.fk.positions
        bias = None
        if self._cell_known.any():  # each known cell's reading, back to its member's middle
            bias = np.where(self._cell_known, load_cell_bias(self.truss, P, self._cell_ends), 0.0)
            forces = forces - bias
        if loaded:
            # A counter counts the band fed into the column: the column's and the cell's
            # shortening under load passes no tooth. Each member is F / k shorter than
            # its count says, less what it was at the first tick (where the counts were
            # zeroed: the lengths are calibrated at the run's start pose).
            if self._zero_forces is None:
                self._zero_forces = forces.copy()
            loaded = np.asarray(lengths) - (forces - self._zero_forces) / self.truss.stiffness
            try:
                pose = self._pose_of(loaded.tolist())
            except VttError as exc:
                return self._hold(f"forward kinematics failed: {exc}")
            P = pose.fk.positions
        if self._hold_lengths is None:
            self._hold_lengths = np.array(lengths)
            self._hold_commands = {
                name: MemberCommand.length_mode(self._hold_lengths[i])
                for i, name in self._held_members
            }
            # Every member's command as a row (COMMAND_FIELDS): the held ones', the forced
            # ones' mode, the rest of theirs written each tick.
            forced_rows = {n: MemberCommand.force_mode(0.0) for n in self._force_names}
            self._hold_table = command_table(
                {**self._hold_commands, **forced_rows}, self.truss.member_names
            )
        if reference.length_control:
            command = self._length_command(P, pose.fk.residual, reference)
            return self._remember(command, P, pose.fk.residual)
        statics = pose.statics
        P_des, F_des = self._desired(reference, P_des)
        table: np.ndarray | None = None
        if self._compiled_tick:  # every member's command written as one array (its table)
            measured, F_cmd, table, scale, hit = self._paper_math(pose, forces, P_des, F_des)
            members = self._force_members
        else:
            measured = statics.node_forces(forces[statics.members], self._weights)
            F_cmd = self.node_force_commands(pose.controlled, measured, P_des, F_des, dt)
            members, member_forces, scale = self.distribute(F_cmd, pose)
            if scale < 1.0:
                limits = self.truss.force_limits[members]
                hit = np.isclose(member_forces, limits[:, 0])
                hit |= np.isclose(member_forces, limits[:, 1])
        if bias is not None:  # the set points as the cells will read them
            if table is not None:
                table[members, 1] += bias[members]
            else:
                member_forces = member_forces + bias[members]
        rates = self.member_rates(pose, reference)
        commands: Mapping[str, MemberCommand]
        if reference.lengths:
            if table is not None:
                member_forces = table[members, 1]
            commands = self._length_targets(reference)
            forced = MemberCommand.force_modes(member_forces.tolist(), rates.tolist())
            commands.update(zip(self._force_names, forced, strict=True))
        else:  # the held members' commands are the run's: every member's as one array
            if table is None:
                table = self._hold_table.copy()
                table[self._force_members, 1] = member_forces
            if rates is not self._no_rates:
                table[self._force_members, 4] = rates
            commands = MemberCommands(self.truss.member_names, table)
        saturated: tuple[str, ...] = ()
        if scale < 1.0:
            saturated = tuple(self.truss.member_names[i] for i in members[hit])
        if P.flags.writeable:  # (forward kinematics gives them read-only: kept as they are)
            P = P.copy()
        diagnostics = built(
            ControllerDiagnostics, P, pose.fk.residual, F_cmd, measured, P_des, F_des,
            scale, "",
        )  # fmt: skip
        self.after_step(scale)
        command = built(Command, commands, saturated, True, diagnostics)
        return self._remember(command, P, pose.fk.residual)

    def _desired(
        self, reference: Reference, P_des: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """P_des and F_des of the controlled nodes, (n, 3) each, read-only [m, N]: the
        reference's own arrays where it keeps them in the controlled nodes' order
        (:class:`NodeVectors`, ``P_des`` already found), else stacked from its vectors."""
        nodes = self.config.controlled_nodes
        if P_des is None:
            P_des = np.array([reference.positions[n] for n in nodes], dtype=float)
            P_des.setflags(write=False)
        forces = reference.forces
        F_des = forces.rows_of(nodes) if isinstance(forces, NodeVectors) else None
        if F_des is None:
            F_des = np.array([forces.get(n, _ZERO) for n in nodes], dtype=float)
            F_des.setflags(write=False)
        return P_des, F_des

    def _paper_math(
        self, pose: _Pose, forces: np.ndarray, P_des: np.ndarray, F_des: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Eqs. (4), (6), (5) and the limit rule in one compiled call (:func:`paper_tick`):
        the measured and commanded node forces [N], every member's command as a table
        (the held ones', the forced ones' with their forces [N]), the limit rule's factor
        and which members sit at a limit (meaningful where it is < 1)."""
        statics = pose.statics
        n = len(self._nodes)
        measured, F_cmd = np.empty((n, 3)), np.empty((n, 3))
        table, hit = self._hold_table.copy(), np.zeros(self._force_members.size, dtype=bool)
        scale = _paper_tick(
            statics.matrix, statics.pseudo_inverse(), forces,
            statics.members, self._weights, self._compensated, pose.controlled, P_des, F_des,
            self._k_pos, self._force_limits, measured, F_cmd, table, hit,
        )  # fmt: skip
        return measured, F_cmd, table, scale, hit

    def after_step(self, scale: float) -> None:
        """Hook run after a valid tick with the limit scale applied (integrator anti-windup)."""

    # --- helpers ----------------------------------------------------------------------------
    def _pose_of(self, lengths: list[float]) -> _Pose:
        """Forward kinematics of the measured lengths, warm-started at the last pose.

        Lengths come from counting band teeth: at rest, and in most ticks of a slow
        move, none of them changes, and then the pose (and everything derived from
        it) is the last one, without a solve.
        """
        pose = self._pose
        if pose is not None and lengths == pose.lengths:
            return pose
        guess = None if pose is None else pose.fk.positions  # the truss's own at the start
        # The pose and the controlled nodes' statics in one compiled call, where it can.
        both = small_pose(
            self.truss, self._nodes, np.array(lengths), guess, FK_TOLERANCE, FK_STEP_TOLERANCE
        )
        if both is None:
            fk = small_forward_kinematics(
                self.truss, np.array(lengths), guess=guess, tolerance=FK_TOLERANCE,
                step_tolerance=FK_STEP_TOLERANCE,
            )  # fmt: skip
            self._pose = _Pose(lengths, fk, self.truss, self._nodes)
        else:
            self._pose = _Pose(lengths, both[0], self.truss, self._nodes, both[1])
        return self._pose

    def _check_members(self) -> None:
        if not self._members_match:
            raise ControlError(
                "the controlled nodes' members differ from the force-controlled members; "
                "set force_members to the members at the controlled nodes"
            )

    def _measurements(self, obs: Observation) -> tuple[list[float], np.ndarray] | None:
        """Measured lengths [m] (a list) and forces [N] of every member; None if unusable."""
        table = obs.states_of(self.truss.member_names)
        if table is not None:  # the same numbers, in one array
            numbers = table[:, :2].ravel().tolist()  # length, force of each member in turn
            if not all(map(math.isfinite, numbers)):
                return None
            return numbers[::2], table[:, 1].copy()
        try:
            states = list(map(obs.modules.__getitem__, self.truss.member_names))
            lengths = [s.length for s in states]
            forces = [s.force for s in states]
            if not (all(map(math.isfinite, lengths)) and all(map(math.isfinite, forces))):
                return None
            return lengths, np.array(forces, dtype=float)
        except (KeyError, AttributeError, TypeError, ValueError):
            return None

    def _length_targets(self, reference: Reference) -> dict[str, MemberCommand]:
        if not reference.lengths:
            return dict(self._hold_commands)
        assert self._hold_lengths is not None
        commands = {}
        for i, name in self._held_members:
            target = reference.lengths.get(name)
            target = self._hold_lengths[i] if target is None else self._in_stroke(i, target)
            commands[name] = MemberCommand.length_mode(target)
        return commands

    def _in_stroke(self, i: int, length: float) -> float:
        """A reference length of member ``i`` clipped to its stroke [m]."""
        low, high = self.truss.length_limits[i]
        return float(min(max(length, low), high))

    def _length_command(self, P: np.ndarray, residual: float, reference: Reference) -> Command:
        """Pure length control: every member to the lengths of the reference pose.

        The pose moves the controlled nodes only; the members away from them hold
        the lengths they had when the controller started, as in force mode. (Set
        to the measured pose, their set points would follow their own drift and
        jump back by that drift at the switch to force mode.)
        """
        assert self._hold_lengths is not None
        target = P.copy()
        for name, k in zip(self.config.controlled_nodes, self._nodes, strict=True):
            target[k] = reference.positions[name]
        lengths = lengths_from_positions(self.truss, target)
        lengths = np.clip(lengths, self.truss.length_limits[:, 0], self.truss.length_limits[:, 1])
        lengths = np.where(self._at_nodes, lengths, self._hold_lengths)
        for name, value in reference.lengths.items():
            i = self.truss.member_index(name)
            lengths[i] = self._in_stroke(i, value)
        commands = {
            m: MemberCommand.length_mode(v)
            for m, v in zip(self.truss.member_names, lengths.tolist(), strict=True)
        }
        # the reference's positions are the controlled nodes' P_des under length control too
        diagnostics = replace(
            self._template, node_positions=P.copy(), fk_residual=residual, P_des=target[self._nodes]
        )
        return Command(commands, (), True, diagnostics)

    def _remember(self, command: Command, P: np.ndarray, residual: float) -> Command:
        self._last = command
        return command

    def _hold(self, reason: str) -> Command:
        """Keep the last valid command, flagged; before any, hold every member still."""
        diagnostics = replace(self._template, rejected=reason)
        if self._last is not None:
            last = self._last
            return Command(last.members, last.saturated, False, diagnostics)
        commands = {m: MemberCommand.hold() for m in self.truss.member_names}
        return Command(commands, (), False, diagnostics)


class PaperController(TrussController):
    """Exactly the paper: eq. (6) per node, eq. (5) with weight compensation, eq. (7) on modules."""

    name = "paper"


def node_table(truss: Truss, values: Mapping[str, np.ndarray]) -> np.ndarray:
    """Stack per-node vectors in truss node order (missing nodes: zeros), shape (N, 3)."""
    out = np.zeros((truss.num_nodes, 3))
    for name, v in values.items():
        out[truss.node_index(name)] = v
    return out
