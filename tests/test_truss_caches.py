"""What the per-truss caches and shared decompositions of the truss layer must preserve."""

import numpy as np

from vtt.truss.kinematics import (
    PIVOT_RTOL,
    forward_kinematics,
    lengths_from_positions,
    rigidity_matrix,
    solve_gram,
)
from vtt.truss.library import configuration
from vtt.truss.statics import (
    controlled_member_forces,
    member_directions_at,
    node_forces,
    weight_vector,
)


def test_a_modified_weight_vector_does_not_change_the_next_one():
    truss = configuration("tent")
    first = weight_vector(truss)
    expected = first.copy()
    first[:] = 1e6
    assert np.array_equal(weight_vector(truss), expected)
    assert np.array_equal(node_forces(truss, np.zeros(truss.num_members)), expected)


def test_node_forces_equal_the_rigidity_matrix_transpose_times_the_member_forces():
    truss = configuration("double_tetrahedron")
    rng = np.random.default_rng(0)
    P = truss.positions + rng.normal(0, 0.01, truss.positions.shape)
    lam = rng.normal(0, 10, truss.num_members)
    expected = rigidity_matrix(truss, P).T @ lam + weight_vector(truss)
    assert np.allclose(node_forces(truss, lam, positions=P), expected, rtol=0, atol=1e-12)


def test_stacked_eq5_for_different_node_sets_of_one_truss_uses_each_sets_own_members():
    truss = configuration("double_tetrahedron")
    rng = np.random.default_rng(1)
    P = truss.positions + rng.normal(0, 0.01, truss.positions.shape)
    free = [n.name for n in truss.nodes if not any(n.fixed)]
    for nodes in ([free[0]], free[:2], [free[1], free[0]]):
        F = rng.normal(0, 5, (len(nodes), 3))
        W = rng.normal(0, 1, (len(nodes), 3))
        members, forces = controlled_member_forces(truss, nodes, F, weights=W, positions=P)
        at_nodes = [truss.members_at(truss.node_index(n)) for n in nodes]
        assert np.array_equal(members, np.unique(np.concatenate(at_nodes)))
        for row, node in enumerate(nodes):  # every node applies its force: J_kᵀ λ_k = F − W
            at, JkT = member_directions_at(truss, node, P)
            lam = forces[np.searchsorted(members, at)]
            assert np.allclose(JkT @ lam, F[row] - W[row], atol=1e-9)


def test_a_small_gram_solve_by_cholesky_equals_a_direct_solve_and_counts_the_nullity():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(20, 12))
    b = rng.normal(size=12)
    for shift in (0.0, 1e-6, 0.3, 1e4):
        G = A.T @ A + shift * np.eye(12)
        solution = solve_gram(G, b)
        assert solution.deficiency == 0
        assert np.allclose(solution.y, np.linalg.solve(G, b), rtol=1e-9, atol=1e-14)
    # Singular, and nearly so: eigenvalues 1e-14 and 9e-12 of the largest, below and above
    # PIVOT_RTOL. Cholesky may succeed on all of them, so the eigenvalues must decide.
    U, _, Vt = np.linalg.svd(A, full_matrices=False)
    for tail, nullity in (((0.0, 0.0), 2), ((1e-3, 1e-7), 1), ((1e-3, 3e-6), 0)):
        sigma = np.concatenate([np.ones(10), tail])
        G = ((U * sigma) @ Vt).T @ ((U * sigma) @ Vt)
        eigenvalues = np.linalg.eigvalsh(G)
        assert np.count_nonzero(eigenvalues <= PIVOT_RTOL * eigenvalues[-1]) == nullity
        solution = solve_gram(G, b)
        assert solution.deficiency == nullity
        if nullity:
            assert solution.y is None
        else:
            assert np.allclose(solution.y, np.linalg.solve(G, b), rtol=1e-3)


def test_forward_kinematics_from_a_poor_start_still_finds_the_pose():
    truss = configuration("tent")
    rng = np.random.default_rng(3)
    guess = truss.positions + np.where(truss.fixed, 0.0, rng.normal(0, 0.05, (truss.num_nodes, 3)))
    L = lengths_from_positions(truss)
    result = forward_kinematics(truss, L, guess=guess)
    assert result.residual < 1e-12
    assert np.allclose(lengths_from_positions(truss, result.positions), L, atol=1e-12)
