"""The typed fault-injection seam: InjectedFault, Backend.inject and who refuses it."""

import pytest

from vtt.core.backend import FAULT_KINDS, InjectedFault
from vtt.core.mock import MockBackend
from vtt.errors import BackendError
from vtt.tasks.spec import ScriptedFault


@pytest.mark.parametrize(
    ("kind", "member", "duration", "message"),
    [
        ("melt", "m01", 0.0, "unknown"),
        ("link_loss", "m01", 1.0, "member"),
        ("load_cell_stuck", None, 0.0, "member"),
        ("link_loss", None, 0.0, "duration"),
    ],
)
def test_a_bad_fault_record_is_refused_naming_what_is_wrong(kind, member, duration, message):
    with pytest.raises(BackendError, match=message):
        InjectedFault(kind, member, duration)


def test_a_backend_without_fault_injection_refuses_it_by_name():
    backend = MockBackend({"m01": 1.0})
    with pytest.raises(BackendError, match="MockBackend cannot inject a 'reboot' fault"):
        backend.inject(InjectedFault("reboot", "m01"))


@pytest.mark.parametrize("kind", sorted(FAULT_KINDS))
def test_a_task_fault_maps_onto_the_record_the_backend_takes(kind):
    member, duration = (None, 0.5) if kind == "link_loss" else ("m02", 0.0)
    fault = ScriptedFault(kind, 1.0, member, duration)
    assert fault.injected() == InjectedFault(kind, member, duration)
