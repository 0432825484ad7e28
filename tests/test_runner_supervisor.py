"""The core runner with a supervisor: hold in the tick of the fault, the run's record kept."""

import numpy as np
import pytest

from vtt.control.config import ControllerConfig
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.mock import MockBackend
from vtt.core.runner import run
from vtt.core.supervisor import Supervisor
from vtt.errors import DivergenceError, ModuleTimeout
from vtt.truss.kinematics import lengths_from_positions
from vtt.truss.library import configuration
from vttmod.modes import MODE_HOLD, STATUS_OVERFORCE

TRUSS = configuration("tetrahedron")
PERIOD = 0.02


class FaultyMock(MockBackend):
    """Member m03 reports an over-force latch from ``at`` [s]; ``advance`` or ``read`` may fail."""

    def __init__(self, at=np.inf, fail_advance_at=np.inf, fail_read_at=np.inf):
        lengths = lengths_from_positions(TRUSS)
        super().__init__(dict(zip(TRUSS.member_names, lengths.tolist(), strict=True)))
        self.at, self.fail_advance_at, self.fail_read_at = at, fail_advance_at, fail_read_at

    def read(self):
        if self.time >= self.fail_read_at - 1e-9:
            raise ModuleTimeout("no state from module m13 in 200 ms — is it powered?")
        obs = super().read()
        if self.time >= self.at - 1e-9:
            modules = dict(obs.modules)
            modules["m03"] = modules["m03"]._replace(status=STATUS_OVERFORCE)
            obs = type(obs)(obs.time, modules)
        return obs

    def advance(self, duration):
        if self.time >= self.fail_advance_at - 1e-9:
            raise DivergenceError("the simulation diverged (NaN in qacc)")
        super().advance(duration)


def push(t):
    return Reference({"n3": TRUSS.positions[3]}, {"n3": np.array([0.0, 0.0, -10.0])})


def controller():
    return make_controller("paper", TRUSS, ControllerConfig(("n3",)))


@pytest.mark.parametrize("policy", ["hold", "stop", "abort"])
def test_a_module_fault_holds_every_module_in_its_tick(policy):
    supervisor = Supervisor(TRUSS, policy)
    recording = run(controller(), FaultyMock(at=0.5), push, 1.0, PERIOD, supervisor=supervisor)
    t = recording["time"]
    first = int(np.argmax(t >= 0.5 - 1e-9))
    assert [(f.kind, f.member, f.time) for f in supervisor.faults] == [
        ("overforce", "m03", pytest.approx(0.5))
    ]
    assert not (recording["cmd_mode"][:first] == MODE_HOLD).all()
    assert (recording["cmd_mode"][first:] == MODE_HOLD).all()
    assert (
        recording["supervisor_held"][first:].all()
        and not recording["supervisor_held"][:first].any()
    )
    assert recording["supervisor_faults"].sum() == 1
    assert len(t) == (50 if policy == "hold" else first + 1)  # hold runs to the end


@pytest.mark.parametrize(
    ("backend", "kind"),
    [
        (FaultyMock(fail_advance_at=0.3), "divergence"),
        (FaultyMock(fail_read_at=0.3), "module_timeout"),
    ],
)
def test_a_failing_backend_is_a_fault_and_the_recording_is_kept(backend, kind):
    supervisor = Supervisor(TRUSS)
    recording = run(controller(), backend, push, 1.0, PERIOD, supervisor=supervisor)
    assert [f.kind for f in supervisor.faults] == [kind]
    assert 14 <= len(recording["time"]) <= 16  # every tick up to the failure


def test_without_a_supervisor_the_runner_raises_as_before():
    with pytest.raises(DivergenceError):
        run(controller(), FaultyMock(fail_advance_at=0.3), push, 1.0, PERIOD)
    recording = run(controller(), FaultyMock(at=0.5), push, 1.0, PERIOD)
    assert "supervisor_held" not in recording.signals and len(recording["time"]) == 50
