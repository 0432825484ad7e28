"""Watching a run while it goes: a row sink of the runner that feeds a viewer.

Give a :class:`LiveSink` to the runner (``vtt.core.runner.run(..., sinks=[sink])``):
it gets every row as the recorder does, once per control tick (the modules'
forces and lengths, the controller's diagnostics with the measured pose and the
targets, the backend's own signals such as the twin's true pose and objects),
turns it into a :class:`~vtt.viewer.frames.Frame` by the same function that reads
a recording, and appends it to the viewer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

from vtt.core.recorder import Column
from vtt.errors import DisplayError
from vtt.viewer.frames import Frame, frame_from_signals
from vtt.viewer.server import TrussViewer


class LiveSink:
    """A :class:`vtt.core.recorder.RowSink` that shows each tick of a run in ``viewer``.

    Args:
        viewer: Where the frames go.
        speed: Hold a simulated run back so that its time goes at most ``speed`` times
            as fast as the wall clock (1: real time, to watch it); None lets it run as
            fast as it can. A run on hardware is never ahead of the wall clock.
    """

    def __init__(self, viewer: TrussViewer, speed: float | None = None) -> None:
        if speed is not None and not (speed > 0 and math.isfinite(speed)):
            raise DisplayError(f"speed must be a finite number > 0 (or None), got {speed!r}")
        self.viewer = viewer
        self.speed = speed
        self._last: Frame | None = None
        self._wall_start = 0.0

    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None:
        self._last = None
        self._wall_start = time.monotonic()

    def write(self, row: Mapping[str, Any]) -> None:
        t = float(row["time"])
        self._last = frame_from_signals(self.viewer.layout, t, row, self._last)
        self.viewer.append(self._last)
        if self.speed is not None:
            ahead = self._wall_start + t / self.speed - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)

    def close(self) -> None:
        """Nothing to release: the viewer keeps the frames and goes on serving."""
