"""A grasp task as the experiments' grasp trial (:class:`vtt.experiments.grasp_trial.GraspTrial`).

The paper's grasp experiments and a lab's own grasp task are then one definition:
the task's scene (in its start pose), controller, reference and duration, the
stand taken away when the motion starts and the object watched for a drop from
then on. The experiments build their trials from the library's tasks through
:func:`grasp_trial`, changing only what a trial varies (controller, seed, motion
time, the carried mass).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from vtt.core.recorder import Recording
from vtt.core.runner import Controller
from vtt.core.signals import ModuleSettings
from vtt.experiments.backends import BackendFactory
from vtt.experiments.common import SIM, supervised_run
from vtt.experiments.grasp_trial import (
    DropWatch,
    GraspTrial,
    RemoveObject,
    carried_mass,
    grasp_controller,
)
from vtt.sim.backend import SimParams
from vtt.sim.scene import Scene
from vtt.tasks.preflight import controller_config, preflight, run_duration, task_truss
from vtt.tasks.references import Plan, plan, start_truss
from vtt.tasks.scene import task_scene, twin_params
from vtt.tasks.spec import (
    ControllerSpec,
    GraspMotion,
    GraspSequence,
    SceneObject,
    Task,
    TaskError,
)
from vtt.truss.model import Truss

#: The object has left the grasp when its centre is this far from the grasp midpoint [m]:
#: half the paper's 20 cm cube (the grasp experiment's drop distance).
DROP_DISTANCE = 0.10


def carried_objects(task: Task) -> tuple[SceneObject, ...]:
    """The free objects that start between the grasp nodes (no position of their own)."""
    return tuple(o for o in task.scene.objects if not o.static and o.position is None)


def carried_object_mass(task: Task) -> float:
    """Mass of what a grasp task carries [kg]: that of its free objects (one mass, the
    reference's one ``carry_mass``)."""
    masses = {o.mass for o in task.scene.objects if not o.static}
    if len(masses) != 1:
        raise TaskError(f"task '{task.name}': its free objects have masses {sorted(masses)}")
    return masses.pop()


def as_trial(task: Task, controller: str, seed: int, **reference_changes: Any) -> Task:
    """``task`` as one trial of an experiment runs it: controller ``controller`` with the
    settings the reference implies (:func:`~vtt.tasks.preflight.controller_config`), the
    twin's ``seed``, for a grasp the mass the controller carries
    (:func:`~vtt.experiments.grasp_trial.carried_mass`), and ``reference_changes`` made to
    the reference (a ramp's target, a shorter sequence)."""
    ref = task.reference
    if isinstance(ref, (GraspMotion, GraspSequence)):
        mass = carried_mass(controller, carried_object_mass(task))
        reference_changes = {"carry_mass": mass, **reference_changes}
    return replace(
        task,
        reference=replace(ref, **reference_changes),
        controller=ControllerSpec(controller),
        twin=replace(task.twin, seed=seed),
    )


def start_scene(task: Task, sim: SimParams | None = None) -> Scene:
    """The scene of ``task`` in its start pose, with the twin ``sim`` (default the task's)."""
    return task_scene(task, task_truss(task), twin_params(task) if sim is None else sim)


def task_controller(
    task: Task, truss: Truss, the_plan: Plan, load_cell_nodes: Mapping[str, str] | None = None
) -> Controller:
    """The controller that runs ``task`` (on ``truss``, its file's pose; ``the_plan`` its
    plan), as every run builds it: the plan's member controller, or the task's controller
    and configuration for the truss in the task's start pose
    (:func:`~vtt.tasks.references.start_truss`: a grasp sequence's opened grasp);
    ``load_cell_nodes``: the backend's record of where the load cells sit."""
    if the_plan.member_controller is not None:
        return with_modules(the_plan.member_controller, task.module_settings)
    config = controller_config(task, truss)
    assert config is not None  # a task without a member controller has a controller
    ref = task.reference
    grasp = (ref.nodes[0], ref.nodes[1]) if isinstance(ref, (GraspMotion, GraspSequence)) else None
    controller = grasp_controller(
        task.controller.name, start_truss(task, truss), config, grasp, load_cell_nodes
    )
    return with_modules(controller, task.module_settings)


class _WithModules:
    """A controller whose module settings have the task's over its own."""

    def __init__(self, inner: Controller, settings: ModuleSettings) -> None:
        self.inner, self.settings = inner, settings
        self.step = inner.step
        self.diagnostics_template = inner.diagnostics_template

    def module_settings(self) -> ModuleSettings:
        return self.inner.module_settings().merged(self.settings)


def with_modules(controller: Controller, settings: ModuleSettings) -> Controller:
    """``controller``, asking for ``settings`` (given fields) over its own module settings."""
    return _WithModules(controller, settings) if settings.given() else controller


def run_task_trial(
    task: Task, sim: SimParams, seed: int, metadata: Mapping[str, Any] | None = None,
    make_backend: BackendFactory = SIM,
) -> Recording:  # fmt: skip
    """Run ``task`` (a task without scene events: a ramp, a hold, a motion) as an
    experiment's trial: its controller (or its direct member command), its scene on a
    backend from ``make_backend`` with the twin ``sim`` and ``seed``, its reference for its
    duration, through the supervised runner (:func:`~vtt.experiments.common.supervised_run`)."""
    truss = task_truss(task)
    the_plan = plan(task, truss)
    duration = run_duration(task, the_plan)
    with make_backend(task_scene(task, truss, sim), sim, seed) as backend:
        controller = task_controller(task, truss, the_plan, backend.load_cell_nodes())
        return supervised_run(controller, backend, truss, the_plan.reference, duration, metadata)


def grasp_trial(
    task: Task, sim: SimParams | None = None, metadata: Mapping[str, Any] | None = None
) -> GraspTrial:
    """The grasp trial of ``task`` (a ``grasp`` or ``grasp_sequence`` reference), checked
    by the pre-flight first; ``sim``: the twin's parameters (default the task's)."""
    ref = task.reference
    if not isinstance(ref, (GraspMotion, GraspSequence)):
        raise TaskError(f"task '{task.name}' is no grasp (its reference is {ref.kind})")
    truss = task_truss(task)
    preflight(task, truss)
    config = controller_config(task, truss)
    assert config is not None  # a grasp has a controller (the pre-flight checked it)
    the_plan = plan(task, truss)
    carried = carried_objects(task)
    start = the_plan.motion_start
    return GraspTrial(
        task_scene(task, truss, twin_params(task) if sim is None else sim),
        (ref.nodes[0], ref.nodes[1]),
        task.controller.name,
        config,
        the_plan.reference,  # type: ignore[arg-type]  # a grasp's reference is never None
        run_duration(task, the_plan),
        removals=tuple(RemoveObject(e.remove, e.time) for e in the_plan.events if e.remove),
        drop=DropWatch(carried[0].name, DROP_DISTANCE, start) if carried else None,
        metadata={"task": task.name, "motion_start": start, **(metadata or {})},
        motion_start=start,
        object_center=the_plan.object_center,
    )
