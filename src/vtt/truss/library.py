"""The configuration library: the paper's trusses, each also shipped as a truss file.

Every dimension here is a modelling choice (the paper gives none); the reasoning
for each is next to it. Masses, stroke and force limits of every member come
from :mod:`vtt.truss.parameters`. All members of a configuration are actuated
modules (a VTT is made only of member modules), and ground nodes are pinned:
the paper's test benches hold the base nodes on the floor.

The shipped files (``vtt/truss/configs/*.yaml``) are written from these
functions by ``python -m vtt.truss.library``; a test checks that they agree.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from vtt.errors import TrussError
from vtt.truss import parameters as hw
from vtt.truss.model import FREE, PINNED, Member, Node, Truss

CONFIG_DIR = Path(__file__).with_name("configs")

#: Radius of the sphere around each node [m]: the contact surface in grasps.
#: Not given; VTT nodes are printed spheres of about this size (Fig. 1).
NODE_SPHERE_RADIUS = 0.04


def _member(name: str, a: str, b: str) -> Member:
    return Member(
        name,
        (a, b),
        mass=hw.MEMBER_MASS,
        length_limits=hw.MEMBER_LENGTH_LIMITS,
        force_limits=hw.MEMBER_FORCE_LIMITS,
        stiffness=hw.MEMBER_AXIAL_STIFFNESS,
    )


def _member_name(a: str, b: str) -> str:
    """'m03' for nodes n0–n3 (docs/design.md's example), 'm_b0_g0' otherwise."""
    if a[0] == b[0] == "n" and len(a) == len(b) == 2:
        return f"m{a[1]}{b[1]}"
    return f"m_{a}_{b}"


def _rounded(p: Sequence[float]) -> tuple[float, float, float]:
    """A position rounded so the shipped files read cleanly (0.6, not 0.5999999999999999)."""
    x, y, z = (round(float(c), 12) + 0.0 for c in p)
    return (x, y, z)


def _build(
    name: str,
    positions: Mapping[str, Sequence[float]],
    pinned: Iterable[str],
    edges: Iterable[tuple[str, str]],
) -> Truss:
    fixed = set(pinned)
    nodes = [
        Node(
            n,
            _rounded(p),
            hw.NODE_MASS,
            PINNED if n in fixed else FREE,
        )
        for n, p in positions.items()
    ]
    members = [_member(_member_name(a, b), a, b) for a, b in edges]
    return Truss(nodes, members, name=name)


def _triangle(radius: float, angles_deg: Sequence[float], z: float, center=(0.0, 0.0)):
    cx, cy = center
    return [
        (cx + radius * math.cos(math.radians(a)), cy + radius * math.sin(math.radians(a)), z)
        for a in angles_deg
    ]


def tetrahedron() -> Truss:
    """The simplest fully constrained truss (paper, Figs. 5, 9b, 11a–b).

    Base: equilateral triangle of 1.2 m sides, pinned on the floor; apex n3 at
    1.0 m above the base centroid. Every member is then ~1.2 m, mid-stroke of
    the 0.6–2.4 m modules, so the apex can move and push in x and z.
    """
    base = _triangle(1.2 / math.sqrt(3), (210, 330, 90), 0.0)
    pos = {"n0": base[0], "n1": base[1], "n2": base[2], "n3": (0.0, 0.0, 1.0)}
    edges = [("n0", "n1"), ("n1", "n2"), ("n0", "n2"), ("n0", "n3"), ("n1", "n3"), ("n2", "n3")]
    return _build("tetrahedron", pos, ["n0", "n1", "n2"], edges)


def pyramid() -> Truss:
    """The simplest over-constrained truss (paper, Figs. 9c, 11c–d).

    Square base of 1.2 m sides pinned on the floor, apex n4 on four members at
    1.0 m above the base centre: four members at one node over three degrees of
    freedom, one state of self-stress.
    """
    h = 0.6
    pos = {
        "n0": (-h, -h, 0.0),
        "n1": (h, -h, 0.0),
        "n2": (h, h, 0.0),
        "n3": (-h, h, 0.0),
        "n4": (0.0, 0.0, 1.0),
    }
    edges = [("n0", "n1"), ("n1", "n2"), ("n2", "n3"), ("n0", "n3")]
    edges += [(f"n{i}", "n4") for i in range(4)]
    return _build("pyramid", pos, ["n0", "n1", "n2", "n3"], edges)


#: Double tetrahedron geometry [m]. The grasp axis is y (the paper's y motion
#: runs along the grasp axis and shows the largest force error). The grasp nodes
#: n3 and n7 start 0.28 m apart: the 0.20 m cube plus two node spheres.
DOUBLE_TET_APEX_HEIGHT = 0.9
DOUBLE_TET_BASE_SIDE = 1.4
DOUBLE_TET_BASE_OFFSET = 0.45  # |y| of the base edge nearest the object


def double_tetrahedron() -> Truss:
    """Two tetrahedra facing each other; grasp nodes n3 and n7 (paper, Fig. 7a–b).

    Each base is an equilateral triangle of 1.4 m sides pinned on the floor, its
    near edge 0.45 m from the grasp plane y = 0, its far vertex outside; the
    apexes lean inwards to y = ∓0.14 m at 0.9 m height. Over the paper's whole
    workspace (x ±0.5 m, y ±0.35 m, z +0.5 m, 0.2 m circles) every member stays
    inside the 0.6–2.4 m stroke and the apexes stay well away from the base
    planes (checked by the library's tests).
    """
    half_grasp = 0.1 + NODE_SPHERE_RADIUS
    s = DOUBLE_TET_BASE_SIDE
    tri_h = s * math.sqrt(3) / 2
    pos: dict[str, tuple[float, float, float]] = {}
    edges: list[tuple[str, str]] = []
    for side, first in ((-1.0, 0), (1.0, 4)):
        near = side * DOUBLE_TET_BASE_OFFSET
        far = side * (DOUBLE_TET_BASE_OFFSET + tri_h)
        names = [f"n{first + i}" for i in range(4)]
        pos[names[0]] = (-s / 2, near, 0.0)
        pos[names[1]] = (s / 2, near, 0.0)
        pos[names[2]] = (0.0, far, 0.0)
        pos[names[3]] = (0.0, side * half_grasp, DOUBLE_TET_APEX_HEIGHT)
        a, b, c, d = names
        edges += [(a, b), (b, c), (a, c), (a, d), (b, d), (c, d)]
    pinned = [n for n in pos if n not in ("n3", "n7")]
    return _build("double_tetrahedron", pos, pinned, edges)


#: Octahedron edge length [m]: large enough for two 0.2 m box piles 0.5 m apart
#: inside it, within the 2.4 m stroke.
OCTAHEDRON_EDGE = 2.0


def octahedron() -> Truss:
    """Octahedron on a face, with two internal grasp nodes (paper, Fig. 7c–d).

    Bottom face b0–b2 pinned on the floor (vertices at 90°, 210°, 330°), top
    face t0–t2 at 30°, 150°, 270° and height a·√(2/3). Internal node g0 hangs
    from the side face (b90, b330, t30) and g1 from its mirror image
    (b90, b210, t150): each forms an internal tetrahedron with its face, and the
    two press an object between them along x, inside the octahedron, while the
    outer shell holds its lengths.
    """
    a = OCTAHEDRON_EDGE
    r = a / math.sqrt(3)
    h = a * math.sqrt(2.0 / 3.0)
    bottom = _triangle(r, (90, 210, 330), 0.0)
    top = _triangle(r, (30, 150, 270), h)
    pos = {"b0": bottom[0], "b1": bottom[1], "b2": bottom[2]}
    pos.update({"t0": top[0], "t1": top[1], "t2": top[2]})
    half_grasp = 0.1 + NODE_SPHERE_RADIUS
    pos["g0"] = (half_grasp, 0.0, 0.45)
    pos["g1"] = (-half_grasp, 0.0, 0.45)
    # Each top vertex joins the two bottom vertices nearest it (30° → 90°, 330°...).
    edges = [("b0", "b1"), ("b1", "b2"), ("b0", "b2"), ("t0", "t1"), ("t1", "t2"), ("t0", "t2")]
    edges += [("t0", "b0"), ("t0", "b2"), ("t1", "b0"), ("t1", "b1"), ("t2", "b1"), ("t2", "b2")]
    edges += [("b0", "g0"), ("b2", "g0"), ("t0", "g0"), ("b0", "g1"), ("b1", "g1"), ("t1", "g1")]
    t = _build("octahedron", pos, ["b0", "b1", "b2"], edges)
    return t


def tent() -> Truss:
    """The tent configuration (paper, Fig. 1b): a ridge over a rectangular footprint.

    Four ground nodes on a 1.6 m × 1.2 m rectangle, pinned, with one diagonal;
    two ridge nodes at 1.1 m, each on the three ground nodes nearest it, and
    the ridge member between them: a rigid roof with one state of self-stress.
    """
    pos = {
        "n0": (-0.8, -0.6, 0.0),
        "n1": (0.8, -0.6, 0.0),
        "n2": (0.8, 0.6, 0.0),
        "n3": (-0.8, 0.6, 0.0),
        "n4": (-0.4, 0.0, 1.1),
        "n5": (0.4, 0.0, 1.1),
    }
    edges = [("n0", "n1"), ("n1", "n2"), ("n2", "n3"), ("n0", "n3"), ("n0", "n2")]
    edges += [("n0", "n4"), ("n3", "n4"), ("n1", "n4"), ("n1", "n5"), ("n2", "n5"), ("n3", "n5")]
    edges += [("n4", "n5")]
    return _build("tent", pos, ["n0", "n1", "n2", "n3"], edges)


def tower() -> Truss:
    """The tower configuration (paper, Fig. 1c): an octahedral storey topped by a tetrahedron.

    A 1.2 m ground triangle (pinned), a second triangle rotated 60° at 0.98 m
    (an octahedron layer: each upper node on two lower ones) and an apex at
    1.96 m on the upper triangle: 10 members above the ground, rigid and
    statically determinate.
    """
    r = 1.2 / math.sqrt(3)
    h = 1.2 * math.sqrt(2.0 / 3.0)
    low = _triangle(r, (90, 210, 330), 0.0)
    mid = _triangle(r, (30, 150, 270), h)
    pos = {"n0": low[0], "n1": low[1], "n2": low[2], "n3": mid[0], "n4": mid[1], "n5": mid[2]}
    pos["n6"] = (0.0, 0.0, 2 * h)
    edges = [("n0", "n1"), ("n1", "n2"), ("n0", "n2"), ("n3", "n4"), ("n4", "n5"), ("n3", "n5")]
    edges += [("n3", "n0"), ("n3", "n2"), ("n4", "n0"), ("n4", "n1"), ("n5", "n1"), ("n5", "n2")]
    edges += [("n3", "n6"), ("n4", "n6"), ("n5", "n6")]
    return _build("tower", pos, ["n0", "n1", "n2"], edges)


CONFIGURATIONS: dict[str, Callable[[], Truss]] = {
    "tetrahedron": tetrahedron,
    "pyramid": pyramid,
    "double_tetrahedron": double_tetrahedron,
    "octahedron": octahedron,
    "tent": tent,
    "tower": tower,
}

#: Grasp nodes of the manipulation configurations (the paper's nodes 3 and 7).
GRASP_NODES = {"double_tetrahedron": ("n3", "n7"), "octahedron": ("g0", "g1")}

#: Target node of the node-force test benches (paper, Fig. 9b–c).
TARGET_NODES = {"tetrahedron": "n3", "pyramid": "n4"}


def configuration(name: str) -> Truss:
    """The library configuration called ``name``."""
    try:
        return CONFIGURATIONS[name]()
    except KeyError:
        raise TrussError(
            f"unknown configuration '{name}'; available: {sorted(CONFIGURATIONS)}"
        ) from None


def config_path(name: str) -> Path:
    """Path of the shipped truss file of configuration ``name``."""
    configuration(name)  # validates the name
    return CONFIG_DIR / f"{name}.yaml"


def write_files(directory: Path = CONFIG_DIR) -> list[Path]:
    """Write every configuration's truss file into ``directory``."""
    from vtt.truss.io import save_truss

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in CONFIGURATIONS:
        path = directory / f"{name}.yaml"
        save_truss(configuration(name), path)
        paths.append(path)
    return paths


def _rank_report(truss: Truss) -> tuple[int, int, int]:
    """(free dofs, rank, active members), used when designing the configurations."""
    P = truss.positions
    rows = []
    for a, b in truss.member_nodes:
        u = (P[a] - P[b]) / np.linalg.norm(P[a] - P[b])
        row = np.zeros(3 * truss.num_nodes)
        row[3 * a : 3 * a + 3] = u
        row[3 * b : 3 * b + 3] = -u
        rows.append(row)
    J = np.array(rows)[:, truss.free_dofs]
    active = int(np.count_nonzero(np.abs(J).sum(axis=1) > 0))
    return int(truss.free_dofs.sum()), int(np.linalg.matrix_rank(J)), active


if __name__ == "__main__":
    for path in write_files():
        print(path)
