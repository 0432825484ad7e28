"""The experiments' numbers at several physics timesteps, side by side.

The digital twin's step (``vtt.sim.scene.TIMESTEP``) must be small enough that
what the experiments measure does not depend on it. This runs the same trials
(same seeds, the calibrated twin) at each step and prints, per trial, the
headline numbers at every step and their largest difference from the finest
step. Default: a representative part of the full protocol (two bench ramps, two
node-force targets, three grasp trajectories with the paper's controller, the
octahedron transfer with the paper's and the extended controller); ``--quick``
runs `vtt reproduce --quick`'s set instead.

    python benchmarks/timestep_convergence.py [--steps 0.001 0.0025 0.005] [--quick]
        [--jobs 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from vtt.experiments.common import calibrated_params, experiment_module
from vtt.experiments.running import run_trials

#: Trials of the full protocol compared by default, by experiment and trial name.
DEFAULT_TRIALS = {
    "spiral_zipper": ("ramp_20N", "ramp_200N"),
    "node_force": ("tetrahedron/x/50N/paper", "pyramid/z/10N/paper"),
    "manipulation": ("y_line/paper/seed1", "z_line/paper/seed1", "xy_circle/paper/seed1"),
    "octahedron": ("transfer/paper/seed1", "transfer/vtt-plus/seed1"),
}

#: The numbers compared, where a trial has them (metres, newtons, percent, seconds).
METRICS = (
    "hold_error_pct", "overshoot_pct", "slope_ratio", "dead_zone_steps",
    "rmse_x", "rmse_y", "rmse_z", "rmse_force", "held", "max_slip",
    "success", "duration_s",
)  # fmt: skip


def selected_specs(quick: bool) -> list:
    specs = []
    controllers = ("paper", "decoupled", "vtt-plus")
    for experiment, names in DEFAULT_TRIALS.items():
        for spec in experiment_module(experiment).trials(quick, controllers):
            if quick or spec.name in names:
                specs.append(spec)
    return specs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+", default=[0.001, 0.0025, 0.005])
    parser.add_argument("--quick", action="store_true", help="the quick set of trials")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    steps = sorted(args.steps)
    specs = selected_specs(args.quick)
    base = calibrated_params()
    table: dict[str, dict[str, list]] = {}
    walls = {}
    for column, step in enumerate(steps):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            results = run_trials(specs, replace(base, timestep=step), Path(out), args.jobs)
            walls[step] = time.perf_counter() - t0
        for r in results:
            row = table.setdefault(f"{r.spec.experiment}:{r.spec.name}", {})
            values = {k: r.metrics.get(k) for k in METRICS if k in r.metrics}
            if r.failure:
                values["failure"] = r.failure  # a failure, or a note on a success
            for key, value in values.items():
                row.setdefault(key, [None] * len(steps))[column] = value
    if args.json:
        print(json.dumps({"steps": steps, "wall_s": walls, "trials": table}, indent=1))
        return
    head = "".join(f"{s * 1e3:>10.1f}ms" for s in steps)
    print(f"{'trial / number':58s}{head}{'max |diff|':>12s}")
    for trial, row in table.items():
        print(trial)
        for key, values in row.items():
            if any(isinstance(v, str) for v in values):  # notes: one line per step
                for step, value in zip(steps, values, strict=True):
                    print(f"  {key} at {step * 1e3:g} ms: {value}")
                continue
            cells = "".join(f"{_fmt(v):>12s}" for v in values)
            print(f"  {key:56s}{cells}{_fmt(_max_diff(values)):>12s}")
    print("wall time per step: " + ", ".join(f"{s * 1e3:g} ms {w:.0f} s" for s, w in walls.items()))


def _max_diff(values: list) -> float | str:
    numbers = [float(v) for v in values if isinstance(v, (int, float)) and v is not None]
    if len(numbers) != len(values) or not numbers:
        return "same" if len(set(map(str, values))) == 1 else "differ"
    return max(abs(v - numbers[0]) for v in numbers)


def _fmt(value) -> str:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return str(value)
    if isinstance(value, float) and (math.isnan(value) or abs(value) >= 100):
        return f"{value:.1f}"
    return f"{value:.4g}"


if __name__ == "__main__":
    main()
