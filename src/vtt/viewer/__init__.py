"""A live 3D view of a truss in the browser (viser, served on 127.0.0.1).

- :mod:`vtt.viewer.frames`: the typed records it draws (:class:`Layout`, :class:`Frame`)
  and how they are built from a recording's or a tick's signals;
- :mod:`vtt.viewer.server`: :class:`TrussViewer`, the browser view with play, pause
  and scrub;
- :mod:`vtt.viewer.live`: :class:`LiveSink`, the runner's ``on_tick`` that shows a
  run while it goes.

Needs the ``view`` extra (``pip install vtt-robot[view]``).
"""
