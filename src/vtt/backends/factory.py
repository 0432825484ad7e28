"""Backends by name: the digital twin (``sim``), the emulator, or a robot file.

Tasks and experiments get their backend here and never import one directly.
Scene events (a stand taken away) and scripted faults (a load cell stuck, a
module powered off or rebooted) are applied through :class:`ScriptedTwin`, the
one place that reaches into a simulated backend.
"""

from __future__ import annotations

from pathlib import Path

from vtt.backends.base import Backend
from vtt.errors import BackendError
from vtt.sim.backend import SimParams
from vtt.sim.scene import Scene

BACKENDS = ("sim", "emulator")

#: Scripted fault kinds each simulated backend can apply.
SUPPORTED_FAULTS = {
    "sim": (),
    "emulator": ("load_cell_stuck", "load_cell_saturated", "power_off", "reboot"),
}


def make_backend(
    kind: str,
    scene: Scene,
    params: SimParams,
    seed: int,
    port: str | None = None,
) -> Backend:
    """The backend ``kind``: ``sim``, ``emulator``, or the path of a robot file (``port``:
    the master's serial port)."""
    if kind == "sim":
        from vtt.sim.backend import SimBackend

        return SimBackend(scene, params, seed=seed)
    if kind == "emulator":
        from vtt.backends.emulator import EmulatorBackend

        return EmulatorBackend(scene, params, seed)
    path = Path(kind)
    if path.suffix.lower() in (".yaml", ".yml", ".json") and path.exists():
        if port is None:
            raise BackendError(f"backend {kind}: give the master's serial port with --port")
        from vtt.backends.bridge import HardwareBackend

        return HardwareBackend(path, port, members=scene.truss.member_names)
    raise BackendError(f"unknown backend '{kind}'; valid: {list(BACKENDS)} or a robot file")


class ScriptedTwin:
    """Scene events and scripted faults on a simulated backend (nothing on a real robot)."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.kind = type(backend).__name__

    def _plant(self):
        plant = getattr(self.backend, "plant", None)
        if plant is None:
            emulator = getattr(self.backend, "emulator", None)
            plant = getattr(emulator, "plant", None)
        if plant is None:
            raise BackendError(f"{self.kind} has no simulated scene to change")
        return plant

    def remove_object(self, name: str) -> None:
        """Take scene object ``name`` away (its collisions switched off)."""
        model = self._plant().model
        geom = model.geom(name).id
        model.geom_contype[geom] = model.geom_conaffinity[geom] = 0

    def apply_fault(self, kind: str, member: str | None, duration: float = 0.0) -> None:
        """Apply scripted fault ``kind`` to ``member``'s module now."""
        emulator = getattr(self.backend, "emulator", None)
        if emulator is None or kind not in SUPPORTED_FAULTS["emulator"]:
            backend = "emulator" if emulator is not None else "sim"
            raise BackendError(
                f"the {backend} backend cannot script a '{kind}' fault; it can: "
                f"{list(SUPPORTED_FAULTS[backend]) or 'none'}"
            )
        assert member is not None
        if kind == "load_cell_stuck":
            emulator.set_load_cell(member, "stuck")
        elif kind == "load_cell_saturated":
            emulator.set_load_cell(member, "saturated")
        elif kind == "power_off":
            emulator.power(member, False)
        elif kind == "reboot":
            emulator.reboot(member)
