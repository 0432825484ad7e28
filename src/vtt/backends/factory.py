"""A robot from its robot file, and scripted faults on the simulated backends.

:func:`robot_backend` opens the real robot for a task (the simulated backends
come from :class:`vtt.experiments.backends.BackendFactory`). Scripted faults (a
load cell stuck or saturated, a module powered off or rebooted, a burst of link
loss) are applied through :class:`ScriptedTwin`, the one place that reaches into
a simulated backend: the emulator's electronics and radio, the twin's plant
readings, modules and links.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from vtt.core.backend import Backend
from vtt.errors import BackendError
from vttmod.module import MemberModule
from vttmod.sensing import HX711_MAX

#: Scripted fault kinds each simulated backend can apply.
FAULT_KINDS = ("load_cell_stuck", "load_cell_saturated", "power_off", "reboot", "link_loss")
SUPPORTED_FAULTS = {"sim": FAULT_KINDS, "emulator": FAULT_KINDS}


class _FaultyPlant:
    """The twin's plant with some members' load cells stuck (frozen raw reading) or
    saturated (the HX711's top code), as the module electronics would read them."""

    def __init__(self, plant: Any) -> None:
        self.plant = plant
        self.load_faults: dict[int, int] = {}  # member index -> raw reading it is stuck at

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        raw, counts = self.plant.sense()
        if self.load_faults:
            raw = raw.copy()
            for i, value in self.load_faults.items():
                raw[i] = value
        return raw, counts

    def __getattr__(self, name: str) -> Any:  # everything else: the plant's own
        return getattr(self.plant, name)


class _UnpoweredModule:
    """A twin module without power: no motor, no radio, its last state frozen."""

    def __init__(self, module: Any) -> None:
        self.module = module
        for name in ("length", "force", "mode", "status", "time"):
            setattr(self, name, getattr(module, name))
        self.pwm = 0.0

    def tick(self, now: float, raw: int, counts: int) -> float:
        return 0.0

    def command(self, *args: Any) -> None:
        pass


class _RebootedModule:
    """A twin module restarted at ``boot`` [s]: its clock and its length count restart at 0
    (its stored config, the flash, is kept)."""

    def __init__(self, config: Any, boot: float, counts: int) -> None:
        self.module = MemberModule(config)
        self.boot, self.counts = boot, counts

    def tick(self, now: float, raw: int, counts: int) -> float:
        return self.module.tick(now - self.boot, raw, counts - self.counts)

    def command(self, mode: int, setpoint: float, now: float, rate: float = 0.0) -> None:
        self.module.command(mode, setpoint, now - self.boot, rate)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.module, name)


class _LinkBurst:
    """A radio link (or an ideal one, None) during a burst of loss: every frame sent is
    lost; frames already in the air still arrive."""

    def __init__(self, links: Any) -> None:
        self.links = links

    def send(self, *args: Any, **kwargs: Any) -> None:
        pass

    def deliver(self, now: float) -> list:
        return [] if self.links is None else self.links.deliver(now)

    def next_arrival(self) -> float:
        return math.inf if self.links is None else self.links.next_arrival()

    def __getattr__(self, name: str) -> Any:  # statistics and the rest: the link's own
        return getattr(self.links, name)


def robot_backend(path: str | Path, port: str | None, members: tuple[str, ...]) -> Backend:
    """The real robot of robot file ``path`` on the master's serial ``port``."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".json") or not path.exists():
        raise BackendError(f"unknown backend '{path}'; valid: sim, emulator or a robot file")
    if port is None:
        raise BackendError(f"backend {path}: give the master's serial port with --port")
    from vtt.backends.bridge import HardwareBackend

    return HardwareBackend(path, port, members=members)


class ScriptedTwin:
    """Scripted faults on a simulated backend (a real robot refuses them)."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.kind = type(backend).__name__

    def _radio(self) -> Any:
        """The object that owns the radio links (``_down``, ``_up``)."""
        return getattr(self.backend, "emulator", self.backend)

    def apply_fault(self, kind: str, member: str | None, t: float, duration: float = 0.0) -> None:
        """Apply scripted fault ``kind`` to ``member``'s module at run time ``t`` [s]."""
        emulator = getattr(self.backend, "emulator", None)
        backend = "emulator" if emulator is not None else "sim"
        if not hasattr(self._radio(), "_down"):
            raise BackendError(
                f"{self.kind} cannot script a '{kind}' fault: on a real robot, make it happen"
            )
        if kind not in SUPPORTED_FAULTS[backend]:
            raise BackendError(
                f"the {backend} backend cannot script a '{kind}' fault; it can: "
                f"{list(SUPPORTED_FAULTS[backend])}"
            )
        if kind == "link_loss":
            radio = self._radio()
            if not isinstance(radio._down, _LinkBurst):
                radio._down, radio._up = _LinkBurst(radio._down), _LinkBurst(radio._up)
            self._burst_end = max(getattr(self, "_burst_end", -math.inf), t + duration)
            return
        assert member is not None
        if emulator is not None:
            if kind in ("load_cell_stuck", "load_cell_saturated"):
                emulator.set_load_cell(member, kind.removeprefix("load_cell_"))
            elif kind == "power_off":
                emulator.power(member, False)
            elif kind == "reboot":
                emulator.reboot(member)
            return
        self._twin_fault(kind, self.backend.member_names.index(member))

    def _twin_fault(self, kind: str, i: int) -> None:
        """A module fault on the twin (:class:`vtt.sim.backend.SimBackend`)."""
        sim: Any = self.backend
        if kind in ("load_cell_stuck", "load_cell_saturated"):
            if not isinstance(sim.plant, _FaultyPlant):
                sim.plant = _FaultyPlant(sim.plant)
            raw = int(sim.plant.plant.sense()[0][i])
            sim.plant.load_faults[i] = raw if kind == "load_cell_stuck" else HX711_MAX
        elif kind == "power_off":
            sim.modules[i] = _UnpoweredModule(sim.modules[i])
        elif kind == "reboot":
            module = sim.modules[i]
            config = module.module.config if isinstance(module, _RebootedModule) else module.config
            counts = int(sim.plant.sense()[1][i])
            sim.modules[i] = _RebootedModule(config, sim.plant.time, counts)

    def update(self, t: float) -> None:
        """End a burst of link loss whose time is up (run time ``t`` [s])."""
        radio = self._radio()
        if isinstance(getattr(radio, "_down", None), _LinkBurst) and t >= self._burst_end - 1e-9:
            radio._down, radio._up = radio._down.links, radio._up.links
