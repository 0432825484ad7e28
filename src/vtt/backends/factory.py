"""A robot from its robot file.

:func:`robot_backend` opens the real robot for a task (the simulated backends
come from :class:`vtt.experiments.backends.BackendFactory`; faults are injected
through :meth:`vtt.core.backend.Backend.inject`).
"""

from __future__ import annotations

from pathlib import Path

from vtt.core.backend import Backend
from vtt.errors import BackendError


def robot_backend(path: str | Path, port: str | None, members: tuple[str, ...]) -> Backend:
    """The real robot of robot file ``path`` on the master's serial ``port``."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".json") or not path.exists():
        raise BackendError(f"unknown backend '{path}'; valid: sim, emulator or a robot file")
    if port is None:
        raise BackendError(f"backend {path}: give the master's serial port with --port")
    from vtt.backends.bridge import HardwareBackend

    return HardwareBackend(path, port, members=members)
