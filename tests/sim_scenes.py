"""Small scenes for the simulator tests, built inline (the configuration library is separate)."""

import numpy as np

from vtt.sim.scene import NODE_RADIUS, ExternalLoadCell, Scene, wooden_cube
from vtt.truss.library import GRASP_NODES, TARGET_NODES
from vtt.truss.model import Member, Node, Truss

NODE_MASS, MEMBER_MASS = 0.4, 1.5


def members(pairs, limits=(0.3, 2.4)):
    return [Member(f"m{a}{b}", (f"n{a}", f"n{b}"), MEMBER_MASS, limits) for a, b in pairs]


def tetrahedron() -> Truss:
    """docs/design.md's example: three pinned base nodes, a free apex n3."""
    nodes = [
        Node("n0", (0.0, 0.0, 0.0), NODE_MASS, "pinned"),
        Node("n1", (1.2, 0.0, 0.0), NODE_MASS, "pinned"),
        Node("n2", (0.6, 1.039, 0.0), NODE_MASS, "pinned"),
        Node("n3", (0.6, 0.346, 1.0), NODE_MASS),
    ]
    return Truss(nodes, members([(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]), name="tetra")


def pyramid() -> Truss:
    """Square pyramid: four pinned base nodes, a free apex n4 on four legs (over-constrained)."""
    base = [(0.0, 0.0), (1.2, 0.0), (1.2, 1.2), (0.0, 1.2)]
    nodes = [Node(f"n{i}", (x, y, 0.0), NODE_MASS, "pinned") for i, (x, y) in enumerate(base)]
    nodes.append(Node("n4", (0.6, 0.6, 1.0), NODE_MASS))
    pairs = [(0, 1), (1, 2), (2, 3), (0, 3), (0, 4), (1, 4), (2, 4), (3, 4)]
    return Truss(nodes, members(pairs), name="pyramid")


GRASP_HEIGHT = 0.7  # [m] cube centre


def double_tetrahedron() -> Truss:
    """Two tetrahedra facing each other, apexes n3 and n7 at the sides of a 20 cm cube.

    Their bases are joined by member m26 so the truss is one piece.
    """
    gap = 0.1 + NODE_RADIUS
    z = GRASP_HEIGHT
    spots = {
        "n0": (-1.0, -0.5, 0.0), "n1": (-1.0, 0.5, 0.0), "n2": (-0.35, 0.0, 0.0),
        "n3": (-gap, 0.0, z),
        "n4": (1.0, -0.5, 0.0), "n5": (1.0, 0.5, 0.0), "n6": (0.35, 0.0, 0.0),
        "n7": (gap, 0.0, z),
    }  # fmt: skip
    nodes = [
        Node(n, p, NODE_MASS, "free" if n in ("n3", "n7") else "pinned") for n, p in spots.items()
    ]
    pairs = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
    pairs += [(4, 5), (5, 6), (4, 6), (4, 7), (5, 7), (6, 7), (2, 6)]
    return Truss(nodes, members(pairs), name="double_tetra")


def grasp_scene(**kwargs) -> Scene:
    return Scene(
        double_tetrahedron(), boxes=(wooden_cube("cube", (0.0, 0.0, GRASP_HEIGHT)),), **kwargs
    )


def bench_truss(top_support=(True, True, False), limits=(0.6, 1.2)) -> Truss:
    """One vertical member of 1 m: a fixed mount at n0, its free end n1 (Fig. 9a)."""
    nodes = [
        Node("n0", (0.0, 0.0, 0.0), NODE_MASS, "pinned"),
        Node("n1", (0.0, 0.0, 1.0), NODE_MASS, top_support),
    ]
    return Truss(nodes, members([(0, 1)], limits), name="bench")


def bench_scene(**kwargs) -> Scene:
    """Fig. 9a: the member's free end held by a load cell."""
    return Scene(
        bench_truss(top_support="free"), load_cells=(ExternalLoadCell("cell", "n1"),), **kwargs
    )


def apex_unit_vectors(truss: Truss, node: str) -> tuple[list[int], np.ndarray]:
    """Members at ``node`` and their unit vectors pointing away from the far end, (3, |E|)."""
    k = truss.node_index(node)
    ids = list(truss.members_at(node))
    columns = []
    for i in ids:
        a, b = truss.member_nodes[i]
        far = b if a == k else a
        u = truss.positions[k] - truss.positions[far]
        columns.append(u / np.linalg.norm(u))
    return ids, np.array(columns).T


def controlled_nodes(name: str, truss: Truss) -> tuple[str, ...]:
    """The nodes a library configuration's controller holds: its grasp or target nodes,
    else its highest free node."""
    if name in GRASP_NODES:
        return GRASP_NODES[name]
    if name in TARGET_NODES:
        return (TARGET_NODES[name],)
    free = [n.name for n in truss.nodes if not any(n.fixed)]
    return (max(free, key=lambda n: truss.node(n).position[2]),)
