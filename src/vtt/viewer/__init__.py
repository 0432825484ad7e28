"""A live 3D view of a truss in the browser (viser, served on 127.0.0.1); docs/viewer.md.

- :mod:`vtt.viewer.frames`: the typed records it draws (:class:`Layout`, :class:`Frame`)
  and how they are built from a recording's or a tick's signals;
- :mod:`vtt.viewer.server`: :class:`TrussViewer`, the browser view with play, pause
  and scrub;
- :mod:`vtt.viewer.live`: :class:`LiveSink`, the runner's row sink that shows a run
  while it goes;
- :mod:`vtt.viewer.sources`: frames from a run log (.mcap) or a recording (.npz);
- :mod:`vtt.viewer.layouts`: an rviz2 config and a Foxglove layout for the same topics.

Serving needs the ``view`` extra (``pip install vtt-robot[view]``).
"""

from vtt.viewer.frames import BoxShape, Frame, Layout
from vtt.viewer.live import LiveSink
from vtt.viewer.server import TrussViewer

__all__ = ["BoxShape", "Frame", "Layout", "LiveSink", "TrussViewer"]
