"""Injected faults on the twin (:meth:`vtt.sim.backend.SimBackend.inject`).

Each fault acts where the real one would: a stuck or saturated load cell in the
raw reading the module's electronics take, a module without power or restarted
in the module itself, a burst of link loss in the radio. The supervisor sees
them only through what the modules report. :class:`LinkBurst` also serves the
emulator's radio.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from vtt.core.backend import InjectedFault
from vttmod.module import MemberModule
from vttmod.sensing import HX711_MAX


class FaultyPlant:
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


class UnpoweredModule:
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


class RebootedModule:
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


class LinkBurst:
    """A radio link during a burst of loss: every frame sent before ``until`` [s] on
    ``clock`` is lost; frames already in the air still arrive. An ideal link (``links``
    None) carries the frames sent after the burst at once, as it did before."""

    def __init__(self, links: Any, until: float, clock: Callable[[], float]) -> None:
        self.links, self.until, self.clock = links, until, clock
        self._ideal: list[tuple[int, Any]] = []  # (member index, message) in flight

    def send(self, now: float, messages: list, size: int, members: list[int] | None = None) -> None:
        if self.clock() < self.until - 1e-9:
            return
        if self.links is not None:
            self.links.send(now, messages, size, members)
            return
        targets = range(len(messages)) if members is None else members
        self._ideal.extend(zip(targets, messages, strict=True))

    def deliver(self, now: float) -> list:
        if self.links is not None:
            return self.links.deliver(now)
        arrived, self._ideal = self._ideal, []
        return arrived

    def next_arrival(self) -> float:
        if self.links is not None:
            return self.links.next_arrival()
        return -math.inf if self._ideal else math.inf

    def __getattr__(self, name: str) -> Any:  # statistics and the rest: the link's own
        return getattr(self.links, name)


def burst(links: Any, until: float, clock: Callable[[], float]) -> LinkBurst:
    """``links`` lost until ``until`` [s]: a burst started, or one under way lengthened."""
    if isinstance(links, LinkBurst):
        links.until = max(links.until, until)
        return links
    return LinkBurst(links, until, clock)


def inject_twin(sim: Any, fault: InjectedFault) -> None:
    """``fault`` on the twin ``sim`` (:class:`vtt.sim.backend.SimBackend`), now."""
    if fault.kind == "link_loss":
        until = sim.plant.time + fault.duration

        def clock() -> float:
            return sim.plant.time

        sim._down, sim._up = burst(sim._down, until, clock), burst(sim._up, until, clock)
        return
    assert fault.member is not None
    i = sim.member_names.index(sim.check_members([fault.member])[0])
    if fault.kind in ("load_cell_stuck", "load_cell_saturated"):
        if not isinstance(sim.plant, FaultyPlant):
            sim.plant = FaultyPlant(sim.plant)
        raw = int(sim.plant.plant.sense()[0][i])
        sim.plant.load_faults[i] = raw if fault.kind == "load_cell_stuck" else HX711_MAX
    elif fault.kind == "power_off":
        sim.modules[i] = UnpoweredModule(sim.modules[i])
    elif fault.kind == "reboot":
        module = sim.modules[i]
        config = module.module.config if isinstance(module, RebootedModule) else module.config
        counts = int(sim.plant.sense()[1][i])
        sim.modules[i] = RebootedModule(config, sim.plant.time, counts)
