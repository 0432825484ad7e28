"""What every ``vtt`` subcommand shares: the one-line error parser and truss lookup."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

import numpy as np

from vtt.errors import VttError
from vtt.truss.model import Truss

#: Exit status for bad input (a file, an argument); the message is one line on stderr.
EXIT_BAD_INPUT = 2

Handler = Callable[[argparse.Namespace], None]


class Parser(argparse.ArgumentParser):
    """An argument parser that reports a usage error as one line, not a usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
