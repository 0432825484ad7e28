"""The experiments' error (below every experiment module, so each can raise it)."""

from vtt.errors import VttError


class ExperimentError(VttError, RuntimeError):
    """An experiment is unknown, missing, or its saved results cannot be read."""
