"""The configuration library: shipped files agree with the code, members fit their strokes."""

import numpy as np
import pytest

from vtt.errors import TrussError
from vtt.truss.io import load_truss
from vtt.truss.library import (
    CONFIGURATIONS,
    GRASP_NODES,
    NODE_SPHERE_RADIUS,
    TARGET_NODES,
    config_path,
    configuration,
)


@pytest.mark.parametrize("name", sorted(CONFIGURATIONS))
def test_shipped_file_equals_the_configuration_built_in_code(name):
    assert load_truss(config_path(name)) == configuration(name)


@pytest.mark.parametrize("name", sorted(CONFIGURATIONS))
def test_every_member_starts_inside_its_stroke(name):
    t = configuration(name)
    P = t.positions
    lengths = np.linalg.norm(P[t.member_nodes[:, 0]] - P[t.member_nodes[:, 1]], axis=1)
    assert np.all(lengths > t.length_limits[:, 0]) and np.all(lengths < t.length_limits[:, 1])


def test_unknown_configuration_lists_the_available_ones():
    with pytest.raises(TrussError, match=r"unknown configuration 'cube'; available: \['double"):
        configuration("cube")


def test_grasp_nodes_face_each_other_across_a_20cm_object():
    for name, (g1, g2) in GRASP_NODES.items():
        t = configuration(name)
        gap = np.linalg.norm(t.node(g1).position - np.asarray(t.node(g2).position))
        assert gap == pytest.approx(0.2 + 2 * NODE_SPHERE_RADIUS)
        assert not any(t.node(g1).fixed) and not any(t.node(g2).fixed)


def test_target_nodes_of_the_force_benches_are_the_free_apexes():
    for name, node in TARGET_NODES.items():
        t = configuration(name)
        assert int(t.free_dofs.sum()) == 3 and not any(t.node(node).fixed)


def _legs_within(truss, moved: dict, margin: float = 0.05):
    """Every member at the moved nodes inside its stroke (with a margin) and non-degenerate."""
    P = truss.positions.copy()
    for node, position in moved.items():
        P[truss.node_index(node)] = position
    for node in moved:
        k = truss.node_index(node)
        U = []
        for i in truss.members_at(node):
            a, b = truss.member_nodes[i]
            d = P[k] - P[b if a == k else a]
            length = np.linalg.norm(d)
            lo, hi = truss.length_limits[i]
            assert lo + margin < length < hi - margin, (node, truss.member_names[i], length)
            U.append(d / length)
        # The node's members span space: far from a flat (singular) pose.
        assert np.linalg.svd(np.array(U), compute_uv=False)[-1] > 0.2


@pytest.mark.parametrize(
    "name", ["x_line", "y_line", "z_line", "xy_circle", "yz_circle", "xz_circle", "oblique_circle"]
)
def test_the_double_tetrahedron_reaches_every_paper_trajectory(name):
    from vtt.control.trajectories import paper_trajectory

    truss = configuration("double_tetrahedron")
    g1, g2 = GRASP_NODES["double_tetrahedron"]
    p1, p2 = (np.asarray(truss.node(n).position) for n in (g1, g2))
    centre, half = (p1 + p2) / 2, (p2 - p1) / 2
    trajectory = paper_trajectory(name, centre)
    for t in np.linspace(0.0, trajectory.duration, 200):
        c = trajectory.position(t)
        _legs_within(truss, {g1: c - half, g2: c + half})


def test_the_octahedron_reaches_the_two_box_transfer_workspace():
    # Object centre: from the top box of pile 1 (z 0.5) down to pile 2 (z 0.1),
    # across 0.5 m in y, grasped along x (docs/design.md experiment 4).
    truss = configuration("octahedron")
    g1, g2 = GRASP_NODES["octahedron"]
    p1, p2 = (np.asarray(truss.node(n).position) for n in (g1, g2))
    half = (p2 - p1) / 2
    for y in np.linspace(-0.25, 0.25, 6):
        for z in np.linspace(0.1, 0.55, 6):
            c = np.array([0.0, y, z])
            _legs_within(truss, {g1: c - half, g2: c + half})
