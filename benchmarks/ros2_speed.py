"""Cost of the ROS 2 node per control tick: a task run plain and as a ROS 2 node, unpaced.

The node must publish a tick's dozen messages well inside the 20 ms control period
to run in real time. The table gives the wall time per tick of the same task run
by ``run_task`` alone and with the ROS 2 node's hooks (publishing on DDS on the
loopback interface, nobody subscribed, ``--speed inf``), side by side in one run.

    python benchmarks/ros2_speed.py [--task grasp_xy_circle] [--duration 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import os

LOOPBACK = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General></Domain></CycloneDDS>"
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="grasp_xy_circle")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated s per run")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK)

    from vtt.ros2.dds import Graph
    from vtt.ros2.node import Ros2Node
    from vtt.session import run_task
    from vtt.tasks.library import find_task

    task = find_task(args.task)
    plain = run_task(task, "sim", duration=args.duration)
    graph = Graph("vtt_bench", domain=201)
    published = [0]

    class Counting(Ros2Node):
        def publish(self, topic, type_name, t, message):
            published[0] += 1
            super().publish(topic, type_name, t, message)

    try:
        node = Counting(task, graph, speed=float("inf"), report=None)
        as_node = run_task(task, "sim", duration=args.duration, hooks=node)
    finally:
        graph.close()
    ticks = plain.metrics["ticks"]
    per_tick = {"run_task": plain.wall_s / ticks, "ros2 node": as_node.wall_s / ticks}

    result = {
        "task": task.name,
        "ticks": ticks,
        "wall_per_tick_s": per_tick,
        "node_overhead_per_tick_s": per_tick["ros2 node"] - per_tick["run_task"],
        "messages_per_tick": published[0] / ticks,
    }
    if args.json:
        print(json.dumps(result))
        return
    rate = result["messages_per_tick"]
    print(f"{task.name}, {ticks} ticks of 20 ms, unpaced, {rate:.1f} messages a tick")
    print(f"{'':34s} {'ms per tick':>12s} {'ratio':>7s}")
    base = per_tick["run_task"]
    for name, value in per_tick.items():
        print(f"{name:34s} {1e3 * value:12.2f} {value / base:7.2f}")


if __name__ == "__main__":
    main()
