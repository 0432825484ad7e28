"""The package's exception hierarchy.

Every error raised on purpose by VTT derives from :class:`VttError` and also
from the matching built-in, so ``except ValueError`` keeps working for callers
who do not know about VTT. Messages name the offending entry and what would be
valid.
"""

import reprlib


class VttError(Exception):
    """Base class of every error VTT raises on purpose."""


class TrussError(VttError, ValueError):
    """A truss description is invalid (bad node, member, limit, load...)."""


class TrussFileError(TrussError):
    """A truss file cannot be read: bad syntax, unknown keys, wrong format."""


class UnknownNodeError(TrussError, KeyError):
    """A name refers to a node that does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class UnknownMemberError(TrussError, KeyError):
    """A name refers to a member that does not exist."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class DuplicateMemberError(TrussError):
    """Two members join the same pair of nodes (in either order)."""


class DisconnectedTrussError(TrussError):
    """The truss falls apart into several pieces."""


class MechanismError(VttError, ArithmeticError):
    """The truss (with its supports) cannot resist a load: it is a mechanism."""


class KinematicsError(VttError, ArithmeticError):
    """Forward kinematics failed (unreachable lengths, no convergence)."""


class UnreachableLengthsError(KinematicsError):
    """The measured member lengths cannot all be met by any node positions."""


class ControlError(VttError, ValueError):
    """A controller was configured or called with invalid data."""


class SimulationError(VttError, RuntimeError):
    """The digital twin cannot be built or has failed during a run."""


class UnstableTimestepError(SimulationError):
    """The physics timestep is too large for the member stiffness and node masses."""


class DivergenceError(SimulationError):
    """The simulation diverged (NaN or energy blow-up) during a run."""


class BackendError(VttError, RuntimeError):
    """A backend (simulator, hardware bridge, emulator) failed."""


class ModuleTimeout(BackendError, TimeoutError):
    """A member module did not answer in time."""


class UnsupportedSettingError(BackendError, ValueError):
    """A backend cannot apply a module setting (the message names the field and why)."""


class RecordingError(VttError, ValueError):
    """A tick's values do not match the recorder's declared columns, or a saved
    recording cannot be read."""


class MessageError(VttError, ValueError):
    """A ROS 2 message definition, value or CDR buffer is invalid (the message names the field)."""


class LogFileError(VttError, ValueError):
    """A log file cannot be read or written (not MCAP, truncated beyond repair, bad record)."""


class DisplayError(VttError, ValueError):
    """A picture or view was asked for with invalid settings (colour scale, port, frames)."""


class MissingDependencyError(VttError, ImportError):
    """An optional dependency is missing; the message says which extra to install."""


def require(module: str, extra: str):
    """Import optional ``module`` or raise :class:`MissingDependencyError` naming ``extra``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"'{module}' is not installed; install it with `pip install vtt-robot[{extra}]`"
        ) from exc


def shorten(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to about ``limit`` characters, for error messages.

    Input values are never printed whole: a value from a file can be a
    thousand-digit integer, a 20,000-deep list or the expansion of a YAML alias
    bomb. Nested containers are summarised (``reprlib``), and a repr that fails
    (an integer too long to print) is replaced by a description.
    """
    short = reprlib.Repr()
    short.maxlevel, short.maxstring, short.maxother, short.maxlong = 2, limit, limit, limit
    short.maxlist = short.maxtuple = short.maxdict = short.maxset = 4
    try:
        text = short.repr(value)
    except Exception:  # noqa: BLE001 - e.g. ValueError: an int beyond the digits limit
        if isinstance(value, int):
            return f"<integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
        return f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def clip(text: str, limit: int = 120, tail: int = 0) -> str:
    """``text`` on one line, cut to ``limit`` characters (for messages quoting other errors).

    ``tail`` characters of the end are kept (cut in the middle): the end of an error
    message often says what to do.
    """
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    tail = min(tail, limit - 4)
    return text[: limit - 3 - tail] + "..." + (text[-tail:] if tail else "")
