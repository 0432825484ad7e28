"""Plain data that flows between controllers and backends.

A controller is a pure ``step(observation, reference, dt) -> Command``; a
backend reads :class:`ModuleState` s and writes :class:`MemberCommand` s. These
types sit at the bottom of the layer stack so that both control and backends
can use them without importing each other.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

from vttmod.modes import MODE_FORCE, MODE_HOLD, MODE_LENGTH, MODE_NAMES, MODE_PWM


class ModuleState(NamedTuple):
    """What one member module reports (a named tuple: a backend builds one per module at
    the report rate).

    Attributes:
        length: Member length from the tooth count [m].
        force: Load-cell force [N], positive in compression (pushing the nodes apart).
        pwm: Motor command in [-1, 1], positive extends.
        mode: One of ``vttmod.modes.MODE_*``.
        status: OR of ``vttmod.modes.STATUS_*`` bits.
        time: Module clock at the measurement [s].
    """

    length: float
    force: float
    pwm: float = 0.0
    mode: int = MODE_HOLD
    status: int = 0
    time: float = 0.0


@dataclass(frozen=True)
class Observation:
    """Everything a controller sees at one tick: module states by member name."""

    time: float
    modules: Mapping[str, ModuleState]


@dataclass(frozen=True)
class MemberCommand:
    """One member's command.

    Attributes:
        mode: One of ``vttmod.modes.MODE_*``.
        force: Force set point [N] (used in force mode).
        length: Length set point [m] (used in length mode).
        pwm: Open-loop PWM in [-1, 1] (used in PWM mode).
        rate: Feed-forward extension rate [m/s] in force mode (0: none).
    """

    mode: int
    force: float = math.nan
    length: float = math.nan
    pwm: float = 0.0
    rate: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODE_NAMES:
            raise ValueError(f"unknown mode {self.mode!r}; valid: {sorted(MODE_NAMES)}")

    def wire(self) -> tuple[int, float, float]:
        """(mode, set point, feed-forward rate) as a module receives it over the radio."""
        if self.mode == MODE_FORCE:
            return (MODE_FORCE, self.force, self.rate)
        if self.mode == MODE_LENGTH:
            return (MODE_LENGTH, self.length, 0.0)
        if self.mode == MODE_PWM:
            return (MODE_PWM, self.pwm, 0.0)
        return (MODE_HOLD, 0.0, 0.0)

    @classmethod
    def hold(cls) -> MemberCommand:
        return cls(MODE_HOLD)

    @classmethod
    def force_mode(cls, force: float, rate: float = 0.0) -> MemberCommand:
        return cls(MODE_FORCE, force=float(force), rate=float(rate))

    @classmethod
    def force_modes(cls, forces: Iterable[float], rates: Iterable[float]) -> list[MemberCommand]:
        """``[force_mode(f, rate=r) for f, r in zip(forces, rates)]`` [N, m/s], at half the cost.

        A controller builds several each tick. The mode is valid by construction,
        so the fields are written into each instance at once instead of one by one
        through the frozen dataclass's guarded ``__setattr__``.
        """
        new = object.__new__
        commands = []
        for force, rate in zip(forces, rates, strict=True):
            command = new(cls)
            command.__dict__.update(
                mode=MODE_FORCE, force=float(force), length=math.nan, pwm=0.0, rate=float(rate)
            )
            commands.append(command)
        return commands

    @classmethod
    def length_mode(cls, length: float) -> MemberCommand:
        return cls(MODE_LENGTH, length=float(length))

    @classmethod
    def pwm_mode(cls, pwm: float) -> MemberCommand:
        return cls(MODE_PWM, pwm=float(pwm))


@dataclass(frozen=True)
class Command:
    """A controller's output for one tick.

    Attributes:
        members: Command per member name.
        saturated: Members whose force command was limited (never silent).
        valid: False when an input was rejected and the last valid command is held.
        info: Diagnostics (commanded node forces, position errors...), for recording.
    """

    members: Mapping[str, MemberCommand]
    saturated: tuple[str, ...] = ()
    valid: bool = True
    info: Mapping[str, object] = field(default_factory=dict)
