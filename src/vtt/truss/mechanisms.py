"""Mechanisms of the structure that holds still while some members are force controlled.

Under the hybrid controller the members at the controlled nodes follow force
set points, the controlled nodes follow their reference through eq. (6), and
every other member holds its length. The nodes that are neither supported nor
controlled are then held by the length-holding members alone: if those, with
the supports and the controlled nodes fixed, leave a flex (a motion that
changes no held length to first order), the structure sags or collapses along
it under any load. :func:`held_structure` finds that flex by rigidity analysis
of the held members (the null space of their rows of the rigidity matrix over
the coordinates nothing else holds) and names the nodes that move in it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from vtt.truss.kinematics import rigidity_matrix
from vtt.truss.model import Truss
from vtt.truss.rigidity import RANK_RTOL

#: A node takes part in a flex when its coordinates carry more than this share of
#: the (unit) flex basis [-]; exact flexes leave the other nodes at round-off level.
MOVING_NODE_TOL = 1e-6


class HeldStructure(NamedTuple):
    """Result of :func:`held_structure`.

    Attributes:
        held_members: Members that hold their length (all but the removed ones).
        fixed_nodes: Nodes held by something other than the members (the
            controlled nodes); supports come from the truss.
        coordinates: Number of coordinates the held members must hold.
        rank: Rank of the held members' rows over those coordinates.
        mechanisms: Independent flexes, ``coordinates − rank``.
        moving_nodes: Nodes that move in some flex, in truss order.
        flexes: An orthonormal basis of the flexes as node motions, shape
            (mechanisms, N, 3) [-], read-only (zero on supported and fixed coordinates).
    """

    held_members: tuple[str, ...]
    fixed_nodes: tuple[str, ...]
    coordinates: int
    rank: int
    mechanisms: int
    moving_nodes: tuple[str, ...]
    flexes: np.ndarray

    @property
    def is_rigid(self) -> bool:
        return self.mechanisms == 0


def held_structure(
    truss: Truss,
    removed_members: Iterable[str],
    fixed_nodes: Iterable[str] = (),
    positions: np.ndarray | None = None,
) -> HeldStructure:
    """Flexes of ``truss`` without ``removed_members``, with ``fixed_nodes`` held in place.

    Args:
        truss: The truss (its supports hold their axes).
        removed_members: Members that do not hold a length (force controlled).
        fixed_nodes: Nodes whose position something else holds (the controlled
            nodes, held by eq. (6)).
        positions: Node positions (N, 3) [m]; default the truss's own.
    """
    removed = {truss.member_index(m) for m in removed_members}
    fixed = [truss.node_index(n) for n in fixed_nodes]
    kept = [i for i in range(truss.num_members) if i not in removed]
    free = truss.fixed.copy()
    free[fixed] = True
    free = ~free.reshape(-1)
    J = rigidity_matrix(truss, positions)[kept][:, free]
    n = int(free.sum())
    if J.shape[0] and n:
        _, sigma, vt = np.linalg.svd(J)
        largest = float(sigma[0])
        rank = int(np.count_nonzero(sigma > RANK_RTOL * largest)) if largest > 0 else 0
        basis = vt[rank:]
    else:
        rank, basis = 0, np.eye(n)
    stacked = np.zeros((basis.shape[0], 3 * truss.num_nodes))
    stacked[:, free] = basis
    flexes = stacked.reshape(-1, truss.num_nodes, 3)
    share = np.sqrt(np.sum(flexes**2, axis=(0, 2)))  # each node's part of the flex space
    moving = tuple(
        name for name, s in zip(truss.node_names, share, strict=True) if s > MOVING_NODE_TOL
    )
    flexes.setflags(write=False)
    return HeldStructure(
        tuple(truss.member_names[i] for i in kept),
        tuple(truss.node_names[k] for k in fixed),
        n,
        rank,
        n - rank,
        moving,
        flexes,
    )
