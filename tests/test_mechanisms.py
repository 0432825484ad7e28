"""The held structure: flexes left when the force-controlled members are taken out."""

import numpy as np
import pytest

from vtt.truss import random_truss, rigidity_analysis
from vtt.truss.io import load_truss
from vtt.truss.kinematics import lengths_from_positions
from vtt.truss.library import configuration
from vtt.truss.mechanisms import held_structure
from vtt.truss.model import Truss


def construction(truss: Truss) -> dict[int, list[int]]:
    """Each free node's three construction ends (random_truss names members m{a}_{b}, b new)."""
    ends: dict[int, list[int]] = {}
    for name in truss.member_names:
        a, b = (int(x) for x in name[1:].split("_"))
        ends.setdefault(b, []).append(a)
    return ends


def expected_moving(truss: Truss, controlled: int) -> set[str]:
    """Nodes left free by a Henneberg construction when ``controlled`` is held and its
    members removed: a node is held when all its ends are held and none is ``controlled``."""
    held = {0, 1, 2, controlled}
    for k, ends in sorted(construction(truss).items()):
        if k != controlled and all(e in held and e != controlled for e in ends):
            held.add(k)
    return {truss.node_names[k] for k in range(truss.num_nodes) if k not in held}


@pytest.mark.parametrize("seed", range(25))
def test_random_rigid_trusses_move_exactly_the_nodes_built_on_the_controlled_one(seed):
    rng = np.random.default_rng(seed)
    truss = random_truss(rng, num_free=int(rng.integers(2, 7)))
    controlled = int(rng.integers(3, truss.num_nodes))
    removed = [truss.member_names[i] for i in truss.members_at(controlled)]
    held = held_structure(truss, removed, [truss.node_names[controlled]])
    expected = expected_moving(truss, controlled)
    assert set(held.moving_nodes) == expected
    assert held.is_rigid == (not expected)


@pytest.mark.parametrize("seed", range(25))
def test_a_truss_missing_a_member_has_the_flexes_rigidity_analysis_counts(seed):
    rng = np.random.default_rng(100 + seed)
    truss = random_truss(
        rng, num_free=int(rng.integers(2, 6)), extra_members=int(rng.integers(0, 2))
    )
    gone = truss.member_names[int(rng.integers(truss.num_members))]
    kept = [m for m in truss.members if m.name != gone]
    reduced = Truss(truss.nodes, kept, truss.loads) if _connected(truss, kept) else None
    held = held_structure(truss, [gone])
    if reduced is not None:  # a second method on the truss without the member
        assert held.mechanisms == rigidity_analysis(reduced).mechanisms
    # each flex changes no kept length to first order (finite differences, both sides)
    index = [truss.member_index(m) for m in held.held_members]
    for flex in held.flexes:
        h = 1e-6
        plus = lengths_from_positions(truss, truss.positions + h * flex)[index]
        minus = lengths_from_positions(truss, truss.positions - h * flex)[index]
        assert np.max(np.abs(plus - minus)) / (2 * h) < 1e-6
        moving = {truss.node_names[k] for k in np.flatnonzero(np.linalg.norm(flex, axis=1) > 1e-6)}
        assert moving <= set(held.moving_nodes)


def _connected(truss: Truss, members) -> bool:
    names = set(truss.node_names)
    linked = {truss.node_names[0]}
    grew = True
    while grew:
        grew = False
        for m in members:
            a, b = m.nodes
            if (a in linked) != (b in linked):
                linked |= {a, b}
                grew = True
    return linked == names


def test_the_library_grasps_and_pushes_leave_no_mechanism():
    for name, nodes in (
        ("tetrahedron", ["n3"]),
        ("pyramid", ["n4"]),
        ("double_tetrahedron", ["n3", "n7"]),
        ("octahedron", ["g0", "g1"]),
    ):
        truss = configuration(name)
        removed = {truss.member_names[i] for n in nodes for i in truss.members_at(n)}
        assert held_structure(truss, removed, nodes).is_rigid, name


def test_the_prism_pressed_at_a_top_node_leaves_a_flex_of_the_other_top_nodes(tmp_path):
    from pathlib import Path

    truss = load_truss(Path(__file__).parents[1] / "examples" / "tasks" / "prism.yaml")
    assert rigidity_analysis(truss).mechanisms == 0  # rigid as a whole
    removed = [truss.member_names[i] for i in truss.members_at("n3")]
    held = held_structure(truss, removed, ["n3"])
    assert held.mechanisms == 1
    assert set(held.moving_nodes) <= {"n4", "n5"} and held.moving_nodes
    assert not held.flexes.flags.writeable
