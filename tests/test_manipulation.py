"""Experiment 3 (double tetrahedron grasp): metrics, summary, and a short simulated grasp."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vtt.control.config import CONTROL_PERIOD
from vtt.control.reference import Reference
from vtt.core.recorder import Recording
from vtt.experiments import manipulation as m
from vtt.experiments.backends import BackendFactory
from vtt.experiments.common import SIM, TrialResult, TrialSpec, calibrated_params
from vtt.experiments.grasp_trial import run_grasp_trial


def test_rmse_of_a_sine_is_its_amplitude_over_root_two_and_of_a_constant_its_magnitude():
    t = np.linspace(0.0, 10.0, 10_000, endpoint=False)  # ten whole periods
    error = np.column_stack([0.03 * np.sin(2 * np.pi * t), np.full_like(t, -0.02)])
    assert m.rmse(error) == pytest.approx([0.03 / math.sqrt(2), 0.02], rel=1e-6)


def _synthetic(T=200, offset=(0.01, 0.0, -0.02), force=63.0, cube_shift=(0.0, 0.0, 0.0)):
    """Signals of a made-up run: the grasp midpoint offset from the reference by ``offset``,
    a constant grasp force, the cube at the midpoint plus ``cube_shift``."""
    reference = np.column_stack([np.linspace(0, 0.5, T), np.zeros(T), np.full(T, 0.9)])
    axis = np.array([0.0, 1.0, 0.0])
    mid = reference + np.array(offset)
    nodes = np.zeros((T, 8, 3))
    nodes[:, 3] = mid - 0.14 * axis
    nodes[:, 7] = mid + 0.14 * axis
    F = np.zeros((T, 2, 3))
    F[:, 0] = 0.5 * force * axis + [0.0, 0.0, 4.0]  # a common part (carrying) cancels
    F[:, 1] = -0.5 * force * axis + [0.0, 0.0, 4.0]
    signals = {
        "node_positions": nodes,
        "true_node_positions": nodes,
        "box_cube_position": mid + np.array(cube_shift),
        "F_meas": F,
        "status": np.zeros((T, 12), dtype=int),
        "saturated": np.zeros((T, 12), dtype=bool),
        "cmd_valid": np.ones(T, dtype=bool),
    }
    return signals, reference, axis


def test_trial_metrics_recover_known_offsets_force_error_and_hold():
    signals, reference, axis = _synthetic()
    mask = np.ones(len(reference), dtype=bool)
    metrics = m.trial_metrics(signals, reference, (3, 7), axis, mask, ground=-0.04)
    assert metrics.rmse_x == pytest.approx(0.01)
    assert metrics.rmse_y == pytest.approx(0.0, abs=1e-12)
    assert metrics.rmse_z == pytest.approx(0.02)
    assert metrics.rmse_force == pytest.approx(3.0)
    assert metrics.held is True


def test_a_cube_that_slipped_six_centimetres_is_not_held():
    signals, reference, axis = _synthetic(cube_shift=(0.0, 0.0, -0.06))
    mask = np.ones(len(reference), dtype=bool)
    metrics = m.trial_metrics(signals, reference, (3, 7), axis, mask, ground=-0.04)
    assert metrics.held is False
    assert metrics.max_slip == pytest.approx(0.06)
    assert metrics.cube_rmse_z == pytest.approx(0.08)


def test_trials_cover_every_trajectory_controller_and_seed_and_quick_one_each():
    specs = m.trials(False, ("paper", "vtt-plus"))
    assert len(specs) == 7 * 2 * 3
    assert len({s.name for s in specs}) == len(specs)
    assert {s.params.trajectory for s in specs} == set(m.TRAJECTORIES)
    quick = m.trials(True, ("paper", "decoupled", "vtt-plus"))
    assert [s.controller for s in quick] == ["paper", "decoupled", "vtt-plus"]
    assert all(s.params.motion_time == m.QUICK_MOTION_TIME for s in quick)


def _result(controller, trajectory, seed, value, held=True):
    metrics = {k: value for k in m.METRICS}
    metrics.update(
        cube_rmse_x=value, cube_rmse_y=value, cube_rmse_z=value, max_slip=0.001, held=held,
        saturated_fraction=0.0, faults=[], motion_time=10.0,
    )  # fmt: skip
    spec = TrialSpec(m.NAME, f"{trajectory}/{controller}/seed{seed}", controller, seed,
                     {"trajectory": trajectory})  # fmt: skip
    return TrialResult(spec, metrics, None, None if held else "dropped")


def test_summary_averages_trials_and_carries_the_papers_values_and_ratios():
    results = [_result("paper", "x_line", s, v) for s, v in ((1, 0.01), (2, 0.02), (3, 0.03))]
    results += [_result("vtt-plus", "x_line", s, 0.005, held=s != 2) for s in (1, 2, 3)]
    typed = m.summarize(results)
    summary = typed.to_json()  # as summary.json holds it
    assert list(summary) == ["paper", "vtt-plus", "paper_values", "comparison"]
    cell = summary["paper"]["x_line"]
    assert cell["rmse_x"] == pytest.approx(0.02)
    assert cell["held"] is True and cell["trials"] == 3
    assert cell["paper"]["rmse_x"] == 0.0321
    assert cell["ratio"]["rmse_force"] == pytest.approx(0.02 / 7.30)
    assert summary["vtt-plus"]["x_line"]["held"] is False
    assert summary["vtt-plus"]["x_line"]["held_trials"] == 2
    assert summary["paper_values"]["z_line"]["rmse_z"] == 0.1372
    comparison = summary["comparison"]["x_line"]
    assert comparison["position_ratio"] == pytest.approx(0.25)
    assert comparison["halved"] is False  # a trial dropped the cube
    assert typed.cells["paper"]["x_line"].rmse_x == pytest.approx(0.02)
    section = m.report_section(typed, [])
    assert "0.0321 / 0.0200 (×0.62)" in section


def test_the_cube_is_held_through_a_short_grasp_with_the_paper_controller(tmp_path):
    spec = TrialSpec(m.NAME, "xy_circle/paper/seed1", "paper", 1,
                     {"trajectory": "xy_circle", "motion_time": 2.0})  # fmt: skip
    result = m.run_trial(spec, calibrated_params(), tmp_path)
    assert result.failure is None
    assert result.metrics["held"] is True
    assert result.metrics["max_slip"] < 0.01
    assert result.metrics["rmse_force"] < 10.0  # 60 N squeeze reached and held
    assert (tmp_path / result.recording).exists()


def test_a_rejected_tick_keeps_every_column_and_the_invalid_ticks_metric_counts_it(tmp_path):
    spec = TrialSpec(m.NAME, "xy_circle/paper/seed1", "paper", 1,
                     {"trajectory": "xy_circle", "motion_time": 3.0})  # fmt: skip
    trial = m.grasp_trial(spec, calibrated_params())
    bad_tick = 40

    good = trial.reference

    def one_bad_tick(t: float) -> Reference:
        if round(t / CONTROL_PERIOD) == bad_tick:  # one tick with an unusable reference
            return Reference({n: np.full(3, np.nan) for n in m.GRASP_NODES[m.CONFIGURATION]})
        return good(t)

    broken = replace(trial, reference=one_bad_tick)
    result = run_grasp_trial(spec, broken, calibrated_params(), tmp_path, SIM,
                             m.outcome_metrics, m.outcome_failure)  # fmt: skip
    assert result.metrics["invalid_ticks"] == 1
    rec = Recording.load(tmp_path / result.recording)
    assert {c.name for c in rec.columns} == set(rec.signals)
    for name in ("node_positions", "F_cmd", "F_meas", "true_node_positions", "box_cube_position"):
        assert len(rec[name]) == len(rec["time"]), name
    assert not rec["cmd_valid"][bad_tick] and rec["rejected"][bad_tick]
    assert np.isnan(rec["F_meas"][bad_tick]).all()
    assert np.isfinite(rec["F_meas"][bad_tick + 1]).all()
    assert math.isfinite(result.metrics["rmse_force"])  # the rejected tick's NaN left out


def test_the_emulator_runs_the_grasp_through_firmware_protocol_and_bridge(tmp_path):
    spec = TrialSpec(m.NAME, "xy_circle/paper/seed1", "paper", 1,
                     {"trajectory": "xy_circle", "motion_time": 3.0})  # fmt: skip
    sim = m.run_trial(spec, calibrated_params(), tmp_path / "sim")
    emulated = m.run_trial(spec, calibrated_params(), tmp_path / "emu", BackendFactory("emulator"))
    assert sim.failure is None and emulated.failure is None
    assert emulated.metrics["held"] is True
    # the same physics behind a different chain: close, not equal
    assert emulated.metrics["rmse_force"] == pytest.approx(sim.metrics["rmse_force"], abs=3.0)
    assert emulated.metrics["rmse_z"] == pytest.approx(sim.metrics["rmse_z"], abs=5e-3)
