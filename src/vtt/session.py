"""Running a task on a backend by name: pre-flight, the core runner under the supervisor, the log.

An interface, like the CLI above it: it opens the backend a user names (``sim``,
``emulator``, a robot file) and applies the task's scripted faults, which no
task or experiment may do itself. :func:`run_task` checks the task
(:func:`vtt.tasks.preflight.preflight`), builds its scene, backend and
controller, refuses to start when the modules are not at the task's start pose
(:func:`vtt.tasks.preflight.check_start`), and runs it through
:func:`vtt.core.runner.run` with a :class:`~vtt.core.supervisor.Supervisor`:
scene events and scripted faults applied when due, a progress line, the MCAP
log streamed as a row sink. A stop request (Ctrl-C, SIGTERM:
:class:`StopRequest`) ends the run at the next tick; whatever ends it, every
module is put in hold and the log is closed.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np

from vtt.backends.factory import robot_backend
from vtt.control.config import CONTROL_PERIOD
from vtt.control.grasp import grasp_axis, grasp_force
from vtt.core.backend import Backend, SceneControl
from vtt.core.recorder import Column, Recording, RowSink
from vtt.core.runlog import LogLayout, RunLog
from vtt.core.runner import Controller, run
from vtt.core.signals import Command, MemberCommand, ModuleState, Observation
from vtt.core.supervisor import FaultEvent, Supervisor
from vtt.errors import BackendError
from vtt.experiments.backends import BACKENDS, BackendFactory
from vtt.sim.backend import SimParams
from vtt.sim.scene import Scene
from vtt.tasks.preflight import (
    check_start,
    preflight,
    run_duration,
    task_truss,
)
from vtt.tasks.references import Plan, plan
from vtt.tasks.rolling import roll_metrics
from vtt.tasks.scene import task_scene, twin_params
from vtt.tasks.spec import (
    GraspMotion,
    GraspSequence,
    MemberForceRamp,
    NodeForceRamp,
    RollReference,
    Task,
)
from vtt.tasks.trials import task_controller
from vtt.truss.kinematics import lengths_from_positions
from vttmod.modes import MODE_HOLD, STATUS_WATCHDOG

#: A carried object is held while its centre stays this close to the grasp midpoint
#: [m]: a quarter of the paper's 20 cm cube (the grasp experiment's threshold).
HELD_DISTANCE = 0.05

#: The ROS 2 type of the supervisor's faults on ``/diagnostics``.
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"

#: Wall time between progress lines [s].
PROGRESS_PERIOD = 1.0

#: Longest time the modules get to answer a hold before the run [s]: fifteen report
#: periods (the hold's way out, the state's way back, a few lost frames).
WAKE_TIMEOUT = 0.3

#: Control periods of hold a robot gets before the run at least: the hold's way to the
#: modules and their next state's way back (report period 20 ms, radio and serial).
WAKE_PERIODS = 3


@dataclass
class StopRequest:
    """Set by a signal handler; the loop stops at the next tick."""

    requested: bool = False
    reason: str = ""

    def __call__(self, reason: str) -> None:
        self.requested, self.reason = True, reason


class RunHooks(RowSink, Protocol):
    """Outside inputs and outputs of a run (the ROS 2 node): it stands between the task's
    controller and the runner (to change the reference, or hold every module), and gets
    every row as a sink."""

    def controller(self, inner: Controller) -> Controller:
        """The controller the runner drives, around the task's ``inner`` one."""
        ...


@dataclass
class RunResult:
    """What a run gave.

    Attributes:
        task: The task's name.
        backend: The backend's name.
        ok: True when the task ran to its end without a fault and was not stopped.
        duration_s: Backend time run [s].
        wall_s: Wall time of the loop [s].
        faults: The supervisor's faults, in order.
        log: The log written, or None.
        metrics: Task-specific numbers.
        stopped: Why the run was stopped from outside (a signal), or "".
        recording: Every signal of the run.
    """

    task: str
    backend: str
    ok: bool
    duration_s: float
    wall_s: float
    faults: list[FaultEvent]
    log: Path | None
    metrics: dict[str, Any]
    stopped: str = ""
    recording: Recording | None = field(default=None, repr=False)

    def summary(self) -> dict[str, Any]:
        """The ``--json`` summary object (NaN and infinite numbers as null)."""
        return _json_ready(
            {
                "ok": self.ok,
                "task": self.task,
                "backend": self.backend,
                "duration_s": self.duration_s,
                "wall_s": self.wall_s,
                "faults": [f.to_json() for f in self.faults],
                "log": None if self.log is None else str(self.log),
                "metrics": self.metrics,
                "stopped": self.stopped or None,
            }
        )


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def make_backend(kind: str, scene: Scene, params: SimParams, seed: int, port: str | None):
    """The backend ``kind``: ``sim``, ``emulator`` (:class:`BackendFactory`) or a robot file."""
    if kind in BACKENDS:
        return BackendFactory(kind)(scene, params, seed)
    return robot_backend(kind, port, scene.truss.member_names)


class _LogWithResult:
    """The run's MCAP log as the runner's sink, closed with the run's result (its faults)."""

    def __init__(self, log: RunLog, supervisor: Supervisor) -> None:
        self.log, self.supervisor = log, supervisor

    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None:
        self.log.open(columns, metadata)

    def write(self, row: Mapping[str, Any]) -> None:
        self.log.write(row)

    def close(self) -> None:
        self.log.close({"faults": [f.to_json() for f in self.supervisor.faults]})


def run_task(
    task: Task,
    backend: str = "sim",
    *,
    port: str | None = None,
    duration: float | None = None,
    log: str | Path | None = None,
    stop: StopRequest | None = None,
    progress: TextIO | None = None,
    on_fault: Callable[[FaultEvent], None] | None = None,
    sinks: Sequence[RowSink] = (),
    hooks: RunHooks | None = None,
) -> RunResult:
    """Run ``task`` on ``backend`` (``sim``, ``emulator`` or a robot file); see the module
    docstring. ``duration`` [s] overrides the task's; ``log`` is where the recording goes;
    ``sinks`` get every row as it is recorded (a live viewer); ``hooks`` (the ROS 2 node)
    wrap the controller and see every row."""
    truss = task_truss(task)
    preflight(task, truss)
    the_plan = plan(task, truss)
    run_time = float(duration) if duration is not None else run_duration(task, the_plan)
    params = twin_params(task)
    scene = task_scene(task, truss, params)
    stop = stop or StopRequest()
    events = list(the_plan.events)
    faults = list(task.faults)
    stream = _open_log(log, truss, task)
    wall_start = time.perf_counter()
    last_progress = wall_start - PROGRESS_PERIOD  # the first tick shows the line

    def show(t: float) -> float:
        """The progress line: simulated and wall time; returns the wall clock."""
        now = time.perf_counter()
        if progress is not None:
            print(
                f"\r{task.name} on {backend}: {t:7.2f} / {run_time:.2f} s simulated, "
                f"{now - wall_start:6.1f} s wall",
                end="",
                file=progress,
                flush=True,
            )
        return now

    def tripped(event: FaultEvent) -> None:
        if progress is not None:
            print(f"\nvtt run: fault {event.line()}", file=progress, flush=True)
        if stream is not None:
            diagnostics = supervisor_diagnostics(event)
            stream.publish("/diagnostics", DIAGNOSTICS_TYPE, event.time, diagnostics)
        if on_fault is not None:
            on_fault(event)

    supervisor = Supervisor(
        truss, task.supervisor.policy, task.supervisor.rejection_ticks, on_fault=tripped
    )
    real_time = backend not in BACKENDS  # a robot: time does not wait for the host
    if real_time and the_plan.member_controller is None:
        # A controller's first step loads its compiled code (about 0.5 s): longer than the
        # modules' watchdog, and the robot's states pile up meanwhile. A throwaway
        # controller of the same kind takes that step, at the start pose, before connecting.
        lengths = lengths_from_positions(scene.truss).tolist()
        at_start = Observation(0.0, {
            m: ModuleState(length, 0.0, 0.0, MODE_HOLD, 0, 0.0)
            for m, length in zip(truss.member_names, lengths, strict=True)
        })  # fmt: skip
        task_controller(task, truss, the_plan).step(
            at_start, the_plan.reference(0.0), CONTROL_PERIOD
        )
    robot = make_backend(backend, scene, params, task.twin.seed, port)
    try:
        for fault in faults:
            robot.check_injectable(fault.kind)
        controller = task_controller(task, truss, the_plan, robot.load_cell_nodes())
    except BaseException:
        robot.close()
        raise

    around = scene_control(robot)

    ended = False  # the reference has finished before the run's longest duration

    def on_tick(t: float, observation: Observation, command: Command) -> bool:
        """Scene events and scripted faults due by ``t`` [s], the progress line, a stop, the
        reference's end."""
        nonlocal last_progress, ended
        while events and events[0].time <= t + 1e-9:
            event = events.pop(0)
            if around is not None and event.remove:
                around.remove_object(event.remove)
            elif around is not None:
                around.push_node(truss.node_index(event.push), np.array(event.force))
            elif progress is not None:  # a robot: the operator does it
                what = f"take '{event.remove}' away" if event.remove else (
                    f"push node '{event.push}' with {list(event.force)} N")  # fmt: skip
                print(f"\nvtt run: t = {t:.2f} s: {what} now", file=progress, flush=True)
        while faults and faults[0].at <= t + 1e-9:
            robot.inject(faults.pop(0).injected())
        if time.perf_counter() - last_progress >= PROGRESS_PERIOD:
            last_progress = show(t)
        ended = the_plan.finished is not None and the_plan.finished(t)
        return stop.requested or ended

    metadata = {"task": task.name, "backend": backend}
    outputs: list[RowSink] = list(sinks)
    if stream is not None:
        outputs.append(_LogWithResult(stream, supervisor))
    if hooks is not None:
        controller = hooks.controller(controller)
        outputs.append(hooks)
    if the_plan.observer is not None:
        outputs.append(the_plan.observer)
        if progress is not None:
            the_plan.observer.progress = lambda line: print(
                f"\nvtt run: {line}", file=progress, flush=True
            )
    try:
        observation = commanded(robot, CONTROL_PERIOD, real_time)
        start = robot.time
        check_start(task, truss, observation)
        recording = run(
            controller,
            robot,
            the_plan.reference,
            run_time,
            CONTROL_PERIOD,
            metadata,
            on_tick,
            outputs,
            supervisor,
        )
        t = float(robot.time - start)
    finally:
        robot.close()
    faults_json = [f.to_json() for f in supervisor.faults]
    recording.metadata["faults"] = faults_json
    path = None
    if stream is not None:
        path = stream.path
    elif log is not None:
        path = recording.save(log)
    show(t)
    if progress is not None:
        print(file=progress, flush=True)
    metrics = task_metrics(task, the_plan, truss, recording)
    # Every tick ran (on a robot, time is the wall's: t is off by its jitter).
    ticks = len(recording.signals["time"]) if "time" in recording.signals else 0
    completed = not stop.requested and (ended or ticks == int(round(run_time / CONTROL_PERIOD)))
    return RunResult(
        task.name,
        backend,
        completed and not supervisor.faults,
        round(t, 9),
        time.perf_counter() - wall_start,
        list(supervisor.faults),
        path,
        metrics,
        stop.reason if stop.requested else "",
        recording,
    )


def scene_control(robot: Backend) -> SceneControl | None:
    """The scene around ``robot`` for a task's scene events, or None on a robot (there an
    operator places and removes objects: the run tells when)."""
    try:
        return robot.scene
    except BackendError:
        return None


def commanded(robot: Backend, period: float, real_time: bool) -> Observation:
    """The modules' states once each has heard a command. A module idle since its power-up
    (a robot switched on before the host started) holds on its watchdog and says so
    (``STATUS_WATCHDOG``, until its next valid command): the robot's state before this run,
    not a fault of it. So hold goes to every module each ``period`` [s] until no state
    carries the flag, for at most :data:`WAKE_TIMEOUT`; a flag that stays is the
    supervisor's first fault. On a robot (``real_time``) hold goes out for at least
    :data:`WAKE_PERIODS` periods first: the states read before are as old as the host's
    start-up, and may predate the flag."""
    observation = robot.read()
    waited = 0.0
    hold = {name: MemberCommand.hold() for name in robot.member_names}
    least = WAKE_PERIODS * period if real_time else 0.0
    while waited < WAKE_TIMEOUT - 1e-9 and (
        waited < least - 1e-9
        or any(state.status & STATUS_WATCHDOG for state in observation.modules.values())
    ):
        robot.write(hold)
        robot.advance(period)
        waited += period
        observation = robot.read()
    return observation


def supervisor_diagnostics(event: FaultEvent) -> dict[str, Any]:
    """A fault and its reaction as a ``diagnostic_msgs/msg/DiagnosticArray`` (level ERROR)."""
    stamp = {"sec": int(event.time // 1), "nanosec": int(round(event.time % 1 * 1e9)) % 10**9}
    values = {"kind": event.kind, "member": event.member or "", "reaction": event.reaction}
    return {
        "header": {"stamp": stamp, "frame_id": "world"},
        "status": [
            {
                "level": 2,
                "name": "vtt/supervisor",
                "message": event.detail,
                "hardware_id": event.member or "",
                "values": [{"key": k, "value": v} for k, v in values.items()],
            }
        ],
    }


def _open_log(log: str | Path | None, truss, task: Task) -> RunLog | None:
    """A streaming MCAP log for a ``.mcap`` path (None otherwise: the .npz is saved at the end)."""
    if log is None or Path(log).suffix.lower() != ".mcap":
        return None
    return RunLog(log, LogLayout.of_truss(truss, task.controlled_nodes))


def _rmse(values: np.ndarray) -> float:
    """RMS of the finite values (ticks under pure length control have no force: NaN)."""
    finite = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(np.square(finite)))) if finite.size else math.nan


def grasp_windows(
    t: np.ndarray, motion_start: float, held: np.ndarray | None
) -> tuple[str, np.ndarray, np.ndarray]:
    """The window a grasp's metrics cover (its name and ticks), and the ticks the
    controller ran (not held by the supervisor: a held tick computes nothing). ``motion``:
    from ``motion_start`` [s], errors over the ticks before a hold; ``before hold``: a hold
    came before the motion, so the errors cover the ticks before the hold (the grasp's
    squeeze, not the motion); ``whole run``: a run cut before the motion without a hold."""
    controlled = np.ones(t.size, dtype=bool) if held is None else ~np.asarray(held, dtype=bool)
    motion = t >= motion_start - 1e-9
    if (controlled & motion).any():
        return "motion", motion, controlled
    everything = np.ones(t.size, dtype=bool)
    return ("whole run" if controlled.all() else "before hold"), everything, controlled


def task_metrics(task: Task, the_plan: Plan, truss, recording: Recording) -> dict[str, Any]:
    """Task-specific numbers from the recording (grasp: RMSE and held; ramps: hold error)."""
    s = recording.signals
    if "time" not in s or not len(s["time"]):
        return {}
    t = s["time"]
    out: dict[str, Any] = {
        "ticks": int(t.size),
        "rejected_ticks": int(np.count_nonzero(~s["cmd_valid"].astype(bool))),
        "saturated_fraction": float(np.mean(np.asarray(s["saturated"]).any(axis=1))),
    }
    ref = task.reference
    if isinstance(ref, (GraspMotion, GraspSequence)) and "node_positions" in s:
        a, b = (truss.node_index(n) for n in ref.nodes)
        held = s.get("supervisor_held")
        out["window"], mask, controlled = grasp_windows(t, the_plan.motion_start, held)
        tracked = mask & controlled  # the errors where the controller ran; slip: whole window
        assert the_plan.object_center is not None and the_plan.grasp_force is not None
        centre = np.array([the_plan.object_center(float(x)) for x in t])
        estimate = 0.5 * (s["node_positions"][:, a] + s["node_positions"][:, b])
        error = (estimate - centre)[tracked]
        for i, name in enumerate("xyz"):
            out[f"rmse_{name}"] = _rmse(error[:, i])
        if "F_meas" in s:
            P = truss.positions
            axis = grasp_axis(P[a], P[b])
            force = grasp_force(s["F_meas"][:, 0], s["F_meas"][:, 1], axis)
            wanted = np.array([the_plan.grasp_force(float(x)) for x in t])
            out["rmse_force"] = _rmse((force - wanted)[tracked])
        boxes = [o.name for o in task.scene.objects if not o.static]
        carried = isinstance(ref, GraspMotion)  # one object, held from the start of the motion
        if carried and boxes and f"box_{boxes[0]}_position" in s and "true_node_positions" in s:
            true_mid = 0.5 * (s["true_node_positions"][:, a] + s["true_node_positions"][:, b])
            slip = np.linalg.norm(s[f"box_{boxes[0]}_position"] - true_mid, axis=1)
            out["max_slip"] = float(slip[mask].max())
            out["held"] = bool(slip[mask].max() <= HELD_DISTANCE)
    if isinstance(ref, RollReference):
        out.update(roll_metrics(task, truss, recording, the_plan.reference))
    if isinstance(ref, NodeForceRamp) and task.scene.load_cells:
        cell = f"load_cell_cell_{ref.node}"
        if cell in s:
            from vtt.tasks.references import unit_axis

            along = s[cell] @ (np.sign(ref.target) * unit_axis(ref.axis))
            tare = float(np.mean(along[(t >= ref.settle - 0.5) & (t < ref.settle)]))
            hold = t >= ref.settle + abs(ref.target) / ref.rate + 1.0
            if hold.any():
                out["hold_error_pct"] = float(
                    100 * abs(np.mean(along[hold] - tare) - abs(ref.target)) / abs(ref.target)
                )
    if isinstance(ref, MemberForceRamp) and task.scene.load_cells:
        cell = f"load_cell_cell_{task.scene.load_cells[0]}"
        if cell in s:
            along = s[cell][:, 2]
            tare = float(np.mean(along[(t >= ref.settle / 2) & (t < ref.settle)]))
            hold = t >= ref.settle + abs(ref.target) / ref.rate + 1.0
            if hold.any():
                out["hold_error_pct"] = float(
                    100 * abs(np.mean(along[hold] - tare) - abs(ref.target)) / abs(ref.target)
                )
    return out


def print_summary(result: RunResult, out: TextIO = sys.stdout) -> None:
    """The human-readable end of a run."""
    state = "ok" if result.ok else ("stopped" if result.stopped else "FAILED")
    print(
        f"{result.task} on {result.backend}: {state} after {result.duration_s:.2f} s "
        f"({result.wall_s:.1f} s wall), {len(result.faults)} fault(s)",
        file=out,
    )
    for f in result.faults:
        print(f"  fault {f.line()}", file=out)
    for k, v in result.metrics.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}", file=out)
    if result.log is not None:
        print(f"  log: {result.log}", file=out)
