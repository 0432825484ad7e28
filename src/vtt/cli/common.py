"""What every ``vtt`` subcommand shares: the one-line error parser and truss lookup."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from vtt.errors import VttError, clip
from vtt.truss.model import Truss

#: Exit status for bad input (a file, an argument); the message is one line on stderr.
EXIT_BAD_INPUT = 2
#: Exit status for an unexpected error inside vtt (a bug); also one line, saying so.
EXIT_INTERNAL_ERROR = 3
#: Longest error line [characters]: values in it are shortened, never printed whole.
MAX_ERROR_LINE = 199

Handler = Callable[[argparse.Namespace], None]


class Parser(argparse.ArgumentParser):
    """An argument parser that reports a usage error as one line, not a usage block."""

    def error(self, message: str) -> NoReturn:
        line = error_line(f"{message} (see {self.prog} --help)", self.prog)
        self.exit(EXIT_BAD_INPUT, line + "\n")


def error_line(message: str, prog: str = "vtt") -> str:
    """``prog: error: message`` on one line of at most MAX_ERROR_LINE characters."""
    return clip(f"{prog}: error: {message}", MAX_ERROR_LINE, tail=60)


def int_in(low: int, high: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer in [low, high] (no upper bound if ``high`` is None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{clip(text, 40)!r} is not an integer") from None
        if value < low or (high is not None and value > high):
            span = f"an integer >= {low}" if high is None else f"an integer in {low}..{high}"
            raise argparse.ArgumentTypeError(f"{clip(text, 40)} is out of range; give {span}")
        return value

    return parse


def float_in(low: float, high: float | None = None) -> Callable[[str], float]:
    """argparse type: a finite number in [low, high] (no upper bound if ``high`` is None)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{clip(text, 40)!r} is not a number") from None
        if not math.isfinite(value) or value < low or (high is not None and value > high):
            span = f">= {low:g}" if high is None else f"in [{low:g}, {high:g}]"
            raise argparse.ArgumentTypeError(f"{clip(text, 40)} must be a finite number {span}")
        return value

    return parse


#: Seeds (numpy refuses negative ones), process counts, standard deviations.
non_negative_int = int_in(0)
positive_int = int_in(1)
finite_non_negative_float = float_in(0.0)


def json_text(data: Any) -> str:
    """``data`` as JSON: non-finite floats (unbounded limits) become null, as in truss files.

    JSON has no Infinity or NaN; Python's ``json`` would print them anyway.
    """
    return json.dumps(_finite_or_null(data), indent=2, allow_nan=False)


def _finite_or_null(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(v) for v in value]
    return value


def add_command(
    sub: argparse._SubParsersAction, name: str, func: Handler, help: str
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` that runs ``func(args)``."""
    parser: argparse.ArgumentParser = sub.add_parser(name, help=help, description=help)
    parser.set_defaults(func=func)
    return parser


def load_config_or_file(spec: str) -> Truss:
    """A library configuration by name, or a truss file by path."""
    from vtt.truss.io import load_truss
    from vtt.truss.library import CONFIGURATIONS, configuration

    if spec in CONFIGURATIONS:
        return configuration(spec)
    path = Path(spec)
    if path.suffix.lower() in (".yaml", ".yml", ".json") or path.exists():
        return load_truss(path)
    raise VttError(
        f"'{spec}' is neither a configuration ({', '.join(sorted(CONFIGURATIONS))}) "
        "nor a truss file (.yaml, .yml, .json)"
    )


def vec(v: np.ndarray) -> list[float]:
    """A vector as a JSON-ready list of floats."""
    return [float(x) for x in v]


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--jobs`` and ``--scheduler``: where a sweep's simulations run
    (:mod:`vtt.experiments.executor`)."""
    p.add_argument(
        "--jobs", type=positive_int, default=None, help="worker processes (default: CPUs)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the simulations on this Dask scheduler (e.g. tcp://host:8786) instead of "
        "local processes; the output must be on a file system its workers share",
    )
