"""A grasp task as the experiments' grasp trial (:class:`vtt.experiments.grasp_trial.GraspTrial`).

The paper's grasp experiment and a lab's own grasp task are then one definition:
the task's scene, controller, reference and duration, the stand taken away when
the motion starts and the object watched for a drop from then on.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vtt.experiments.grasp_trial import DropWatch, GraspTrial, RemoveObject
from vtt.tasks.preflight import controller_config, preflight, run_duration, task_truss
from vtt.tasks.references import plan
from vtt.tasks.scene import task_scene, twin_params
from vtt.tasks.spec import GraspMotion, GraspSequence, Task, TaskError

#: The object has left the grasp when its centre is this far from the grasp midpoint [m]:
#: half the paper's 20 cm cube (the grasp experiment's drop distance).
DROP_DISTANCE = 0.10


def grasp_trial(task: Task, metadata: Mapping[str, Any] | None = None) -> GraspTrial:
    """The grasp trial of ``task`` (a ``grasp`` or ``grasp_sequence`` reference), checked
    by the pre-flight first."""
    ref = task.reference
    if not isinstance(ref, (GraspMotion, GraspSequence)):
        raise TaskError(f"task '{task.name}' is no grasp (its reference is {ref.kind})")
    truss = task_truss(task)
    preflight(task, truss)
    config = controller_config(task)
    assert config is not None  # a grasp has a controller (the pre-flight checked it)
    the_plan = plan(task, truss)
    carried = [o.name for o in task.scene.objects if not o.static and o.position is None]
    start = the_plan.motion_start
    return GraspTrial(
        task_scene(task, truss, twin_params(task)),
        (ref.nodes[0], ref.nodes[1]),
        task.controller.name,
        config,
        the_plan.reference,  # type: ignore[arg-type]  # a grasp's reference is never None
        run_duration(task, the_plan),
        removals=tuple(RemoveObject(e.remove, e.time) for e in the_plan.events),
        drop=DropWatch(carried[0], DROP_DISTANCE, start) if carried else None,
        metadata={"task": task.name, "motion_start": start, **(metadata or {})},
    )
