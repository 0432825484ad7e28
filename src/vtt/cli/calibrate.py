"""``vtt calibrate``: fit the simulator's unknown parameters to experiments 1-2."""

from __future__ import annotations

import argparse
import json

from vtt.cli.common import add_command


def cmd_calibrate(args: argparse.Namespace) -> None:
    from vtt.experiments import calibrate

    record = calibrate(args.out, args.quick)
    print(json.dumps(record, indent=2))


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "calibrate",
        cmd_calibrate,
        "Fit the simulator's unknown parameters to experiments 1-2.",
    )
    p.add_argument(
        "--out",
        default=None,
        help="where to write the record (default: the file the experiments read)",
    )
    p.add_argument("--quick", action="store_true", help="a smoke test; writes nothing by default")
