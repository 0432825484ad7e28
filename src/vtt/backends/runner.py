"""Drive any controller against any backend at the controller's rate, recording every signal.

Pacing lives here, not in controllers: each tick the runner reads the module
states, asks the controller for a command, writes it, and advances the backend
by one control period.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from vtt.backends.base import Backend
from vtt.errors import BackendError
from vtt.signals import Command, Observation

#: Relative slack when checking that the control period is a whole multiple of the step.
MULTIPLE_TOL = 1e-9


class Controller(Protocol):
    def step(self, observation: Observation, reference: Any, dt: float) -> Command: ...


def check_period(control_period: float, timestep: float) -> int:
    """Number of backend steps per control period; refuses a period that is not a multiple."""
    if not (control_period > 0 and math.isfinite(control_period)):
        raise BackendError(
            f"control period must be a positive number of seconds, got {control_period}"
        )
    ratio = control_period / timestep
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > MULTIPLE_TOL * max(1.0, ratio):
        lower = max(1, math.floor(ratio)) * timestep
        raise BackendError(
            f"control period {control_period} s is not a whole multiple of the backend step "
            f"{timestep} s; use e.g. {lower:g} s or {(math.floor(ratio) + 1) * timestep:g} s"
        )
    return steps


@dataclass
class Recording:
    """Every signal of a run, one row per control tick.

    ``signals`` maps a name to an array whose first axis is time: ``time`` (T,) [s];
    per member (T, M): ``length`` [m], ``force`` [N], ``pwm``, ``mode``, ``status``,
    ``cmd_mode``, ``cmd_force`` [N], ``cmd_length`` [m], ``saturated`` (bool);
    ``cmd_valid`` (T,); and whatever the controller's ``info`` and the backend's
    ``record()`` give as numbers (e.g. ``node_positions`` (T, N, 3)).
    """

    members: tuple[str, ...]
    signals: dict[str, np.ndarray]
    metadata: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def member(self, signal: str, member: str) -> np.ndarray:
        return self.signals[signal][:, self.members.index(member)]

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz of the signals, with the members and metadata as JSON inside)."""
        path = Path(path).with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        header = json.dumps({"members": list(self.members), "metadata": self.metadata})
        np.savez_compressed(path, __header__=np.array(header), **self.signals)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        with np.load(Path(path), allow_pickle=False) as data:
            header = json.loads(str(data["__header__"]))
            signals = {k: data[k] for k in data.files if k != "__header__"}
        return cls(tuple(header["members"]), signals, header["metadata"])


#: Types of the diagnostics a recording keeps (one value per tick).
_RECORDABLE = (int, float, np.ndarray, list, tuple, bool, np.generic)


class _Recorder:
    def __init__(self, members: tuple[str, ...]) -> None:
        self.members = members
        self.rows: dict[str, list[Any]] = {}

    def add(self, name: str, value: Any) -> None:
        self.rows.setdefault(name, []).append(value)

    def tick(self, t: float, obs: Observation, cmd: Command, extra: Mapping[str, Any]) -> None:
        modules = obs.modules
        length, force, pwm, mode, status, _ = zip(*[modules[m] for m in self.members], strict=True)
        add = self.add
        add("time", t)
        add("length", length)
        add("force", force)
        add("pwm", pwm)
        add("mode", mode)
        add("status", status)
        commands = [cmd.members.get(m) for m in self.members]
        add("cmd_mode", [c.mode if c else -1 for c in commands])
        add("cmd_force", [c.force if c else math.nan for c in commands])
        add("cmd_length", [c.length if c else math.nan for c in commands])
        add("saturated", [m in cmd.saturated for m in self.members])
        add("cmd_valid", cmd.valid)
        for source in (cmd.info, extra):
            for key, value in source.items():
                if isinstance(value, _RECORDABLE):
                    add(key, value)

    def finish(self, metadata: dict[str, Any]) -> Recording:
        signals = {}
        length = len(self.rows.get("time", []))
        for key, rows in self.rows.items():
            if len(rows) == length:  # a signal missing on some ticks is not recorded
                signals[key] = np.asarray(rows)
        return Recording(self.members, signals, metadata)


def run(
    controller: Controller,
    backend: Backend,
    reference: Callable[[float], Any],
    duration: float,
    control_period: float,
    metadata: Mapping[str, Any] | None = None,
    on_tick: Callable[[float, Observation, Command], bool | None] | None = None,
) -> Recording:
    """Run ``controller`` on ``backend`` for ``duration`` [s] at ``control_period`` [s].

    ``reference(t)`` gives the controller's reference at time ``t``; ``on_tick``
    may return True to stop the run early (e.g. a dropped object). Whatever
    happens, the modules are put in hold at the end.
    """
    check_period(control_period, backend.timestep)
    recorder = _Recorder(backend.member_names)
    ticks = int(round(duration / control_period))
    start = backend.time
    try:
        for _ in range(ticks):
            obs = backend.read()
            t = backend.time - start
            cmd = controller.step(obs, reference(t), control_period)
            backend.write(cmd.members)
            recorder.tick(t, obs, cmd, backend.record())
            if on_tick is not None and on_tick(t, obs, cmd):
                break
            backend.advance(control_period)
    finally:
        backend.stop()
    return recorder.finish(dict(metadata or {}, control_period=control_period))
