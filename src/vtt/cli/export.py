"""``vtt export``: a run's log as another format (the ``.npz`` recording)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtt.cli.common import add_command


def cmd_export(args: argparse.Namespace) -> None:
    from vtt.core.runlog import read_log

    log = read_log(args.log)
    out = Path(args.output) if args.output else Path(args.log).with_suffix(".npz")
    path = log.recording().save(out)
    ticks = len(log.signals["time"]) if "time" in log.signals else 0
    note = "" if log.complete else " (the log was cut short: its complete chunks)"
    print(f"{path}: {len(log.signals)} signals, {ticks} ticks{note}")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "export", cmd_export, "Export a run's log (.mcap) as a .npz recording.")
    p.add_argument("log", help="the .mcap log of a run")
    p.add_argument("--npz", action="store_true", required=True, help="export the recording")
    p.add_argument("-o", "--output", help="output file (default: LOG with .npz)")
