"""``vtt report``: rebuild the report from saved runs, without simulating."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtt.cli.common import add_command


def cmd_report(args: argparse.Namespace) -> None:
    from vtt.experiments.running import report  # not the package attribute: a submodule shadows it

    report(args.dir)
    print(f"report: {Path(args.dir) / 'report.md'}")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "report", cmd_report, "Rebuild the report from saved runs, without simulating."
    )
    p.add_argument("dir", help="output directory of a reproduction")
