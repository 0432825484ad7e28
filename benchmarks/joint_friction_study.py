"""What load-dependent joint friction does to the paper's experiments: a sensitivity study.

The calibrated twin has no load-dependent friction at the spherical joints
(``vtt.sim.scene.MEMBER_FRICTION_COEFFICIENT`` = 0): experiments 1 and 2, to which
it is fitted, hold the target node still, so its joints hardly turn and the
coefficient cannot be identified from them (the table's experiment-2 line shows
how little they see of it). This runs, for each coefficient, experiment 2's
compared node-force trials and experiment 3's seven grasp trajectories with the
paper's controller (same seeds, the calibrated twin otherwise) and prints our
numbers next to the paper's, with their ratio. It is an analysis, not a fit: the
reproduction (`vtt reproduce`) keeps the calibrated value.

    python benchmarks/joint_friction_study.py [--coefficients 0 0.1 0.3] [--seeds 1]
        [--jobs 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from vtt.experiments.common import calibrated_params, experiment_module
from vtt.experiments.manipulation import PAPER_RMSE
from vtt.experiments.running import run_trials

#: Experiment 2's trials shown (the paper: hold within ~5 %).
NODE_FORCE_TRIALS = ("tetrahedron/x/10N/paper", "tetrahedron/z/50N/paper", "pyramid/z/10N/paper")
NUMBERS = ("rmse_x", "rmse_y", "rmse_z", "rmse_force")


def specs(seeds: int) -> list:
    node = [s for s in experiment_module("node_force").trials(False, ("paper",))
            if s.name in NODE_FORCE_TRIALS]  # fmt: skip
    grasp = [s for s in experiment_module("manipulation").trials(False, ("paper",))
             if s.seed <= seeds]  # fmt: skip
    return node + grasp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coefficients", type=float, nargs="+", default=[0.0, 0.1, 0.3])
    parser.add_argument("--seeds", type=int, default=1, help="grasp trials per trajectory")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    base = calibrated_params()
    trials = specs(args.seeds)
    out: dict[str, dict] = {}
    for mu in args.coefficients:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            sim = replace(base, member_friction_coefficient=mu)
            results = run_trials(trials, sim, Path(tmp), args.jobs)
        node, grasp = {}, {}
        for r in results:
            if r.spec.experiment == "node_force":
                node[r.spec.name] = r.metrics.get("hold_error_pct")
                continue
            trajectory = r.spec.params.trajectory
            row = grasp.setdefault(trajectory, {k: [] for k in (*NUMBERS, "held")})
            for key in NUMBERS:
                row[key].append(r.metrics.get(key, float("nan")))
            row["held"].append(bool(r.metrics.get("held")) and not r.failure)
        grasp = {
            t: {**{k: sum(v[k]) / len(v[k]) for k in NUMBERS}, "held": all(v["held"])}
            for t, v in grasp.items()
        }
        out[f"{mu:g}"] = {"node_force_hold_error_pct": node, "manipulation": grasp,
                          "wall_s": time.perf_counter() - t0}  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for mu, data in out.items():
        print(f"\njoint friction coefficient {mu} ({data['wall_s']:.0f} s)")
        node = data["node_force_hold_error_pct"]
        print("  experiment 2 hold error %: " + ", ".join(f"{n} {v:.2f}" for n, v in node.items()))
        print(f"  {'trajectory':16s}" + "".join(f"{k:>22s}" for k in NUMBERS) + "   held")
        for trajectory, row in data["manipulation"].items():
            cells = ""
            for key in NUMBERS:
                ours, paper = row[key], PAPER_RMSE[trajectory][key]
                scale, unit = (1.0, "N") if key == "rmse_force" else (1e3, "mm")
                cells += f"{ours * scale:8.1f}/{paper * scale:<6.1f}{unit:2s}({ours / paper:4.2f})"
            print(f"  {trajectory:16s}{cells}   {row['held']}")
    print("\ncells: ours / paper (ratio); experiment 3 with the paper's controller")


if __name__ == "__main__":
    main()
