"""The experiments' plotting module: the only one that imports matplotlib.

Every figure is drawn from saved results and recordings (so ``vtt report`` draws
them again without simulating) on the Agg backend, no display needed: the force
responses of experiments 1-2 (Figs. 10-11), the grasp tracking of experiment 3
(Figs. 12-13), the transfer of experiment 4, and the captions of the twin's
snapshots (Figs. 14-15).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vtt.control.grasp import grasp_axis, grasp_force
from vtt.core.recorder import Recording
from vtt.errors import VttError, require
from vtt.experiments.backends import render_snapshots
from vtt.experiments.common import TrialResult
from vtt.sim.scene import Scene

#: Where the figures go, relative to the output directory.
FIGURE_DIR = "figures"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    matplotlib = require("matplotlib", "viz")
    matplotlib.use("Agg")
    return require("matplotlib.pyplot", "viz")


def save_figure(fig, out_dir: Path, name: str) -> Path:
    """Save ``fig`` as ``figures/<name>.png`` under ``out_dir``; the path relative to it."""
    relative = Path(FIGURE_DIR) / f"{name}.png"
    (Path(out_dir) / FIGURE_DIR).mkdir(parents=True, exist_ok=True)
    fig.savefig(Path(out_dir) / relative, dpi=110, bbox_inches="tight")
    pyplot().close(fig)
    return relative


def _save(fig, title: str, path: Path) -> Path:
    """Title ``fig``, save it as ``path`` and close it."""
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    pyplot().close(fig)
    return path


def force_response_figure(
    out_dir: Path,
    name: str,
    curves: Sequence[tuple[str, Any, Any, Any]],
    ylabel: str,
    title: str,
) -> Path:
    """Force against time like the paper's Figs. 10-11: one colour per target,
    measured solid, set point dashed. ``curves``: (label, time [s], measured [N],
    set point [N])."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for i, (label, t, measured, setpoint) in enumerate(curves):
        colour = f"C{i % 10}"
        ax.plot(t, measured, color=colour, lw=1.2, label=label)
        ax.plot(t, setpoint, color=colour, lw=0.9, ls="--")
    ax.set_xlabel("time since the ramp started [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return save_figure(fig, out_dir, name)


def tracking_figure(
    recording: Recording, nodes: tuple[int, int], grasp_force_setpoint: float, title: str,
    path: Path,
) -> Path:  # fmt: skip
    """Figs. 12–13: 3-D trajectory, grasp force (set point ``grasp_force_setpoint`` [N]),
    and x, y, z tracking against time, of a grasp run whose object is ``box_cube``."""
    plt = pyplot()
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
    axf.axhline(grasp_force_setpoint, color="k", ls="--", label="set point")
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
    return _save(fig, title, path)


def transfer_figure(
    recording: Recording, boxes: Sequence[str], nodes: tuple[int, int], force: np.ndarray,
    grasp_force_setpoint: float, title: str, path: Path,
) -> Path:  # fmt: skip
    """Experiment 4: the boxes' positions, and the measured grasp force ``force`` [N] per
    tick against its set point [N], against time."""
    plt = pyplot()
    s = recording.signals
    t = s["time"]
    fig, (ax_z, ax_f) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k, box in enumerate(boxes):
        ax_z.plot(t, s[f"box_{box}_position"][:, 2], f"C{k}", label=f"{box} centre z")
        ax_z.plot(t, s[f"box_{box}_position"][:, 1], f"C{k}:", label=f"{box} centre y")
    a, b = nodes
    mid = 0.5 * (s["true_node_positions"][:, a] + s["true_node_positions"][:, b])
    ax_z.plot(t, mid[:, 2], "k--", lw=0.8, label="grasp midpoint z")
    ax_z.set_ylabel("position [m]")
    ax_z.legend(fontsize=7, ncol=3)
    ax_f.plot(t, force, "C0", label="measured (load cells, eq. 4)")
    ax_f.axhline(grasp_force_setpoint, color="k", ls="--", lw=0.8,
                 label=f"{grasp_force_setpoint:g} N")  # fmt: skip
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("grasp force [N]")
    ax_f.legend(fontsize=7)
    return _save(fig, title, path)


def first_seed(results: Sequence[TrialResult], controller: str, **params: Any):
    """The saved trial of ``controller`` with the lowest seed whose params include
    ``params``, or None."""
    candidates = [
        r
        for r in results
        if r.spec.controller == controller
        and r.recording is not None
        and all(getattr(r.spec.params, k, None) == v for k, v in params.items())
    ]
    return min(candidates, key=lambda r: r.spec.seed) if candidates else None


def snapshot_figures(
    build_scene: Callable[[], Scene],
    states_file: Path,
    out_dir: Path,
    name: str,
    captions: Sequence[str],
    hidden: Sequence[str] = (),
) -> list[tuple[str, Path]]:
    """The snapshots kept in ``states_file`` drawn as ``figures/<name>_<k>.png``, with
    ``captions`` (one per snapshot); a machine without OpenGL gives one caption saying so."""
    stem = out_dir / FIGURE_DIR / name
    try:
        paths = render_snapshots(build_scene(), np.load(states_file), stem, hidden)
    except VttError as exc:  # no OpenGL here: say so instead of failing the report
        return [(f"Snapshots not rendered: {exc}", Path(""))]
    return [(c, p.relative_to(out_dir)) for c, p in zip(captions, paths, strict=False)]
