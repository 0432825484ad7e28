"""How long `vtt reproduce` takes: `--quick` (aim < 20 s) and the full run (aim < 2 min), 2 cores.

Runs ``reproduce(quick=True)`` and the full ``reproduce()`` into temporary
directories (``--skip-full`` leaves the full run out; ``--experiments`` restricts
both to a subset, which the table then says), and prints per case the trials, the
wall time, the sum of the trials' own times (what one process would take) and
the aim. The experiments present are those whose modules are installed.

    python benchmarks/reproduce_speed.py [--jobs N] [--skip-full] [--experiments A B] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time

from vtt.experiments.common import available_experiments
from vtt.experiments.running import load_results, reproduce

AIMS = {"quick": 20.0, "full": 120.0}


def measure(quick: bool, jobs: int, experiments: list[str] | None) -> dict:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(io.StringIO()):  # the progress display
            reproduce(out, quick=quick, jobs=jobs, experiments=experiments)
        wall = time.perf_counter() - t0
        meta, results = load_results(out)
    per_experiment: dict[str, float] = {}
    for r in results:
        per_experiment[r.spec.experiment] = per_experiment.get(r.spec.experiment, 0.0) + r.wall_time
    return {
        "case": "quick" if quick else "full",
        "experiments": meta["experiments"],
        "trials": len(results),
        "failures": sum(1 for r in results if r.failure),
        "wall_s": wall,
        "trial_time_sum_s": sum(r.wall_time for r in results),
        "per_experiment_s": per_experiment,
        "aim_s": AIMS["quick" if quick else "full"],
        "jobs": jobs,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--skip-full", action="store_true", help="time --quick only")
    parser.add_argument("--experiments", nargs="+", help="a subset of the experiments")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = [measure(True, args.jobs, args.experiments)]
    if not args.skip_full:
        rows.append(measure(False, args.jobs, args.experiments))
    missing = sorted(n for n, why in available_experiments().items() if why)
    if args.json:
        print(json.dumps({"rows": rows, "missing_experiments": missing}, indent=1))
        return
    print(f"{'case':<6} {'trials':>6} {'wall [s]':>9} {'sum of trials [s]':>18} {'aim [s]':>8}  "
          f"experiments")  # fmt: skip
    for r in rows:
        print(f"{r['case']:<6} {r['trials']:>6} {r['wall_s']:>9.1f} {r['trial_time_sum_s']:>18.1f} "
              f"{r['aim_s']:>8.0f}  {', '.join(r['experiments'])}")  # fmt: skip
        for name, t in r["per_experiment_s"].items():
            print(f"{'':<6} {'':>6} {'':>9} {t:>18.1f} {'':>8}    {name}")
    if missing or args.experiments:
        print(f"note: a subset: not timed: {', '.join(missing) or '-'}"
              + (f"; restricted to {', '.join(args.experiments)}" if args.experiments else ""),
              file=sys.stderr)  # fmt: skip


if __name__ == "__main__":
    main()
