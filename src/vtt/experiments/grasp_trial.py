"""One grasp trial, whatever the experiment: the template both grasp experiments call.

A :class:`GraspTrial` says everything about a two-node grasp trial: the scene,
the grasp nodes, the controller and its configuration, the reference over
time, when objects are taken away (:class:`RemoveObject`), when the carried
object counts as dropped (:class:`DropWatch`) and when to keep snapshots of the
scene. A task file describes the same thing. :func:`run_grasp_trial` runs it
on any backend from a factory, saves the recording and the snapshots, and asks
the experiment's two hooks for the metrics and the failure.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vtt.control.config import CONTROL_PERIOD, K_INT, ControllerConfig
from vtt.control.grasp import grasp_axis
from vtt.control.hybrid import TrussController
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.recorder import Recording
from vtt.experiments.backends import BackendFactory
from vtt.experiments.common import (
    SIM,
    TrialResult,
    TrialSpec,
    recording_path,
    snapshot_path,
    supervised_run,
    trial_faults,
    trial_metadata,
)
from vtt.sim.backend import SimParams
from vtt.sim.scene import Scene
from vtt.truss.model import Truss


@dataclass(frozen=True)
class RemoveObject:
    """Take object ``name`` away at trial time ``time`` [s] (a stand under a handed-over
    object)."""

    name: str
    time: float


@dataclass(frozen=True)
class DropWatch:
    """The trial ends, dropped, once the true centre of ``name`` is farther than
    ``distance`` [m] from the true midpoint of the grasp nodes, from time ``after`` [s]."""

    name: str
    distance: float
    after: float = 0.0


@dataclass(frozen=True)
class GraspTrial:
    """A two-node grasp trial, fully described.

    Attributes:
        scene: The robot and the objects around it.
        grasp_nodes: The two grasping nodes (g1, g2; the grasp axis runs g1 → g2).
        controller: Controller name (``vtt.control.registry``).
        config: Its configuration (:func:`grasp_controller_config`).
        reference: The controller's reference at trial time t [s].
        duration: How long the trial runs [s].
        removals: Objects taken away during the trial.
        drop: When the trial ends as dropped, or None.
        snapshot_times: Trial times [s] at which the scene's state is kept for figures.
        metadata: Extra metadata of the saved run (JSON-able).
        motion_start: When the motion starts [s] (after the squeeze and its settle).
        object_center: The grasped object's centre reference at an array of trial
            times [s] [m], for the metrics (None if the trial does not say).
    """

    scene: Scene
    grasp_nodes: tuple[str, str]
    controller: str
    config: ControllerConfig
    reference: Callable[[float], Reference]
    duration: float
    removals: tuple[RemoveObject, ...] = ()
    drop: DropWatch | None = None
    snapshot_times: tuple[float, ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)
    motion_start: float = 0.0
    object_center: Callable[[Any], np.ndarray] | None = None

    @property
    def grasp_indices(self) -> tuple[int, int]:
        truss = self.scene.truss
        return truss.node_index(self.grasp_nodes[0]), truss.node_index(self.grasp_nodes[1])

    @property
    def axis(self) -> np.ndarray:
        """The grasp axis at the start, unit vector g1 → g2."""
        a, b = self.grasp_indices
        positions = self.scene.truss.positions
        return grasp_axis(positions[a], positions[b])


@dataclass
class GraspOutcome:
    """What running a :class:`GraspTrial` gave, for the experiment's hooks.

    Attributes:
        spec: The trial's spec.
        trial: The trial.
        recording: Every signal of the run.
        dropped_at: Trial time [s] at which the object was found dropped, or None.
    """

    spec: TrialSpec
    trial: GraspTrial
    recording: Recording
    dropped_at: float | None


#: An experiment's hooks: its trial from a spec, the typed metrics of an outcome, the
#: failure they show (None for a good trial).
TrialHook = Callable[[TrialSpec, SimParams], GraspTrial]
MetricsHook = Callable[[GraspOutcome], Any]
FailureHook = Callable[[Any, GraspOutcome], "str | None"]


def grasp_controller_config(name: str, nodes: Sequence[str], axis: Sequence[float]):
    """Configuration of controller ``name`` for a two-node grasp along ``axis``.

    ``decoupled``: position across the grasp axis, force along it (the classic
    selection S = I − ê êᵀ). ``vtt-plus``: its integral action acts across the
    grasp axis only. Along the axis the squeeze is the task: an integral of the
    nodes' position errors there would wind up against the squeeze (the object
    turns a little in the grasp, the nodes close by a few millimetres, the
    integral pushes them apart) and trade force error for position error.
    """
    e = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    across = np.eye(3) - np.outer(e, e)
    if name == "decoupled":
        return ControllerConfig(tuple(nodes), position_axes={n: across for n in nodes})
    if name == "vtt-plus":
        return ControllerConfig(tuple(nodes), k_int=K_INT * across)
    return ControllerConfig(tuple(nodes))


def carried_mass(controller: str, mass: float) -> float:
    """Mass of the object the controller's F_des carries [kg]: ``mass`` for ``vtt-plus``
    (the object's weight as a feed-forward, half per node, so it does not have to sag
    ``m g / (2 k_pos)`` before eq. (6) lifts it), 0 for the others (the paper's F_des,
    the squeeze only)."""
    return float(mass) if controller == "vtt-plus" else 0.0


def rmse(error: np.ndarray) -> np.ndarray:
    """Root mean square over the first axis (time) of an error signal, per column
    (NaN for no samples)."""
    error = np.asarray(error, dtype=float)
    if not error.shape[0]:
        return np.full(error.shape[1:], np.nan)
    return np.sqrt(np.mean(error**2, axis=0))


def grasp_trial_runner(
    trial_of: TrialHook, metrics: MetricsHook, failure: FailureHook
) -> Callable[..., TrialResult]:
    """An experiment's ``run_trial`` from its three hooks (see :func:`run_grasp_trial`)."""

    def run_trial(
        spec: TrialSpec, sim: SimParams, out_dir: Path, make_backend: BackendFactory = SIM
    ) -> TrialResult:
        """Run the grasp trial ``spec`` on a backend from ``make_backend``; save its run."""
        trial = trial_of(spec, sim)
        return run_grasp_trial(spec, trial, sim, out_dir, make_backend, metrics, failure)

    return run_trial


def grasp_controller(
    name: str, truss: Truss, config: ControllerConfig, grasp_nodes: tuple[str, str] | None,
    load_cell_nodes: Mapping[str, str] | None = None,
) -> TrussController:  # fmt: skip
    """Controller ``name`` for ``truss`` in the task's start pose, of a grasp of
    ``grasp_nodes`` (None: no grasp): ``length`` also takes the grasp nodes (its squeeze);
    ``load_cell_nodes``: the backend's record of where the load cells sit."""
    options = {"grasp_nodes": grasp_nodes} if name == "length" and grasp_nodes else {}
    return make_controller(name, truss, config, load_cell_nodes, **options)


def run_grasp_trial(
    spec: TrialSpec,
    trial: GraspTrial,
    sim: SimParams,
    out_dir: Path,
    make_backend: BackendFactory,
    metrics: MetricsHook,
    failure: FailureHook,
) -> TrialResult:
    """Run ``trial`` on a backend from ``make_backend``, save its recording (and snapshots)
    under ``out_dir``, and return the result with the hooks' ``metrics`` and ``failure``."""
    removals = sorted(trial.removals, key=lambda r: r.time)
    a, b = trial.grasp_indices
    states: list[np.ndarray] = []
    dropped: list[float] = []
    with make_backend(trial.scene, sim, spec.seed) as backend:
        controller = grasp_controller(
            trial.controller, trial.scene.truss, trial.config, trial.grasp_nodes,
            backend.load_cell_nodes(),
        )  # fmt: skip
        scene = backend.scene

        def on_tick(t: float, obs, cmd) -> bool:
            while removals and t + 1e-9 >= removals[0].time:
                scene.remove_object(removals.pop(0).name)
            times = trial.snapshot_times
            if len(states) < len(times) and t + 1e-9 >= times[len(states)]:
                states.append(scene.snapshot())
            watch = trial.drop
            if watch is not None and t >= watch.after:
                nodes = scene.node_positions()
                mid = 0.5 * (nodes[a] + nodes[b])
                if np.linalg.norm(scene.object_position(watch.name) - mid) > watch.distance:
                    dropped.append(t)
                    return True
            return False

        recording = supervised_run(
            controller,
            backend,
            trial.scene.truss,
            trial.reference,
            trial.duration + CONTROL_PERIOD,
            trial_metadata(spec, sim) | dict(trial.metadata),
            on_tick,
        )
    path = recording_path(spec)
    recording.save(Path(out_dir) / path)
    if trial.snapshot_times:
        np.save(Path(out_dir) / snapshot_path(spec), np.array(states))
    outcome = GraspOutcome(spec, trial, recording, dropped[0] if dropped else None)
    values = metrics(outcome)
    faults = trial_faults(recording)
    return TrialResult(spec, values.to_json(), path, failure(values, outcome), faults=faults)
