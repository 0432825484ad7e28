"""Statics: loads, eq. (4), eq. (5) by hand, whole-structure equilibrium, stiffness method."""

import numpy as np
import pytest

from vtt.errors import MechanismError, TrussError
from vtt.truss import (
    PINNED,
    Member,
    Node,
    Truss,
    controlled_member_forces,
    lattice_truss,
    lengths_from_positions,
    node_forces,
    node_local_member_forces,
    random_truss,
    rigidity_analysis,
    rigidity_matrix,
    solve_statics,
    weight_vector,
)
from vtt.truss.parameters import GRAVITY

SQ2, SQ3, SQ6 = np.sqrt(2), np.sqrt(3), np.sqrt(6)


def symmetric_tetrahedron() -> Truss:
    """Base on the unit circle, apex at height √2: every member is √3 long."""
    base = [(1.0, 0.0), (-0.5, SQ3 / 2), (-0.5, -SQ3 / 2)]
    nodes = [Node(f"b{i}", (x, y, 0.0), 0.4, PINNED) for i, (x, y) in enumerate(base)]
    nodes.append(Node("apex", (0.0, 0.0, SQ2), 0.4))
    members = [
        Member("m0", ("apex", "b0"), 1.5),  # apex is end a
        Member("m1", ("b1", "apex"), 1.5),  # apex is end b: orientation must not matter
        Member("m2", ("apex", "b2"), 1.5),
    ]
    return Truss(nodes, members, {"apex": (0.0, 0.0, -5.0)}, name="symmetric tetrahedron")


def independent_rigidity_matrix(truss: Truss) -> np.ndarray:
    """J written out member by member, for the comparisons below."""
    P = truss.positions
    J = np.zeros((truss.num_members, 3 * truss.num_nodes))
    for i, member in enumerate(truss.members):
        a, b = (truss.node_index(name) for name in member.nodes)
        d = P[a] - P[b]
        u = d / np.sqrt(d @ d)
        J[i, 3 * a : 3 * a + 3] = u
        J[i, 3 * b : 3 * b + 3] = -u
    return J


def stiffness_method(truss: Truss, stiffness: np.ndarray) -> np.ndarray:
    """Member forces by the displacement method, element stiffness matrices assembled.

    Under the loads W the free coordinates move by u with K u = W_free; member i
    lengthens by δ_i and pushes with λ_i = −k_i δ_i (compression positive).
    """
    P = truss.positions
    n = 3 * truss.num_nodes
    K = np.zeros((n, n))
    for member, k in zip(truss.members, stiffness, strict=True):
        a, b = (truss.node_index(name) for name in member.nodes)
        d = P[a] - P[b]
        e = d / np.linalg.norm(d)
        block = k * np.outer(e, e)
        for r, c, sign in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            K[3 * r : 3 * r + 3, 3 * c : 3 * c + 3] += sign * block
    W = np.zeros((truss.num_nodes, 3))
    W[:, 2] -= GRAVITY * truss.node_masses
    for member in truss.members:
        for end in member.nodes:
            W[truss.node_index(end), 2] -= GRAVITY * member.mass / 2
    W += truss.load_array
    free = truss.free_dofs
    u = np.zeros(n)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], W.reshape(-1)[free])
    U = u.reshape(-1, 3)
    forces = []
    for member, k in zip(truss.members, stiffness, strict=True):
        a, b = (truss.node_index(name) for name in member.nodes)
        d = P[a] - P[b]
        e = d / np.linalg.norm(d)
        forces.append(-k * e @ (U[a] - U[b]))
    return np.array(forces)


def test_weight_vector_carries_node_mass_half_of_each_member_and_declared_load():
    truss = symmetric_tetrahedron()
    W = weight_vector(truss).reshape(-1, 3)
    apex = -GRAVITY * (0.4 + 3 * 0.75) - 5.0
    base = -GRAVITY * (0.4 + 0.75)
    np.testing.assert_allclose(W[:, 2], [base, base, base, apex])
    np.testing.assert_array_equal(W[:, :2], 0.0)
    np.testing.assert_allclose(weight_vector(truss, gravity=False).reshape(-1, 3)[3], [0, 0, -5])


def test_node_forces_are_the_gradient_of_virtual_work_plus_the_loads():
    # Jᵀλ is the gradient of λ · L(P): check eq. (4) by finite differences
    rng = np.random.default_rng(0)
    truss = random_truss(rng, num_free=4, extra_members=2)
    lam = rng.normal(0.0, 20.0, truss.num_members)
    P = truss.positions.reshape(-1)
    h = 1e-6

    def virtual_work(Q: np.ndarray) -> float:
        return float(lam @ lengths_from_positions(truss, Q))

    gradient = np.array(
        [(virtual_work(P + h * e) - virtual_work(P - h * e)) / (2 * h) for e in np.eye(P.size)]
    )
    expected = gradient + weight_vector(truss)
    np.testing.assert_allclose(node_forces(truss, lam), expected, atol=1e-6)


def test_eq5_at_the_apex_of_a_symmetric_tetrahedron_matches_the_hand_solution():
    # Columns of J_apexᵀ, pointing from each base node to the apex:
    #   c0 = (-1, 0, √2)/√3, c1 = (1/2, -√3/2, √2)/√3, c2 = (1/2, √3/2, √2)/√3.
    # With F_des = (10, 0, 0) N and W_apex = (0, 0, -20) N, Σ λ_i c_i = (10, 0, 20):
    #   z: √2/√3 (λ0 + λ1 + λ2) = 20     → λ0 + λ1 + λ2 = 10√6
    #   y: (-λ1 + λ2)/2 = 0               → λ1 = λ2 = s
    #   x: (-λ0 + s)/√3 = 10              → s - λ0 = 10√3
    # so s = 10 (√6 + √3)/3 = 13.93847 N and λ0 = 10 (√6 - 2√3)/3 = -3.38204 N.
    truss = symmetric_tetrahedron()
    members, lam = node_local_member_forces(truss, "apex", [10.0, 0.0, 0.0], weight=[0, 0, -20])
    np.testing.assert_array_equal(members, [0, 1, 2])
    s = 10 * (SQ6 + SQ3) / 3
    np.testing.assert_allclose(lam, [10 * (SQ6 - 2 * SQ3) / 3, s, s], rtol=1e-12)
    np.testing.assert_allclose(lam, [-3.38204, 13.93847, 13.93847], atol=1e-5)


def test_eq5_makes_the_node_apply_the_desired_force_under_its_own_weight():
    truss = symmetric_tetrahedron()
    F_des = np.array([3.0, -7.0, 12.0])
    members, lam = node_local_member_forces(truss, 3, F_des)
    full = np.zeros(truss.num_members)
    full[members] = lam
    np.testing.assert_allclose(node_forces(truss, full).reshape(-1, 3)[3], F_des, atol=1e-12)


def test_stacked_eq5_equals_eq5_at_each_node_when_no_member_is_shared():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(20):
        truss = random_truss(rng, num_free=6, extra_members=2)
        free = [k for k in range(truss.num_nodes) if not truss.fixed[k].any()]
        for k1 in free:
            for k2 in free:
                if k2 <= k1 or set(truss.members_at(k1)) & set(truss.members_at(k2)):
                    continue
                F = rng.normal(0.0, 10.0, (2, 3))
                members, lam = controlled_member_forces(truss, [k1, k2], F)
                m1, l1 = node_local_member_forces(truss, k1, F[0])
                m2, l2 = node_local_member_forces(truss, k2, F[1])
                order = np.argsort(np.concatenate([m1, m2]))
                np.testing.assert_array_equal(members, np.concatenate([m1, m2])[order])
                np.testing.assert_allclose(lam, np.concatenate([l1, l2])[order], atol=1e-10)
                checked += 1
    assert checked > 10


def test_stacked_eq5_meets_both_forces_when_two_nodes_share_a_member():
    rng = np.random.default_rng(2)
    truss = random_truss(rng, num_free=5, extra_members=6)
    free = [k for k in range(truss.num_nodes) if not truss.fixed[k].any()]
    for k1 in free:
        for k2 in free:
            shared = set(truss.members_at(k1)) & set(truss.members_at(k2))
            union = set(truss.members_at(k1)) | set(truss.members_at(k2))
            if k2 <= k1 or not shared or len(union) < 6:
                continue
            F = rng.normal(0.0, 10.0, (2, 3))
            members, lam = controlled_member_forces(truss, [truss.node_names[k1], k2], F)
            full = np.zeros(truss.num_members)
            full[members] = lam
            got = node_forces(truss, full).reshape(-1, 3)[[k1, k2]]
            np.testing.assert_allclose(got, F, atol=1e-9)
            return
    pytest.fail("no pair of nodes sharing a member found")


def test_controlled_member_forces_rejects_repeated_nodes_and_bad_shapes():
    truss = symmetric_tetrahedron()
    with pytest.raises(TrussError, match="distinct"):
        controlled_member_forces(truss, ["apex", 3], np.zeros((2, 3)))
    with pytest.raises(TrussError, match=r"shape \(1, 3\)"):
        controlled_member_forces(truss, ["apex"], np.zeros(3))


def test_statics_balances_every_free_node_and_the_reactions_balance_all_loads():
    rng = np.random.default_rng(3)
    for seed in range(10):
        truss = random_truss(rng, num_free=3 + seed % 5, extra_members=seed % 4)
        result = solve_statics(truss)
        W = weight_vector(truss).reshape(-1, 3)
        assert result.residual < 1e-8
        F = node_forces(truss, result.member_forces).reshape(-1, 3)
        np.testing.assert_allclose(F[~truss.fixed], 0.0, atol=1e-8)
        R = np.zeros_like(W)
        for name, reaction in result.reactions.items():
            R[truss.node_index(name)] = reaction
        np.testing.assert_allclose(R.sum(axis=0) + W.sum(axis=0), 0.0, atol=1e-8)
        moments = np.cross(truss.positions, R + W).sum(axis=0)
        np.testing.assert_allclose(moments, 0.0, atol=1e-8)
        assert result.self_stress_states == seed % 4
        assert result.mechanisms == 0


def test_determinate_statics_equals_the_unique_solution_of_the_equilibrium_equations():
    rng = np.random.default_rng(4)
    for _ in range(5):
        truss = random_truss(rng, num_free=5)
        free = truss.free_dofs
        A = independent_rigidity_matrix(truss).T[free]
        expected = np.linalg.solve(A, -weight_vector(truss)[free])
        np.testing.assert_allclose(solve_statics(truss).member_forces, expected, atol=1e-8)


def test_indeterminate_statics_matches_the_stiffness_method():
    rng = np.random.default_rng(5)
    for extra in (1, 3, 6):
        truss = random_truss(rng, num_free=6, extra_members=extra)
        equal = stiffness_method(truss, np.full(truss.num_members, 2e4))
        np.testing.assert_allclose(solve_statics(truss).member_forces, equal, atol=1e-7)
        weighted = stiffness_method(truss, truss.stiffness)
        # with unequal stiffness the minimum-norm answer is a different one
        assert np.max(np.abs(weighted - equal)) > 1e-3
        got = solve_statics(truss, weighting="stiffness").member_forces
        np.testing.assert_allclose(got, weighted, atol=1e-7)


def test_lattice_statics_matches_the_stiffness_method():
    truss = lattice_truss(3, 2, 2, top_load=20.0)
    expected = stiffness_method(truss, np.ones(truss.num_members))
    result = solve_statics(truss)
    np.testing.assert_allclose(result.member_forces, expected, atol=1e-7)
    report = rigidity_analysis(truss)
    assert result.self_stress_states == report.self_stress_states
    assert result.mechanisms == 0


def test_statics_falls_back_to_the_factorisation_when_iterations_do_not_converge(monkeypatch):
    import vtt.truss.kinematics as kinematics

    rng = np.random.default_rng(6)
    truss = random_truss(rng, num_free=6, extra_members=4)
    expected = stiffness_method(truss, np.ones(truss.num_members))
    monkeypatch.setattr(kinematics, "CG_MAXITER", 1)
    result = solve_statics(truss)
    np.testing.assert_allclose(result.member_forces, expected, atol=1e-8)
    assert (result.mechanisms, result.self_stress_states) == (0, 4)


def test_reactions_are_zero_on_the_axes_a_support_leaves_free():
    # pinned, slotted (x free) and roller (x, y free) base: a determinate tetrahedron
    nodes = [
        Node("p", (0.0, 0.0, 0.0), 0.4, PINNED),
        Node("s", (1.2, 0.0, 0.0), 0.4, (False, True, True)),
        Node("r", (0.6, 1.0, 0.0), 0.4, (False, False, True)),
        Node("apex", (0.6, 0.35, 1.0), 0.4),
    ]
    pairs = [("p", "s"), ("s", "r"), ("r", "p"), ("p", "apex"), ("s", "apex"), ("r", "apex")]
    members = [Member(f"{a}{b}", (a, b), 1.5) for a, b in pairs]
    truss = Truss(nodes, members, {"apex": (8.0, -3.0, -20.0)})
    result = solve_statics(truss)
    assert (result.mechanisms, result.self_stress_states) == (0, 0)
    assert result.reactions["s"][0] == 0.0
    np.testing.assert_array_equal(result.reactions["r"][:2], 0.0)
    total = sum(result.reactions.values()) + weight_vector(truss).reshape(-1, 3).sum(axis=0)
    np.testing.assert_allclose(total, 0.0, atol=1e-9)


def test_statics_of_a_loaded_mechanism_raises_with_the_unbalanced_force():
    nodes = [
        Node("n0", (0.0, 0.0, 0.0), fixed=PINNED),
        Node("n1", (1.0, 0.0, 0.0), fixed=PINNED),
        Node("n2", (0.5, 0.3, 0.8), 0.4),
    ]
    truss = Truss(nodes, [Member("a", ("n0", "n2")), Member("b", ("n1", "n2"))], name="hinge")
    with pytest.raises(
        MechanismError, match="is a mechanism under its load.*node 'n2'.*1 mechanism"
    ):
        solve_statics(truss)


def test_mechanism_that_the_load_does_not_excite_is_solved_and_counted():
    # apex in the base plane: a first-order mechanism along z, a self-stress in plane;
    # an in-plane load is carried, gravity is not
    base = [(1.0, 0.0), (-0.5, SQ3 / 2), (-0.5, -SQ3 / 2)]
    nodes = [Node(f"b{i}", (x, y, 0.0), fixed=PINNED) for i, (x, y) in enumerate(base)]
    nodes.append(Node("apex", (0.0, 0.0, 0.0), 0.4))
    members = [Member(f"m{i}", ("apex", f"b{i}")) for i in range(3)]
    truss = Truss(nodes, members, {"apex": (6.0, 0.0, 0.0)})
    result = solve_statics(truss, gravity=False)
    report = rigidity_analysis(truss)
    assert (result.mechanisms, result.self_stress_states) == (report.mechanisms, 1) == (1, 1)
    # in plane the apex columns of Jᵀ are c_i = -base_i; the minimum-norm λ solves
    # Σ λ_i c_i = -(6, 0) with the least Σ λ_i²
    c = -np.array([[1.0, 0.0], [-0.5, SQ3 / 2], [-0.5, -SQ3 / 2]])
    expected = np.linalg.pinv(c.T) @ np.array([-6.0, 0.0])
    np.testing.assert_allclose(result.member_forces, expected, atol=1e-9)
    with pytest.raises(MechanismError, match="1 mechanism"):
        solve_statics(truss)


def test_solve_statics_rejects_an_unknown_weighting():
    with pytest.raises(TrussError, match=r"weighting must be one of \['equal', 'stiffness'\]"):
        solve_statics(symmetric_tetrahedron(), weighting="energy")


def test_pseudo_inverse_equals_numpys_for_full_rank_rank_deficient_and_ill_conditioned_matrices():
    from vtt.truss.statics import pseudo_inverse

    rng = np.random.default_rng(7)
    for rows, columns in ((3, 3), (3, 4), (6, 6), (6, 8), (3, 2), (6, 4)):
        # smallest singular value 1e-3: cond(B Bᵀ) = 1e6, past GRAM_CONDITION_LIMIT
        for smallest in (1.0, 1e-1, 1e-2, 1e-3, 0.0):
            U, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
            V, _ = np.linalg.qr(rng.normal(size=(columns, columns)))
            sigma = np.ones(min(rows, columns))
            sigma[-1] = smallest
            B = (U[:, : sigma.size] * sigma) @ V[:, : sigma.size].T
            expected = np.linalg.pinv(B)
            scale = np.abs(expected).max()
            np.testing.assert_allclose(pseudo_inverse(B), expected, rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize(
    "name, nodes",
    [("double_tetrahedron", ("n3", "n7")), ("octahedron", ("g0", "g1")), ("pyramid", ("n4",))],
)
def test_node_statics_at_controlled_nodes_equal_eq3_eq4_and_the_minimum_norm_eq5(name, nodes):
    from vtt.truss.library import configuration
    from vtt.truss.statics import NodeStatics, member_directions_at

    truss = configuration(name)
    rng = np.random.default_rng(8)
    ks = [truss.node_index(n) for n in nodes]
    for _ in range(5):
        P = truss.positions + np.where(truss.fixed, 0.0, rng.normal(0, 0.02, truss.positions.shape))
        statics = NodeStatics(truss, ks, P)
        lam = rng.normal(0, 50, truss.num_members)
        W = weight_vector(truss).reshape(-1, 3)[ks]
        expected = node_forces(truss, lam, positions=P).reshape(-1, 3)[ks]  # eq. (4), all members
        got = statics.node_forces(lam[statics.members], W)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11)
        J = rigidity_matrix(truss, P)[statics.members]  # eq. (3), every member's row
        np.testing.assert_allclose(statics.rigidity_rows(), J, rtol=0, atol=1e-15)
        # eq. (5): the least-squares solution of least norm, from an SVD-based solver
        B = np.zeros((3 * len(ks), statics.members.size))
        for row, k in enumerate(ks):
            at, JkT = member_directions_at(truss, k, P)
            B[3 * row : 3 * row + 3, np.searchsorted(statics.members, at)] = JkT
        F = rng.normal(0, 30, (len(ks), 3))
        expected = np.linalg.lstsq(B, (F - W).reshape(-1), rcond=None)[0]
        np.testing.assert_allclose(statics.member_forces(F, W), expected, rtol=0, atol=1e-10)
