"""``vtt view LOG``: a run in the browser, members coloured by force, with play, pause and scrub."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtt.cli.common import add_command, load_config_or_file
from vtt.colors import FORCE_SCALE
from vtt.errors import VttError


def cmd_view(args: argparse.Namespace) -> None:
    from vtt.viewer.server import TrussViewer
    from vtt.viewer.sources import load_log, load_recording

    path = Path(args.source)
    suffix = path.suffix.lower()
    if suffix not in (".mcap", ".npz"):
        raise VttError(
            f"'{args.source}' is not a run log (.mcap) or a recording (.npz); "
            "watch a run live from Python with vtt.viewer.live.LiveSink (docs/viewer.md)"
        )
    if not path.is_file():
        raise VttError(f"{path}: no such file")
    truss = load_config_or_file(args.truss) if args.truss else None
    nodes = tuple(n for n in args.nodes.split(",") if n) if args.nodes else None
    if suffix == ".mcap":
        source = load_log(path, truss)
    else:
        source = load_recording(path, truss, nodes)
    with TrussViewer(source.layout, args.port, args.force_scale) as viewer:
        viewer.extend(source.frames)
        span = source.frames[-1].time - source.frames[0].time
        cut = "" if source.complete else " (cut short: read up to its last complete chunk)"
        print(f"{path}: {len(source.frames)} frames over {span:.2f} s{cut}")
        print(f"viewer at {viewer.url} (Ctrl-C to stop)", flush=True)
        viewer.serve_forever()


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "view", cmd_view, "Show a run's log or recording in the browser.")
    p.add_argument("source", help="run log (.mcap) or recording (.npz)")
    p.add_argument("--port", type=int, help="port on 127.0.0.1 to serve on (default: a free one)")
    p.add_argument(
        "--truss", help="the run's truss, name or file (for a recording that does not name it)"
    )
    p.add_argument(
        "--nodes", help="a recording's controlled nodes, comma-separated (shows its targets)"
    )
    p.add_argument(
        "--force-scale",
        type=float,
        default=FORCE_SCALE,
        help=f"member force drawn fully red/blue [N] (default {FORCE_SCALE:g})",
    )
