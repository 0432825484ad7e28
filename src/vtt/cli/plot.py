"""``vtt plot LOG``: the paper-style panels of a run (tracking, force, member forces, faults)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtt.cli.common import add_command


def cmd_plot(args: argparse.Namespace) -> None:
    from vtt.tasks.figures import load_run, save_figure

    out = Path(args.output) if args.output else Path(args.log).with_suffix(".png")
    path = save_figure(load_run(args.log), out)
    print(f"wrote {path}")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "plot", cmd_plot, "Plot a run's log: tracking per axis, force, member forces, faults."
    )
    p.add_argument("log", help="a run's log (.mcap) or recording (.npz)")
    p.add_argument("-o", "--output", help="image to write (.png, .pdf, .svg); default LOG.png")
