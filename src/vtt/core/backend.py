"""The one interface to a truss robot, real or simulated.

The simulator, the hardware bridge and the emulator implement :class:`Backend`
(and :class:`~vtt.core.mock.MockBackend` for tests); switching from simulation
to hardware is changing the backend's name. A backend owns time: the runner
asks it to ``advance`` by one control period, reads the module states, hands
them to the controller and writes its commands back. Besides that loop the
interface carries what a lab does with the robot: stop, tare the load cells,
zero the lengths, reset latched faults, apply module settings and read the
link's statistics; the simulated backends also take injected faults
(:meth:`Backend.inject`) so that a lab can test its safety reactions.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from vtt.core.recorder import Column
from vtt.core.signals import MemberCommand, ModuleSettings, Observation
from vtt.errors import BackendError, UnsupportedSettingError
from vttmod.modes import STATUS_FAULTS


@dataclass(frozen=True)
class MemberLink:
    """The link to one member module as the host sees it so far.

    Attributes:
        states_received: State reports the host received.
        states_lost: State reports lost on the way (never arrived).
        command_loss: Fraction of the command frames lost on the way to the module
            (NaN when the backend cannot tell: the real radio does not say).
        round_trip_median: Median time from a command to the first state reporting it
            [s] (on the twin: the median delay down plus the median delay up); NaN
            before any.
        round_trip_p95: 95th percentile of the same [s]; NaN before any.
        sessions: Sessions the module opened with this host (1, and one more for each
            reboot or loss of the host it came back from).
        firmware: Firmware version word of the module's latest hello (``0x0100`` is 1.0);
            None where no firmware runs (the simulator) or before any hello.
        boot_count: The module's boots so far, from the same hello; None likewise.
    """

    states_received: int
    states_lost: int
    command_loss: float = math.nan
    round_trip_median: float = math.nan
    round_trip_p95: float = math.nan
    sessions: int = 0
    firmware: int | None = None
    boot_count: int | None = None

    @property
    def state_loss(self) -> float:
        """Lost / sent state reports (NaN before any)."""
        total = self.states_received + self.states_lost
        return self.states_lost / total if total else math.nan


@dataclass(frozen=True)
class LinkStatistics:
    """The host's link to the robot so far.

    Attributes:
        members: Per member name, its :class:`MemberLink`.
        counters: The backend's own counters of the chain, by name (the master's
            frames, the serial decoder's bad CRCs, frames rejected...); each
            backend always gives the same names.
    """

    members: Mapping[str, MemberLink]
    counters: Mapping[str, int] = field(default_factory=dict)


class SceneControl(abc.ABC):
    """What an experiment does to the world around the robot, as typed events: on the twin
    the simulator does it; on the robot an operator does (a backend without a scene says
    so). Positions are the true ones, in the world frame [m]."""

    @abc.abstractmethod
    def remove_object(self, name: str) -> None:
        """Take object ``name`` away (a stand under a handed-over object): it stops touching
        anything."""

    @abc.abstractmethod
    def object_position(self, name: str) -> np.ndarray:
        """Centre of object ``name`` now [m], (3,)."""

    @abc.abstractmethod
    def node_positions(self) -> np.ndarray:
        """Every node's position now [m], (N, 3) in truss order."""

    @abc.abstractmethod
    def snapshot(self) -> np.ndarray:
        """The whole state of the scene now, to be drawn later (a flat float array)."""

    def push_node(self, node: int, force: np.ndarray) -> None:
        """Push node ``node`` (truss order) with ``force`` [N] (world axes) from now on,
        besides its declared load; zero ends the push."""
        raise BackendError(f"{type(self).__name__} cannot push a node")


#: Faults a simulated backend can inject, and what each does to the robot.
FAULT_KINDS = MappingProxyType(
    {
        "load_cell_stuck": "the member's load cell freezes at its present reading",
        "load_cell_saturated": "the member's load cell reads its top code",
        "power_off": "the member's module loses power (no motor, no radio)",
        "reboot": "the member's module restarts (its length count restarts at 0)",
        "link_loss": "every radio frame to and from the modules is lost for `duration` s",
    }
)


@dataclass(frozen=True)
class InjectedFault:
    """A fault made to happen now on a simulated robot (:meth:`Backend.inject`).

    Attributes:
        kind: One of :data:`FAULT_KINDS`.
        member: The module it hits (every kind but ``link_loss``, which hits every link).
        duration: How long a ``link_loss`` burst lasts [s]; 0 for the other kinds.
    """

    kind: str
    member: str | None = None
    duration: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise BackendError(f"fault type {self.kind!r} is unknown; valid: {sorted(FAULT_KINDS)}")
        if (self.kind == "link_loss") != (self.member is None):
            raise BackendError(f"a {self.kind} fault: a member for every kind but link_loss")
        if self.kind == "link_loss" and not self.duration > 0:
            raise BackendError("a link_loss fault needs a duration > 0 s")


def unsupported(setting: str, why: str) -> UnsupportedSettingError:
    """The error a backend raises for a module setting it cannot apply."""
    return UnsupportedSettingError(f"module setting '{setting}' cannot be applied: {why}")


class Backend(abc.ABC):
    """Read module states, write member commands, advance time; and what a lab does
    with the modules besides (stop, tare, zero lengths, reset faults, settings)."""

    #: Smallest time step of the backend [s]; the control period must be a whole multiple.
    timestep: float

    #: The kinds of :data:`FAULT_KINDS` :meth:`inject` can make happen, and why not the others.
    fault_kinds: tuple[str, ...] = ()
    no_injection = "on a real robot, make it happen"

    @property
    @abc.abstractmethod
    def member_names(self) -> tuple[str, ...]:
        """Names of the members (modules) this backend drives, in truss order."""

    @property
    @abc.abstractmethod
    def time(self) -> float:
        """Backend time [s] (simulated time, or host time since the start on hardware)."""

    @abc.abstractmethod
    def read(self) -> Observation:
        """The latest state of every module."""

    @abc.abstractmethod
    def write(self, commands: Mapping[str, MemberCommand]) -> None:
        """Send one command per member name (members left out keep their last command)."""

    @abc.abstractmethod
    def advance(self, duration: float) -> None:
        """Let ``duration`` [s] of time pass (simulate it, or wait for it on hardware)."""

    @abc.abstractmethod
    def configure(self, settings: ModuleSettings) -> None:
        """Apply ``settings`` to every module, all of it or nothing: a field the backend
        cannot apply raises :class:`~vtt.errors.UnsupportedSettingError` naming it."""

    @abc.abstractmethod
    def tare(self, members: Sequence[str] | None = None) -> None:
        """Make the present load-cell reading of ``members`` (default all) read 0 N."""

    @abc.abstractmethod
    def zero_length(self, lengths: Mapping[str, float]) -> None:
        """The present tooth count of each member named reads as its given length [m]."""

    @abc.abstractmethod
    def reset_faults(self, members: Sequence[str] | None = None, mask: int = STATUS_FAULTS) -> None:
        """Clear the latched faults ``mask`` of ``members`` (default all); they hold until
        their next command."""

    @abc.abstractmethod
    def link_statistics(self) -> LinkStatistics:
        """Loss and delays of the link to each module so far."""

    def load_cell_nodes(self) -> Mapping[str, str]:
        """Where each module's load cell sits, as the robot was assembled: member -> the
        node at that end of it. Empty when the backend does not know (a robot's is given
        in the task's controller settings) or the cells read the members' middles."""
        return {}

    def stop(self) -> None:
        """Put every module in hold (PWM 0). Must always reach the modules."""
        self.write({name: MemberCommand.hold() for name in self.member_names})

    @property
    def scene(self) -> SceneControl:
        """The scene around the robot, for an experiment's scene events; a backend that has
        none (the real robot) raises :class:`~vtt.errors.BackendError` saying so."""
        raise BackendError(
            f"{type(self).__name__} has no scene control: on the robot an operator places and "
            "removes objects"
        )

    def inject(self, fault: InjectedFault) -> None:
        """Make ``fault`` happen now, in the modules' electronics or the radio (never in what
        the supervisor reads directly); a backend that cannot (the real robot) raises
        :class:`~vtt.errors.BackendError` saying so."""
        self.check_injectable(fault.kind)

    def check_injectable(self, kind: str) -> None:
        """Raise :class:`~vtt.errors.BackendError` naming why, unless :meth:`inject` can do
        ``kind`` (checked before a run, so that a scripted fault never fails half-way)."""
        if kind not in self.fault_kinds:
            raise BackendError(
                f"{type(self).__name__} cannot inject a '{kind}' fault: {self.no_injection}"
            )

    def record_columns(self) -> tuple[Column, ...]:
        """The extra signals :meth:`record` gives on every tick (true positions,
        contacts...), declared before the run; none by default."""
        return ()

    def record(self) -> Mapping[str, Any]:
        """This tick's value of each of :meth:`record_columns`."""
        return {}

    def close(self) -> None:  # noqa: B027 - most backends have nothing to release
        """Release the backend's resources."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.stop()
        finally:
            self.close()

    # --- helpers for implementations ---------------------------------------------------------
    def check_members(self, names: Sequence[str] | None) -> tuple[str, ...]:
        """``names`` (default: every member) as a tuple; unknown names raise naming them."""
        if names is None:
            return self.member_names
        names = tuple(names)
        unknown = sorted(set(names) - set(self.member_names))
        if unknown:
            raise BackendError(f"unknown members {unknown}; members: {list(self.member_names)}")
        return names
