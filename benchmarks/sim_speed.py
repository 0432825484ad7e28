"""Real-time factor of the digital twin's whole closed loop, next to bare MuJoCo stepping.

For each scene: the `paper` controller (50 Hz) holding its nodes, the simulated
modules (100 Hz, the firmware's state machine), sensors, actuators and radio
link; the same run with the controller's commands replayed (the twin alone); and
`mj_step` alone on the same model for the same simulated time (the floor). Prints a
table; `--json` prints `{SCENE: {"realtime_factor": x, "bare_physics_realtime_factor":
y, "twin_realtime_factor": z, ...}}`.

    python benchmarks/sim_speed.py [--json] [--seconds 10] [--repeat 3] [--clock cpu]

``--clock cpu`` times by the process's CPU time instead of the wall clock: on a machine
shared with other work, the numbers then do not depend on what else runs.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import mujoco
import numpy as np

from vtt.control.config import CONTROL_PERIOD, ControllerConfig
from vtt.control.grasp import GraspReference
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.runner import run
from vtt.sim.backend import SimBackend
from vtt.sim.mjcf import build_model, reset
from vtt.sim.scene import Scene, wooden_cube
from vtt.truss.library import GRASP_NODES, NODE_SPHERE_RADIUS, TARGET_NODES, configuration


def scenes():
    """(name, scene, controlled nodes, reference function) of every benchmarked scene."""
    for name in ("tetrahedron", "pyramid", "octahedron", "tent", "tower"):
        truss = configuration(name)
        nodes = GRASP_NODES.get(name) or (TARGET_NODES.get(name) or _top(truss),)
        hold = {n: truss.positions[truss.node_index(n)] for n in nodes}
        yield name, Scene(truss), nodes, lambda t, hold=hold: Reference(hold)
    truss = configuration("double_tetrahedron")
    g1, g2 = GRASP_NODES["double_tetrahedron"]
    p1, p2 = truss.positions[truss.node_index(g1)], truss.positions[truss.node_index(g2)]
    centre = (p1 + p2) / 2
    grasp = GraspReference(g1, g2, centre, (p2 - p1) / np.linalg.norm(p2 - p1),
                           float(np.linalg.norm(p2 - p1)), 60.0)  # fmt: skip
    scene = Scene(truss, boxes=(wooden_cube("cube", tuple(centre)),))
    assert abs(np.linalg.norm(p2 - p1) - 0.2 - 2 * NODE_SPHERE_RADIUS) < 1e-9

    def reference(t):
        positions, forces = grasp.at(t)
        return Reference(positions, forces)

    yield "double_tetrahedron_grasp", scene, (g1, g2), reference


def _top(truss):
    free = [n.name for n in truss.nodes if not any(n.fixed)]
    return max(free, key=lambda n: truss.node(n).position[2])


class Recorded:
    """Wraps a controller and keeps every command it gives."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self.commands: list = []

    def step(self, observation, reference, dt):
        command = self.controller.step(observation, reference, dt)
        self.commands.append(command)
        return command

    def diagnostics_template(self):
        return self.controller.diagnostics_template()

    def module_settings(self):
        return self.controller.module_settings()


class Replay:
    """Gives back the commands a :class:`Recorded` kept, tick by tick: the twin's own
    cost, no control law."""

    def __init__(self, recorded: Recorded) -> None:
        self._commands = iter(recorded.commands)
        self._controller = recorded.controller

    def step(self, observation, reference, dt):
        return next(self._commands)

    def diagnostics_template(self):
        return self._controller.diagnostics_template()

    def module_settings(self):
        return self._controller.module_settings()


def measure(
    scene, nodes, reference, seconds: float, repeat: int, clock=time.perf_counter
) -> dict[str, float]:
    """Best of ``repeat`` runs of each: closed loop, twin alone, bare physics [s]."""
    loop = twin = bare = math.inf
    for _ in range(repeat):
        config = ControllerConfig(tuple(nodes))
        controller = Recorded(make_controller("paper", scene.truss, config))
        start = clock()
        run(controller, SimBackend(scene, seed=0), reference, seconds, CONTROL_PERIOD)
        loop = min(loop, clock() - start)
        # The same run again (same seed, same commands) with the control law replaced by
        # its recorded output: what the twin itself costs.
        replay = Replay(controller)
        start = clock()
        run(replay, SimBackend(scene, seed=0), reference, seconds, CONTROL_PERIOD)
        twin = min(twin, clock() - start)
        model = build_model(scene)
        data = mujoco.MjData(model)
        reset(model, data, scene)
        start = clock()
        mujoco.mj_step(model, data, round(seconds / scene.timestep))
        bare = min(bare, clock() - start)
    return {
        "realtime_factor": seconds / loop,
        "twin_realtime_factor": seconds / twin,
        "bare_physics_realtime_factor": seconds / bare,
        "loop_s_per_sim_s": loop / seconds,
        "physics_share": bare / loop,
        "controller_share": max(loop - twin, 0.0) / loop,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time per scene [s]")
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs of each measurement; the best is kept"
    )
    parser.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="what to time by (see above)"
    )
    args = parser.parse_args()
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    results = {
        name: measure(s, n, r, args.seconds, args.repeat, clock) for name, s, n, r in scenes()
    }
    print(json.dumps(results, indent=2) if args.json else table(results))


def table(results) -> str:
    """The measurements as a table, one scene a row."""
    rows = [
        f"{name:<26} {r['realtime_factor']:16.1f} {r['twin_realtime_factor']:14.1f} "
        f"{r['bare_physics_realtime_factor']:17.1f} {r['physics_share']:8.0%} "
        f"{r['controller_share']:11.0%}"
        for name, r in results.items()
    ]
    return "\n".join([
        f"{'scene':<26} {'closed loop ×RT':>16} {'twin only ×RT':>14} {'bare physics ×RT':>17} "
        f"{'physics':>8} {'controller':>11}",
        *rows,
        "twin only: the same run with the controller's recorded commands replayed (modules, "
        "sensors, actuators, link, physics);\nphysics, controller: shares of the closed loop's "
        "time (the rest is the twin's Python: modules, sensors, actuators, link, recording).",
    ])  # fmt: skip


if __name__ == "__main__":
    main()
