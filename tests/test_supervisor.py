"""The supervisor: faults from what the modules report, and the reaction within 3 periods."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vtt.core.signals import Command, ControllerDiagnostics, MemberCommand, ModuleState, Observation
from vtt.core.supervisor import LINK_TIMEOUT, Supervisor
from vtt.session import HELD_DISTANCE, run_task
from vtt.tasks.io import load_task, task_from_dict, task_to_dict
from vtt.tasks.references import plan
from vtt.truss.library import configuration
from vttmod.modes import MODE_HOLD, STATUS_SATURATED, STATUS_SENSOR

EXAMPLES = Path(__file__).parents[1] / "examples" / "tasks"
TRUSS = configuration("tetrahedron")


def observation(t, **changes):
    modules = {}
    for name in TRUSS.member_names:
        state = ModuleState(1.2, 10.0, 0.0, MODE_HOLD, 0, t)
        modules[name] = state._replace(**changes.get(name, {}))
    return Observation(t, modules)


GOOD = Command({m: MemberCommand.hold() for m in TRUSS.member_names})
REJECTED = Command(GOOD.members, (), False, ControllerDiagnostics.empty(4, 1, "invalid reference"))


def test_a_healthy_tick_raises_nothing_and_a_warning_bit_is_not_a_fault():
    sup = Supervisor(TRUSS)
    assert sup.check(0.0, observation(0.0), GOOD) == []
    assert sup.check(0.02, observation(0.02, m03={"status": STATUS_SATURATED}), GOOD) == []


def test_a_sensor_bit_is_one_fault_with_the_policy_even_if_it_stays():
    sup = Supervisor(TRUSS, policy="stop")
    first = sup.check(0.0, observation(0.0, m03={"status": STATUS_SENSOR}), GOOD)
    again = sup.check(0.02, observation(0.02, m03={"status": STATUS_SENSOR}), GOOD)
    assert [(f.kind, f.member, f.reaction) for f in first] == [("sensor", "m03", "stop")]
    assert again == [] and len(sup.faults) == 1


@pytest.mark.parametrize(
    ("change", "kind"),
    [
        ({"force": math.nan}, "nan_reading"),
        ({"length": math.inf}, "nan_reading"),
        ({"length": 5.0}, "out_of_range"),
        ({"force": 1e4}, "out_of_range"),
    ],
)
def test_bad_readings_are_faults(change, kind):
    sup = Supervisor(TRUSS)
    assert [f.kind for f in sup.check(0.0, observation(0.0, m13=change), GOOD)] == [kind]


@pytest.mark.parametrize("ticks", [1, 3, 5])
def test_rejections_are_a_fault_only_when_they_persist(ticks):
    sup = Supervisor(TRUSS, rejection_ticks=ticks)
    seen = []
    for i in range(ticks + 2):
        command = GOOD if i == 0 else REJECTED  # one good tick, then rejections
        seen.append(bool(sup.check(0.02 * i, observation(0.02 * i), command)))
    assert seen.index(True) == ticks  # the ticks-th rejection in a row
    sup = Supervisor(TRUSS, rejection_ticks=ticks)
    for i in range(3 * ticks):  # alternating: never `ticks` in a row unless ticks == 1
        sup.check(0.02 * i, observation(0.02 * i), REJECTED if i % 2 else GOOD)
    assert bool(sup.faults) == (ticks == 1)


def test_a_module_clock_going_back_is_a_reboot_and_a_stale_state_a_link_loss():
    sup = Supervisor(TRUSS)
    sup.check(0.0, observation(5.0), GOOD)
    assert [f.kind for f in sup.check(0.02, observation(5.02, m01={"time": 0.01}), GOOD)] == [
        "reboot"
    ]
    sup = Supervisor(TRUSS)
    t, kinds = 0.0, []
    while t < 2 * LINK_TIMEOUT and not kinds:
        frozen = {"m12": {"time": 0.0}}
        kinds = [f.kind for f in sup.check(t, observation(t, **frozen), GOOD)]
        t += 0.02
    assert kinds == ["link_loss"] and LINK_TIMEOUT < t <= LINK_TIMEOUT + 0.05


def held_within_3_periods(result, first, silent=()):
    """Hold sent in tick ``first`` (the first state frame carrying the fault) and every module
    (but the ``silent`` ones, which report nothing) reporting hold within 3 control periods
    of it, and from then on."""
    s = result.recording.signals
    assert result.faults[0].time == s["time"][first]
    assert np.all(s["cmd_mode"][first:] == MODE_HOLD)  # hold sent in that very tick
    heard = [i for i, name in enumerate(result.recording.members) if name not in silent]
    reported = np.all(s["mode"][:, heard] == MODE_HOLD, axis=1)
    held_at = first + int(np.argmax(reported[first:]))
    assert reported[first:].any() and held_at - first <= 3
    assert reported[held_at:].all()  # and it stays in hold


@pytest.mark.parametrize("backend", ["sim", "emulator"])
def test_a_stuck_load_cell_ends_in_hold_within_3_periods(backend):
    result = run_task(load_task(EXAMPLES / "grasp_stuck_load_cell.yaml"), backend)
    assert not result.ok
    assert [(f.kind, f.member) for f in result.faults] == [("sensor", "m03")]
    s = result.recording.signals
    member = result.recording.members.index("m03")
    first = int(np.argmax(s["status"][:, member] & STATUS_SENSOR > 0))  # first frame with the bit
    assert s["status"][first, member] & STATUS_SENSOR
    assert not s["status"][:first, member].any() & STATUS_SENSOR
    assert 5.0 <= result.faults[0].time <= 5.1  # the module's own 2 s, from 3 s on
    held_within_3_periods(result, first)


def faulty_task(kind, extra, at=1.0, duration=2.0):
    data = task_to_dict(load_task(EXAMPLES / "grasp_stuck_load_cell.yaml"))
    data["faults"] = [{"type": kind, "at": at, **extra}]
    data["duration"] = duration
    return task_from_dict(data)


@pytest.mark.parametrize(
    ("kind", "extra", "seen"),
    [
        ("load_cell_saturated", {"member": "m03"}, {("sensor", "m03"), ("nan_reading", "m03")}),
        ("reboot", {"member": "m13"}, {("reboot", "m13")}),
        ("power_off", {"member": "m23"}, {("link_loss", "m23")}),
    ],
)
def test_a_module_fault_on_the_twin_is_seen_in_its_reports_and_held(kind, extra, seen):
    result = run_task(faulty_task(kind, extra), "sim")
    assert not result.ok and {(f.kind, f.member) for f in result.faults} == seen
    s = result.recording.signals
    member = result.recording.members.index(extra["member"])
    clock = s["module_time"][:, member]
    if kind == "power_off":  # no frame carries it: the state stops coming
        first = int(np.argmax(s["time"] >= result.faults[0].time))
        last = int(np.argmax(clock == clock[-1]))  # the tick of its last state
        assert 1.0 <= s["time"][last] <= 1.02 + 1e-9
        assert first - last == math.floor(LINK_TIMEOUT / 0.02 + 1e-9) + 1
    elif kind == "reboot":  # the first frame of the restarted module: its clock went back
        first = 1 + int(np.argmax(np.diff(clock) < 0))
        assert clock[first] < 0.1 and 1.0 < s["time"][first] <= 1.06 + 1e-9
    else:
        first = int(np.argmax(s["status"][:, member] & STATUS_SENSOR > 0))
        assert np.isnan(s["force"][first, member]) and 1.0 < s["time"][first] <= 1.06
    held_within_3_periods(result, first, silent=[extra["member"]] if kind == "power_off" else [])


@pytest.mark.parametrize(("burst", "faults"), [(0.1, 0), (1.0, 12)])
def test_a_burst_of_link_loss_on_the_twin_is_a_fault_only_past_the_link_timeout(burst, faults):
    result = run_task(faulty_task("link_loss", {"duration": burst}, duration=2.5), "sim")
    assert len(result.faults) == faults and result.ok == (faults == 0)
    assert {f.kind for f in result.faults} <= {"link_loss"}
    for f in result.faults:
        assert 1.0 + LINK_TIMEOUT < f.time <= 1.0 + LINK_TIMEOUT + 0.06
    if faults:  # the hold reaches the modules once the link is back
        assert (result.recording.signals["mode"][-1] == MODE_HOLD).all()


def test_vtt_run_exits_0_and_prints_the_summary_last(tmp_path):
    log = tmp_path / "r.npz"
    out = subprocess.run(
        [sys.executable, "-m", "vtt.cli", "run", "grasp_xy_circle", "--backend", "sim",
         "--duration", "1", "--log", str(log), "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["ok"] is True and summary["faults"] == [] and summary["log"] == str(log)
    assert summary["duration_s"] == pytest.approx(1.0) and log.exists()
    assert "simulated" in out.stderr and "wall" in out.stderr


def test_vtt_run_refuses_the_prism_before_it_runs():
    out = subprocess.run(
        [sys.executable, "-m", "vtt.cli", "run", str(EXAMPLES / "prism_push_z.yaml")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    assert "mechanism: nodes ['n5'] can move" in out.stderr and out.stderr.count("\n") == 1


@pytest.mark.parametrize("backend", ["sim", "emulator"])
def test_the_fault_is_in_the_mcap_log_and_on_diagnostics(tmp_path, backend):
    from mcap_ros2.reader import read_ros2_messages

    log = tmp_path / "e.mcap"
    result = run_task(load_task(EXAMPLES / "grasp_stuck_load_cell.yaml"), backend, log=log)
    assert result.log == log and not result.ok
    supervisor, module = [], []
    for m in read_ros2_messages(str(log), topics=["/diagnostics"]):
        for status in m.ros_msg.status:
            if status.name == "vtt/supervisor":
                supervisor.append({kv.key: kv.value for kv in status.values})
            if status.name == "vtt/modules/m03" and "sensor" in status.message:
                module.append(m.log_time_ns * 1e-9)
    assert supervisor == [{"kind": "sensor", "member": "m03", "reaction": "hold"}]
    assert module and module[0] == pytest.approx(result.faults[0].time, abs=1e-6)


def test_a_module_losing_power_on_the_emulator_ends_the_run_with_its_log_closed(tmp_path):
    from vtt.core.mcapio import read_records
    from vtt.core.runlog import read_log

    data = task_to_dict(load_task(EXAMPLES / "grasp_stuck_load_cell.yaml"))
    data["faults"] = [{"type": "power_off", "at": 2.0, "member": "m13"}]
    log = tmp_path / "p.mcap"
    result = run_task(task_from_dict(data), "emulator", log=log)
    assert not result.ok and [f.kind for f in result.faults] == ["module_timeout"]
    assert 2.0 < result.faults[0].time < 2.5 and result.duration_s < 3.0
    assert read_records(log).complete  # the timeout no longer discards the run's record
    logged = read_log(log)
    assert logged.metadata["faults"][0]["kind"] == "module_timeout"
    assert len(logged.signals["time"]) == len(result.recording["time"]) > 100


def test_a_hold_before_the_motion_gives_the_grasp_errors_over_the_ticks_before_it():
    """The held ticks compute nothing (NaN estimates): the errors are over those before the
    hold, named by ``window``, not NaN (null in the summary)."""
    truss = configuration("double_tetrahedron")
    the_plan = plan(faulty_task("load_cell_saturated", {"member": "m03"}), truss)
    duration = the_plan.motion_start + 0.5
    result = run_task(faulty_task("load_cell_saturated", {"member": "m03"}, 1.0, duration), "sim")
    s, m = result.recording.signals, result.metrics
    t, before = s["time"], ~s["supervisor_held"].astype(bool)
    assert 1.0 < t[before][-1] < 1.1 and t[-1] > the_plan.motion_start
    assert m["window"] == "before hold"
    a, b = truss.node_index("n3"), truss.node_index("n7")
    centre = np.array([the_plan.object_center(float(x)) for x in t[before]])
    error = 0.5 * (s["node_positions"][before, a] + s["node_positions"][before, b]) - centre
    for i, axis in enumerate("xyz"):
        assert m[f"rmse_{axis}"] == pytest.approx(np.sqrt(np.mean(error[:, i] ** 2)), rel=1e-9)
    assert math.isfinite(m["rmse_force"])
    # held: the slip over the whole run (the cube may leave a grasp frozen before its squeeze)
    assert m["held"] == (m["max_slip"] <= HELD_DISTANCE)
