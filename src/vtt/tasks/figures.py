"""Seeing a run: the paper-style panels of any run's log, and an offscreen video of it.

:func:`run_figure` draws, from a log's columns: the tracking per axis (the grasped
object's or the controlled node's position against its reference), the force
(the grasp force, or the controlled node's force along its set point, against the
set point; an external load cell's reading too), every member's force, and the
modules' status; faults (the supervisor's, from the log's metadata) are marked on
every panel and the time the supervisor held is shaded. :func:`render_video`
draws the truss frame by frame, members coloured by force on a colour scale, nodes
labelled, and writes an MP4. matplotlib is imported here only (the ``viz`` extra).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vtt.core.recorder import Recording
from vtt.core.runlog import LogLayout, read_log
from vtt.errors import LogFileError, MissingDependencyError

#: Frames per second of the video and, by default, simulated seconds per video second.
VIDEO_FPS = 20
VIDEO_SPEED = 1.0


@dataclass(frozen=True)
class RunData:
    """A run's columns and what names them.

    Attributes:
        signals: Every column, time first axis.
        layout: The robot's names (members; nodes and member ends when the log has them).
        metadata: The run's metadata (the supervisor's ``faults`` among them).
        path: Where it was read from.
    """

    signals: dict[str, np.ndarray]
    layout: LogLayout
    metadata: dict[str, Any]
    path: Path

    @property
    def time(self) -> np.ndarray:
        return self.signals["time"]

    def fault_times(self) -> list[tuple[float, str]]:
        """(time [s], label) of each of the supervisor's faults."""
        out = []
        for f in self.metadata.get("faults") or []:
            who = f" {f['member']}" if f.get("member") else ""
            out.append((float(f["time"]), f"{f['kind']}{who}"))
        return out


def load_run(path: str | Path) -> RunData:
    """A run's log (``.mcap``, finished or cut short) or recording (``.npz``)."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        recording = Recording.load(path)
        return RunData(
            dict(recording.signals), LogLayout(recording.members), recording.metadata, path
        )
    data = read_log(path)
    if "time" not in data.signals:
        raise LogFileError(f"{path}: the log holds no tick")
    return RunData(data.signals, data.layout, data.metadata, path)


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise MissingDependencyError(
            "plots and videos need matplotlib; install it with `pip install vtt-robot[viz]`"
        ) from exc
    return plt


def _finite_rows(values: np.ndarray) -> np.ndarray:
    return np.isfinite(values.reshape(len(values), -1)).all(axis=1)


def tracking(run: RunData) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(measured, reference, label) positions (T, 3) [m] of the tracked point, or None.

    Two controlled nodes: their midpoint (a grasped object); one: the node itself.
    """
    s = run.signals
    if "P_des" not in s or "node_positions" not in s or not run.layout.controlled_nodes:
        return None
    nodes = list(run.layout.nodes)
    controlled = [nodes.index(n) for n in run.layout.controlled_nodes if n in nodes]
    if not controlled:
        return None
    reference = s["P_des"][:, : len(controlled)].mean(axis=1)
    measured = s["node_positions"][:, controlled].mean(axis=1)
    label = "object (grasp midpoint)" if len(controlled) == 2 else run.layout.controlled_nodes[0]
    return measured, reference, label


def force_tracking(run: RunData) -> tuple[np.ndarray, np.ndarray, str, np.ndarray] | None:
    """(measured, set point, label, axis) of the controlled force [N], or None.

    Two controlled nodes: the grasp force ``F_1·ê − F_2·ê`` (ê from the first node's
    reference to the second's); one node: its force along its strongest set point.
    """
    s = run.signals
    if "F_meas" not in s or "F_des" not in s:
        return None
    F_meas, F_des = s["F_meas"], s["F_des"]
    rows = _finite_rows(F_des)
    if not rows.any():
        return None
    if F_des.shape[1] == 2 and "P_des" in s:
        P = s["P_des"][rows][0]
        axis = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
        measured = (F_meas[:, 0] - F_meas[:, 1]) @ axis
        wanted = (F_des[:, 0] - F_des[:, 1]) @ axis
        return measured, wanted, "grasp force", axis
    strongest = int(np.nanargmax(np.linalg.norm(F_des[:, 0], axis=1)))
    vector = F_des[strongest, 0]
    norm = float(np.linalg.norm(vector))
    axis = vector / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
    return F_meas[:, 0] @ axis, F_des[:, 0] @ axis, "node force along its set point", axis


def _mark_faults(ax, run: RunData, label: bool) -> None:
    for t, text in run.fault_times():
        ax.axvline(t, color="red", linestyle="--", linewidth=1.0)
        if label:
            ax.annotate(text, (t, 1.0), xycoords=("data", "axes fraction"), color="red",
                        fontsize=7, rotation=90, va="top", ha="right")  # fmt: skip
    held = run.signals.get("supervisor_held")
    if held is not None and np.asarray(held).any():
        times = run.time
        start = float(times[np.argmax(np.asarray(held).astype(bool))])
        ax.axvspan(start, float(times[-1]), color="red", alpha=0.08, linewidth=0)


def run_figure(run: RunData):
    """The panels of a run (see the module docstring), as a matplotlib figure."""
    plt = pyplot()
    s, t = run.signals, run.time
    track, force = tracking(run), force_tracking(run)
    rows = 2 + (track is not None) + (force is not None)
    fig = plt.figure(figsize=(11, 2.6 * rows), constrained_layout=True)
    grid = fig.add_gridspec(rows, 3)
    row = 0
    first = True
    if track is not None:
        measured, reference, label = track
        for i, axis in enumerate("xyz"):
            ax = fig.add_subplot(grid[row, i])
            ax.plot(t, reference[:, i], "k--", linewidth=1.0, label="reference")
            ax.plot(t, measured[:, i], linewidth=1.2, label="measured")
            ax.set_title(f"{label}: {axis}")
            ax.set_ylabel(f"{axis} [m]")
            _mark_faults(ax, run, first and i == 0)
            if i == 0:
                ax.legend(fontsize=7)
        row, first = row + 1, False
    if force is not None:
        measured_f, wanted, label, _ = force
        ax = fig.add_subplot(grid[row, :])
        ax.plot(t, wanted, "k--", linewidth=1.0, label="set point")
        ax.plot(t, measured_f, linewidth=1.2, label="measured (load cells, eq. 4)")
        for name in sorted(k for k in s if k.startswith("load_cell_")):
            ax.plot(t, s[name] @ force[3], linewidth=1.0, label=f"external {name[10:]}")
        ax.set_title(label)
        ax.set_ylabel("force [N]")
        ax.legend(fontsize=7)
        _mark_faults(ax, run, first)
        row, first = row + 1, False
    ax = fig.add_subplot(grid[row, :])
    members = run.layout.members
    for j, name in enumerate(members):
        ax.plot(t, s["force"][:, j], linewidth=0.9, label=name)
    ax.set_title("member forces (+ compression)")
    ax.set_ylabel("force [N]")
    ax.legend(fontsize=6, ncol=max(1, math.ceil(len(members) / 4)), loc="upper left")
    _mark_faults(ax, run, first)
    row += 1
    ax = fig.add_subplot(grid[row, :])
    status = np.asarray(s["status"]).astype(np.int64)
    bits = [b for b in range(8) if (status >> b & 1).any()]
    for j in range(len(members)):
        for b in bits:
            on = (status[:, j] >> b & 1).astype(bool)
            if on.any():
                ax.fill_between(t, j - 0.4, j + 0.4, where=on, step="mid", alpha=0.5,
                                color=f"C{b}", linewidth=0)  # fmt: skip
    from vttmod.modes import STATUS_NAMES

    for b in bits:
        ax.plot([], [], color=f"C{b}", linewidth=6, alpha=0.5, label=STATUS_NAMES.get(1 << b))
    ax.set_yticks(range(len(members)), members, fontsize=6)
    ax.set_title("module status")
    ax.set_xlabel("time [s]")
    if bits:
        ax.legend(fontsize=7, loc="upper left")
    _mark_faults(ax, run, False)
    for axes in fig.axes:
        axes.set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(f"{run.metadata.get('task', run.path.stem)} ({run.metadata.get('backend', '')})")
    return fig


def save_figure(run: RunData, out: str | Path) -> Path:
    """Draw :func:`run_figure` into ``out`` (PNG, PDF or SVG by its suffix)."""
    fig = run_figure(run)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    pyplot().close(fig)
    return out


def node_track(run: RunData) -> np.ndarray:
    """Node positions to draw (T, N, 3) [m]: the twin's true ones if logged, else the
    controller's forward kinematics of the measured lengths."""
    s = run.signals
    for name in ("true_node_positions", "node_positions"):
        if name in s and _finite_rows(s[name]).any():
            return s[name]
    raise LogFileError(f"{run.path}: the log has no node positions to draw")


def render_video(
    run: RunData,
    out: str | Path,
    fps: int = VIDEO_FPS,
    speed: float = VIDEO_SPEED,
    size: tuple[int, int] = (800, 600),
) -> tuple[Path, int]:
    """Write an MP4 of the run: members coloured by force, a colour scale, node labels.

    ``speed``: simulated seconds per video second. Returns the path and the frame count.
    """
    if not run.layout.nodes or not run.layout.member_nodes:
        raise LogFileError(f"{run.path}: the log does not name the truss's nodes (an .npz?)")
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise MissingDependencyError(
            "videos need imageio; install it with `pip install vtt-robot[viz]`"
        ) from exc
    plt = pyplot()
    from matplotlib import cm, colors

    t = run.time
    positions = node_track(run)
    forces = run.signals["force"]
    scale = float(np.nanmax(np.abs(forces))) if np.isfinite(forces).any() else 1.0
    scale = max(scale, 1.0)
    norm = colors.Normalize(-scale, scale)
    cmap = plt.get_cmap("coolwarm")  # blue tension, red compression
    finite = positions[_finite_rows(positions)]
    low, high = finite.min(axis=(0, 1)), finite.max(axis=(0, 1))
    centre, half = 0.5 * (low + high), 0.5 * float(np.max(high - low)) + 0.1
    step = speed / fps
    frames = np.searchsorted(t, np.arange(float(t[0]), float(t[-1]) + 1e-9, step))
    frames = np.clip(frames, 0, len(t) - 1)
    faults = run.fault_times()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dpi = 100
    fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    fig.colorbar(cm.ScalarMappable(norm, cmap), ax=ax, shrink=0.6,
                 label="member force [N] (+ compression)")  # fmt: skip
    with imageio.get_writer(out, fps=fps, codec="libx264", macro_block_size=1) as writer:
        for k in frames.tolist():
            ax.cla()
            P = positions[k]
            for j, (a, b) in enumerate(run.layout.member_nodes):
                f = forces[k, j]
                colour = cmap(norm(f)) if math.isfinite(f) else (0.5, 0.5, 0.5, 1.0)
                ax.plot(*np.array([P[a], P[b]]).T, color=colour, linewidth=3)
            ax.scatter(*P.T, color="k", s=12)
            for name, p in zip(run.layout.nodes, P, strict=True):
                ax.text(*p, f" {name}", fontsize=8)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_zlim(centre[2] - half, centre[2] + half)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_zlabel("z [m]")
            seen = [text for time, text in faults if time <= t[k] + 1e-9]
            title = f"t = {t[k]:6.2f} s"
            ax.set_title(title + (f"   FAULT: {', '.join(seen)}" if seen else ""),
                         color="red" if seen else "black")  # fmt: skip
            fig.canvas.draw()
            image = np.asarray(fig.canvas.buffer_rgba())[:, :, :3]
            writer.append_data(image)  # type: ignore[attr-defined]  # the ffmpeg writer's
    plt.close(fig)
    return out, len(frames)
