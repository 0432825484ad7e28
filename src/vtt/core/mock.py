"""A backend without physics or MuJoCo, for controller, runner and experiment-glue tests.

:class:`MockBackend` is a bank of ideal modules on a truss: a length-mode member
moves to its set point at up to ``speed`` [m/s], a force-mode member reads its
set point and extends at its feed-forward rate, a PWM-mode member moves at
``pwm * speed``, a held member keeps its length. It applies every
:class:`~vtt.core.signals.ModuleSettings` field (it keeps them in ``settings``)
and keeps what was asked of it (tares, zeroed lengths, fault resets) so that a
test can check it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from vtt.core.backend import Backend, LinkStatistics, MemberLink
from vtt.core.signals import MemberCommand, ModuleSettings, ModuleState, Observation
from vtt.errors import BackendError
from vttmod.modes import MODE_FORCE, MODE_LENGTH, MODE_PWM, STATUS_FAULTS

#: Speed of a mock member at full PWM [m/s]: the spiral zipper's free speed, about.
MOCK_SPEED = 0.05


class MockBackend(Backend):
    """Ideal modules, one per member.

    Args:
        lengths: Start length of each member [m], in member order (its names).
        timestep: The backend's step [s].
        speed: Member speed at full PWM, and the largest length-mode speed [m/s].
    """

    def __init__(
        self, lengths: Mapping[str, float], timestep: float = 0.01, speed: float = MOCK_SPEED
    ) -> None:
        self.timestep = timestep
        self.speed = speed
        self._names = tuple(lengths)
        self._states = {n: ModuleState(float(v), 0.0) for n, v in lengths.items()}
        self._commands = {n: MemberCommand.hold() for n in self._names}
        self._time = 0.0
        self.settings = ModuleSettings()
        self.tared: list[tuple[str, ...]] = []
        self.zeroed: list[dict[str, float]] = []
        self.faults_reset: list[tuple[tuple[str, ...], int]] = []
        self.commands_written = 0

    @property
    def member_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def time(self) -> float:
        return self._time

    def read(self) -> Observation:
        return Observation(self._time, dict(self._states))

    def write(self, commands: Mapping[str, MemberCommand]) -> None:
        self.check_members(tuple(commands))
        self._commands.update(commands)
        self.commands_written += 1

    def advance(self, duration: float) -> None:
        if duration < 0:
            raise BackendError(f"cannot advance by a negative duration {duration}")
        steps = int(round(duration / self.timestep))
        for _ in range(steps):
            self._time += self.timestep
            for name in self._names:
                self._states[name] = self._step(self._states[name], self._commands[name])

    def _step(self, state: ModuleState, command: MemberCommand) -> ModuleState:
        dt, length, force, pwm = self.timestep, state.length, state.force, 0.0
        if command.mode == MODE_LENGTH:
            error = command.length - length
            move = max(-self.speed * dt, min(self.speed * dt, error))
            length += move
            pwm = move / (self.speed * dt) if move else 0.0
        elif command.mode == MODE_FORCE:
            force = command.force
            length += command.rate * dt
        elif command.mode == MODE_PWM:
            pwm = command.pwm
            length += pwm * self.speed * dt
        return ModuleState(length, force, pwm, command.mode, 0, self._time)

    def configure(self, settings: ModuleSettings) -> None:
        self.settings = self.settings.merged(settings)

    def tare(self, members: Sequence[str] | None = None) -> None:
        names = self.check_members(members)
        self.tared.append(names)
        for name in names:
            self._states[name] = self._states[name]._replace(force=0.0)

    def zero_length(self, lengths: Mapping[str, float]) -> None:
        self.check_members(tuple(lengths))
        self.zeroed.append(dict(lengths))
        for name, length in lengths.items():
            self._states[name] = self._states[name]._replace(length=float(length))

    def reset_faults(self, members: Sequence[str] | None = None, mask: int = STATUS_FAULTS) -> None:
        self.faults_reset.append((self.check_members(members), mask))

    def link_statistics(self) -> LinkStatistics:
        ticks = int(round(self._time / self.timestep))
        return LinkStatistics(
            {n: MemberLink(ticks, 0, 0.0, 0.0, 0.0) for n in self._names},
            {"commands_written": self.commands_written},
        )
