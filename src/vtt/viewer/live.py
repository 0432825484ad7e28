"""Watching a run while it goes: the runner's per-tick callback that feeds a viewer.

Pass a :class:`LiveSink` as ``on_tick`` to the runner; each control tick it
builds a :class:`~vtt.viewer.frames.Frame` from what the modules report (forces,
lengths), what the controller computed (its ``info``: the measured pose, the
targets) and, when given, the backend's own record (the twin's true pose and
objects), and appends it to the viewer.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from vtt.signals import Command, Observation
from vtt.viewer.frames import Frame, frame_from_signals
from vtt.viewer.server import TrussViewer


class LiveSink:
    """``on_tick(t, observation, command)`` that shows each tick in ``viewer``.

    Args:
        viewer: The viewer to feed; its layout names the truss and objects.
        record: Called each tick for the backend's extra signals (e.g. a twin's
            ``backend.record``: its true node positions, its objects' positions).
        then: Another ``on_tick`` to call after it; its answer (True stops the
            run) is returned.
    """

    def __init__(
        self,
        viewer: TrussViewer,
        record: Callable[[], Mapping[str, Any]] | None = None,
        then: Callable[[float, Observation, Command], bool | None] | None = None,
    ) -> None:
        self.viewer = viewer
        self._record = record
        self._then = then
        self._members = viewer.layout.member_names
        self._last: Frame | None = None

    def __call__(self, t: float, obs: Observation, cmd: Command) -> bool | None:
        signals: dict[str, Any] = dict(self._record()) if self._record is not None else {}
        signals.update(cmd.info)
        states = [obs.modules[m] for m in self._members]
        signals["force"] = [s.force for s in states]
        signals["length"] = [s.length for s in states]
        self._last = frame_from_signals(self.viewer.layout, t, signals, self._last)
        self.viewer.append(self._last)
        return None if self._then is None else self._then(t, obs, cmd)
