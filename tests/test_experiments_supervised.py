"""The experiments' trials run under the supervisor: a fault is held and kept in the result."""

from vtt.core.backend import InjectedFault
from vtt.experiments.backends import BackendFactory
from vtt.experiments.common import TrialResult, saved_result, trial_faults
from vtt.experiments.node_force import run_node_force, trials
from vtt.sim.backend import SimParams
from vttmod.modes import MODE_HOLD


def test_a_module_fault_in_a_trial_holds_every_module_and_is_in_the_trials_result(tmp_path):
    def faulty(scene, sim, seed):
        backend = BackendFactory("emulator")(scene, sim, seed)
        backend.inject(InjectedFault("load_cell_saturated", backend.member_names[0]))
        return backend

    recording, metrics = run_node_force(
        "tetrahedron", "x", 20.0, "paper", SimParams(), 1, hold_time=0.2, make_backend=faulty
    )
    faults = trial_faults(recording)
    assert {f["member"] for f in faults} == {"m01"} and "sensor" in {f["kind"] for f in faults}
    assert all(f["reaction"] == "hold" for f in faults)
    held = recording["supervisor_held"].astype(bool)
    first = int(held.argmax())
    assert held[first:].all() and (recording["cmd_mode"][first:] == MODE_HOLD).all()
    spec = trials(True, ["paper"])[0]
    result = saved_result(spec, recording, metrics, tmp_path, None)
    assert TrialResult.from_json(result.to_json()).faults == faults
