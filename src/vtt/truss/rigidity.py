"""Rigidity analysis: mechanisms and self-stress states of a truss on its supports.

The rigidity matrix restricted to the free coordinates, ``J_free`` (M × n),
maps free node velocities to member length rates. Its null space holds the
mechanisms (flexes: motions that change no length), the null space of its
transpose the self-stress states (member forces in equilibrium with no load).

A member whose two ends are both fully held by supports (a base member of a
truss standing on pinned nodes) has an all-zero row in ``J_free``: its force is
whatever the supports set and it changes nothing the truss can do. Such
members are counted apart and left out of the self-stress count, as the paper
counts: its tetrahedron (six members, three of them in the pinned base) is
"the simplest fully-constrained structure" and its pyramid "the simplest
over-constrained system".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vtt.truss.kinematics import rigidity_matrix
from vtt.truss.model import Truss

#: A singular value of ``J_free`` counts as zero when below this fraction of the
#: largest one. Exact mechanisms give ratios at round-off level (~1e-16); a
#: ratio of 1e-9 would already mean member forces a billion times the load, so
#: anything below it is a mechanism for every practical purpose.
RANK_RTOL = 1e-9

FULLY_CONSTRAINED = "fully constrained"
OVER_CONSTRAINED = "over-constrained"
UNDER_CONSTRAINED = "under-constrained"


class RigidityReport(NamedTuple):
    """Result of :func:`rigidity_analysis`.

    Attributes:
        free_coordinates: Number of free node coordinates n.
        members: Number of members M.
        members_between_supports: Members whose both ends are fully held.
        rank: Numerical rank of ``J_free``.
        mechanisms: Independent flexes, ``n − rank``.
        self_stress_states: Independent self-stresses among the other members,
            ``M − members_between_supports − rank``.
        classification: "fully constrained" (no mechanism, no self-stress),
            "over-constrained" (no mechanism, self-stress) or "under-constrained"
            (at least one mechanism).
        smallest_singular_value: The n-th singular value of ``J_free`` (0 when
            M < n): how far the pose is from losing rigidity [dimensionless].
        condition_number: Largest over smallest singular value (inf at a mechanism).
        tolerance: Absolute threshold used for the rank, ``RANK_RTOL × σ_max``.
    """

    free_coordinates: int
    members: int
    members_between_supports: int
    rank: int
    mechanisms: int
    self_stress_states: int
    classification: str
    smallest_singular_value: float
    condition_number: float
    tolerance: float

    def as_dict(self) -> dict[str, int | float | str]:
        """Plain numbers and strings, for JSON."""
        return {
            k: (v if isinstance(v, str) else float(v) if isinstance(v, float) else int(v))
            for k, v in self._asdict().items()
        }


def members_between_supports(truss: Truss) -> np.ndarray:
    """Mask of the members whose two end nodes are both fully held, shape (M,)."""
    held = np.all(truss.fixed, axis=1)
    a, b = truss.member_nodes.T
    return held[a] & held[b]


def rigidity_analysis(truss: Truss, positions: np.ndarray | None = None) -> RigidityReport:
    """Rank, mechanisms and self-stress states of ``truss`` with its supports applied.

    A dense singular value decomposition of ``J_free`` (fine up to a few
    thousand coordinates); the rank counts singular values above
    :data:`RANK_RTOL` times the largest.
    """
    J = rigidity_matrix(truss, positions)[:, truss.free_dofs]
    M, n = J.shape
    sigma = np.linalg.svd(J, compute_uv=False) if J.size else np.zeros(0)
    largest = float(sigma[0]) if sigma.size else 0.0
    tolerance = RANK_RTOL * largest
    rank = int(np.count_nonzero(sigma > tolerance)) if largest > 0 else 0
    mechanisms = n - rank
    between = int(members_between_supports(truss).sum())
    self_stress = M - between - rank
    if mechanisms > 0:
        classification = UNDER_CONSTRAINED
    elif self_stress > 0:
        classification = OVER_CONSTRAINED
    else:
        classification = FULLY_CONSTRAINED
    if n == 0:  # nothing can move
        smallest, condition = float("inf"), 1.0
    else:
        smallest = float(sigma[n - 1]) if n <= sigma.size else 0.0
        condition = largest / smallest if smallest > 0 else float("inf")
    return RigidityReport(
        n,
        M,
        between,
        rank,
        mechanisms,
        self_stress,
        classification,
        smallest,
        condition,
        tolerance,
    )
