"""Experiment 3 of the paper: the double tetrahedron carries a cube in a two-node grasp.

Tables 1–2 and Figs. 12–14 of the paper. The library ``double_tetrahedron``
(supports pinned, a ground plane under them) holds the paper's 20 cm, 931 g
wooden cube with silicone pads (:func:`vtt.sim.scene.wooden_cube`) between its
grasp nodes n3 and n7, grasp axis +y (n3 → n7), 0.28 m apart: the cube plus
the two node spheres, touching without squeezing.

Each trial is its library task (``grasp_<trajectory>``, :mod:`vtt.tasks.library`),
built into the grasp trial by :func:`vtt.tasks.trials.grasp_trial`; the trial
varies only the controller, the seed, the seconds of motion and the carried mass
(:func:`trial_task`). Protocol of one trial, as the task files say:

1. The cube starts centred between the grasp nodes, resting on a stand (a
   static post from the ground to the cube's bottom face), as if handed over.
2. The grasp-force set point ramps from 0 at the paper's 10 N/s to 60 N
   (30 N per node), then holds for 1 s (the member force loops settle).
3. The stand is taken away (its collisions switched off) and the cube centre
   reference follows :func:`vtt.control.trajectories.paper_trajectory`, one
   cycle from the cube's start (durations in ``PAPER_TRAJECTORIES``: 100–200 s).

The reference (:class:`vtt.control.grasp.GraspReference`) gives P_des of both
nodes as the centre ∓ half the grasp width along the axis and F_des as the
squeeze; the trajectory's velocity is given as the nodes' ``velocities`` (only
``vtt-plus`` uses it). ``decoupled`` controls position in x and z and force
along the grasp axis y (the classic selection); ``length`` commands the
inverse kinematics with its squeeze penetration. ``vtt-plus`` also carries
the cube's known weight in F_des (:func:`carried_mass`), from when the stand
goes; its integral action, off by default (``vtt.control.config.K_INT``), would
act across the grasp axis only (:func:`grasp_controller_config`). ``vtt-plus``
reads each module's load cell where the twin's assembly puts it, at one end of
its member (the backend's record, ``ControllerConfig.load_cell_nodes``); the
others read them as eq. (4) does, as the member's middle force. Every
controller runs on the same seeds and the calibrated simulator.

Metrics per trial, over the trajectory (stand removed):

- ``rmse_x, rmse_y, rmse_z`` [m]: the object's position as the paper measured
  it, through the robot: the midpoint of the grasp nodes from the controller's
  forward kinematics of the measured lengths (``Command.info["node_positions"]``),
  against the centre reference. ``cube_rmse_*`` [m]: the true cube body
  position against the same reference (the cube may creep in the grasp).
- ``rmse_force`` [N]: the grasp force measured through the member load cells
  and eq. (4) (``Command.info["F_meas"]``, :func:`vtt.control.grasp.grasp_force`)
  against 60 N.
- ``held``: the true cube centre stayed within :data:`HELD_DISTANCE` of the
  true grasp midpoint and off the ground throughout; a cube more than
  :data:`vtt.tasks.trials.DROP_DISTANCE` away ends the trial early as a failure
  ("dropped").
- ``saturated_fraction``: fraction of ticks with a member at its force limit;
  ``faults``: status bits the modules raised (names); ``invalid_ticks``: ticks
  the controller rejected.

Deliberate shortening: none of the motion; each trajectory is one cycle (the
paper repeats trajectories across trials, not within one). ``--quick`` runs
the xy circle for :data:`QUICK_MOTION_TIME` only, one seed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from vtt.control.config import CONTROL_PERIOD, K_POS
from vtt.control.grasp import grasp_force
from vtt.control.trajectories import PAPER_TRAJECTORIES, paper_trajectory
from vtt.core.recorder import Recording
from vtt.experiments import plots
from vtt.experiments.common import (
    Agreement,
    AgreementSection,
    JsonRecord,
    TrialParams,
    TrialResult,
    TrialSpec,
    plain,
    snapshot_path,
)
from vtt.experiments.grasp_trial import GraspOutcome, GraspTrial, grasp_trial_runner, rmse
from vtt.experiments.markdown import fmt, ratio, section, table, verdict
from vtt.sim.backend import SimParams
from vtt.sim.scene import WOODEN_CUBE_MASS, WOODEN_CUBE_SIZE, Scene
from vtt.tasks.library import find_task
from vtt.tasks.references import stand_name
from vtt.tasks.spec import GraspMotion, PaperMotion, Task
from vtt.tasks.trials import as_trial, start_scene
from vtt.tasks.trials import grasp_trial as grasp_trial_of
from vtt.truss.library import GRASP_NODES
from vtt.truss.parameters import GRAVITY
from vttmod.modes import STATUS_FAULTS, status_names

NAME = "manipulation"
CONFIGURATION = "double_tetrahedron"
TRAJECTORIES = tuple(PAPER_TRAJECTORIES)
LINES = ("x_line", "y_line", "z_line")
CIRCLES = ("xy_circle", "yz_circle", "xz_circle", "oblique_circle")
CONTROLLERS = ("paper", "decoupled", "vtt-plus", "length")

#: Three trials per trajectory, as the paper, each with its own seed (sensors, radio).
SEEDS = (1, 2, 3)

#: The paper's grasp force [N] (30 N per node), the set point of every library grasp
#: task (the metrics' target).
GRASP_FORCE = 60.0

#: The cube is "held" while its true centre stays this close to the grasp
#: midpoint [m]: a quarter of its size; a slip that large is a failed grasp.
HELD_DISTANCE = 0.05

#: Clearance of the cube's bottom face above the ground that counts as "on the ground" [m].
GROUND_CLEARANCE = 0.01

#: --quick: the xy circle's first seconds only, one seed.
QUICK_TRAJECTORIES = ("xy_circle",)
QUICK_MOTION_TIME = 4.0  # [s]

#: The paper's Tables 1–2 (docs/design.md): RMSE of x, y, z [m] and of the grasp force [N].
PAPER_RMSE: Mapping[str, Mapping[str, float]] = {
    "x_line": {"rmse_x": 0.0321, "rmse_y": 0.0049, "rmse_z": 0.0197, "rmse_force": 7.30},
    "y_line": {"rmse_x": 0.0143, "rmse_y": 0.0421, "rmse_z": 0.0295, "rmse_force": 13.87},
    "z_line": {"rmse_x": 0.0118, "rmse_y": 0.0051, "rmse_z": 0.1372, "rmse_force": 5.67},
    "xy_circle": {"rmse_x": 0.0244, "rmse_y": 0.0236, "rmse_z": 0.0095, "rmse_force": 5.05},
    "yz_circle": {"rmse_x": 0.0100, "rmse_y": 0.0181, "rmse_z": 0.0824, "rmse_force": 10.35},
    "xz_circle": {"rmse_x": 0.0188, "rmse_y": 0.0093, "rmse_z": 0.0648, "rmse_force": 9.18},
    "oblique_circle": {"rmse_x": 0.0109, "rmse_y": 0.0173, "rmse_z": 0.0689, "rmse_force": 9.15},
}
METRICS = ("rmse_x", "rmse_y", "rmse_z", "rmse_force")

#: Fig. 14's snapshot times (0:00, 0:18, 0:42, 1:16, 1:40, 1:57 of the 1:57 xyz
#: circle) as fractions of the trajectory, so they scale to any run length.
SNAPSHOT_FRACTIONS = (0.0, 18 / 117, 42 / 117, 76 / 117, 100 / 117, 1.0)

#: Trajectories whose first-seed runs keep physics states for snapshots (Fig. 14).
SNAPSHOT_TRAJECTORIES = ("oblique_circle", "xy_circle")

#: The carried cube's name in the library's grasp tasks.
CUBE = "cube"


# --- the trial's task -----------------------------------------------------------------------
def task_name(trajectory: str) -> str:
    """The library task of ``trajectory`` (:mod:`vtt.tasks.library`)."""
    return f"grasp_{trajectory}"


def trial_task(spec: TrialSpec) -> Task:
    """The library task of ``spec``'s trajectory as the trial runs it
    (:func:`~vtt.tasks.trials.as_trial`: its controller and seed, the cube's weight
    carried by ``vtt-plus``), for ``motion_time`` seconds of the motion (all if None)."""
    task = as_trial(find_task(task_name(spec.params.trajectory)), spec.controller, spec.seed)
    ref = task.reference
    assert isinstance(ref, GraspMotion)
    motion = spec.params.motion_time
    return task if motion is None else replace(task, duration=ref.motion_start + float(motion))


def scene(sim: SimParams | None = None) -> Scene:
    """The double tetrahedron with the cube between n3 and n7 on its stand, ground below."""
    return start_scene(find_task(task_name(TRAJECTORIES[0])), sim)


@dataclass(frozen=True)
class GraspParams(TrialParams):
    """A grasp trial: the paper's ``trajectory`` (a name of ``PAPER_TRAJECTORIES``), the
    seconds of it to run, ``motion_time`` (None: the whole trajectory), and the eq. (6)
    gain ``k_pos`` [N/m] (None: the controller's own, ``vtt.control.config.K_POS``)."""

    trajectory: str
    motion_time: float | None = None
    k_pos: float | None = None


PARAMS = GraspParams


# --- metrics -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class GraspErrors(JsonRecord):
    """What a trial and a summary cell both give (see the module docstring).

    Attributes:
        rmse_x, rmse_y, rmse_z: The grasp midpoint (forward kinematics) against the centre
            reference over the motion [m].
        rmse_force: The grasp force (load cells, eq. 4) against 60 N over the motion [N].
        cube_rmse_x, cube_rmse_y, cube_rmse_z: The true cube against the reference [m].
        max_slip: Largest distance of the true cube from the true grasp midpoint [m].
        held: The cube stayed in the grasp and off the ground throughout.
    """

    rmse_x: float
    rmse_y: float
    rmse_z: float
    rmse_force: float
    cube_rmse_x: float
    cube_rmse_y: float
    cube_rmse_z: float
    max_slip: float
    held: bool

    def metric(self, name: str) -> float:
        """One of :data:`METRICS` (or another float field) by name."""
        return float(getattr(self, name))


@dataclass(frozen=True)
class GraspMetrics(GraspErrors):
    """The metrics of one grasp trial: its errors (:class:`GraspErrors`) and

    Attributes:
        saturated_fraction: Fraction of the motion's ticks with a member at its force limit.
        faults: Latched fault bits the modules raised (names).
        status_bits: Every status bit the modules raised (names).
        invalid_ticks: Ticks whose input the controller rejected.
        motion_time: Time of the motion measured [s].
    """

    saturated_fraction: float
    faults: tuple[str, ...]
    status_bits: tuple[str, ...]
    invalid_ticks: int
    motion_time: float


def trial_metrics(
    signals: Mapping[str, np.ndarray],
    reference: np.ndarray,
    nodes: tuple[int, int],
    axis: np.ndarray,
    mask: np.ndarray,
    ground: float,
) -> GraspMetrics:
    """The metrics of one trial from its recorded signals (see the module docstring).

    ``reference``: centre reference per tick [m], (T, 3); ``nodes``: the grasp
    nodes' indices; ``mask``: the ticks that count (the trajectory); ``ground``:
    the ground height [m]. The position and force errors leave out the ticks whose
    input the controller rejected (they measured nothing); ``invalid_ticks`` counts them.
    """
    a, b = nodes
    estimate = 0.5 * (signals["node_positions"][:, a] + signals["node_positions"][:, b])
    true_mid = 0.5 * (signals["true_node_positions"][:, a] + signals["true_node_positions"][:, b])
    cube = signals[f"box_{CUBE}_position"]
    F = signals["F_meas"]
    force = grasp_force(F[:, 0], F[:, 1], axis)
    # A rejected tick measured nothing (NaN estimates): the errors are over the others.
    measured = mask & signals["cmd_valid"].astype(bool)
    pos = rmse((estimate - reference)[measured])
    true = rmse((cube - reference)[mask])
    slip = np.linalg.norm(cube - true_mid, axis=1)[mask]
    off_ground = cube[mask, 2] - 0.5 * WOODEN_CUBE_SIZE > ground + GROUND_CLEARANCE
    status = np.bitwise_or.reduce(signals["status"].astype(np.int64), axis=None)
    return GraspMetrics(
        rmse_x=float(pos[0]),
        rmse_y=float(pos[1]),
        rmse_z=float(pos[2]),
        rmse_force=float(rmse(force[measured] - GRASP_FORCE)),
        cube_rmse_x=float(true[0]),
        cube_rmse_y=float(true[1]),
        cube_rmse_z=float(true[2]),
        max_slip=float(slip.max()) if slip.size else math.nan,
        held=bool(slip.size and slip.max() <= HELD_DISTANCE and off_ground.all()),
        saturated_fraction=float(np.mean(signals["saturated"][mask].any(axis=1))),
        faults=tuple(status_names(int(status) & STATUS_FAULTS)),
        status_bits=tuple(status_names(int(status))),
        invalid_ticks=int(np.count_nonzero(~signals["cmd_valid"].astype(bool))),
        motion_time=float(np.count_nonzero(mask) * CONTROL_PERIOD),
    )


# --- the experiment's interface ----------------------------------------------------------------
def trials(quick: bool, controllers: Sequence[str]) -> list[TrialSpec]:
    """Every trajectory × controller × seed (quick: the xy circle's start, one seed)."""
    names = QUICK_TRAJECTORIES if quick else TRAJECTORIES
    seeds = SEEDS[:1] if quick else SEEDS
    specs = []
    for trajectory in names:
        for controller in controllers:
            if controller not in CONTROLLERS:
                continue
            for seed in seeds:
                params = GraspParams(trajectory, QUICK_MOTION_TIME if quick else None)
                specs.append(
                    TrialSpec(
                        NAME, f"{trajectory}/{controller}/seed{seed}", controller, seed, params
                    )
                )
    return specs


def simulated_seconds(spec: TrialSpec) -> float:
    """Simulated time of a grasp trial [s] (for scheduling and the time-left estimate)."""
    task = trial_task(spec)
    if task.duration is not None:
        return task.duration
    ref = task.reference
    assert isinstance(ref, GraspMotion) and isinstance(ref.motion, PaperMotion)
    return ref.motion_start + paper_trajectory(ref.motion.name, (0.0, 0.0, 0.0)).duration


def grasp_trial(spec: TrialSpec, sim: SimParams | None = None) -> GraspTrial:
    """The trial ``spec`` as a :class:`GraspTrial`, from its library task
    (:func:`trial_task`): the squeeze, the stand taken away when the motion starts, the
    cube watched for a drop; Fig. 14's snapshots on the first seed of the snapshot
    trajectories."""
    trial = grasp_trial_of(trial_task(spec), sim)
    if spec.params.k_pos is not None:
        trial = replace(trial, config=replace(trial.config, k_pos=float(spec.params.k_pos)))
    snapshot = (
        spec.seed == SEEDS[0]
        and spec.params.trajectory in SNAPSHOT_TRAJECTORIES
        and spec.params.motion_time is None  # a shortened run is no Fig. 14
        and spec.params.k_pos is None  # nor a run at another gain
    )
    if not snapshot:
        return trial
    start = trial.motion_start
    motion_time = trial.duration - start
    return replace(trial, snapshot_times=tuple(start + f * motion_time for f in SNAPSHOT_FRACTIONS))


def outcome_metrics(outcome: GraspOutcome) -> GraspMetrics:
    """The trial's metrics (:func:`trial_metrics` over the motion); a dropped cube is not held."""
    trial = outcome.trial
    assert trial.object_center is not None  # a grasp task's plan gives it
    signals = outcome.recording.signals
    t = signals["time"]
    mask = t >= trial.motion_start - 1e-9
    ground = float(trial.scene.ground_height or 0.0)
    values = trial_metrics(
        signals, trial.object_center(t), trial.grasp_indices, trial.axis, mask, ground
    )
    if outcome.dropped_at is not None:
        return replace(values, held=False)
    return values


def outcome_failure(values: GraspMetrics, outcome: GraspOutcome) -> str | None:
    """Dropped, not held, or a module fault; None for a good trial."""
    if outcome.dropped_at is not None:
        return f"dropped: the cube left the grasp at t = {outcome.dropped_at:.1f} s"
    if not values.held:
        return f"cube not held: slipped {values.max_slip * 100:.1f} cm from the grasp"
    if values.faults:
        return f"module faults: {', '.join(values.faults)}"
    return None


#: Run one grasp-and-carry trial on a backend from a factory and save its recording.
run_trial = grasp_trial_runner(grasp_trial, outcome_metrics, outcome_failure)


def _mean(values: list[float]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


@dataclass(frozen=True)
class GraspCell(GraspErrors):
    """One controller on one trajectory, over its trials (summary.json's cell): the
    errors averaged over the trials that ran (:class:`GraspErrors`; ``held``: every trial
    ran and held the cube), and

    Attributes:
        held_trials: How many trials held the cube; trials: how many ran; seeds: theirs.
        saturated_fraction, motion_time: Means [-, s]; faults: every fault bit seen.
        failures: ``"<trial>: <failure>"`` per failed trial.
        paper: The paper's Tables 1-2 values; ratio: ours over the paper's, per metric.
    """

    held_trials: int
    trials: int
    seeds: list[int]
    saturated_fraction: float
    faults: list[str]
    motion_time: float
    failures: list[str]
    paper: dict[str, float]
    ratio: dict[str, float]


@dataclass(frozen=True)
class Comparison(JsonRecord):
    """vtt-plus over paper on one trajectory: 3-D position and force RMSE ratios, the
    per-axis ratios and whether the aim (both halved, cube held) was met."""

    position_ratio: float
    force_ratio: float
    axis_ratios: dict[str, float]
    halved: bool


@dataclass(frozen=True)
class GraspSummary(JsonRecord):
    """The experiment's summary: controller -> trajectory -> :class:`GraspCell`, the
    paper's Tables 1-2 and vtt-plus against paper (None unless both ran).

    Written flat (``to_json``): one key per controller, then ``paper_values`` and
    ``comparison`` (a controller is never called so).
    """

    cells: dict[str, dict[str, GraspCell]]
    paper_values: dict[str, dict[str, float]]
    comparison: dict[str, Comparison] | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {c: plain(cells) for c, cells in self.cells.items()}
        out["paper_values"] = plain(self.paper_values)
        if self.comparison is not None:
            out["comparison"] = plain(self.comparison)
        return out


def summarize(results: list[TrialResult]) -> GraspSummary:
    """Averages over the trials per controller and trajectory; each cell also carries the
    paper's values (``paper``), our value over the paper's (``ratio``) and the failures;
    the paper's Tables 1-2 and vtt-plus against paper (:func:`compare`)."""
    cells: dict[str, dict[str, list[TrialResult]]] = {}
    for r in results:
        if r.spec.experiment != NAME:
            continue
        cells.setdefault(r.spec.controller, {}).setdefault(r.spec.params.trajectory, []).append(r)
    out: dict[str, dict[str, GraspCell]] = {}
    for controller, by_trajectory in cells.items():
        out[controller] = {}
        for trajectory in TRAJECTORIES:
            rs = by_trajectory.get(trajectory)
            if not rs:
                continue
            ran = [r for r in rs if "rmse_x" in r.metrics]

            def mean(key: str, ran: list[TrialResult] = ran) -> float:
                return _mean([r.metrics[key] for r in ran])

            means = {m: mean(m) for m in METRICS}
            paper = PAPER_RMSE[trajectory]
            out[controller][trajectory] = GraspCell(
                **means,
                cube_rmse_x=mean("cube_rmse_x"),
                cube_rmse_y=mean("cube_rmse_y"),
                cube_rmse_z=mean("cube_rmse_z"),
                max_slip=mean("max_slip"),
                held=bool(ran) and len(ran) == len(rs) and all(r.metrics["held"] for r in ran),
                held_trials=sum(bool(r.metrics.get("held")) for r in rs),
                trials=len(rs),
                seeds=[r.spec.seed for r in rs],
                saturated_fraction=mean("saturated_fraction"),
                faults=sorted({f for r in ran for f in r.metrics["faults"]}),
                motion_time=mean("motion_time"),
                failures=[f"{r.spec.name}: {r.failure}" for r in rs if r.failure],
                paper=dict(paper),
                ratio={m: means[m] / paper[m] for m in METRICS},
            )
    paper_values = {t: dict(v) for t, v in PAPER_RMSE.items()}
    both = "paper" in out and "vtt-plus" in out
    comparison = compare(out["paper"], out["vtt-plus"]) if both else None
    return GraspSummary(out, paper_values, comparison)


def position_rmse(cell: GraspCell) -> float:
    """3-D position RMSE of a summary cell, sqrt(rmse_x² + rmse_y² + rmse_z²) [m]."""
    return math.sqrt(cell.rmse_x**2 + cell.rmse_y**2 + cell.rmse_z**2)


def compare(paper: Mapping[str, GraspCell], plus: Mapping[str, GraspCell]) -> dict[str, Comparison]:
    """vtt-plus over paper per trajectory: 3-D position and force RMSE ratios, and the aim
    (both halved and the cube held)."""
    out: dict[str, Comparison] = {}
    for trajectory in TRAJECTORIES:
        if trajectory not in paper or trajectory not in plus:
            continue
        a, b = paper[trajectory], plus[trajectory]
        position = position_rmse(b) / position_rmse(a)
        force = b.rmse_force / a.rmse_force
        axes = {m: b.metric(m) / a.metric(m) for m in METRICS}
        halved = bool(position <= 0.5 and force <= 0.5 and b.held)
        out[trajectory] = Comparison(position, force, axes, halved)
    return out


# --- figures and report ------------------------------------------------------------------------
def figures(
    results: list[TrialResult], summary: GraspSummary, out_dir: Path
) -> list[tuple[str, Path]]:
    """Figs. 12–13 redrawn (xy and oblique circles) and Fig. 14's snapshots; paths
    relative to ``out_dir``."""
    out_dir = Path(out_dir)
    out: list[tuple[str, Path]] = []
    truss = scene().truss
    g1, g2 = GRASP_NODES[CONFIGURATION]
    nodes = (truss.node_index(g1), truss.node_index(g2))
    for trajectory, number in (("xy_circle", 12), ("oblique_circle", 13)):
        for controller in ("paper", "vtt-plus"):
            r = plots.first_seed(results, controller, trajectory=trajectory)
            if r is None or not (out_dir / r.recording).exists():
                continue
            rel = Path(plots.FIGURE_DIR) / f"manipulation_{trajectory}_{controller}.png"
            title = (
                f"Fig. {number} redrawn: {trajectory.replace('_', ' ')}, controller "
                f"{controller}, seed {r.spec.seed}"
            )
            recording = Recording.load(out_dir / r.recording)
            plots.tracking_figure(recording, nodes, GRASP_FORCE, title, out_dir / rel)
            out.append((title, rel))
    stands = [stand_name(o) for o in find_task(task_name(TRAJECTORIES[0])).scene.objects if o.stand]
    for controller in ("paper", "vtt-plus"):
        for trajectory in SNAPSHOT_TRAJECTORIES:
            r = plots.first_seed(results, controller, trajectory=trajectory)
            if r is None or not (out_dir / snapshot_path(r.spec)).exists():
                continue
            captions = [
                f"Fig. 14 ({'abcdef'[k]}): {trajectory.replace('_', ' ')}, {controller}, "
                f"{fraction:.0%} of the trajectory"
                for k, fraction in enumerate(SNAPSHOT_FRACTIONS)
            ]
            name = f"manipulation_snapshot_{trajectory}_{controller}"
            out += plots.snapshot_figures(
                scene, out_dir / snapshot_path(r.spec), out_dir, name, captions, stands
            )
            break
    return out


def _cell(ours: float, paper: float, digits: int) -> str:
    if not math.isfinite(ours):
        return f"{paper:.{digits}f} / — "
    return f"{paper:.{digits}f} / {ours:.{digits}f} (×{ours / paper:.2f})"


def rmse_table(summary: GraspSummary, controller: str, trajectories: Sequence[str]) -> str:
    """A Markdown table of paper / ours (ours ÷ paper) per trajectory for ``controller``."""
    cells = summary.cells.get(controller, {})
    rows = []
    for trajectory in (t for t in trajectories if t in cells):
        c = cells[trajectory]
        held = "yes" if c.held else f"**no** ({c.held_trials}/{c.trials})"
        values = [_cell(c.metric(m), c.paper[m], 2 if m == "rmse_force" else 4) for m in METRICS]
        rows.append([trajectory.replace("_", " "), *values, held])
    header = ["trajectory", "x [m]", "y [m]", "z [m]", "F [N]", "held"]
    return "\n".join(table(header, rows))


def report_section(summary: GraspSummary, figures: list[tuple[str, Path]]) -> str:
    """Markdown: Tables 1–2 (paper / ours / ratio) per controller, the comparison, figures."""
    parts = [
        "## Experiment 3: double tetrahedron grasp of the 931 g cube (Tables 1–2, Figs. 12–14)",
        "",
        "Each cell: the paper's RMSE / ours (ours ÷ paper), averaged over the trials. "
        "Position: midpoint of the grasp nodes from the controller's forward kinematics of the "
        "measured lengths (the paper measured the object through the robot); force: the grasp "
        "force from the member load cells and eq. (4), against 60 N. One cycle of each "
        "trajectory, after a 10 N/s squeeze ramp to 60 N.",
        "",
        "The calibrated twin's spherical joints have no load-dependent friction (experiments "
        "1-2 cannot tell its values apart); `python benchmarks/joint_friction_study.py` shows "
        "how adding it moves these cells towards the paper's (docs/joint-friction-study.md).",
    ]
    for controller, cells in _by_controller(summary).items():
        parts += ["", f"### Controller `{controller}`"]
        for caption, names in (("Table 1 (lines)", LINES), ("Table 2 (circles)", CIRCLES)):
            if any(t in cells for t in names):
                parts += ["", f"{caption}:", "", rmse_table(summary, controller, names)]
        short = [
            f"{t.replace('_', ' ')} {c.motion_time:.0f} s"
            for t, c in cells.items()
            if c.motion_time < paper_trajectory(t, (0.0, 0.0, 0.0)).duration - 0.5
        ]
        if short:
            parts += ["", "**Shortened runs** (seconds of motion, not the paper's whole "
                      "trajectory): " + ", ".join(short) + "."]  # fmt: skip
        slips = [
            f"{t.replace('_', ' ')} {c.max_slip * 100:.1f} cm"
            for t, c in cells.items()
            if math.isfinite(c.max_slip)
        ]
        if slips:
            parts += ["", "Largest slip of the true cube in the grasp: " + ", ".join(slips) + "."]
        failures = [f for c in cells.values() for f in c.failures]
        if failures:
            parts += ["", "Failures (recorded, not retried):", ""]
            parts += [f"- {f}" for f in failures]
    comparison = summary.comparison
    if comparison:
        parts += [
            "",
            "### `vtt-plus` against `paper` (same seeds, same simulator)",
            "",
            "Aim: halve the 3-D position RMSE and the force RMSE on every trajectory, cube held.",
            "",
        ]
        rows = [
            [trajectory.replace("_", " "), fmt(c.position_ratio, 2), fmt(c.force_ratio, 2),
             *(fmt(c.axis_ratios[m], 2) for m in ("rmse_x", "rmse_y", "rmse_z")),
             "yes" if c.halved else "**no**"]
            for trajectory, c in comparison.items()
        ]  # fmt: skip
        header = ["trajectory", "position RMSE ratio", "force RMSE ratio", "x", "y", "z",
                  "aim met"]  # fmt: skip
        parts += table(header, rows)
    return section(parts, figures)


def _by_controller(summary: GraspSummary) -> dict[str, dict[str, GraspCell]]:
    """Controller -> trajectory -> cell, in :data:`CONTROLLERS` order."""
    return {c: summary.cells[c] for c in CONTROLLERS if c in summary.cells}


def comparison_columns(summary: GraspSummary, controller: str) -> list[tuple[str, str]]:
    """RMSE averaged over the trajectories [m, N] and the trajectories with the cube held."""
    cells = list(_by_controller(summary).get(controller, {}).values())
    out = []
    for key, header in zip(
        METRICS, ("grasp x [m]", "grasp y [m]", "grasp z [m]", "grasp F [N]"), strict=True
    ):
        values = [c.metric(key) for c in cells]
        digits = 2 if key == "rmse_force" else 4
        out.append((header, fmt(sum(values) / len(values), digits) if values else "-"))
    held = [c.held for c in cells]
    out.append(("cube held", f"{sum(held)}/{len(held)}" if held else "-"))
    return out


def comparison_notes(summary: GraspSummary) -> list[str]:
    """What the columns are, and vtt-plus's aim against paper: half the position and force
    RMSE, cube held."""
    legend = ("Grasp (experiment 3): RMSE averaged over the trajectories and the trajectories "
              "on which the cube stayed held.")  # fmt: skip
    rows = summary.comparison or {}
    if not rows:
        return [legend, ""]
    halved = [t for t, c in rows.items() if c.halved]
    line = (f"vtt-plus against paper (manipulation): aim met (position and force RMSE halved, "
            f"cube held) on {len(halved)} of {len(rows)} trajectories.")  # fmt: skip
    missed = [
        f"{t} (position x{fmt(c.position_ratio, 2)}, force x{fmt(c.force_ratio, 2)})"
        for t, c in rows.items()
        if not c.halved
    ]
    if missed:
        line += " Missed on: " + ", ".join(missed) + "."
    return [legend, "", line, ""]


#: The grasped cube's static sag under the eq. (6) stiffness [m]: m g / (2 k_pos), two
#: grasp nodes each giving k_pos.
STATIC_SAG = WOODEN_CUBE_MASS * GRAVITY / (2.0 * K_POS)
#: Why the circles' "z lags" holds whatever the dynamics: the sag alone exceeds x and y.
Z_BY_CONSTRUCTION = f"k_pos chosen from Tables 1-2; static sag {1e3 * STATIC_SAG:.1f} mm"


def agreement(summary: GraspSummary) -> AgreementSection:
    """The effects the paper reports on Tables 1-2 and each RMSE cell of controller
    ``paper`` over the paper's (agreeing within a factor of 2)."""
    ours = _by_controller(summary).get("paper")
    paper = summary.paper_values
    if not ours:
        return AgreementSection()

    def value(traj: str, key: str) -> float | None:
        cell = ours.get(traj)
        v = None if cell is None else cell.metric(key)
        return v if v is not None and math.isfinite(v) else None

    rows = []
    measured = {t: value(t, "rmse_force") for t in LINES}
    forces = {t: v for t, v in measured.items() if v is not None}
    if len(forces) == len(LINES):
        largest = max(forces, key=forces.__getitem__)
        rows.append(Agreement(
            "force RMSE largest on the y line (motion along the grasp axis): "
            "ours y over the larger of x, z",
            paper["y_line"]["rmse_force"]
            / max(paper["x_line"]["rmse_force"], paper["z_line"]["rmse_force"]),
            forces["y_line"] / max(forces["x_line"], forces["z_line"]),
            largest == "y_line",
        ))  # fmt: skip
    for traj in ("yz_circle", "xz_circle", "oblique_circle"):
        z, x, y = (value(traj, k) for k in ("rmse_z", "rmse_x", "rmse_y"))
        if z is None or x is None or y is None:
            continue
        ref = paper[traj]
        rows.append(Agreement(
            f"z lags on the {traj.replace('_', ' ')}: rmse_z over the larger of rmse_x, rmse_y",
            ref["rmse_z"] / max(ref["rmse_x"], ref["rmse_y"]), z / max(x, y), z > max(x, y),
            Z_BY_CONSTRUCTION,
        ))  # fmt: skip
    # Each cell of Tables 1-2 is a row (ours over the paper's), so that over several seeds
    # each has its median, range and the seeds it agrees at: a count of cells from one
    # seed would hide that spread.
    not_run = [t for t in paper if t not in ours]
    for traj, ref in paper.items():
        for key in METRICS if traj in ours else ():
            r = ratio(value(traj, key), ref.get(key))
            unit = "N" if key == "rmse_force" else "m"
            rows.append(Agreement(
                f"Tables 1-2, {traj.replace('_', ' ')} {key}: ours over the paper's "
                f"{fmt(ref.get(key), 4)} {unit}, within 2x", 1.0, r,
                None if r is None else verdict(r) == "within 2x",
            ))  # fmt: skip
    notes = [
        f"`k_pos` = {K_POS:g} N/m is **chosen**, not identified: it was read off Tables 1-2 "
        "(vtt.control.config), so no cell is a prediction of it, and the z cells mostly show "
        f"the cube's static sag m g / (2 k_pos) = {1e3 * STATIC_SAG:.1f} mm; the section "
        "after Tables 1-2 shows every cell as a sweep of it.",
        "",
    ]
    if not_run:
        notes += [f"Tables 1-2, controller `paper`: trajectories not run: {', '.join(not_run)}.",
                  ""]  # fmt: skip
    return AgreementSection(tuple(rows), tuple(notes))
