"""Cost of MuJoCo physics steps for the digital twin's scenes.

Per physics step [us] of the tetrahedron (free apex) and of the double-tetrahedron
grasp of the 931 g cube (paper, Fig. 7a-b), stepped ``mj_step(m, d, nstep)`` in one
call, one call per step, and in calls of one 10 ms module period each followed by the
divergence monitor's check, measured side by side in one run. At the default 2.5 ms
timestep, 400 steps are one simulated second.

    python benchmarks/bench_sim_step.py [--nstep 1000] [--json]
"""

from __future__ import annotations

import argparse
import json
import timeit

import mujoco
import numpy as np

from vtt.sim import mjcf
from vtt.sim.scene import Scene, wooden_cube
from vtt.sim.stability import DivergenceMonitor
from vtt.truss import library
from vttmod.member_loop import LOOP_PERIOD_S


def scenes() -> dict[str, Scene]:
    grasp = library.double_tetrahedron()
    a, b = (grasp.node_index(n) for n in library.GRASP_NODES["double_tetrahedron"])
    centre = 0.5 * (grasp.positions[a] + grasp.positions[b])
    return {
        "tetrahedron": Scene(library.tetrahedron()),
        "grasp": Scene(grasp, boxes=(wooden_cube("cube", centre),)),
    }


def per_step(fn, steps_per_call: int, seconds: float = 0.3) -> float:
    """Median time of one physics step [s] over a few repeats of ~``seconds`` each."""
    number = max(1, int(seconds / max(timeit.timeit(fn, number=1), 1e-9)))
    return float(np.median(timeit.repeat(fn, number=number, repeat=5)) / number / steps_per_call)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nstep", type=int, default=1000, help="steps per batched call")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    n = args.nstep
    results = {}
    for name, scene in scenes().items():
        model = mjcf.build_model(scene)
        data = mujoco.MjData(model)
        mjcf.reset(model, data, scene)
        index = mjcf.SceneIndex.of(model, scene)
        monitor = DivergenceMonitor(model, index, data)

        def looped(model=model, data=data):
            for _ in range(n):
                mujoco.mj_step(model, data)

        period = round(LOOP_PERIOD_S / model.opt.timestep)  # steps per module period

        def checked(model=model, data=data, monitor=monitor, period=period):
            for _ in range(n // period):
                mujoco.mj_step(model, data, period)
                monitor.check(data)

        def settled(fn, model=model, data=data, scene=scene):
            # Same start for every variant: 2 s after the reset the scene has settled.
            mjcf.reset(model, data, scene)
            mujoco.mj_step(model, data, round(2.0 / model.opt.timestep))
            return fn

        def batch(model=model, data=data):
            mujoco.mj_step(model, data, n)

        batched = per_step(settled(batch), n)
        results[name] = {
            "nv": int(model.nv),
            "batched_us": 1e6 * batched,
            "looped_us": 1e6 * per_step(settled(looped), n),
            "tick_checked_us": 1e6 * per_step(settled(checked), period * (n // period)),
            "realtime_factor": model.opt.timestep / batched,
        }
    if args.json:
        print(json.dumps({"nstep": n, "scenes": results}, indent=2))
        return
    header = ("scene", "nv", "batched us", "looped us", "tick+chk us", "x realtime")
    print("{:<12} {:>3} {:>11} {:>10} {:>10} {:>11}".format(*header))
    for name, r in results.items():
        print(
            f"{name:<12} {r['nv']:>3} {r['batched_us']:>11.2f} {r['looped_us']:>10.2f} "
            f"{r['tick_checked_us']:>10.2f} {r['realtime_factor']:>11.0f}"
        )


if __name__ == "__main__":
    main()
