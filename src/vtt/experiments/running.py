"""Running the experiments: trials over several processes, their progress, the results on
disk, and the report rebuilt from them (``vtt reproduce``, ``vtt report``)."""

from __future__ import annotations

import datetime
import json
import multiprocessing
import os
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any

from vtt.control.registry import CONTROLLERS
from vtt.experiments.backends import BackendFactory
from vtt.experiments.common import (
    DEFAULT_CONTROLLERS,
    EXPERIMENTS,
    RESULTS_FORMAT,
    SEED_STRIDE,
    SIM,
    TrialResult,
    TrialSpec,
    available_experiments,
    calibrated_params,
    experiment_module,
    fitted_names,
    load_calibration,
    params_to_json,
)
from vtt.experiments.errors import ExperimentError
from vtt.experiments.report import write_report
from vtt.sim.backend import SimParams


def run_one(
    spec: TrialSpec, sim: SimParams, out_dir: Path, make_backend: BackendFactory = SIM
) -> TrialResult:
    """Run one trial; an exception becomes a recorded failure, never a retry."""
    start = time.perf_counter()
    try:
        module = experiment_module(spec.experiment)
        result = module.run_trial(spec, sim, Path(out_dir), make_backend)
    except Exception as exc:  # noqa: BLE001 - a failed trial is a result, shown in the report
        detail = traceback.format_exc(limit=-3)
        result = TrialResult(
            spec, {"exception": detail}, None, failure=f"{type(exc).__name__}: {exc}"
        )
    result.wall_time = time.perf_counter() - start
    return result


def expected_seconds(spec: TrialSpec) -> float:
    """Simulated time of a trial [s], as its experiment estimates it."""
    return float(experiment_module(spec.experiment).simulated_seconds(spec))


class Progress:
    """Which experiment, which trial, time left: one line per finished trial on stderr.

    Time left: the elapsed time scaled by the simulated time still to run over the
    simulated time done (trials differ a hundredfold in length).
    """

    def __init__(self, specs: Sequence[TrialSpec], stream=None) -> None:
        self.total = len(specs)
        self.done = 0
        self.work = sum(expected_seconds(s) for s in specs)
        self.work_done = 0.0
        self.start = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr

    def update(self, result: TrialResult) -> None:
        self.done += 1
        self.work_done += expected_seconds(result.spec)
        elapsed = time.perf_counter() - self.start
        left = elapsed / max(self.work_done, 1e-9) * max(self.work - self.work_done, 0.0)
        status = "FAILED " + (result.failure or "") if result.failure else "ok"
        spec = result.spec
        print(
            f"[{self.done:>{len(str(self.total))}}/{self.total}] {spec.experiment}: {spec.name} "
            f"({result.wall_time:.1f} s) {status} | elapsed {elapsed:.0f} s, ~{left:.0f} s left",
            file=self.stream,
            flush=True,
        )


def run_trials(
    specs: Sequence[TrialSpec],
    sim: SimParams,
    out_dir: Path,
    jobs: int = 1,
    progress=None,
    make_backend: BackendFactory = SIM,
) -> list[TrialResult]:
    """Run ``specs`` over ``jobs`` processes on backends from ``make_backend``; results
    in the order of ``specs``."""
    out_dir = Path(out_dir)
    results: list[TrialResult | None] = [None] * len(specs)
    if jobs <= 1 or len(specs) <= 1:
        for i, spec in enumerate(specs):
            results[i] = run_one(spec, sim, out_dir, make_backend)
            if progress:
                progress.update(results[i])
        return [r for r in results if r is not None]
    # Spawn: the same behaviour on every platform, and no forked MuJoCo state.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=context) as pool:
        # Longest first, so that the short trials fill the tail instead of one worker
        # finishing a long trial alone.
        order = sorted(range(len(specs)), key=lambda i: -expected_seconds(specs[i]))
        futures = {pool.submit(run_one, specs[i], sim, out_dir, make_backend): i for i in order}
        for future in as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as exc:  # noqa: BLE001 - the worker itself died
                results[i] = TrialResult(
                    specs[i], {}, None, failure=f"worker failed: {type(exc).__name__}: {exc}"
                )
            if progress:
                progress.update(results[i])
    return [r for r in results if r is not None]


def git_revision() -> str | None:
    """The source tree's git revision (with "+dirty" for local changes), if it is a checkout."""
    root = Path(__file__).resolve().parents[3]
    try:
        rev = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("+dirty" if dirty else "")


def reproduce(
    out_dir: str | Path = "results",
    quick: bool = False,
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    jobs: int | None = None,
    seed: int = 0,
    experiments: Sequence[str] | None = None,
    command: str | None = None,
    backend: str = "sim",
) -> dict[str, Any]:
    """Run the paper's experiments and write the results and the report.

    Args:
        out_dir: Output directory (created).
        quick: A reduced set, one trial each.
        controllers: Controllers to compare (each experiment uses those that apply).
        jobs: Worker processes (default: the number of CPUs).
        seed: Base seed; the same seed gives the same numbers.
        experiments: A subset of the registered experiments (default: every one present).
        command: The command line to quote in the report.
        backend: What runs them: ``sim`` (the digital twin) or ``emulator`` (the real
            firmware, wire protocol and bridge on the twin).

    Returns:
        The summary (what ``summary.json`` holds).
    """
    out_dir = Path(out_dir)
    make_backend = BackendFactory(backend)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ExperimentError(f"jobs must be >= 1, got {jobs}")
    controllers = tuple(controllers)
    if not controllers:
        raise ExperimentError("give at least one controller")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ExperimentError(f"unknown controllers {unknown}; available: {sorted(CONTROLLERS)}")
    available = available_experiments()
    names = list(EXPERIMENTS) if experiments is None else list(experiments)
    for name in names:
        if name not in EXPERIMENTS:
            raise ExperimentError(f"unknown experiment '{name}'; available: {sorted(EXPERIMENTS)}")
    missing = {n: available[n] for n in names if available[n] is not None}
    if experiments is not None and missing:
        raise ExperimentError("; ".join(str(v) for v in missing.values()))
    names = [n for n in names if n not in missing]
    for name in missing:
        print(f"note: skipping experiment '{name}': {missing[name]}", file=sys.stderr)

    specs: list[TrialSpec] = []
    for name in names:
        for spec in experiment_module(name).trials(quick, controllers):
            specs.append(replace(spec, seed=SEED_STRIDE * seed + spec.seed))
    sim = calibrated_params()
    started = datetime.datetime.now(datetime.UTC)
    t0 = time.perf_counter()
    print(
        f"vtt reproduce: {len(specs)} trials of {', '.join(names)} on {jobs} process(es)",
        file=sys.stderr,
    )
    results = run_trials(specs, sim, out_dir, jobs, Progress(specs), make_backend)
    meta = {
        "format": RESULTS_FORMAT,
        "command": command or _default_command(quick, controllers, jobs, seed, out_dir, backend),
        "backend": backend,
        "seed": seed,
        "quick": quick,
        "controllers": list(controllers),
        "jobs": jobs,
        "experiments": names,
        "skipped": missing,
        "date": started.isoformat(timespec="seconds"),
        "git_revision": git_revision(),
        "wall_time": time.perf_counter() - t0,
        "sim": params_to_json(sim),
        "fitted": list(fitted_names()),
        "calibration": _calibration_brief(),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    data = {"meta": meta, "trials": [r.to_json() for r in results]}
    (out_dir / "results.json").write_text(json.dumps(data, indent=1, default=_json_default))
    return report(out_dir)


def _calibration_brief() -> dict[str, Any] | None:
    """The calibration record without its per-point search log (for the report)."""
    record = load_calibration()
    return None if record is None else {k: v for k, v in record.items() if k != "search"}


def _default_command(quick, controllers, jobs, seed, out_dir, backend) -> str:
    parts = ["vtt reproduce", f"--out {out_dir}"]
    if quick:
        parts.append("--quick")
    if tuple(controllers) != DEFAULT_CONTROLLERS:
        parts += [f"--controller {c}" for c in controllers]
    parts.append(f"--jobs {jobs}")
    if seed:
        parts.append(f"--seed {seed}")
    if backend != "sim":
        parts.append(f"--backend {backend}")
    return " ".join(parts)


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return value.as_posix()
    raise TypeError(f"not JSON-able: {value!r}")


def load_results(out_dir: str | Path) -> tuple[dict[str, Any], list[TrialResult]]:
    """``results.json`` of ``out_dir``: the run's metadata and every TrialResult."""
    path = Path(out_dir) / "results.json"
    if not path.exists():
        raise ExperimentError(f"no results in {out_dir}: {path} is missing; run vtt reproduce")
    try:
        data = json.loads(path.read_text())
        return data["meta"], [TrialResult.from_json(r) for r in data["trials"]]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ExperimentError(f"cannot read {path}: {exc}") from exc


def summarize(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Every experiment's ``summarize`` over its own results, keyed by experiment."""
    by_experiment: dict[str, list[TrialResult]] = {}
    for r in results:
        by_experiment.setdefault(r.spec.experiment, []).append(r)
    return {name: experiment_module(name).summarize(rs) for name, rs in by_experiment.items()}


def report(out_dir: str | Path) -> dict[str, Any]:
    """Rebuild ``summary.json`` and the report of ``out_dir`` from its saved results
    (``results.json`` and ``runs/``), without simulating. Returns the summary."""
    out_dir = Path(out_dir)
    meta, results = load_results(out_dir)
    summary = summarize(results)
    (out_dir / "summary.json").write_text(
        json.dumps(summary, indent=1, sort_keys=False, default=_json_default)
    )
    write_report(out_dir, meta, results, summary)
    return summary
