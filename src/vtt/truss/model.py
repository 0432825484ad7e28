"""The truss model: named nodes joined by named members, immutable and self-validating.

Conventions (docs/design.md): SI units, z up; node and member order is the order
given (the stable index order of every stacked vector); member ``i`` joins
nodes ``a`` and ``b`` in that order.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vtt.errors import (
    DisconnectedTrussError,
    DuplicateMemberError,
    TrussError,
    UnknownMemberError,
    UnknownNodeError,
    shorten,
)
from vtt.truss import parameters

FREE = (False, False, False)
PINNED = (True, True, True)
ZERO_LENGTH_TOL = 1e-9  # [m] members shorter than this are refused as zero-length
# Largest magnitude of any number of a truss, in SI units [m, kg, N, N/m]: far beyond any
# truss robot, and small enough that squares and sums over thousands of members stay finite
# (coordinates of 1e308 would give infinite lengths).
MAGNITUDE_LIMIT = 1e9


def _finite(value: float, what: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise TrussError(f"{what} must be a number, got {shorten(value)}") from exc
    if not math.isfinite(out):
        raise TrussError(f"{what} must be finite, got {shorten(value)}")
    if abs(out) > MAGNITUDE_LIMIT:
        raise TrussError(f"{what} must be within ±{MAGNITUDE_LIMIT:g}, got {shorten(value)}")
    return out


def _vector3(value: Iterable[float], what: str) -> tuple[float, float, float]:
    try:
        items = list(value)
    except TypeError as exc:
        raise TrussError(f"{what} must be a list of 3 numbers, got {shorten(value)}") from exc
    if len(items) != 3:
        raise TrussError(f"{what} must have 3 components (x, y, z), got {len(items)}")
    x, y, z = (_finite(v, what) for v in items)
    return (x, y, z)


def _interval(value: Sequence[float], what: str, low_ok: float = -math.inf) -> tuple[float, float]:
    """A [min, max] pair; ``None`` or ±inf means unbounded on that side."""
    try:
        lo, hi = value
    except (TypeError, ValueError) as exc:
        raise TrussError(f"{what} must be a pair [min, max], got {shorten(value)}") from exc
    try:
        lo = -math.inf if lo is None or lo == -math.inf else _finite(lo, what)
        hi = math.inf if hi is None or hi == math.inf else _finite(hi, what)
    except TrussError:
        raise TrussError(
            f"{what} must be numbers within ±{MAGNITUDE_LIMIT:g} or null (unbounded), "
            f"got {shorten(value)}"
        ) from None
    if lo > hi:
        raise TrussError(f"{what} has min > max ({lo} > {hi}); give [min, max] with min <= max")
    if lo < low_ok:
        raise TrussError(f"{what} min must be >= {low_ok}, got {lo}")
    return (lo, hi)


def _support(value: object, what: str) -> tuple[bool, bool, bool]:
    if value is None or value == "free":
        return FREE
    if value == "pinned":
        return PINNED
    if (
        isinstance(value, (list, tuple))
        and len(value) == 3
        and all(isinstance(v, bool) for v in value)
    ):
        return (bool(value[0]), bool(value[1]), bool(value[2]))
    raise TrussError(
        f"{what} must be 'free', 'pinned' or three booleans [fix_x, fix_y, fix_z], "
        f"got {shorten(value)}"
    )


@dataclass(frozen=True)
class Node:
    """A passive spherical joint.

    Attributes:
        name: Unique name.
        position: Position in the world frame [m].
        mass: Mass of the joint itself [kg] (members add half their mass at each end).
        fixed: Which world axes a support holds (x, y, z).
    """

    name: str
    position: tuple[float, float, float]
    mass: float = 0.0
    fixed: tuple[bool, bool, bool] = FREE

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TrussError(f"node name must be a non-empty string, got {shorten(self.name)}")
        what = f"node {shorten(self.name)}"
        object.__setattr__(self, "position", _vector3(self.position, f"{what} position"))
        mass = _finite(self.mass, f"{what} mass")
        if mass < 0:
            raise TrussError(f"{what} mass must be >= 0 kg, got {mass}")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "fixed", _support(self.fixed, f"{what} support"))

    @property
    def support(self) -> str | list[bool]:
        """The support as written in a truss file: 'free', 'pinned' or three booleans."""
        if self.fixed == FREE:
            return "free"
        if self.fixed == PINNED:
            return "pinned"
        return list(self.fixed)


@dataclass(frozen=True)
class Member:
    """An actuated member module (a spiral zipper) between two nodes.

    Attributes:
        name: Unique name.
        nodes: Names of the end nodes (a, b).
        mass: Mass of the module [kg], lumped half at each end.
        length_limits: Actuator stroke [min, max] [m].
        force_limits: Allowed axial force [min, max] [N], positive in compression.
        stiffness: Axial stiffness of band column plus load cell [N/m].
    """

    name: str
    nodes: tuple[str, str]
    mass: float = 0.0
    length_limits: tuple[float, float] = (0.0, math.inf)
    force_limits: tuple[float, float] = (-math.inf, math.inf)
    stiffness: float = parameters.MEMBER_AXIAL_STIFFNESS

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TrussError(f"member name must be a non-empty string, got {shorten(self.name)}")
        what = f"member {shorten(self.name)}"
        try:
            a, b = self.nodes
        except (TypeError, ValueError) as exc:
            raise TrussError(
                f"{what} nodes must be a pair [a, b], got {shorten(self.nodes)}"
            ) from exc
        if not isinstance(a, str) or not isinstance(b, str):
            raise TrussError(f"{what} nodes must be node names, got {shorten(self.nodes)}")
        if a == b:
            raise TrussError(f"{what} is a self-loop: both ends are node '{a}'")
        object.__setattr__(self, "nodes", (a, b))
        mass = _finite(self.mass, f"{what} mass")
        if mass < 0:
            raise TrussError(f"{what} mass must be >= 0 kg, got {mass}")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(
            self, "length_limits", _interval(self.length_limits, f"{what} length", low_ok=0.0)
        )
        object.__setattr__(self, "force_limits", _interval(self.force_limits, f"{what} force"))
        k = _finite(self.stiffness, f"{what} stiffness")
        if k <= 0:
            raise TrussError(f"{what} stiffness must be > 0 N/m, got {k}")
        object.__setattr__(self, "stiffness", k)


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


class Truss:
    """An immutable truss robot: nodes, members and declared loads.

    Validated when built; arrays exposed by its properties are read-only and in
    the stable index order of the nodes and members.
    """

    __slots__ = (
        "_name", "_nodes", "_members", "_loads", "_node_index", "_member_index",
        "_positions", "_member_nodes", "_fixed", "_node_masses", "_member_masses",
        "_load_array", "_length_limits", "_force_limits", "_stiffness", "_incidence",
        "_node_names", "_member_names",
    )  # fmt: skip
    # The slots' types (set once in __init__ through object.__setattr__: Truss is immutable).
    _name: str
    _nodes: tuple[Node, ...]
    _members: tuple[Member, ...]
    _loads: dict[str, tuple[float, float, float]]
    _node_index: dict[str, int]
    _member_index: dict[str, int]
    _positions: np.ndarray
    _member_nodes: np.ndarray
    _fixed: np.ndarray
    _node_masses: np.ndarray
    _member_masses: np.ndarray
    _load_array: np.ndarray
    _length_limits: np.ndarray
    _force_limits: np.ndarray
    _stiffness: np.ndarray
    _incidence: tuple[tuple[int, ...], ...]
    _node_names: tuple[str, ...]
    _member_names: tuple[str, ...]

    def __init__(
        self,
        nodes: Sequence[Node],
        members: Sequence[Member],
        loads: Mapping[str, Iterable[float]] | None = None,
        name: str = "truss",
    ) -> None:
        set_ = object.__setattr__
        set_(self, "_name", str(name))
        nodes = tuple(nodes)
        members = tuple(members)
        if not nodes:
            raise TrussError("a truss needs at least one node")
        node_index: dict[str, int] = {}
        for i, node in enumerate(nodes):
            if not isinstance(node, Node):
                raise TrussError(f"nodes must be Node objects, got {shorten(node)}")
            if node.name in node_index:
                raise TrussError(f"node {shorten(node.name)} is defined twice")
            node_index[node.name] = i
        member_index: dict[str, int] = {}
        pairs: dict[frozenset[str], str] = {}
        for i, member in enumerate(members):
            if not isinstance(member, Member):
                raise TrussError(f"members must be Member objects, got {shorten(member)}")
            if member.name in member_index:
                raise TrussError(f"member {shorten(member.name)} is defined twice")
            for end in member.nodes:
                if end not in node_index:
                    raise UnknownNodeError(
                        f"member {shorten(member.name)} refers to unknown node {shorten(end)}; "
                        f"available nodes: {shorten(sorted(node_index), 120)}"
                    )
            pair = frozenset(member.nodes)
            if pair in pairs:
                raise DuplicateMemberError(
                    f"member {shorten(member.name)} joins the same nodes {list(member.nodes)} "
                    f"as member '{pairs[pair]}'"
                )
            pairs[pair] = member.name
            member_index[member.name] = i
        set_(self, "_nodes", nodes)
        set_(self, "_members", members)
        set_(self, "_node_names", tuple(node_index))
        set_(self, "_member_names", tuple(member_index))
        set_(self, "_node_index", node_index)
        set_(self, "_member_index", member_index)

        positions = np.array([n.position for n in nodes], dtype=float).reshape(-1, 3)
        member_nodes = np.array(
            [[node_index[m.nodes[0]], node_index[m.nodes[1]]] for m in members], dtype=np.intp
        ).reshape(-1, 2)
        for member, (a, b) in zip(members, member_nodes, strict=True):
            length = float(np.linalg.norm(positions[a] - positions[b]))
            if length < ZERO_LENGTH_TOL:
                raise TrussError(
                    f"member {shorten(member.name)} has zero length: nodes "
                    f"{shorten(member.nodes[0])} and {shorten(member.nodes[1])} are at the "
                    "same position"
                )

        load_array = np.zeros_like(positions)
        clean_loads: dict[str, tuple[float, float, float]] = {}
        for node_name, value in (loads or {}).items():
            if node_name not in node_index:
                raise UnknownNodeError(
                    f"load on unknown node {shorten(node_name)}; "
                    f"available nodes: {shorten(sorted(node_index), 120)}"
                )
            vec = _vector3(value, f"load on node {shorten(node_name)}")
            clean_loads[node_name] = vec
            load_array[node_index[node_name]] = vec
        set_(self, "_loads", clean_loads)

        _check_connected(nodes, member_nodes)

        set_(self, "_positions", _readonly(positions))
        set_(self, "_member_nodes", _readonly(member_nodes))
        set_(self, "_fixed", _readonly(np.array([n.fixed for n in nodes], dtype=bool)))
        set_(self, "_node_masses", _readonly(np.array([n.mass for n in nodes], dtype=float)))
        set_(self, "_member_masses", _readonly(np.array([m.mass for m in members], dtype=float)))
        set_(self, "_load_array", _readonly(load_array))
        lengths = np.array([m.length_limits for m in members], dtype=float).reshape(-1, 2)
        forces = np.array([m.force_limits for m in members], dtype=float).reshape(-1, 2)
        set_(self, "_length_limits", _readonly(lengths))
        set_(self, "_force_limits", _readonly(forces))
        set_(self, "_stiffness", _readonly(np.array([m.stiffness for m in members], dtype=float)))
        incidence: list[list[int]] = [[] for _ in nodes]
        for i, (a, b) in enumerate(member_nodes):
            incidence[a].append(i)
            incidence[b].append(i)
        set_(self, "_incidence", tuple(tuple(members_of) for members_of in incidence))

    def __setattr__(self, key: str, value: object) -> None:
        raise AttributeError(
            f"Truss is immutable; use with_positions() to get a moved copy ({key})"
        )

    def __delattr__(self, key: str) -> None:
        raise AttributeError("Truss is immutable")

    # --- identity -------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._name

    @property
    def nodes(self) -> tuple[Node, ...]:
        return self._nodes

    @property
    def members(self) -> tuple[Member, ...]:
        return self._members

    @property
    def loads(self) -> Mapping[str, tuple[float, float, float]]:
        """Declared loads by node name [N] (part of W)."""
        return dict(self._loads)

    @property
    def node_names(self) -> tuple[str, ...]:
        return self._node_names

    @property
    def member_names(self) -> tuple[str, ...]:
        return self._member_names

    @property
    def num_nodes(self) -> int:
        return len(self._nodes)

    @property
    def num_members(self) -> int:
        return len(self._members)

    def node_index(self, name: str) -> int:
        try:
            return self._node_index[name]
        except (KeyError, TypeError):
            raise UnknownNodeError(
                f"node {shorten(name)} does not exist; "
                f"available nodes: {shorten(list(self._node_index), 120)}"
            ) from None

    def member_index(self, name: str) -> int:
        try:
            return self._member_index[name]
        except (KeyError, TypeError):
            raise UnknownMemberError(
                f"member {shorten(name)} does not exist; "
                f"available members: {shorten(list(self._member_index), 120)}"
            ) from None

    def node(self, name: str) -> Node:
        return self._nodes[self.node_index(name)]

    def member(self, name: str) -> Member:
        return self._members[self.member_index(name)]

    def members_at(self, node: str | int) -> tuple[int, ...]:
        """Indices of the members attached to ``node`` (the paper's set E_k)."""
        k = self.node_index(node) if isinstance(node, str) else int(node)
        return self._incidence[k]

    # --- arrays (read-only) ---------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Node positions, shape (N, 3) [m]."""
        return self._positions

    @property
    def member_nodes(self) -> np.ndarray:
        """End-node indices (a, b) of each member, shape (M, 2)."""
        return self._member_nodes

    @property
    def fixed(self) -> np.ndarray:
        """Support mask, shape (N, 3): True where a world axis of the node is held."""
        return self._fixed

    @property
    def free_dofs(self) -> np.ndarray:
        """Mask of the stacked coordinates P (3N,) that are not held by a support."""
        return ~self._fixed.reshape(-1)

    @property
    def node_masses(self) -> np.ndarray:
        return self._node_masses

    @property
    def member_masses(self) -> np.ndarray:
        return self._member_masses

    @property
    def load_array(self) -> np.ndarray:
        """Declared loads per node, shape (N, 3) [N]."""
        return self._load_array

    @property
    def length_limits(self) -> np.ndarray:
        """Stroke [min, max] per member, shape (M, 2) [m]."""
        return self._length_limits

    @property
    def force_limits(self) -> np.ndarray:
        """Force [min, max] per member, shape (M, 2) [N]."""
        return self._force_limits

    @property
    def stiffness(self) -> np.ndarray:
        """Axial stiffness per member, shape (M,) [N/m]."""
        return self._stiffness

    @property
    def total_mass(self) -> float:
        return float(self._node_masses.sum() + self._member_masses.sum())

    # --- derived trusses --------------------------------------------------------------------
    def with_positions(self, positions: np.ndarray) -> Truss:
        """The same truss with its nodes moved to ``positions`` (N, 3) [m]."""
        P = np.asarray(positions, dtype=float).reshape(self.num_nodes, 3)
        nodes = [
            Node(n.name, tuple(p), n.mass, n.fixed) for n, p in zip(self._nodes, P, strict=True)
        ]
        return Truss(nodes, self._members, self._loads, self._name)

    def with_loads(self, loads: Mapping[str, Iterable[float]]) -> Truss:
        """The same truss with its declared loads replaced by ``loads`` [N]."""
        return Truss(self._nodes, self._members, loads, self._name)

    # --- value semantics ------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Truss):
            return NotImplemented
        return (
            self._name == other._name
            and self._nodes == other._nodes
            and self._members == other._members
            and self._loads == other._loads
        )

    def __hash__(self) -> int:
        return hash((self._name, self._nodes, self._members, tuple(sorted(self._loads.items()))))

    def __repr__(self) -> str:
        return f"Truss({self._name!r}, nodes={self.num_nodes}, members={self.num_members})"


def _check_connected(nodes: Sequence[Node], member_nodes: np.ndarray) -> None:
    """Refuse a truss that falls apart into several pieces (union-find over members).

    Supported nodes are joined through the ground, so two trusses standing on the
    same ground (the double tetrahedron) are one robot; a free-floating piece is not.
    """
    parent = list(range(len(nodes)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in member_nodes:
        parent[root(int(a))] = root(int(b))
    supported = [i for i, node in enumerate(nodes) if any(node.fixed)]
    for i in supported[1:]:
        parent[root(i)] = root(supported[0])
    pieces: dict[int, list[str]] = {}
    for i, node in enumerate(nodes):
        pieces.setdefault(root(i), []).append(node.name)
    if len(pieces) > 1:
        groups = sorted(pieces.values(), key=len, reverse=True)
        raise DisconnectedTrussError(
            f"the truss is in {len(groups)} disconnected pieces: "
            + "; ".join("[" + ", ".join(g) + "]" for g in groups)
            + " — add members joining them"
        )
