"""``vtt log``: look into a run's MCAP log, and recover one cut short by a crash or a kill."""

from __future__ import annotations

import argparse
import json
from collections import Counter


def cmd_info(args: argparse.Namespace) -> None:
    from vtt.core.mcapio import read_records

    contents = read_records(args.file)
    counts = Counter(contents.channels[m.channel_id].topic for m in contents.messages)
    times = [m.log_time for m in contents.messages]
    topics = {
        c.topic: {"type": contents.schemas[c.schema_id].name, "messages": counts[c.topic]}
        for c in contents.channels.values()
    }
    info = {
        "file": str(args.file),
        "complete": contents.complete,
        "messages": len(contents.messages),
        "start_s": min(times) * 1e-9 if times else None,
        "end_s": max(times) * 1e-9 if times else None,
        "topics": topics,
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return
    state = "finished" if contents.complete else "cut short (run `vtt log recover` on it)"
    span = f"{min(times) * 1e-9:.3f} s to {max(times) * 1e-9:.3f} s" if times else "no messages"
    print(f"{args.file}: {state}; {len(contents.messages)} messages, {span}")
    for topic, entry in topics.items():
        print(f"  {topic:<44} {entry['type']:<40} {entry['messages']:>7}")


def cmd_recover(args: argparse.Namespace) -> None:
    from vtt.core.mcapio import recover

    out = args.output or args.file
    contents = recover(args.file, out)
    state = "was finished" if contents.complete else "was cut short"
    print(f"{out}: {len(contents.messages)} messages kept; the log {state} and is now finished")


def register(sub: argparse._SubParsersAction) -> None:
    about = "Look into a run's MCAP log, or recover one."
    p = sub.add_parser("log", help=about, description=about)
    actions = p.add_subparsers(dest="action", required=True, parser_class=type(p))
    info = actions.add_parser("info", help="topics, types, message counts, whether finished")
    info.add_argument("file", help="the .mcap log")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(func=cmd_info)
    recover = actions.add_parser(
        "recover", help="rewrite a log cut short (a crash, SIGKILL) as a finished one"
    )
    recover.add_argument("file", help="the .mcap log")
    recover.add_argument("-o", "--output", help="write here instead of replacing FILE")
    recover.set_defaults(func=cmd_recover)
