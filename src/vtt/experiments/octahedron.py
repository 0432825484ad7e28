"""Experiment 4 of the paper: the octahedron moves two 309 g boxes onto another pile (Fig. 15).

The library ``octahedron`` (bottom face pinned on the floor, outer shell
holding its lengths) grasps with its two internal nodes g0 = (0.14, 0, 0.45)
and g1 = (−0.14, 0, 0.45), grasp axis ê = g0 → g1 = −x, at the paper's
12 N. The paper's sequence (:func:`vtt.control.sequences.octahedron_transfer`,
its timings) is, after moving to the start under pure length control:
grasp box 1; z +0.08 m in 10 s; y +0.5 m in 52 s; z −0.4 m in 42.5 s;
release; back to the second grasp; grasp box 2; z +0.1 m in 8.5 s;
y +0.5 m in 52.5 s; release.

The scene, the grasp and the sequence are the library task
``octahedron_transfer`` (:mod:`vtt.tasks.library`), built into the trial by
:func:`vtt.tasks.trials.grasp_trial`. The paper gives neither the box size
nor the piles. Its offsets close for this scene (all heights are of the
boxes' faces; the ground is at z = −0.04 m, under the node spheres):

- Boxes: two 0.20 m cubes of 309 g, silicone-padded like the cube of
  experiment 3 (:data:`vtt.sim.scene.PAD_FRICTION`): 12 N (6 N per node)
  holds the 3.0 N box with a margin of 4.
- Pile 1 at (0, 0): a 0.2 × 0.2 m pedestal with its top at
  :data:`PILE_1_TOP` = 0.15 m; box 2 on it (centre z 0.25), box 1 on box 2
  (centre z 0.45, between the grasp nodes of the library pose).
- Pile 2 at (0, 0.5): a pedestal with its top at :data:`PILE_2_TOP` =
  0.15 + 0.2 − 0.325 = 0.025 m.
- Box 1, lifted 0.08 and lowered 0.4, is released with its centre at
  0.45 + 0.08 − 0.4 = 0.13 m, its bottom 5 mm above pile 2; it drops 5 mm and
  rests with its top at 0.225 m.
- Box 2, grasped at z 0.25, lifted 0.1 and carried +0.5 in y, is released
  with its bottom at 0.25 m: 2.5 cm above box 1, onto which it drops.

The grasp nodes start opened by the task's ``opening`` (3 cm each side) at the
first grasp and close onto box 1 during the approach (the pure length-control
move "to the start"). After each release they open again during the settle
time before moving, so they never drag a released box, and they close onto box
2 over the last ``closing_time`` (10 s) of the return
(:func:`vtt.tasks.references.sequence_opening`). Opened, the node spheres
pass 3 cm beside the 0.2 m boxes. Over the whole workspace (y 0–0.5 m, grasp
centre z 0.13–0.53 m, opened or closed) the six members at g0 and g1 stay
between 0.68 m and 1.83 m, inside the 0.6–2.4 m stroke.

Metrics: ``success`` (box 1 on pile 2, box 2 on box 1, neither dropped in a
carry: a box whose centre left the grasp midpoint by more than half its size;
one that moved more than a quarter of it has ``slipped``, shown as a failure
note but still a success when it ends stacked), ``duration_s`` (the
sequence's time), ``rmse_force`` (grasp force through the load cells and
eq. (4) against 12 N while carrying), the largest slip of a carried box,
per-phase timing, saturation and faults. ``--quick``
runs only the first grasp and lift (box 1, 0.08 m).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from vtt.control.config import CONTROL_PERIOD
from vtt.control.grasp import grasp_axis, grasp_force, grasp_width
from vtt.control.sequences import (
    OCTAHEDRON_GRASP_FORCE,
    MoveBy,
    MoveToPose,
    Release,
    TaskSequence,
)
from vtt.core.recorder import Recording
from vtt.experiments import plots
from vtt.experiments.common import (
    Agreement,
    AgreementSection,
    JsonRecord,
    TrialParams,
    TrialResult,
    TrialSpec,
    snapshot_path,
)
from vtt.experiments.grasp_trial import GraspOutcome, GraspTrial, grasp_trial_runner, rmse
from vtt.experiments.markdown import fmt, ratio, section, table, verdict
from vtt.sim.backend import SimParams
from vtt.sim.scene import NODE_RADIUS, Scene
from vtt.tasks.library import find_task
from vtt.tasks.spec import GraspSequence, Task
from vtt.tasks.trials import as_trial, start_scene
from vtt.tasks.trials import grasp_trial as grasp_trial_of
from vtt.truss.library import GRASP_NODES
from vtt.truss.model import Truss
from vtt.truss.statics import node_forces
from vttmod.modes import STATUS_FAULTS, status_names

NAME = "octahedron"
CONFIGURATION = "octahedron"
CONTROLLERS = ("paper", "decoupled", "vtt-plus", "length")
SEED = 1

#: The transfer's library task (:mod:`vtt.tasks.library`): the scene (boxes, piles), the
#: grasp nodes, their opening around a box they do not hold and the paper's sequence.
TASK = find_task("octahedron_transfer")
_OBJECTS = {o.name: o for o in TASK.scene.objects}


def top(name: str) -> float:
    """Height of the top face of the task's scene object ``name`` [m]."""
    obj = _OBJECTS[name]
    assert obj.position is not None  # every object of the transfer has its place
    return obj.position[2] + 0.5 * obj.size[2]


#: Edge of the two boxes [m]: the paper gives only their mass (309 g); 0.2 m,
#: like the cube of experiment 3, fits between the grasp nodes of the library pose.
BOX_SIZE = _OBJECTS["box1"].size[0]

#: Pile 1 (where both boxes start) and pile 2 (the target), centres (x, y) [m].
PILE_1_XY = _OBJECTS["pile1"].position[:2]  # type: ignore[index]  # placed (see top)
PILE_2_XY = _OBJECTS["pile2"].position[:2]  # type: ignore[index]

#: Pedestal tops [m]. Pile 1's puts box 1 (on box 2) at the grasp nodes' height
#: (0.45 m); pile 2's is 0.325 m below pile 1's + one box, so the paper's
#: offsets land box 1 5 mm above it (see the module docstring).
PILE_1_TOP = top("pile1")
PILE_2_TOP = top("pile2")

#: A carried box has slipped when its centre moves this far from the grasp
#: midpoint [m] (a quarter of its size), and is dropped, out of the grasp, when
#: it moves farther than half its size (the nodes are then off its faces).
SLIP_DISTANCE = 0.05
DROP_DISTANCE = 0.5 * BOX_SIZE

#: A box ends "on" its support when its centre is within these tolerances [m]:
#: horizontally a quarter of the box, vertically 1 cm of the resting height.
PLACE_XY_TOLERANCE = 0.05
PLACE_Z_TOLERANCE = 0.01

#: --quick: the approach (closing onto box 1) is shortened to this [s].
QUICK_APPROACH_TIME = 2.0

#: The paper's run: about 4 min 50 s (docs/design.md).
PAPER_DURATION = 290.0

#: Fig. 15's snapshot times (0:00, 1:13, 1:52, 3:31, 4:23, 4:40 of about 4:50)
#: as fractions of the sequence.
SNAPSHOT_FRACTIONS = (0.0, 73 / 290, 112 / 290, 211 / 290, 263 / 290, 280 / 290)

BOXES = ("box1", "box2")

#: The grasp axis (g0 → g1).
GRASP_AXIS = (-1.0, 0.0, 0.0)


# --- the trial's task ---------------------------------------------------------------------
def grasp_centers() -> tuple[np.ndarray, np.ndarray]:
    """Where box 1 and box 2 start: the first and second grasp centres [m]."""
    return tuple(np.array(_OBJECTS[box].position) for box in BOXES)  # type: ignore[return-value]


def _sequence(quick: bool) -> TaskSequence:
    ref = TASK.reference
    assert isinstance(ref, GraspSequence)
    full = ref.sequence
    if not quick:
        return full
    approach, grasp, settle, lift = full.phases[:4]
    assert isinstance(approach, MoveToPose)
    shorter = replace(approach, duration=QUICK_APPROACH_TIME)
    return TaskSequence((shorter, grasp, settle, lift), None, "octahedron_first_lift")


def trial_task(spec: TrialSpec) -> Task:
    """The library transfer as the trial runs it (:func:`~vtt.tasks.trials.as_trial`: its
    controller and seed, the boxes' weight carried by ``vtt-plus``); quick: the first
    grasp and lift only, after a shortened approach."""
    return as_trial(TASK, spec.controller, spec.seed, sequence=_sequence(spec.params.quick))


def sequence(quick: bool = False) -> TaskSequence:
    """The paper's transfer for this scene (quick: the first grasp and lift only)."""
    return _sequence(quick)


def scene(sim: SimParams | None = None) -> Scene:
    """The octahedron opened around box 1, both boxes on pile 1, pile 2 beside it."""
    return start_scene(TASK, sim)


def contact_width() -> float:
    """Distance between the grasp-node centres touching a box [m]."""
    return grasp_width(BOX_SIZE, NODE_RADIUS)


def carried_box(seq: TaskSequence, index: int) -> str | None:
    """The box held during phase ``index``: box 1 until the first release, then box 2."""
    phase = seq.phases[index]
    if not isinstance(phase, MoveBy):
        return None
    releases = sum(isinstance(p, Release) for p in seq.phases[:index])
    return BOXES[min(releases, 1)]


def planned_outcome(seq: TaskSequence | None = None) -> dict[str, Any]:
    """Where the reference puts each box, followed exactly, without simulation.

    Each box moves with the grasp centre from its grasp to its release, then
    falls straight down onto whatever is under it (a pedestal or a box). Returns
    per box: the release centre [m], the drop [m] and what it lands on.
    """
    seq = seq or sequence()
    first, second = grasp_centers()
    supports = {"pile1": (PILE_1_XY, PILE_1_TOP), "pile2": (PILE_2_XY, PILE_2_TOP)}
    resting = {"box1": first.copy(), "box2": second.copy()}
    out: dict[str, Any] = {}
    releases = [i for i, p in enumerate(seq.phases) if isinstance(p, Release)]
    for box, i in zip(BOXES, releases, strict=False):
        center = seq.object_trajectory.position(float(seq.starts[i]))
        bottom = center[2] - 0.5 * BOX_SIZE
        under = []
        for name, (xy, top) in supports.items():
            if np.hypot(*(center[:2] - xy)) < 0.5 * BOX_SIZE and top <= bottom + 1e-9:
                under.append((top, name))
        for other, c in resting.items():
            top = c[2] + 0.5 * BOX_SIZE
            if other != box and np.hypot(*(center[:2] - c[:2])) < BOX_SIZE and top <= bottom + 1e-9:
                under.append((top, other))
        top, name = max(under) if under else (-math.inf, "nothing")
        resting[box] = np.array([center[0], center[1], top + 0.5 * BOX_SIZE])
        out[box] = {"release_center": center, "drop": bottom - top, "lands_on": name}
    return out


@dataclass(frozen=True)
class TransferParams(TrialParams):
    """A transfer: the whole sequence, or with ``quick`` the first grasp and lift only."""

    quick: bool = False


PARAMS = TransferParams


# --- metrics ---------------------------------------------------------------------------------
def measured_grasp_force(
    truss: Truss, signals: Mapping[str, np.ndarray], index: tuple[int, int], axis: np.ndarray
) -> np.ndarray:
    """Grasp force per tick [N] as the controller measures it: its own eq. (4) (``F_meas``
    of the grasp nodes, the controlled ones in order) where it computes one; in the
    length-control phases, where it does not (NaN), eq. (4) of the member load cells'
    readings at its forward-kinematics node positions."""
    a, b = index
    own = signals["F_meas"]
    out = grasp_force(own[:, 0], own[:, 1], axis)
    for k in np.flatnonzero(~np.isfinite(out)):
        forces, P = signals["force"][k], signals["node_positions"][k]
        F = node_forces(truss, forces, positions=P).reshape(-1, 3)
        out[k] = grasp_force(F[a], F[b], axis)
    return out


@dataclass(frozen=True)
class PhaseTiming(JsonRecord):
    """One phase of the sequence: its kind, start and duration [s]."""

    kind: str
    start_s: float
    duration_s: float


@dataclass(frozen=True)
class TransferMetrics(JsonRecord):
    """The metrics of one transfer (see the module docstring).

    Attributes:
        success: Box 1 on pile 2, box 2 on box 1, neither dropped in a carry (quick:
            box 1 not dropped).
        placed: Per box, whether it ended where the sequence puts it.
        dropped, slipped: Boxes that left the grasp, or slipped in it, during a carry.
        duration_s: The sequence's time [s]; run_time_s: the run's [s].
        rmse_force: Grasp force (load cells, eq. 4) against 12 N while carrying [N].
        max_slip: Largest slip of a carried box from the grasp midpoint [m].
        final_positions: Per box, its centre at the end [m].
        phases: Each phase's kind and timing.
        saturated_fraction: Fraction of ticks with a member at its force limit.
        faults: Latched fault bits the modules raised (names).
        invalid_ticks: Ticks whose input the controller rejected.
    """

    success: bool
    placed: dict[str, bool]
    dropped: tuple[str, ...]
    slipped: tuple[str, ...]
    duration_s: float
    run_time_s: float
    rmse_force: float
    max_slip: float
    final_positions: dict[str, list[float]]
    phases: tuple[PhaseTiming, ...]
    saturated_fraction: float
    faults: tuple[str, ...]
    invalid_ticks: int


def trial_metrics(
    signals: Mapping[str, np.ndarray], seq: TaskSequence, truss: Truss, index, axis
) -> TransferMetrics:
    """Success, timing, grasp force while carrying, slips (see the module docstring)."""
    t = signals["time"]
    phases = np.array([seq.phase_at(float(x))[0] for x in t])
    a, b = index
    true_mid = 0.5 * (signals["true_node_positions"][:, a] + signals["true_node_positions"][:, b])
    carried = np.array([carried_box(seq, int(p)) or "" for p in phases])
    slips = []
    dropped, slipped = [], []
    for box in BOXES:
        mask = carried == box
        if not mask.any():
            continue
        slip = np.linalg.norm(signals[f"box_{box}_position"][mask] - true_mid[mask], axis=1)
        slips.append(float(slip.max()))
        if slip.max() > DROP_DISTANCE:
            dropped.append(box)
        elif slip.max() > SLIP_DISTANCE:
            slipped.append(box)
    force = measured_grasp_force(truss, signals, index, axis)
    force_errors = force[(carried != "") & np.isfinite(force)] - OCTAHEDRON_GRASP_FORCE
    final = {box: signals[f"box_{box}_position"][-1] for box in BOXES}
    box1_goal = np.array([*PILE_2_XY, PILE_2_TOP + 0.5 * BOX_SIZE])
    box2_goal = final["box1"] + np.array([0.0, 0.0, BOX_SIZE])
    placed = {
        "box1": _placed(final["box1"], box1_goal),
        "box2": _placed(final["box2"], box2_goal),
    }
    status = np.bitwise_or.reduce(signals["status"].astype(np.int64), axis=None)
    return TransferMetrics(
        success=bool(all(placed.values()) and not dropped and len(slips) == 2),
        placed=placed,
        dropped=tuple(dropped),
        slipped=tuple(slipped),
        duration_s=float(seq.duration),
        run_time_s=float(t[-1] - t[0] + CONTROL_PERIOD),
        rmse_force=float(rmse(force_errors)),
        max_slip=max(slips) if slips else math.nan,
        final_positions={box: [float(v) for v in p] for box, p in final.items()},
        phases=tuple(
            PhaseTiming(p.kind, float(seq.starts[i]), float(seq.durations[i]))
            for i, p in enumerate(seq.phases)
        ),
        saturated_fraction=float(np.mean(signals["saturated"].any(axis=1))),
        faults=tuple(status_names(int(status) & STATUS_FAULTS)),
        invalid_ticks=int(np.count_nonzero(~signals["cmd_valid"].astype(bool))),
    )


def _placed(position: np.ndarray, goal: np.ndarray) -> bool:
    return bool(
        np.hypot(*(position[:2] - goal[:2])) <= PLACE_XY_TOLERANCE
        and abs(position[2] - goal[2]) <= PLACE_Z_TOLERANCE
    )


# --- the experiment's interface --------------------------------------------------------------
def trials(quick: bool, controllers: Sequence[str]) -> list[TrialSpec]:
    """One transfer per controller (quick: the first grasp and lift)."""
    return [
        TrialSpec(NAME, f"transfer/{c}/seed{SEED}", c, SEED, TransferParams(bool(quick)))
        for c in controllers
        if c in CONTROLLERS
    ]


def simulated_seconds(spec: TrialSpec) -> float:
    """Simulated time of a transfer [s] (for scheduling and the time-left estimate)."""
    return float(sequence(spec.params.quick).duration)


def grasp_trial(spec: TrialSpec, sim: SimParams | None = None) -> GraspTrial:
    """The transfer ``spec`` as a :class:`GraspTrial`, from its library task
    (:func:`trial_task`), with Fig. 15's snapshots unless quick."""
    trial = grasp_trial_of(trial_task(spec), sim)
    if spec.params.quick:
        return trial
    times = tuple(f * trial.duration for f in SNAPSHOT_FRACTIONS)
    return replace(trial, snapshot_times=times)


def outcome_metrics(outcome: GraspOutcome) -> TransferMetrics:
    """The transfer's metrics (:func:`trial_metrics`); quick: success is not dropping."""
    trial = outcome.trial
    signals = outcome.recording.signals
    seq = sequence(outcome.spec.params.quick)
    values = trial_metrics(signals, seq, trial.scene.truss, trial.grasp_indices, trial.axis)
    if outcome.spec.params.quick:  # the first lift only: nothing to stack
        return replace(values, success=not values.dropped)
    return values


def outcome_failure(values: TransferMetrics, outcome: GraspOutcome) -> str | None:
    """A box dropped, not stacked, a module fault or a slip; None for a clean transfer."""
    if values.dropped:
        return f"dropped {', '.join(values.dropped)} during a carry"
    if not values.success:
        wrong = [b for b, ok in values.placed.items() if not ok]
        return f"not stacked: {', '.join(wrong)} not where the sequence puts it"
    if values.faults:
        return f"module faults: {', '.join(values.faults)}"
    if values.slipped:
        return (
            f"stacked, but {', '.join(values.slipped)} slipped "
            f"{values.max_slip * 100:.1f} cm in the grasp during a carry"
        )
    return None


#: Run the transfer on a backend from a factory and save its recording.
run_trial = grasp_trial_runner(grasp_trial, outcome_metrics, outcome_failure)


@dataclass(frozen=True)
class TransferCell(JsonRecord):
    """One controller's transfer in the summary: its metrics (:class:`TransferMetrics`;
    the defaults where a failed trial has none), the paper's time and grasp force, whether
    it was the quick run and its failure."""

    success: bool
    duration_s: float
    paper_duration_s: float
    rmse_force: float
    grasp_force: float
    max_slip: float
    placed: dict[str, bool]
    dropped: list[str]
    slipped: list[str]
    final_positions: dict[str, list[float]]
    phases: list[dict[str, Any]]
    saturated_fraction: float
    faults: list[str]
    quick: bool
    failure: str | None


@dataclass(frozen=True)
class ByController(JsonRecord, Mapping[str, TransferCell]):
    """The experiment's summary: controller -> :class:`TransferCell`, written as that
    mapping (``to_json``)."""

    cells: dict[str, TransferCell]

    def __getitem__(self, controller: str) -> TransferCell:
        return self.cells[controller]

    def __iter__(self) -> Iterator[str]:
        return iter(self.cells)

    def __len__(self) -> int:
        return len(self.cells)

    def to_json(self) -> dict[str, Any]:
        return {c: cell.to_json() for c, cell in self.cells.items()}


def summarize(results: list[TrialResult]) -> ByController:
    """Per controller its transfer (:class:`TransferCell`)."""
    out: dict[str, TransferCell] = {}
    for r in results:
        if r.spec.experiment != NAME:
            continue
        m = r.metrics
        out[r.spec.controller] = TransferCell(
            success=bool(m.get("success", False)),
            duration_s=m.get("duration_s", math.nan),
            paper_duration_s=PAPER_DURATION,
            rmse_force=m.get("rmse_force", math.nan),
            grasp_force=OCTAHEDRON_GRASP_FORCE,
            max_slip=m.get("max_slip", math.nan),
            placed=m.get("placed", {}),
            dropped=m.get("dropped", []),
            slipped=m.get("slipped", []),
            final_positions=m.get("final_positions", {}),
            phases=m.get("phases", []),
            saturated_fraction=m.get("saturated_fraction", math.nan),
            faults=m.get("faults", []),
            quick=r.spec.params.quick,
            failure=r.failure,
        )
    return ByController(out)


def figures(
    results: list[TrialResult], summary: ByController, out_dir: Path
) -> list[tuple[str, Path]]:
    """Box heights and grasp force against time per controller, and Fig. 15's snapshots
    (of the first controller that kept them); paths relative to ``out_dir``."""
    out_dir = Path(out_dir)
    out: list[tuple[str, Path]] = []
    truss = scene().truss
    nodes = (truss.node_index(GRASP_NODES[CONFIGURATION][0]),
             truss.node_index(GRASP_NODES[CONFIGURATION][1]))  # fmt: skip
    axis = grasp_axis(truss.positions[nodes[0]], truss.positions[nodes[1]])
    snapshots_done = False
    for r in sorted(results, key=lambda r: CONTROLLERS.index(r.spec.controller)):
        if r.recording is None or not (out_dir / r.recording).exists():
            continue
        rel = Path(plots.FIGURE_DIR) / f"octahedron_{r.spec.controller}.png"
        title = f"Experiment 4: box heights and grasp force, controller {r.spec.controller}"
        recording = Recording.load(out_dir / r.recording)
        force = measured_grasp_force(truss, recording.signals, nodes, axis)
        plots.transfer_figure(
            recording, BOXES, nodes, force, OCTAHEDRON_GRASP_FORCE, title, out_dir / rel
        )
        out.append((title, rel))
        states_file = out_dir / snapshot_path(r.spec)
        if snapshots_done or not states_file.exists():
            continue
        captions = [
            f"Fig. 15 ({'abcdef'[k]}): {r.spec.controller}, {fraction:.0%} of the sequence"
            for k, fraction in enumerate(SNAPSHOT_FRACTIONS)
        ]
        name = f"octahedron_snapshot_{r.spec.controller}"
        out += plots.snapshot_figures(scene, states_file, out_dir, name, captions)
        snapshots_done = True
    return out


def report_section(summary: ByController, figures: list[tuple[str, Path]]) -> str:
    """Markdown: success, time and grasp force per controller, and the figures."""
    parts = [
        "## Experiment 4: octahedron two-box transfer (Fig. 15)",
        "",
        "Scene (the paper gives no sizes): 0.2 m boxes of 309 g; pile 1 a pedestal with its top "
        f"at {PILE_1_TOP:.3f} m carrying box 2 and box 1; pile 2 a pedestal 0.5 m away in +y "
        f"with its top at {PILE_2_TOP:.3f} m, so the paper's offsets land box 1 5 mm above it and "
        "box 2 2.5 cm above box 1. The grasp nodes open 3 cm each side around a box they do not "
        "hold.",
        "",
    ]
    rows = [
        [controller,
         ("yes" if c.success else "**no**") + (" (quick: first lift)" if c.quick else ""),
         f"{c.duration_s:.1f}", f"{c.rmse_force:.2f}", f"{c.max_slip * 100:.1f}",
         c.failure or ""]
        for controller in CONTROLLERS
        if (c := summary.get(controller)) is not None
    ]  # fmt: skip
    header = ["controller", "success", "time [s] (paper ≈ 290)", "grasp force RMSE vs 12 N [N]",
              "largest slip [cm]", "failure"]  # fmt: skip
    return section([*parts, *table(header, rows)], figures)


def comparison_columns(summary: ByController, controller: str) -> list[tuple[str, str]]:
    """Transfer success and the sequence's time [s]."""
    cell = summary.get(controller)
    return [
        ("octahedron ok", fmt(cell.success) if cell else "-"),
        ("octahedron time [s]", fmt(cell.duration_s, 1) if cell else "-"),
    ]


def comparison_notes(summary: ByController) -> list[str]:
    return ["Octahedron (experiment 4): transfer success and the sequence's time.", ""]


#: Why the sequence's time agrees whatever the physics.
DURATION_BY_CONSTRUCTION = "the time is the planned sequence's, not a measurement"


def agreement(summary: ByController) -> AgreementSection:
    """The transfer succeeded in the paper (both boxes stacked), in about 4 min 50 s."""
    cell = summary.get("paper")
    if cell is None:
        return AgreementSection()
    rows = [Agreement("both boxes end stacked on the target pile, none dropped (controller "
                      "paper)", "yes", fmt(cell.success), cell.success)]  # fmt: skip
    r = ratio(cell.duration_s, cell.paper_duration_s)
    if cell.quick:
        claim = "time taken [s] (the sequence is shortened in --quick: not compared)"
        rows.append(Agreement(claim, cell.paper_duration_s, cell.duration_s, None))
    elif r is not None:
        rows.append(Agreement(f"time taken [s] ({verdict(r)})", cell.paper_duration_s,
                              cell.duration_s, verdict(r).startswith("within"),
                              DURATION_BY_CONSTRUCTION))  # fmt: skip
    return AgreementSection(tuple(rows))
