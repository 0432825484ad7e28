"""Watching a run while it goes: a row sink of the runner that feeds a viewer.

Give a :class:`LiveSink` to the runner (``vtt.core.runner.run(..., sinks=[sink])``):
it gets every row as the recorder does, once per control tick (the modules'
forces and lengths, the controller's diagnostics with the measured pose and the
targets, the backend's own signals such as the twin's true pose and objects),
turns it into a :class:`~vtt.viewer.frames.Frame` by the same function that reads
a recording, and appends it to the viewer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from vtt.core.recorder import Column
from vtt.viewer.frames import Frame, frame_from_signals
from vtt.viewer.server import TrussViewer


class LiveSink:
    """A :class:`vtt.core.recorder.RowSink` that shows each tick of a run in ``viewer``."""

    def __init__(self, viewer: TrussViewer) -> None:
        self.viewer = viewer
        self._last: Frame | None = None

    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None:
        self._last = None

    def write(self, row: Mapping[str, Any]) -> None:
        self._last = frame_from_signals(self.viewer.layout, row["time"], row, self._last)
        self.viewer.append(self._last)

    def close(self) -> None:
        """Nothing to release: the viewer keeps the frames and goes on serving."""
