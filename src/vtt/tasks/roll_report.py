"""The report page of a rolling run: the plan from above, a snapshot of each step, a video.

``vtt run TASK --report DIR`` writes ``DIR/index.html`` beside ``plan.png`` (the
faces the plan rolls onto, the planned and the measured paths of the centre of
mass, the goal), ``step_<k>.png`` (the truss as the twin had it at the end of
each phase of step k), ``run.mp4`` (:func:`vtt.tasks.figures.render_video`) and
the run's log ``run.mcap``. Plotting stays in this module (matplotlib).
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from vtt.tasks.figures import load_run, node_track, pyplot, render_video
from vtt.tasks.rolling import roll_geometry, roll_plan
from vtt.tasks.spec import RollReference, Task
from vtt.truss.model import Truss
from vtt.truss.support import centre_of_mass


def _plan_figure(task: Task, truss: Truss, positions: np.ndarray, time: np.ndarray, out: Path):
    ref = task.reference
    assert isinstance(ref, RollReference)
    geometry = roll_geometry(ref, truss)
    plan = roll_plan(ref, truss)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 7))
    faces = [plan.steps[0].face] + [s.next_face for s in plan.steps] if plan.steps else []
    rests = [plan.steps[0].poses[0]] + [s.poses[3] for s in plan.steps] if plan.steps else []
    for k, (face, P) in enumerate(zip(faces, rests, strict=True)):
        polygon = P[list(face), :2]
        ax.fill(
            *polygon.T,
            alpha=0.25,
            label=f"face {k}: " + "-".join(truss.node_names[i] for i in face),
        )
    planned = np.array([geometry.com(plan.at(geometry, float(t))[0]) for t in time[::20]])
    measured = np.array([centre_of_mass(truss, P) for P in positions[::20]])
    ax.plot(*planned[:, :2].T, "k--", label="centre of mass, planned")
    ax.plot(*measured[:, :2].T, "r-", label="centre of mass, twin")
    ax.plot(*plan.goal, "g*", markersize=16, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{task.name}: the plan from above ({len(plan.steps)} steps)")
    ax.legend(fontsize=8, loc="best")
    fig.savefig(out, dpi=100)
    plt.close(fig)


def _snapshots(task: Task, truss: Truss, positions: np.ndarray, time: np.ndarray, out_dir: Path):
    ref = task.reference
    assert isinstance(ref, RollReference)
    plan = roll_plan(ref, truss)
    plt = pyplot()
    paths = []
    edges = truss.member_nodes
    for index, (start, step) in enumerate(zip(plan.starts.tolist(), plan.steps, strict=True)):
        ends = start + np.cumsum(step.durations)
        fig = plt.figure(figsize=(12, 4))
        for column, when in enumerate(ends.tolist()):
            k = int(np.clip(np.searchsorted(time, when), 0, len(time) - 1))
            P = positions[k]
            ax = fig.add_subplot(1, 3, column + 1, projection="3d")
            for a, b in edges:
                ax.plot(*np.array([P[a], P[b]]).T, color="0.4")
            ax.scatter(*P.T, color="k", s=10)
            centre = P.mean(axis=0)
            for axis, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
                setter(centre[axis] - 1.5, centre[axis] + 1.5)
            ax.set_title(f"step {index + 1}, {('lowered', 'shifted', 'rolled')[column]}: "
                         f"t = {time[k]:.1f} s", fontsize=9)  # fmt: skip
        path = out_dir / f"step_{index + 1}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def write_roll_report(
    task: Task, truss: Truss, log: Path, summary: dict[str, Any], out_dir: Path
) -> Path:
    """Write the report page of a rolling run from its log; returns ``index.html``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    run = load_run(log)
    positions = node_track(run)
    time = run.time
    _plan_figure(task, truss, positions, time, out_dir / "plan.png")
    steps = _snapshots(task, truss, positions, time, out_dir)
    video, _ = render_video(run, out_dir / "run.mp4", speed=10.0)
    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(json.dumps(v))}</td></tr>"
        for k, v in summary.get("metrics", {}).items()
    )
    images = "".join(f'<p><img src="{p.name}" alt="{p.stem}"></p>' for p in steps)
    page = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(task.name)}</title>"
        f"</head><body><h1>{html.escape(task.name)}</h1><p>{html.escape(task.description)}</p>"
        f"<p>ok: {summary.get('ok')}, {summary.get('duration_s')} s simulated</p>"
        f"<table>{rows}</table><h2>The plan from above</h2><p><img src='plan.png'></p>"
        f"<h2>Each step</h2>{images}<h2>Video (10x)</h2>"
        f"<video src='{video.name}' controls width='800'></video></body></html>"
    )
    index = out_dir / "index.html"
    index.write_text(page, encoding="utf-8")
    return index
