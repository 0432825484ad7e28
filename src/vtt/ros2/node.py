"""The host controller as a ROS 2 node: a task run whose topics are on DDS.

:class:`Ros2Node` plugs into the task runner (:func:`vtt.session.run_task`,
as its hooks: a controller around the task's, and a row sink). Each control tick it

1. takes what arrived on the subscriptions when the runner asks the controller for
   its command (:meth:`Ros2Node.controller` wraps the task's) (``/vtt/stop`` and ``/vtt/resume``,
   ``/vtt/grasp_force``, each controlled node's ``target_position`` and
   ``target_force``), refusing bad input with a diagnostic (:mod:`vtt.ros2.inputs`);
2. holds every module while stopped, or gives the controller the task's reference
   with the topics' targets and forces;
3. publishes the tick as the run log's ROS 2 topics (:class:`vtt.core.runlog.RobotTopics`:
   ``/vtt/member_states``, ``/tf``, ``/vtt/nodes/<node>/wrench`` and the references,
   ``/diagnostics``, ``/vtt/markers``) and, on a simulated backend, ``/clock``;
4. paces simulated time against the wall clock (``speed`` = 1: real time).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from vtt.control.config import CONTROL_PERIOD
from vtt.core.recorder import Column
from vtt.core.runlog import LogLayout, RobotTopics
from vtt.core.runner import Controller
from vtt.core.signals import Command, Diagnostics, ModuleSettings, Observation
from vtt.core.supervisor import hold_command
from vtt.errors import VttError
from vtt.ros2.dds import Graph
from vtt.ros2.inputs import InputRefused, Inputs
from vtt.ros2.qos import DEFAULT, profile
from vtt.tasks.preflight import controller_config, task_truss
from vtt.tasks.spec import GraspMotion, GraspSequence, Task

#: The node's name (``ros2 node list`` shows ``/vtt``).
NODE_NAME = "vtt"

#: Topic and type of the inputs that are not per node.
STOP_TOPIC = "/vtt/stop"
RESUME_TOPIC = "/vtt/resume"
GRASP_FORCE_TOPIC = "/vtt/grasp_force"
CLOCK_TOPIC = "/clock"
DIAGNOSTICS_TOPIC = "/diagnostics"

#: ``diagnostic_msgs/msg/DiagnosticStatus`` levels: resumed, stopped, a refused input.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


@dataclass(frozen=True)
class Subscription:
    """One subscribed topic: its name, message type, and what takes its messages."""

    topic: str
    type_name: str
    take: Callable[[Mapping[str, Any]], None]


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class Ros2Node(RobotTopics):
    """A task's run as a ROS 2 node (see the module docstring).

    Args:
        task: The task to run.
        graph: The DDS participant the node lives in.
        speed: Simulated seconds per wall second (``math.inf``: no pacing).
        simulated: Publish ``/clock`` (the backend's time is a simulated one).
        report: Where refused inputs are printed (default stderr), or None.
    """

    def __init__(
        self,
        task: Task,
        graph: Graph,
        *,
        speed: float = 1.0,
        simulated: bool = True,
        report: TextIO | None = sys.stderr,
    ) -> None:
        if not speed > 0:
            raise VttError(f"--speed must be > 0 (simulated s per wall s), got {speed}")
        truss = task_truss(task)
        config = controller_config(task)
        layout = LogLayout.of_truss(truss, task.controlled_nodes)
        super().__init__(layout)
        ref = task.reference
        self.graph = graph
        self.speed = speed
        self.simulated = simulated
        self.report = report
        self.inputs = Inputs(
            truss,
            tuple(task.controlled_nodes),
            layout.frame,
            (ref.nodes[0], ref.nodes[1]) if isinstance(ref, GraspMotion | GraspSequence) else None,
            config.weight_compensation if config is not None else True,
        )
        self.refused: list[str] = []
        self.subscriptions = self._subscriptions()
        for sub in self.subscriptions:
            graph.reader(sub.topic, sub.type_name, DEFAULT)
        graph.writer(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", DEFAULT)
        if simulated:
            graph.writer(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", profile(CLOCK_TOPIC))
        self._wall_start: float | None = None
        self._next_time = 0.0  # run time of the coming tick [s]

    def _subscriptions(self) -> tuple[Subscription, ...]:
        inputs = self.inputs
        subs = [
            Subscription(STOP_TOPIC, "std_msgs/msg/Empty", lambda m: inputs.stop()),
            Subscription(RESUME_TOPIC, "std_msgs/msg/Empty", lambda m: inputs.resume()),
            Subscription(GRASP_FORCE_TOPIC, "std_msgs/msg/Float64", inputs.set_grasp_force),
        ]
        for node in inputs.nodes:

            def position(m: Mapping[str, Any], node: str = node) -> None:
                inputs.target_position(node, m)

            def force(m: Mapping[str, Any], node: str = node) -> None:
                inputs.target_force(node, m)

            base = f"/vtt/nodes/{node}"
            subs += [
                Subscription(f"{base}/target_position", "geometry_msgs/msg/PointStamped", position),
                Subscription(f"{base}/target_force", "geometry_msgs/msg/Vector3Stamped", force),
            ]
        return tuple(subs)

    # --- RobotTopics -----------------------------------------------------------------------
    def publish(self, topic: str, type_name: str, t: float, message: Mapping[str, Any]) -> None:
        self.graph.writer(topic, type_name, profile(topic))
        self.graph.publish(topic, type_name, message)

    # --- the runner's hooks: the controller it drives, and a row sink ------------------
    def controller(self, inner: Controller) -> Controller:
        """The controller the runner drives: ``inner`` with the topics' inputs."""
        return _NodeController(self, inner)

    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None:
        self._wall_start = None

    def write(self, row: Mapping[str, Any]) -> None:
        """Publish the tick, then wait for the wall clock to reach its end."""
        t = float(row["time"])
        self._next_time = t + CONTROL_PERIOD
        self.topics(t, row)
        if self.simulated:
            self.publish(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", t, {"clock": _stamp(t)})
        if math.isinf(self.speed):
            return
        now = time.perf_counter()
        if self._wall_start is None:
            self._wall_start = now - t / self.speed
        wait = self._wall_start + (t + CONTROL_PERIOD) / self.speed - now
        if wait > 0:
            time.sleep(wait)

    def close(self) -> None:
        pass

    def take_inputs(self) -> bool:
        """Take every subscription's new messages, in topic order; True while stopped.

        A change between stopped and running is reported on ``/diagnostics``
        (``vtt/stop``), stamped with this tick: the tick whose command holds, or
        controls again."""
        t = self._next_time
        was_stopped = self.inputs.stopped
        for sub in self.subscriptions:
            for message in self.graph.take(sub.topic):
                try:
                    sub.take(message)
                except (InputRefused, KeyError, TypeError, ValueError) as exc:
                    self._refuse(t, sub.topic, exc)
        if self.inputs.stopped != was_stopped:
            if self.inputs.stopped:
                line = "stopped by /vtt/stop: every module in hold until /vtt/resume"
            else:
                line = "resumed by /vtt/resume"
            level = LEVEL_WARN if self.inputs.stopped else LEVEL_OK
            self._status(t, level, "stop", line, STOP_TOPIC)
        return self.inputs.stopped

    def _refuse(self, t: float, topic: str, error: Exception) -> None:
        line = f"refused a message on {topic}: {error}"
        self.refused.append(line)
        self._status(t, LEVEL_ERROR, "inputs", line, topic)

    def _status(self, t: float, level: int, name: str, line: str, topic: str) -> None:
        """Print ``line`` and publish it as the node's status ``vtt/<name>``."""
        if self.report is not None:
            print(f"\nvtt ros2: t = {t:.3f} s: {line}", file=self.report, flush=True)
        status = {
            "level": level,
            "name": f"{NODE_NAME}/{name}",
            "message": line,
            "hardware_id": NODE_NAME,
            "values": [{"key": "topic", "value": topic}],
        }
        header = {"stamp": _stamp(t), "frame_id": self.layout.frame}
        self.publish(
            DIAGNOSTICS_TOPIC,
            "diagnostic_msgs/msg/DiagnosticArray",
            t,
            {"header": header, "status": [status]},
        )


class _NodeController:
    """The task's controller as the node drives it: every module held while stopped, else
    the task's reference with the topics' targets and forces."""

    def __init__(self, node: Ros2Node, inner: Controller) -> None:
        self.node, self.inner = node, inner

    def step(self, observation: Observation, reference: Any, dt: float) -> Command:
        if self.node.take_inputs():  # every member of the truss, reporting or not
            members = self.node.layout.members
            return hold_command(members, self.inner.diagnostics_template())
        if reference is not None:  # a direct member controller has none
            reference = self.node.inputs.reference(reference, dt)
        return self.inner.step(observation, reference, dt)

    def diagnostics_template(self) -> Diagnostics:
        return self.inner.diagnostics_template()

    def module_settings(self) -> ModuleSettings:
        return self.inner.module_settings()
