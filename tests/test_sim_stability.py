"""The timestep guard's bound is the real one, and the divergence monitor names what broke."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
import sim_scenes as S

from vtt.errors import DivergenceError, SimulationError, UnstableTimestepError
from vtt.sim import mjcf
from vtt.sim.scene import Scene
from vtt.sim.stability import (
    DivergenceMonitor,
    check_timestep,
    max_angular_frequency,
    stable_timestep,
)


def started(scene):
    model = mjcf.build_model(scene)
    data = mujoco.MjData(model)
    mjcf.reset(model, data, scene)
    index = mjcf.SceneIndex.of(model, scene)
    return model, data, index, DivergenceMonitor(model, index, data)


def test_single_member_frequency_is_sqrt_k_over_m():
    scene = Scene(S.bench_truss())
    m = S.NODE_MASS + 0.5 * S.MEMBER_MASS
    assert max_angular_frequency(scene) == pytest.approx(math.sqrt(20000 / m))


def test_frequency_matches_a_finite_difference_stiffness_of_the_mujoco_model():
    # Independent check: the stiffness K of the compiled model by finite differences of
    # qfrc_actuator over the apex's qpos, then the generalized eigenvalue against its mass.
    scene = Scene(S.tetrahedron(), member_damping=0.0, member_frictionloss=0.0)
    model, data, _, _ = started(scene)
    h = 1e-7
    K = np.zeros((3, 3))
    for j in range(3):
        for sign in (1.0, -1.0):
            mujoco.mj_resetDataKeyframe(model, data, 0)
            data.qpos[j] += sign * h
            mujoco.mj_forward(model, data)
            K[:, j] -= sign * data.qfrc_actuator[:3] / (2 * h)
    mass = model.body_mass[model.jnt_bodyid[0]]
    omega = math.sqrt(np.linalg.eigvalsh(K / mass)[-1])
    assert max_angular_frequency(scene) == pytest.approx(omega, rel=1e-5)


def test_default_timestep_passes_the_guard():
    for scene in (Scene(S.tetrahedron()), Scene(S.pyramid()), S.grasp_scene(), S.bench_scene()):
        check_timestep(scene)


def test_guard_rejects_a_big_timestep_and_says_the_largest_stable_one():
    scene = Scene(S.tetrahedron(), timestep=0.02)
    limit = stable_timestep(scene)
    with pytest.raises(UnstableTimestepError, match=f"largest stable timestep is {limit:.4g} s"):
        check_timestep(scene)
    check_timestep(dataclasses.replace(scene, timestep=0.99 * limit))


@pytest.mark.parametrize("truss", [S.tetrahedron, S.pyramid])
def test_bound_is_sharp_a_step_just_under_it_is_stable_and_one_over_it_diverges(truss):
    # Undamped springs: implicitfast integrates damping implicitly, stiffness explicitly.
    scene = Scene(truss(), member_damping=0.0, member_frictionloss=0.0, ground=None)
    bound = stable_timestep(scene, safety=1.0)

    def run(factor):
        model, data, _, monitor = started(dataclasses.replace(scene, timestep=factor * bound))
        data.qvel[:] = 0.01
        for _ in range(int(1.0 / model.opt.timestep)):
            mujoco.mj_step(model, data)
            monitor.check(data)
        return np.abs(data.qvel).max()

    assert run(0.95) < 1.0  # bounded: the unstable case grows past 20 m/s
    with pytest.raises(DivergenceError, match=r"at t = \d+\.\d+ s: 'n\d' moves at"):
        run(1.2)


def test_monitor_names_the_node_with_a_non_finite_state():
    model, data, _, monitor = started(Scene(S.pyramid()))
    mujoco.mj_step(model, data, 10)
    monitor.check(data)
    data.qvel[1] = np.nan  # n4's y velocity
    at = f"{10 * model.opt.timestep:.4f}".replace(".", r"\.")
    with pytest.raises(DivergenceError, match=rf"t = {at} s: non-finite state at \['n4'\]"):
        monitor.check(data)


def test_monitor_names_the_fastest_node():
    model, data, _, monitor = started(S.grasp_scene())
    data.qvel[3:6] = [0.0, 30.0, 0.0]  # n7
    with pytest.raises(DivergenceError, match="'n7' moves at 30 m/s"):
        monitor.check(data)


def test_monitor_surfaces_mujoco_warnings(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    model, data, index, monitor = started(Scene(S.tetrahedron()))
    data.ctrl[0] = np.inf  # MuJoCo zeroes a bad ctrl and warns
    mujoco.mj_step(model, data)
    with pytest.raises(SimulationError, match="mjWARN_BADCTRL"):
        monitor.check(data)
    monitor.check(data)  # a warning is reported once


def test_monitor_refuses_a_non_positive_speed_limit():
    model, data, index, _ = started(Scene(S.tetrahedron()))
    with pytest.raises(SimulationError, match="max_speed must be > 0"):
        DivergenceMonitor(model, index, data, max_speed=0.0)


def test_guard_refuses_a_safety_outside_zero_one():
    with pytest.raises(SimulationError, match="safety must be in"):
        check_timestep(Scene(S.tetrahedron()), safety=1.5)


def test_monitor_watches_only_the_data_it_was_made_with():
    model, data, _, monitor = started(Scene(S.pyramid()))
    with pytest.raises(SimulationError, match="the MjData it was made with"):
        monitor.check(mujoco.MjData(model))
