"""The ``vtt`` command: a thin layer over the library, one module per subcommand.

Every subcommand module has a ``register(subparsers)`` that adds its parser and
sets ``func``; adding a command is adding a module and naming it in
:data:`COMMANDS`. Every command reports bad input as one line on stderr and
exits non-zero, never with a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from vtt.cli import (
    calibrate,
    demo,
    export,
    firmware,
    fk,
    info,
    log,
    plot,
    report,
    reproduce,
    ros2,
    run,
    sim,
    statics,
    tasks,
    video,
)
from vtt.cli.common import EXIT_BAD_INPUT, Parser
from vtt.errors import VttError

#: Subcommand modules, in the order ``vtt --help`` lists them.
COMMANDS = (
    info, statics, fk, sim, firmware, reproduce, report, calibrate, demo, log, export, tasks, run,
    ros2, plot, video,
)  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vtt", description="Variable Topology Truss robots.")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.register(sub)
    return parser


def _version() -> str:
    from vtt import __version__

    return f"vtt {__version__}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except BrokenPipeError:  # the reader (e.g. `head`) went away: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the exit-time flush
        return 0
    except (VttError, OSError) as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        print(f"vtt: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("vtt: interrupted", file=sys.stderr)
        return 130
    return 0
