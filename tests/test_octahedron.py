"""Experiment 4 (octahedron two-box transfer): the scene closes, the nodes clear the boxes."""

from __future__ import annotations

import numpy as np
import pytest

from vtt.control.grasp import grasp_force
from vtt.control.sequences import (
    OCTAHEDRON_GRASP_FORCE,
    OCTAHEDRON_UNSTATED_TIMES,
    PAPER_FORCE_RAMP_RATE,
    MoveBy,
)
from vtt.experiments import octahedron as o
from vtt.experiments.common import TrialResult, TrialSpec, calibrated_params
from vtt.truss.kinematics import lengths_from_positions
from vtt.truss.library import GRASP_NODES, configuration
from vtt.truss.statics import node_forces


def test_the_papers_offsets_land_box_1_on_pile_2_and_box_2_on_box_1():
    outcome = o.planned_outcome()
    assert outcome["box1"]["lands_on"] == "pile2"
    assert outcome["box2"]["lands_on"] == "box1"
    assert 0.0 < outcome["box1"]["drop"] <= 0.01
    assert 0.0 < outcome["box2"]["drop"] <= 0.03


def test_the_scene_numbers_close_by_hand():
    # Box 1 grasped at z 0.45 (0.15 pedestal + two boxes less half a box), +0.08, -0.4:
    # released at 0.13, bottom 0.03, 5 mm over pile 2's top at 0.025; it then rests with
    # its top at 0.225. Box 2 grasped at 0.25, +0.1: bottom at 0.25, 2.5 cm over box 1.
    first, second = o.grasp_centers()
    assert first[2] == pytest.approx(0.45) and second[2] == pytest.approx(0.25)
    assert o.PILE_2_TOP == pytest.approx(0.025)
    outcome = o.planned_outcome()
    assert outcome["box1"]["release_center"] == pytest.approx([0.0, 0.5, 0.13])
    assert outcome["box1"]["drop"] == pytest.approx(0.005)
    assert outcome["box2"]["release_center"] == pytest.approx([0.0, 0.5, 0.35])
    assert outcome["box2"]["drop"] == pytest.approx(0.025)


def _trial(controller="paper"):
    return o.grasp_trial(TrialSpec(o.NAME, "transfer", controller, 1, {}), calibrated_params())


def _reference_poses(seq, times):
    trial = _trial()
    truss = trial.scene.truss
    g0, g1 = trial.grasp_indices
    reference = trial.reference
    for t in times:
        ref = reference(float(t))
        P = truss.positions.copy()
        P[g0], P[g1] = ref.positions["g0"], ref.positions["g1"]
        yield t, ref, P, truss


def test_the_grasp_members_stay_inside_their_stroke_over_the_whole_reference():
    seq = o.sequence()
    for _, _, P, truss in _reference_poses(seq, np.linspace(0, seq.duration, 400)):
        lengths = lengths_from_positions(truss, P)
        lo, hi = truss.length_limits.T
        assert np.all(lengths > lo + 0.05) and np.all(lengths < hi)


def test_the_nodes_are_open_whenever_they_move_without_a_box():
    seq = o.sequence()
    width = o.contact_width()
    for t, ref, _, _ in _reference_poses(seq, np.linspace(0, seq.duration, 600)):
        index, phase, _ = seq.phase_at(float(t))
        moving = np.linalg.norm(seq.object_trajectory.velocity(float(t))) > 1e-6
        gap = np.linalg.norm(ref.positions["g0"] - ref.positions["g1"]) - width
        if moving and o.carried_box(seq, index) is None and phase.kind != "move_to_pose":
            pytest.fail(f"moving without a box outside a move_to_pose at t={t}")
        if phase.kind == "move_by":
            assert gap == pytest.approx(0.0, abs=1e-12)  # carrying: closed on the box
        if phase.kind == "move_to_pose" and index > 0 and seq.phase_at(float(t))[2] < 30.0:
            assert gap == pytest.approx(0.06)  # leaving pile 2: fully open (3 cm a side)


def test_a_short_simulated_grasp_lifts_box_1_off_box_2(tmp_path):
    spec = TrialSpec(o.NAME, "transfer/paper/seed1", "paper", 1, {"quick": True})
    result = o.run_trial(spec, calibrated_params(), tmp_path)
    assert result.failure is None and result.metrics["dropped"] == []
    box1, box2 = (np.array(result.metrics["final_positions"][b]) for b in o.BOXES)
    assert box1[2] - 0.45 == pytest.approx(0.08, abs=0.02)  # lifted with the grasp
    assert box2[2] == pytest.approx(0.25, abs=0.005)  # left on pile 1
    assert result.metrics["rmse_force"] < 6.0


def test_summary_has_success_duration_and_the_papers_duration_per_controller():
    metrics = {"success": True, "duration_s": 290.3, "rmse_force": 1.5, "max_slip": 0.004,
               "placed": {"box1": True, "box2": True}, "dropped": [], "phases": []}  # fmt: skip
    results = [TrialResult(TrialSpec(o.NAME, f"transfer/{c}/seed1", c, 1, {}), metrics, None)
               for c in ("paper", "vtt-plus")]  # fmt: skip
    summary = o.summarize(results)
    assert set(summary) == {"paper", "vtt-plus"}
    assert summary["paper"].success is True
    assert summary["paper"].duration_s == 290.3
    assert summary["paper"].paper_duration_s == o.PAPER_DURATION
    written = summary.to_json()  # as summary.json holds it
    assert list(written) == ["paper", "vtt-plus"] and written["paper"]["grasp_force"] == 12.0
    assert "| paper | yes |" in o.report_section(summary, [])


def test_the_reference_is_continuous_and_every_lift_starts_from_a_settled_grasp():
    # P_des moves at most the fastest move's top speed per tick; the squeeze moves only
    # at the paper's 10 N/s ramps (no carrying feed-forward for the paper's F_des).
    seq = o.sequence()
    trial = _trial()
    reference, axis = trial.reference, trial.axis
    dt = 0.05
    times = np.arange(0.0, seq.duration, dt)
    refs = [reference(t) for t in times]
    P = np.array([np.concatenate([r.positions["g0"], r.positions["g1"]]) for r in refs])
    F = np.array([np.concatenate([r.forces["g0"], r.forces["g1"]]) for r in refs])
    moves = [p for p in seq.phases if isinstance(p, MoveBy)]
    fastest = max(1.875 * np.linalg.norm(p.delta) / p.duration for p in moves)  # min-jerk peak
    assert np.abs(np.diff(P, axis=0)).max() <= fastest * dt * (1 + 1e-6)
    assert np.abs(np.diff(F, axis=0)).max() <= 0.5 * PAPER_FORCE_RAMP_RATE * dt * (1 + 1e-6)
    lifts = [i for i, p in enumerate(seq.phases) if isinstance(p, MoveBy) and p.delta[2] > 0]
    assert len(lifts) == 2
    for i in lifts:  # over the settle before it: squeeze at 12 N, nodes on the faces, still
        start = float(seq.starts[i])
        for t, ref in zip(times, refs, strict=True):
            if start - OCTAHEDRON_UNSTATED_TIMES["settle"] <= t < start:
                squeeze = grasp_force(ref.forces["g0"], ref.forces["g1"], axis)
                assert squeeze == pytest.approx(OCTAHEDRON_GRASP_FORCE)
                width = np.linalg.norm(ref.positions["g0"] - ref.positions["g1"])
                assert width == pytest.approx(o.contact_width(), abs=1e-12)
                assert np.linalg.norm(seq.object_trajectory.velocity(t)) < 1e-12


def test_the_trial_starts_opened_around_box_1_where_its_reference_starts_and_closes_on_it():
    # The scene's start pose is the reference's at t = 0: the grasp nodes 3 cm off box 1's
    # faces on either side, centred on it; by the end of the approach they touch its faces.
    trial = _trial()
    g0, g1 = trial.grasp_indices
    P = trial.scene.truss.positions
    start = trial.reference(0.0)
    assert np.allclose(P[g0], start.positions["g0"]) and np.allclose(P[g1], start.positions["g1"])
    first, _ = o.grasp_centers()
    assert np.allclose(0.5 * (P[g0] + P[g1]), first)
    assert np.linalg.norm(P[g1] - P[g0]) == pytest.approx(o.BOX_SIZE + 2 * o.NODE_RADIUS + 0.06)
    approach_end = float(o.sequence().starts[1])
    closed = trial.reference(approach_end)
    gap = np.linalg.norm(closed.positions["g0"] - closed.positions["g1"]) - o.contact_width()
    assert gap == pytest.approx(0.0, abs=1e-12)


def test_vtt_plus_alone_carries_the_boxes_weight_while_a_box_is_carried():
    seq = o.sequence()
    carry = next(i for i, p in enumerate(seq.phases) if isinstance(p, MoveBy))
    t = 0.5 * float(seq.starts[carry] + seq.starts[carry + 1])
    weight = 0.309 * 9.81  # the task's box mass [kg] times g
    for controller, share in (("paper", 0.0), ("vtt-plus", 0.5 * weight)):
        forces = _trial(controller).reference(t).forces
        assert forces["g0"][2] == pytest.approx(share, rel=1e-3)
        assert forces["g1"][2] == pytest.approx(share, rel=1e-3)


def test_the_transfers_grasp_force_is_the_controllers_own_where_it_computes_one():
    """F_meas (the controller's eq. (4), of the readings as it reads them) where it is a
    number; eq. (4) of the raw readings at its kinematics in the length-control ticks."""
    truss = configuration("octahedron")
    a, b = (truss.node_index(n) for n in GRASP_NODES["octahedron"])
    axis = truss.positions[b] - truss.positions[a]
    rng = np.random.default_rng(3)
    ticks = 6
    forces = rng.uniform(-10.0, 30.0, (ticks, truss.num_members))
    P = np.repeat(truss.positions[None], ticks, axis=0)
    own = rng.uniform(-20.0, 20.0, (ticks, 2, 3))
    own[[1, 4]] = np.nan  # length-control ticks: eq. (5) not computed
    signals = {"time": np.arange(ticks) * 0.02, "force": forces, "node_positions": P,
               "F_meas": own}  # fmt: skip
    got = o.measured_grasp_force(truss, signals, (a, b), axis)
    for k in range(ticks):
        if k in (1, 4):
            F = node_forces(truss, forces[k], positions=P[k]).reshape(-1, 3)
            want = grasp_force(F[a], F[b], axis)
        else:
            want = grasp_force(own[k, 0], own[k, 1], axis)
        assert got[k] == pytest.approx(float(want), abs=1e-9)
