"""Figures of experiments 3 and 4 (Figs. 12–15 of the paper), drawn from saved runs.

The one module of the manipulation experiments that imports matplotlib (and
the renderer, for snapshots). Every figure is rebuilt from the saved
recordings, so ``vtt report`` draws them again without simulating.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from vtt.control.grasp import grasp_axis, grasp_force
from vtt.core.recorder import Recording
from vtt.errors import VttError
from vtt.experiments.common import TrialResult
from vtt.sim.scene import Scene

FIGURE_DIR = "figures"
SNAPSHOT_SIZE = (480, 360)  # [px]


def _pyplot():
    from vtt.errors import require

    matplotlib = require("matplotlib", "viz")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _first_seed(results: Sequence[TrialResult], trajectory: str, controller: str):
    candidates = [
        r
        for r in results
        if r.spec.params.get("trajectory") == trajectory
        and r.spec.controller == controller
        and r.recording is not None
    ]
    return min(candidates, key=lambda r: r.spec.seed) if candidates else None


def tracking_figure(recording: Recording, nodes: tuple[int, int], title: str, path: Path) -> Path:
    """Figs. 12–13: 3-D trajectory, grasp force, and x, y, z tracking against time."""
    from vtt.experiments.manipulation import GRASP_FORCE

    plt = _pyplot()
    s = recording.signals
    t = s["time"]
    start = float(recording.metadata.get("motion_start", 0.0))
    mask = t >= start - 1e-9
    a, b = nodes
    ours = 0.5 * (s["node_positions"][:, a] + s["node_positions"][:, b])
    reference = 0.5 * (s["P_des"][:, 0] + s["P_des"][:, 1])
    cube = s["box_cube_position"]
    axis = grasp_axis(s["P_des"][0, 0], s["P_des"][0, 1])
    force = grasp_force(s["F_meas"][:, 0], s["F_meas"][:, 1], axis)
    tau = t[mask] - start
    fig = plt.figure(figsize=(12, 7))
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    ax3.plot(*reference[mask].T, "k--", label="reference")
    ax3.plot(*ours[mask].T, "C0", label="grasp midpoint (FK)")
    ax3.plot(*cube[mask].T, "C1", lw=0.8, label="cube (true)")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("(a) 3-D trajectory")
    ax3.legend(fontsize=7)
    axf = fig.add_subplot(2, 3, 2)
    axf.plot(tau, force[mask], "C0", label="measured (load cells, eq. 4)")
    axf.axhline(GRASP_FORCE, color="k", ls="--", label="set point")
    axf.set_xlabel("t [s]")
    axf.set_ylabel("grasp force [N]")
    axf.set_title("(b) internal force")
    axf.legend(fontsize=7)
    for k, name in enumerate("xyz"):
        ax = fig.add_subplot(2, 3, 4 + k)
        ax.plot(tau, reference[mask, k], "k--", label="reference")
        ax.plot(tau, ours[mask, k], "C0", label="grasp midpoint (FK)")
        ax.plot(tau, cube[mask, k], "C1", lw=0.8, label="cube (true)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.set_title(f"({'cde'[k]}) {name} tracking")
        if k == 0:
            ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render_snapshots(
    build_scene: Callable[[], Scene],
    states: np.ndarray,
    stem: Path,
    hidden: Sequence[str] = (),
) -> list[Path]:
    """PNGs of recorded physics states of a scene (``hidden``: geoms drawn invisible)."""
    import mujoco

    from vtt.sim.mjcf import SceneIndex, build_model
    from vtt.sim.render import TrussRenderer

    scene = build_scene()
    model = build_model(scene)
    for name in hidden:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid >= 0:
            model.geom_rgba[gid, 3] = 0.0
    index = SceneIndex.of(model, scene)
    data = mujoco.MjData(model)
    paths = []
    stem.parent.mkdir(parents=True, exist_ok=True)
    with TrussRenderer(model, index, *SNAPSHOT_SIZE) as renderer:
        for k, state in enumerate(states):
            mujoco.mj_setState(
                model, data, np.asarray(state, float), mujoco.mjtState.mjSTATE_PHYSICS
            )
            mujoco.mj_forward(model, data)
            if k == 0:
                renderer.frame(data)
            paths.append(renderer.save_png(data, stem.with_name(f"{stem.name}_{k}.png")))
    return paths


def manipulation_figures(
    results: Sequence[TrialResult], summary: dict, out_dir: Path
) -> list[tuple[str, Path]]:
    """Experiment 3's figures; paths relative to ``out_dir``."""
    from vtt.experiments import manipulation as m

    out: list[tuple[str, Path]] = []
    truss = m.scene().truss
    g1, g2 = m.GRASP_NODES[m.CONFIGURATION]
    nodes = (truss.node_index(g1), truss.node_index(g2))
    figure_dir = Path(FIGURE_DIR)
    for trajectory, number in (("xy_circle", 12), ("oblique_circle", 13)):
        for controller in ("paper", "vtt-plus"):
            r = _first_seed(results, trajectory, controller)
            if r is None or not (out_dir / r.recording).exists():
                continue
            rel = figure_dir / f"manipulation_{trajectory}_{controller}.png"
            title = (
                f"Fig. {number} redrawn: {trajectory.replace('_', ' ')}, controller "
                f"{controller}, seed {r.spec.seed}"
            )
            tracking_figure(Recording.load(out_dir / r.recording), nodes, title, out_dir / rel)
            out.append((title, rel))
    for controller in ("paper", "vtt-plus"):
        for trajectory in m.SNAPSHOT_TRAJECTORIES:
            r = _first_seed(results, trajectory, controller)
            if r is None:
                continue
            states_file = out_dir / m.snapshot_path(r.spec)
            if not states_file.exists():
                continue
            stem = figure_dir / f"manipulation_snapshot_{trajectory}_{controller}"
            try:
                paths = render_snapshots(m.scene, np.load(states_file), out_dir / stem, [m.STAND])
            except VttError as exc:  # no OpenGL here: say so instead of failing the report
                out.append((f"Fig. 14 snapshots not rendered: {exc}", Path("")))
                break
            for k, (path, fraction) in enumerate(zip(paths, m.SNAPSHOT_FRACTIONS, strict=False)):
                caption = (
                    f"Fig. 14 ({'abcdef'[k]}): {trajectory.replace('_', ' ')}, {controller}, "
                    f"{fraction:.0%} of the trajectory"
                )
                out.append((caption, path.relative_to(out_dir)))
            break
    return out


def transfer_figure(recording: Recording, truss, nodes: tuple[int, int], title: str, path: Path):
    """Experiment 4: the boxes' positions and the grasp force against time."""
    from vtt.control.sequences import OCTAHEDRON_GRASP_FORCE
    from vtt.experiments.octahedron import BOXES, measured_grasp_force

    plt = _pyplot()
    s = recording.signals
    t = s["time"]
    fig, (ax_z, ax_f) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k, box in enumerate(BOXES):
        ax_z.plot(t, s[f"box_{box}_position"][:, 2], f"C{k}", label=f"{box} centre z")
        ax_z.plot(t, s[f"box_{box}_position"][:, 1], f"C{k}:", label=f"{box} centre y")
    a, b = nodes
    mid = 0.5 * (s["true_node_positions"][:, a] + s["true_node_positions"][:, b])
    ax_z.plot(t, mid[:, 2], "k--", lw=0.8, label="grasp midpoint z")
    ax_z.set_ylabel("position [m]")
    ax_z.legend(fontsize=7, ncol=3)
    axis = grasp_axis(truss.positions[a], truss.positions[b])
    force = measured_grasp_force(truss, s, nodes, axis)
    ax_f.plot(t, force, "C0", label="measured (load cells, eq. 4)")
    ax_f.axhline(OCTAHEDRON_GRASP_FORCE, color="k", ls="--", lw=0.8, label="12 N")
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("grasp force [N]")
    ax_f.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def octahedron_figures(
    results: Sequence[TrialResult], summary: dict, out_dir: Path
) -> list[tuple[str, Path]]:
    """Experiment 4's figures; paths relative to ``out_dir``."""
    from vtt.experiments import octahedron as o

    out: list[tuple[str, Path]] = []
    truss = o.scene().truss
    g0, g1 = o.GRASP_NODES[o.CONFIGURATION]
    nodes = (truss.node_index(g0), truss.node_index(g1))
    figure_dir = Path(FIGURE_DIR)
    snapshots_done = False
    for r in sorted(results, key=lambda r: o.CONTROLLERS.index(r.spec.controller)):
        if r.recording is None or not (out_dir / r.recording).exists():
            continue
        rel = figure_dir / f"octahedron_{r.spec.controller}.png"
        title = f"Experiment 4: box heights and grasp force, controller {r.spec.controller}"
        transfer_figure(Recording.load(out_dir / r.recording), truss, nodes, title, out_dir / rel)
        out.append((title, rel))
        states_file = out_dir / o.snapshot_path(r.spec)
        if snapshots_done or not states_file.exists():
            continue
        stem = figure_dir / f"octahedron_snapshot_{r.spec.controller}"
        try:
            paths = render_snapshots(o.scene, np.load(states_file), out_dir / stem)
        except VttError as exc:
            out.append((f"Fig. 15 snapshots not rendered: {exc}", Path("")))
            snapshots_done = True
            continue
        for k, (path, fraction) in enumerate(zip(paths, o.SNAPSHOT_FRACTIONS, strict=False)):
            caption = (
                f"Fig. 15 ({'abcdef'[k]}): {r.spec.controller}, {fraction:.0%} of the sequence"
            )
            out.append((caption, path.relative_to(out_dir)))
        snapshots_done = True
    return out
