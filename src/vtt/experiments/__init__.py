"""The paper's experiments in the digital twin, their metrics, figures and report.

``reproduce`` runs them all (``vtt reproduce``), ``report`` rebuilds the report
from saved results (``vtt report``), ``calibrate`` fits the simulator's unknown
physical parameters once (``vtt calibrate``). See :mod:`vtt.experiments.common`;
:mod:`vtt.experiments.backends` is the one place an experiment gets a backend from.
"""

from vtt.experiments.calibration import calibrate
from vtt.experiments.common import (
    EXPERIMENTS,
    Experiment,
    TrialResult,
    TrialSpec,
    TwinParams,
    calibrated_params,
    calibrated_twin,
    experiment_module,
    scene_options,
)
from vtt.experiments.errors import ExperimentError
from vtt.experiments.running import report, reproduce

__all__ = [
    "EXPERIMENTS",
    "Experiment",
    "ExperimentError",
    "TrialResult",
    "TrialSpec",
    "TwinParams",
    "calibrate",
    "calibrated_params",
    "calibrated_twin",
    "experiment_module",
    "report",
    "reproduce",
    "scene_options",
]
