"""``vtt calibrate``: fit the simulator's unknown parameters to experiments 1-2, or to a
lab's own bench logs."""

from __future__ import annotations

import argparse
import json

from vtt.cli.common import add_command, add_executor_arguments


def cmd_calibrate(args: argparse.Namespace) -> None:
    from vtt.experiments import calibrate

    record = calibrate(
        args.out, args.quick, args.jobs, logs=args.logs or (), scheduler=args.scheduler
    )
    print(json.dumps({k: v for k, v in record.items() if k != "search"}, indent=2))
    print(f"calibration: {args.out}")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "calibrate",
        cmd_calibrate,
        "Fit the simulator's unknown parameters to experiments 1-2 (or to your bench logs).",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="PATH",
        help="where to write the calibration record (required: the shipped calibration is "
        "replaced only when you name it)",
    )
    p.add_argument(
        "--from",
        dest="logs",
        nargs="+",
        metavar="LOG",
        help="fit to these bench ramp run logs (.mcap) of your robot instead of the paper",
    )
    p.add_argument("--quick", action="store_true", help="a smoke test: fewer trials and values")
    add_executor_arguments(p)
