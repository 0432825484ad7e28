"""``vtt ros2 TASK``: a task run as a ROS 2 node over DDS (no ROS installation needed)."""

from __future__ import annotations

import argparse
import math
import os

from vtt.cli.common import add_command, int_in
from vtt.cli.run import add_run_arguments, cmd_run
from vtt.errors import VttError

#: Highest ROS domain id (ROS 2's limit: the DDS ports of higher ones overflow).
MAX_DOMAIN = 232


def ros_domain(value: int | None) -> int:
    """``--domain`` if given, else ``ROS_DOMAIN_ID``, else 0."""
    if value is not None:
        return value
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        domain = int(text)
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN:
        raise VttError(f"ROS_DOMAIN_ID={text[:20]!r} is not a domain id (0..{MAX_DOMAIN})")
    return domain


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
    add_run_arguments(p)
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        help="simulated seconds per wall second (default 1: real time; 'inf': unpaced)",
    )
    p.add_argument(
        "--domain",
        type=int_in(0, MAX_DOMAIN),
        help="ROS domain id (default: ROS_DOMAIN_ID, else 0)",
    )
