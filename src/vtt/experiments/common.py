"""What every experiment shares: trials, results, the registry, running them, the parameters.

An experiment is a module with five module-level functions (:class:`Experiment`):
``trials`` lists its :class:`TrialSpec` s, ``run_trial`` runs one in the digital
twin and saves its :class:`~vtt.core.runner.Recording`, ``summarize`` turns
its results into its section of ``summary.json``, ``figures`` draws them and
``report_section`` writes its Markdown. :func:`reproduce` runs every registered
experiment over several processes and writes, under the output directory::

    runs/<experiment>/<trial name>.npz   every trial's Recording (docs/results-format.md)
    results.json                          {"meta": ..., "trials": [TrialResult...]}
    summary.json                          {<experiment>: its summary, ...}
    report.md, figures/*.png              the report (vtt.experiments.report)

:func:`report` rebuilds ``summary.json`` and the report from ``results.json``
and the saved runs, without simulating.

The simulator's physical parameters are the calibrated ones
(:func:`calibrated_params`, from ``calibration.json`` written by ``vtt calibrate``)
and are the same for every experiment: no per-experiment tuning.
"""

from __future__ import annotations

import datetime
import importlib
import json
import multiprocessing
import os
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

from vtt.errors import VttError, clip, shorten
from vtt.files import load_file
from vtt.sim.backend import SimParams
from vtt.sim.scene import MEMBER_FRICTION_COEFFICIENT, MEMBER_FRICTIONLOSS, TIMESTEP

#: Experiment name -> module, imported only when needed so that a missing module
#: leaves the others runnable.
EXPERIMENTS: dict[str, str] = {
    "spiral_zipper": "vtt.experiments.actuator",
    "node_force": "vtt.experiments.node_force",
    "manipulation": "vtt.experiments.manipulation",
    "octahedron": "vtt.experiments.octahedron",
}

#: Controllers compared by default (issue 5): the paper's and the two alternatives.
DEFAULT_CONTROLLERS = ("paper", "decoupled", "vtt-plus")

#: The committed result of ``vtt calibrate``.
CALIBRATION_FILE = Path(__file__).with_name("calibration.json")

#: A trial's seed is ``SEED_STRIDE * base seed + spec.seed``: base seed 0 keeps the
#: experiment's own seeds, other base seeds give disjoint ones.
SEED_STRIDE = 1000

RESULTS_FORMAT = "vtt-results/1"


class ExperimentError(VttError, RuntimeError):
    """An experiment is unknown, missing, or its saved results cannot be read."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial: picklable, it crosses process boundaries.

    Attributes:
        experiment: "spiral_zipper", "node_force", "manipulation" or "octahedron".
        name: Unique within the experiment, e.g. "x_line/paper/seed1"; also the
            saved run's path under ``runs/<experiment>/``.
        controller: "paper", "decoupled", "vtt-plus", "length", or "" (no controller).
        seed: Seed of every random process of the trial (sensors, radio).
        params: Experiment-specific settings (JSON-able: trajectory, target force, axis...).
    """

    experiment: str
    name: str
    controller: str
    seed: int
    params: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "params": dict(self.params)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TrialSpec:
        return cls(**{f.name: data[f.name] for f in fields(cls)})


@dataclass
class TrialResult:
    """What one trial gave.

    Attributes:
        spec: The trial.
        metrics: Plain numbers, bools and strings (JSON-able).
        recording: The saved run, relative to the output directory, or None.
        failure: Why the trial failed (dropped object, saturation, unreachable pose,
            divergence, an exception), or None. A failure is a result: it is shown.
        wall_time: Wall-clock time the trial took [s].
    """

    spec: TrialSpec
    metrics: dict[str, Any]
    recording: Path | None
    failure: str | None = None
    wall_time: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "spec": self.spec.to_json(),
            "metrics": self.metrics,
            "recording": None if self.recording is None else self.recording.as_posix(),
            "failure": self.failure,
            "wall_time": self.wall_time,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TrialResult:
        recording = data.get("recording")
        return cls(
            TrialSpec.from_json(data["spec"]),
            dict(data.get("metrics", {})),
            None if recording is None else Path(recording),
            data.get("failure"),
            float(data.get("wall_time", 0.0)),
        )


class Experiment(Protocol):
    """The module-level functions of an experiment module."""

    NAME: str

    def trials(self, quick: bool, controllers: Sequence[str]) -> list[TrialSpec]: ...

    def run_trial(self, spec: TrialSpec, sim: SimParams, out_dir: Path) -> TrialResult: ...

    def summarize(self, results: list[TrialResult]) -> dict: ...

    def figures(
        self, results: list[TrialResult], summary: dict, out_dir: Path
    ) -> list[tuple[str, Path]]:
        """(caption, PNG path relative to ``out_dir``), drawn with
        :func:`vtt.experiments.report.pyplot` and saved by ``report.save_figure``."""

    def simulated_seconds(self, spec: TrialSpec) -> float:
        """How much simulated time the trial takes [s], to schedule the long ones first and
        estimate the time left."""

    def report_section(self, summary: dict, figures: list[tuple[str, Path]]) -> str:
        """Markdown, starting with a "## Experiment N: ..." heading. A summary may hold an
        ``"agreement"`` list of {claim, paper, ours, agrees} rows for the report's
        agreement section."""


# --- registry --------------------------------------------------------------------------------
def experiment_module(name: str) -> ModuleType:
    """The module of experiment ``name``; a clear error when unknown or not installed."""
    try:
        path = EXPERIMENTS[name]
    except KeyError:
        raise ExperimentError(
            f"unknown experiment '{name}'; available: {sorted(EXPERIMENTS)}"
        ) from None
    try:
        return importlib.import_module(path)
    except ModuleNotFoundError as exc:
        if exc.name != path:
            raise  # a dependency of the module is missing: not ours to hide
        raise ExperimentError(
            f"experiment '{name}' is registered but its module {path} is not present"
        ) from exc


def available_experiments() -> dict[str, str | None]:
    """Each registered experiment -> None if its module loads, else why not."""
    out: dict[str, str | None] = {}
    for name in EXPERIMENTS:
        try:
            experiment_module(name)
            out[name] = None
        except ExperimentError as exc:
            out[name] = str(exc)
    return out


# --- parameters ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TwinParams(SimParams):
    """:class:`~vtt.sim.backend.SimParams` plus the scene's physical values that
    calibration fits (they live on :class:`~vtt.sim.scene.Scene`, not the plant).

    Attributes:
        member_frictionloss: Friction loss of every member [N] (the spherical
            joints' friction stand-in, ``Scene.member_frictionloss``).
        member_friction_coefficient: Friction loss per newton of member force [-]
            (``Scene.member_friction_coefficient``); 0, as experiments 1-2 cannot
            tell its values apart (``benchmarks/joint_friction_study.py`` varies it).
        timestep: Physics timestep of every scene [s] (``Scene.timestep``); not
            fitted: ``benchmarks/timestep_convergence.py`` compares the experiments'
            numbers at several steps.
    """

    member_frictionloss: float = MEMBER_FRICTIONLOSS
    member_friction_coefficient: float = MEMBER_FRICTION_COEFFICIENT
    timestep: float = TIMESTEP


def scene_options(sim: SimParams) -> dict[str, Any]:
    """The :class:`~vtt.sim.scene.Scene` keyword arguments that ``sim`` sets:
    build every experiment's scene as ``Scene(..., **scene_options(sim))``."""
    return {
        "member_frictionloss": getattr(sim, "member_frictionloss", MEMBER_FRICTIONLOSS),
        "member_friction_coefficient": getattr(
            sim, "member_friction_coefficient", MEMBER_FRICTION_COEFFICIENT
        ),
        "timestep": getattr(sim, "timestep", TIMESTEP),
    }


def params_with(values: Mapping[str, float], base: SimParams | None = None) -> TwinParams:
    """``base`` (default: the defaults) with ``values`` applied, named ``actuator.<field>``
    (SpiralZipperParams), ``load_cell.<field>`` (LoadCellParams) or ``member_frictionloss``."""
    base = base if base is not None else TwinParams()
    groups: dict[str, dict[str, float]] = {"actuator": {}, "load_cell": {}, "": {}}
    for key, value in values.items():
        group, _, attr = key.rpartition(".")
        if group not in groups:
            raise ExperimentError(
                f"unknown parameter '{key}'; valid: actuator.<field>, load_cell.<field>, "
                "member_frictionloss"
            )
        groups[group][attr] = float(value)
    try:
        plant = replace(
            base.plant,
            actuator=replace(base.plant.actuator, **groups["actuator"]),
            load_cell=replace(base.plant.load_cell, **groups["load_cell"]),
        )
        top = {f.name: getattr(base, f.name) for f in fields(SimParams)}
        frictionloss = groups[""].pop("member_frictionloss", None)
        if groups[""]:
            raise TypeError(f"unexpected parameters {sorted(groups[''])}")
        if frictionloss is None:
            frictionloss = scene_options(base)["member_frictionloss"]
        return TwinParams(
            **{**top, "plant": plant},
            member_frictionloss=frictionloss,
            member_friction_coefficient=scene_options(base)["member_friction_coefficient"],
            timestep=scene_options(base)["timestep"],
        )
    except TypeError as exc:
        raise ExperimentError(f"bad calibration parameters {dict(values)}: {exc}") from exc


def load_calibration(path: Path = CALIBRATION_FILE) -> dict[str, Any] | None:
    """The calibration record (``vtt calibrate``'s output), or None if there is none."""
    if not path.exists():
        return None
    return load_file(path, ExperimentError, "calibration", fmt="json")


def calibrated_params(path: Path = CALIBRATION_FILE) -> TwinParams:
    """The simulator's parameters with the fitted values of ``calibration.json`` applied
    (the defaults when the file is absent). :func:`fitted_names` says which were fitted."""
    record = load_calibration(path)
    return params_with(record["fitted"] if record else {})


def fitted_names(path: Path = CALIBRATION_FILE) -> tuple[str, ...]:
    """Names of the parameters the calibration fitted (empty without a calibration)."""
    record = load_calibration(path)
    return tuple(sorted(record["fitted"])) if record else ()


def params_to_json(sim: SimParams) -> dict[str, Any]:
    """``sim`` as plain data (a saved run's metadata): the values it was built from,
    not the ones derived from them (stall force, sample period...)."""

    def given(obj: Any) -> Any:
        if hasattr(obj, "__dataclass_fields__"):
            return {f.name: given(getattr(obj, f.name)) for f in fields(obj) if f.init}
        if isinstance(obj, Mapping):
            return {k: given(v) for k, v in obj.items()}
        return obj

    data = given(sim)
    for name, value in scene_options(sim).items():
        data.setdefault(name, value)
    return data


# --- running ---------------------------------------------------------------------------------
def controller_and_twin(
    name: str,
    truss: Any,
    scene: Any,
    sim: SimParams,
    seed: int,
    config: Any,
    grasp_nodes: Sequence[str] = (),
) -> tuple[Any, Any]:
    """The controller called ``name`` and a digital twin to run it on.

    The runner applies the module settings the controller relies on (vtt-plus's
    dead-zone compensation); ``grasp_nodes`` go to the ``length`` controller, the
    one that needs them.
    """
    from vtt.control.registry import make_controller
    from vtt.sim.backend import SimBackend

    options = {"grasp_nodes": tuple(grasp_nodes)} if name == "length" and grasp_nodes else {}
    controller = make_controller(name, truss, config, **options)
    backend = SimBackend(scene, sim, seed=seed)
    return controller, backend


def recording_path(spec: TrialSpec) -> Path:
    """Where a trial's Recording goes, relative to the output directory."""
    return Path("runs") / spec.experiment / f"{spec.name}.npz"


def trial_metadata(spec: TrialSpec, sim: SimParams) -> dict[str, Any]:
    """The metadata every saved run carries: its spec, seed and simulator parameters."""
    return {"spec": spec.to_json(), "seed": spec.seed, "sim": params_to_json(sim)}


def run_one(spec: TrialSpec, sim: SimParams, out_dir: Path) -> TrialResult:
    """Run one trial; an exception becomes a recorded failure, never a retry."""
    start = time.perf_counter()
    try:
        result = experiment_module(spec.experiment).run_trial(spec, sim, Path(out_dir))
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
    specs: Sequence[TrialSpec], sim: SimParams, out_dir: Path, jobs: int = 1, progress=None
) -> list[TrialResult]:
    """Run ``specs`` over ``jobs`` processes; results in the order of ``specs``."""
    out_dir = Path(out_dir)
    results: list[TrialResult | None] = [None] * len(specs)
    if jobs <= 1 or len(specs) <= 1:
        for i, spec in enumerate(specs):
            results[i] = run_one(spec, sim, out_dir)
            if progress:
                progress.update(results[i])
        return [r for r in results if r is not None]
    # Spawn: the same behaviour on every platform, and no forked MuJoCo state.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=context) as pool:
        # Longest first, so that the short trials fill the tail instead of one worker
        # finishing a long trial alone.
        order = sorted(range(len(specs)), key=lambda i: -expected_seconds(specs[i]))
        futures = {pool.submit(run_one, specs[i], sim, out_dir): i for i in order}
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
    force: bool = False,
) -> dict[str, Any]:
    """Run the paper's experiments in the digital twin and write the results and the report.

    Args:
        out_dir: Output directory (created). One that holds an earlier run is refused
            (results of two runs must not mix) unless ``force``, which first removes
            that run's files (:data:`RUN_ENTRIES`) and nothing else.
        quick: A reduced set, one trial each.
        controllers: Controllers to compare (each experiment uses those that apply).
        jobs: Worker processes (default: the number of CPUs).
        seed: Base seed; the same seed gives the same numbers.
        experiments: A subset of the registered experiments (default: every one present).
        command: The command line to quote in the report.
        force: Replace an earlier run in ``out_dir``.

    Returns:
        The summary (what ``summary.json`` holds).
    """
    out_dir = Path(out_dir)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ExperimentError(f"jobs must be >= 1, got {jobs}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ExperimentError(f"seed must be an integer >= 0, got {shorten(seed)}")
    from vtt.control.registry import CONTROLLERS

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

    _clear_out_dir(out_dir, force)  # before any trial: nothing runs to be thrown away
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
    results = run_trials(specs, sim, out_dir, jobs, Progress(specs))
    meta = {
        "format": RESULTS_FORMAT,
        "command": command or _default_command(quick, controllers, jobs, seed, out_dir),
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


#: What a run writes into its output directory (``--force`` removes these, nothing else).
RUN_ENTRIES = ("results.json", "summary.json", "report.md", "runs", "figures")


def _clear_out_dir(out_dir: Path, force: bool) -> None:
    """Refuse an output directory that is a file, or holds an earlier run unless
    ``force``; with ``force``, remove that run's entries."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ExperimentError(f"--out {out_dir} is a file; give a directory")
    earlier = [name for name in RUN_ENTRIES if (out_dir / name).exists()]
    if not earlier:
        return
    if not force:
        raise ExperimentError(
            f"{out_dir} holds an earlier run ({', '.join(earlier)}); give another --out, "
            "or --force to replace it"
        )
    for name in earlier:
        entry = out_dir / name
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _calibration_brief() -> dict[str, Any] | None:
    """The calibration record without its per-point search log (for the report)."""
    record = load_calibration()
    return None if record is None else {k: v for k, v in record.items() if k != "search"}


def _default_command(quick, controllers, jobs, seed, out_dir) -> str:
    parts = ["vtt reproduce", f"--out {out_dir}"]
    if quick:
        parts.append("--quick")
    if tuple(controllers) != DEFAULT_CONTROLLERS:
        parts += [f"--controller {c}" for c in controllers]
    parts.append(f"--jobs {jobs}")
    if seed:
        parts.append(f"--seed {seed}")
    return " ".join(parts)


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return value.as_posix()
    raise TypeError(f"not JSON-able: {value!r}")


#: Types of the metadata fields a report reads (another type: the results are damaged).
META_TYPES: dict[str, tuple[type, ...]] = {
    "format": (str,),
    "command": (str,),
    "seed": (int,),
    "quick": (bool,),
    "controllers": (list,),
    "jobs": (int,),
    "experiments": (list,),
    "skipped": (dict,),
    "date": (str,),
    "git_revision": (str, type(None)),
    "wall_time": (int, float),
    "sim": (dict,),
    "fitted": (list,),
    "calibration": (dict, type(None)),
}


def load_results(out_dir: str | Path) -> tuple[dict[str, Any], list[TrialResult]]:
    """``results.json`` of ``out_dir``: the run's metadata and every TrialResult."""
    meta, results, problems = _read_results(out_dir)
    if problems:
        raise ExperimentError(problems[0])
    return meta, results


def _read_results(out_dir: str | Path) -> tuple[dict[str, Any], list[TrialResult], list[str]]:
    """The metadata, the trials that can be read and what is wrong with the others.

    ExperimentError, naming the field, for a file that cannot be used at all.
    """
    path = Path(out_dir) / "results.json"
    if not path.exists():
        raise ExperimentError(f"no results in {out_dir}: {path} is missing; run vtt reproduce")
    data = load_file(path, ExperimentError, "results", fmt="json")
    if not isinstance(data, dict) or not isinstance(data.get("meta"), dict):
        raise ExperimentError(f"{path}: needs an object with 'meta' (an object) and 'trials'")
    meta = data["meta"]
    for key, types in META_TYPES.items():
        value = meta.get(key)
        bad_bool = isinstance(value, bool) and bool not in types
        if key in meta and (bad_bool or not isinstance(value, types)):
            kinds = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            raise ExperimentError(f"{path}: meta '{key}' must be {kinds}, got {shorten(value)}")
    trials = data.get("trials")
    if not isinstance(trials, list):
        raise ExperimentError(f"{path}: 'trials' must be a list, got {shorten(trials)}")
    results, problems = [], []
    for i, item in enumerate(trials):
        try:
            results.append(TrialResult.from_json(item))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            problems.append(f"trial {i} cannot be read ({clip(repr(exc), 60)})")
    return meta, results, problems


def summarize(results: Sequence[TrialResult], problems: list[str] | None = None) -> dict[str, Any]:
    """Every experiment's ``summarize`` over its own results, keyed by experiment.

    With ``problems``, an experiment whose saved metrics cannot be summarised is left
    out and said there, and the others are summarised (a damaged results file)."""
    by_experiment: dict[str, list[TrialResult]] = {}
    for r in results:
        by_experiment.setdefault(r.spec.experiment, []).append(r)
    summary = {}
    for name, rs in by_experiment.items():
        try:
            summary[name] = experiment_module(name).summarize(rs)
        except (VttError, KeyError, TypeError, ValueError, AttributeError) as exc:
            if problems is None:
                raise
            problems.append(f"'{clip(name, 40)}' cannot be summarised from its metrics "
                            f"({clip(repr(exc), 50)})")  # fmt: skip
    return summary


def report(out_dir: str | Path) -> dict[str, Any]:
    """Rebuild ``summary.json`` and the report of ``out_dir`` from its saved results
    (``results.json`` and ``runs/``), without simulating. Returns the summary.

    Damaged results (trials that cannot be read, metrics that cannot be summarised,
    recordings missing from ``runs/``) still give the report of what can be drawn; it
    lists the problems, and then ExperimentError says what is missing."""
    from vtt.experiments.report import write_report

    out_dir = Path(out_dir)
    meta, results, problems = _read_results(out_dir)
    missing = [
        r for r in results if r.recording is not None and not (out_dir / r.recording).is_file()
    ]
    if missing:
        problems.append(f"{len(missing)} recording(s) missing (first: {missing[0].recording}): "
                        "their figures are left out")  # fmt: skip
    summary = summarize(results, problems)
    (out_dir / "summary.json").write_text(
        json.dumps(summary, indent=1, sort_keys=False, default=_json_default)
    )
    path = write_report(out_dir, meta, results, summary)
    if problems:
        lines = ["", "## Problems with the saved results", ""] + [f"- {p}" for p in problems]
        path.write_text(path.read_text() + "\n".join(lines) + "\n")
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ExperimentError(
            f"{problems[0]}{more}: damaged results in {out_dir}; report.md shows the rest"
        )
    return summary
