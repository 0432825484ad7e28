"""Statics of the truss: loads, node forces, member forces for wanted node forces, equilibrium.

Conventions (docs/design.md): member force ``λ_i > 0`` is compression (the member
pushes its nodes apart); the member forces on all nodes are ``Jᵀλ``; ``W`` is
the external load other than contact; ``F = Jᵀλ + W`` is the force each node
applies to what it touches; at equilibrium a free node has ``F_k = 0`` and a
support's reaction is ``R_k = −F_k`` on its held axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from vtt.errors import MechanismError, TrussError, shorten
from vtt.truss.kinematics import (
    _positions,
    cached_for_truss,
    cholesky_inverse_factor,
    solve_gram,
    sparse_rigidity_matrix,
    unit_vectors,
)
from vtt.truss.model import Truss
from vtt.truss.parameters import GRAVITY
from vtt.truss.rigidity import members_between_supports

#: Unbalanced force [N] accepted by :func:`solve_statics`, relative to the norm
#: of all loads: round-off in a well-conditioned solve is ~1e-13 of the load;
#: a load that a mechanism cannot carry leaves a residual of order the load.
BALANCE_RTOL = 1e-8

WEIGHTINGS = ("equal", "stiffness")

#: Eq. (5) is solved through ``B Bᵀ`` (see :func:`pseudo_inverse`) when its
#: condition number is shown to be below this. That loses about cond × 1e-16 of
#: relative accuracy, here below 1e-11: the pseudo-inverse's answer to round-off.
#: A node whose members are nearly coplanar (or fewer than three) exceeds it and
#: gets the singular value decomposition. The library's controlled nodes are at 10–100.
GRAM_CONDITION_LIMIT = 1e5


class StaticsResult(NamedTuple):
    """Equilibrium of the whole truss under its loads.

    Attributes:
        member_forces: λ per member, shape (M,) [N], positive in compression.
        reactions: Force of each support on its node by node name, shape (3,) [N]
            (0 on the axes the support leaves free).
        residual: Norm of the unbalanced force on the free coordinates [N].
        self_stress_states: Independent self-stresses (M − rank, members between
            fully held supports left out, see :mod:`vtt.truss.rigidity`): the member
            forces are the minimum-norm ones when this is > 0.
        mechanisms: Independent mechanisms (free coordinates − rank); a truss
            with mechanisms is only solved when its load does not excite them.
    """

    member_forces: np.ndarray
    reactions: dict[str, np.ndarray]
    residual: float
    self_stress_states: int
    mechanisms: int


def weight_vector(
    truss: Truss, gravity: bool = True, positions: np.ndarray | None = None
) -> np.ndarray:
    """The external loads W other than contact, shape (3N,) [N].

    Node k carries its own weight, half the weight of each member attached to
    it, and its declared load. ``positions`` is checked but does not change W
    (weights do not depend on the pose); it is accepted so that every statics
    function takes the same arguments.
    """
    if positions is not None:
        _positions(truss, positions)
    return _weights(truss, gravity).copy()


def _weights(truss: Truss, gravity: bool) -> np.ndarray:
    """:func:`weight_vector`, computed once per truss (read-only: callers copy or add)."""

    def compute() -> np.ndarray:
        W = np.array(truss.load_array, dtype=float)
        if gravity:
            mass = np.array(truss.node_masses, dtype=float)
            half = 0.5 * truss.member_masses
            mn = truss.member_nodes
            mass += np.bincount(mn[:, 0], half, truss.num_nodes)
            mass += np.bincount(mn[:, 1], half, truss.num_nodes)
            W[:, 2] -= GRAVITY * mass
        W = W.reshape(-1)
        W.setflags(write=False)
        return W

    return cached_for_truss(truss, f"weights, gravity {bool(gravity)}", compute)


def _member_forces_on_nodes(truss: Truss, member_forces: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``Jᵀλ`` without forming J, shape (N, 3) [N]."""
    lam = np.asarray(member_forces, dtype=float)
    if lam.shape != (truss.num_members,):
        raise TrussError(
            f"member_forces must have shape ({truss.num_members},), one per member, got {lam.shape}"
        )
    on_a, on_b = cached_for_truss(truss, "end coordinates", lambda: _end_coordinates(truss))
    push = (lam[:, None] * u).reshape(-1)
    size = 3 * truss.num_nodes
    # each coordinate sums its members in member order, as a bincount per axis would
    return (np.bincount(on_a, push, size) - np.bincount(on_b, push, size)).reshape(-1, 3)


def _end_coordinates(truss: Truss) -> tuple[np.ndarray, np.ndarray]:
    """Stacked coordinate index (3M,) of node a's and of node b's x, y, z for each member."""
    mn = truss.member_nodes
    xyz = np.arange(3)
    return (3 * mn[:, :1] + xyz).reshape(-1), (3 * mn[:, 1:] + xyz).reshape(-1)


def node_forces(
    truss: Truss,
    member_forces: np.ndarray,
    gravity: bool = True,
    positions: np.ndarray | None = None,
) -> np.ndarray:
    """The force each node applies to what it touches, ``F = Jᵀλ + W``, shape (3N,) [N].

    Eq. (4) of the paper.
    """
    u = unit_vectors(truss, positions)
    F = _member_forces_on_nodes(truss, member_forces, u).reshape(-1)
    return F + _weights(truss, gravity)


def _node(truss: Truss, node: str | int) -> int:
    if isinstance(node, str):
        return truss.node_index(node)
    k = int(node)
    if not 0 <= k < truss.num_nodes:
        raise TrussError(f"node index {node} out of range 0..{truss.num_nodes - 1}")
    return k


def _vector3(value: np.ndarray, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise TrussError(f"{what} must be 3 finite numbers (x, y, z) [N], got {value!r}")
    return v


def member_directions_at(
    truss: Truss, node: str | int, positions: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The members at ``node`` (E_k) and ``J_kᵀ``, the 3×|E_k| matrix of their unit vectors.

    Each column points along its member away from the far end: ``u_i`` where the
    node is end a, ``−u_i`` where it is end b (the node's columns of row i of J).
    """
    return _directions_at(truss, _node(truss, node), _positions(truss, positions))


def _directions_at(truss: Truss, k: int, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`member_directions_at` of node index ``k`` at checked positions ``P``."""
    members = np.array(truss.members_at(k), dtype=np.intp)
    ends = truss.member_nodes[members]
    far = np.where(ends[:, 0] == k, ends[:, 1], ends[:, 0])
    away = P[k] - P[far]  # only the members at k: eq. (5) stays cheap on a large truss
    return members, (away / np.linalg.norm(away, axis=1)[:, None]).T


def pseudo_inverse(B: np.ndarray) -> np.ndarray:
    """The Moore–Penrose pseudo-inverse ``B⁺`` of a matrix such as eq. (5)'s ``J_kᵀ``.

    ``Bᵀ (B Bᵀ)⁻¹`` by Cholesky when ``B`` has full row rank and ``B Bᵀ`` is well
    conditioned (:data:`GRAM_CONDITION_LIMIT`): ``np.linalg.pinv(B)`` to round-off,
    at a fraction of the cost of its singular value decomposition, which is used
    otherwise.
    """
    C_inv = cholesky_inverse_factor(B @ B.T, GRAM_CONDITION_LIMIT) if B.size else None
    if C_inv is None:
        return np.linalg.pinv(B)
    Y = C_inv @ B
    return Y.T @ C_inv  # Bᵀ C⁻ᵀ C⁻¹ = Bᵀ (C Cᵀ)⁻¹


def node_local_member_forces(
    truss: Truss,
    node: str | int,
    desired_force: np.ndarray,
    weight: np.ndarray | None = None,
    positions: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Forces of the members at ``node`` that make it apply ``desired_force``.

    Eq. (5) of the paper: :math:`\\lambda_k = (J_k^\\top)^\\dagger (F_{des} - W_k)`.

    Args:
        truss: The truss.
        node: Node name or index k.
        desired_force: Force the node should apply to what it touches [N].
        weight: W_k [N]; default the node's weight share and declared load.
        positions: Node positions (N, 3) [m]; default the truss's own.

    Returns:
        The member indices E_k and their forces λ_k [N] (positive in compression).
    """
    k = _node(truss, node)
    F_des = _vector3(desired_force, "desired_force")
    W_k = _weights(truss, True)[3 * k : 3 * k + 3] if weight is None else _vector3(weight, "weight")
    return controlled_member_forces(truss, [k], F_des[None], W_k[None], positions)


class NodeStatics:
    """Eqs. (4) and (5) at a set of distinct nodes, stacked over their members, at one pose.

    ``members`` is the union E of the members at the nodes (sorted); ``matrix``
    B (3n × |E|) holds each node's ``J_kᵀ`` (:func:`member_directions_at`) in
    its three rows and its members' columns, so that ``B λ_E`` stacks the
    nodes' ``(Jᵀλ)_k``. Built once per pose; the topology part is cached per truss.
    """

    __slots__ = ("members", "matrix", "_truss", "_pattern", "_units", "_pseudo_inverse")

    def __init__(self, truss: Truss, nodes: Sequence[int], P: np.ndarray) -> None:
        """``nodes``: distinct node indices; ``P``: checked positions (N, 3) [m]."""
        pattern = cached_for_truss(
            truss, ("members at nodes", tuple(nodes)), lambda: _stacked_pattern(truss, nodes)
        )
        away = P[pattern.node] - P[pattern.far]  # each J_kᵀ column, as member_directions_at's
        units = away / np.sqrt(np.add.reduce(away * away, axis=1))[:, None]
        B = np.zeros((3 * len(nodes), pattern.members.size))
        B.reshape(-1)[pattern.entries] = units.reshape(-1)
        self.members = pattern.members
        self.matrix = B
        self._truss = truss
        self._pattern = pattern
        self._units = units
        self._pseudo_inverse: np.ndarray | None = None

    def pseudo_inverse(self) -> np.ndarray:
        """``B⁺`` (|E| × 3n), computed once (:func:`pseudo_inverse`)."""
        if self._pseudo_inverse is None:
            self._pseudo_inverse = pseudo_inverse(self.matrix)
        return self._pseudo_inverse

    def member_forces(self, desired_forces: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Eq. (5) stacked: ``λ_E = B⁺ (F_des − W)``, the minimum-norm forces [N].

        ``desired_forces``, ``weights``: (n, 3) [N], rows in node order.
        """
        return self.pseudo_inverse() @ (desired_forces - weights).reshape(-1)

    def node_forces(self, member_forces: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Eq. (4) at the nodes: ``F_k = J_kᵀ λ_{E_k} + W_k``, shape (n, 3) [N].

        ``member_forces``: λ of the members E (in ``members`` order) [N];
        ``weights``: the nodes' W, (n, 3) [N]. Equal to :func:`node_forces` at
        these nodes, which sums over every member instead.
        """
        return (self.matrix @ member_forces).reshape(-1, 3) + weights

    def rigidity_rows(self) -> np.ndarray:
        """The members' rows of the rigidity matrix J (eq. 3), (|E| × 3N), from B's unit vectors.

        Equal to ``rigidity_matrix(truss, P)[members]``: a member's unit vector
        away from its far end sits in a controlled node's columns, its negative
        in the far end's, whichever of the two is end a.
        """
        J = np.zeros((self.members.size, 3 * self._truss.num_nodes))
        flat = J.reshape(-1)
        flat[self._pattern.near] = self._units.reshape(-1)
        flat[self._pattern.far_entries] = -self._units.reshape(-1)
        return J


def controlled_member_forces(
    truss: Truss,
    nodes: Sequence[str | int],
    desired_forces: np.ndarray,
    weights: np.ndarray | None = None,
    positions: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (5) for several controlled nodes that may share members.

    The 3×|E_k| equations ``J_kᵀ λ = F_des,k − W_k`` of all the nodes are stacked
    over the union E of their members and solved together with the
    pseudo-inverse (:class:`NodeStatics`); with no shared member this is eq. (5)
    at each node.

    Args:
        truss: The truss.
        nodes: Controlled node names or indices (distinct).
        desired_forces: Forces the nodes should apply, shape (len(nodes), 3) [N].
        weights: Their W_k, shape (len(nodes), 3) [N]; default their weight share
            and declared loads.
        positions: Node positions (N, 3) [m]; default the truss's own.

    Returns:
        The member indices E (sorted) and their forces [N].
    """
    ks = [_node(truss, k) for k in nodes]
    if len(set(ks)) != len(ks):
        raise TrussError(f"controlled nodes must be distinct, got {list(nodes)}")
    F_des = np.asarray(desired_forces, dtype=float)
    if F_des.shape != (len(ks), 3):
        raise TrussError(
            f"desired_forces must have shape ({len(ks)}, 3), one row per node, got {F_des.shape}"
        )
    if weights is None:
        W = _weights(truss, True).reshape(-1, 3)[ks]
    else:
        W = np.asarray(weights, dtype=float)
        if W.shape != (len(ks), 3):
            raise TrussError(f"weights must have shape ({len(ks)}, 3), got {W.shape}")
    statics = NodeStatics(truss, ks, _positions(truss, positions))
    return statics.members, statics.member_forces(F_des, W)


class _StackedPattern(NamedTuple):
    """Topology of :class:`NodeStatics`, per (node, member) pair: the pair's node and the
    member's far end, and the flat indices of its three direction entries in B and in
    the rigidity rows (at the node's columns and at the far end's)."""

    members: np.ndarray
    node: np.ndarray
    far: np.ndarray
    entries: np.ndarray
    near: np.ndarray
    far_entries: np.ndarray


def _stacked_pattern(truss: Truss, ks: Sequence[int]) -> _StackedPattern:
    """For :class:`NodeStatics`: the union E of the members at nodes ``ks`` (sorted)
    and where each (node, member) pair's direction goes."""
    local = [np.array(truss.members_at(k), dtype=np.intp) for k in ks]
    members = np.unique(np.concatenate(local))
    column = {int(i): c for c, i in enumerate(members)}
    node, far, entries, near, far_entries = [], [], [], [], []
    width = 3 * truss.num_nodes
    for row, (k, m) in enumerate(zip(ks, local, strict=True)):
        for i in m:
            a, b = truss.member_nodes[i]
            other = b if a == k else a
            c = column[int(i)]
            node.append(k)
            far.append(other)
            for axis in range(3):
                entries.append((3 * row + axis) * members.size + c)
                near.append(c * width + 3 * k + axis)
                far_entries.append(c * width + 3 * other + axis)
    return _StackedPattern(
        members,
        np.array(node, dtype=np.intp),
        np.array(far, dtype=np.intp),
        np.array(entries, dtype=np.intp),
        np.array(near, dtype=np.intp),
        np.array(far_entries, dtype=np.intp),
    )


def solve_statics(
    truss: Truss,
    gravity: bool = True,
    positions: np.ndarray | None = None,
    weighting: str = "equal",
) -> StaticsResult:
    """Member forces and support reactions holding the whole truss in equilibrium.

    Solves ``A λ = −W_free`` with ``A = Jᵀ`` restricted to the free coordinates
    (eq. (4) with ``F = 0`` at every free coordinate). When the truss is
    over-constrained the solution minimising ``Σ λ_i² / w_i`` is returned, with
    ``w_i = 1`` ("equal": the minimum-norm forces, which is also what the
    stiffness method gives for equal member stiffness) or ``w_i = k_i``
    ("stiffness": the stiffness method with the members' axial stiffness).

    It is ``λ = w ⊙ (Aᵀ y)`` with ``G y = b``, ``G = A diag(w) Aᵀ`` (the stiffness
    matrix), solved by :func:`~vtt.truss.kinematics.solve_gram` (preconditioned
    conjugate gradients, cost about linear in the lattice size, with a proof of
    non-singularity and a sparse factorisation as fallback, which counts the
    mechanisms). With mechanisms, LSMR gives the minimum-norm least-squares forces
    and the residual decides whether the load is balanced.

    Raises:
        MechanismError: The load cannot be balanced (it excites a mechanism).
    """
    if weighting not in WEIGHTINGS:
        raise TrussError(f"weighting must be one of {list(WEIGHTINGS)}, got {weighting!r}")
    P = _positions(truss, positions)
    W = weight_vector(truss, gravity)
    free = truss.free_dofs
    n, M = int(free.sum()), truss.num_members
    w = np.ones(M) if weighting == "equal" else np.array(truss.stiffness, dtype=float)
    J_free = sparse_rigidity_matrix(truss, P)[:, free].tocsc()  # Aᵀ
    b = -W[free]
    mechanisms = 0
    if n == 0:
        lam = np.zeros(M)
    else:
        solution = solve_gram(J_free.T @ sp.diags(w) @ J_free, b)
        if solution.y is not None:
            lam = w * (J_free @ solution.y)
        else:
            mechanisms = solution.deficiency
            root_w = np.sqrt(w)
            scaled = (J_free.T @ sp.diags(root_w)).tocsr()
            lsmr = spla.lsmr(scaled, b, atol=1e-15, btol=1e-15, maxiter=20 * (n + M))
            lam = root_w * lsmr[0]
    F = node_forces(truss, lam, gravity, P).reshape(-1, 3)
    residual = float(np.linalg.norm(F.reshape(-1)[free]))
    if residual > BALANCE_RTOL * float(np.linalg.norm(W)):
        unbalanced = np.where(truss.fixed, 0.0, F)
        k, axis = np.unravel_index(int(np.argmax(np.abs(unbalanced))), unbalanced.shape)
        raise MechanismError(
            f"{shorten(truss.name, 40)} is a mechanism under its load: {residual:.3g} N "
            f"unbalanced, largest {unbalanced[k, axis]:+.3g} N on node "
            f"{shorten(truss.node_names[k], 30)} along {'xyz'[axis]} ({mechanisms} mechanism "
            "mode(s)); add members or supports (rigidity_analysis() shows them)"
        )
    reactions = {
        truss.node_names[k]: np.where(truss.fixed[k], -F[k], 0.0)
        for k in np.flatnonzero(truss.fixed.any(axis=1))
    }
    between = int(members_between_supports(truss).sum())
    return StaticsResult(lam, reactions, residual, M - between - (n - mechanisms), mechanisms)


def member_end_force(
    force: float | np.ndarray, half_weight: float | np.ndarray, rise: float | np.ndarray,
    length: float | np.ndarray,
) -> float | np.ndarray:  # fmt: skip
    """The axial force [N] (compression positive) at the end of a uniform member whose
    middle carries ``force`` [N]: the middle's force less the axial share of the half
    member's weight ``half_weight`` [N] between the two, ``rise`` [m] the height of that
    end above the other, ``length`` [m] the member's. Scalars or arrays alike.

    Eq. (4)'s statics give each node half of the member's weight and the force at the
    middle along the member; a load cell at the upper end reads m g / 2 times the
    member's slope (rise / length) less, at the lower end as much more. The twin's load
    cells read it (:mod:`vtt.sim.sensors`); a controller that knows where each cell sits
    takes it back out (:func:`load_cell_bias`).
    """
    return force - half_weight * rise / length


def load_cell_bias(truss: Truss, positions: np.ndarray, cell_ends: np.ndarray) -> np.ndarray:
    """What each member's load cell reads beyond the force in its middle [N], shape (M,),
    with the nodes at ``positions`` (N, 3) [m] and each member's cell at its end
    ``cell_ends[i]`` (0: the member's first node, 1: its second): :func:`member_end_force`
    of a middle force of 0."""
    members = np.arange(truss.num_members)
    nodes = truss.member_nodes
    at = positions[nodes[members, cell_ends]]
    far = positions[nodes[members, 1 - cell_ends]]
    length = np.linalg.norm(at - far, axis=1)
    half_weight = 0.5 * GRAVITY * truss.member_masses
    return np.asarray(member_end_force(0.0, half_weight, at[:, 2] - far[:, 2], length))
