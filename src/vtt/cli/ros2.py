"""``vtt ros2 TASK``: a task run as a ROS 2 node over DDS (no ROS installation needed)."""

from __future__ import annotations

import argparse
import math
import os

from vtt.cli.common import add_command
from vtt.cli.run import cmd_run
from vtt.errors import VttError


def ros_domain(value: int | None) -> int:
    """``--domain`` if given, else ``ROS_DOMAIN_ID``, else 0."""
    if value is not None:
        return value
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        return int(text)
    except ValueError:
        raise VttError(f"ROS_DOMAIN_ID={text!r} is not a number (0..232)") from None


def cmd_ros2(args: argparse.Namespace) -> None:
    from vtt.ros2.dds import Graph
    from vtt.ros2.node import NODE_NAME, Ros2Node
    from vtt.tasks.library import find_task

    task = find_task(args.task)
    graph = Graph(NODE_NAME, ros_domain(args.domain))
    try:
        node = Ros2Node(
            task,
            graph,
            speed=args.speed,
            simulated=args.backend in ("sim", "emulator"),
        )
        cmd_run(args, task=task, hooks=node)
    finally:
        graph.close()


def _speed(text: str) -> float:
    value = math.inf if text in ("inf", "max") else float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"speed must be > 0 or 'inf', got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "ros2", cmd_ros2, "Run a task as a ROS 2 node over DDS (see docs/ros2.md)."
    )
    p.add_argument("task", help="library task (see `vtt tasks`) or task file")
    p.add_argument(
        "--backend", default="sim", help="sim (default), emulator, or a robot file (ROBOT.yaml)"
    )
    p.add_argument("--port", help="serial port of the master (with a robot file)")
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        help="simulated seconds per wall second (default 1: real time; 'inf': unpaced)",
    )
    p.add_argument("--domain", type=int, help="ROS domain id (default: ROS_DOMAIN_ID, else 0)")
    p.add_argument("--duration", type=float, help="run this long [s] instead of the task's")
    p.add_argument("--log", help="write the run's log to this file")
    p.add_argument("--json", action="store_true", help="print one summary object last on stdout")
