"""``vtt view TASK|LOG``: a run in the browser, members coloured by force; play, pause, scrub.

A task runs on the twin (or the emulator) and is shown live, as ``vtt run TASK --view``
does; a run log (.mcap) or a recording (.npz) is played back.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vtt.cli.common import add_command, finite_non_negative_float, float_in, load_config_or_file
from vtt.cli.run import MAX_DURATION, POSITIVE_FORCE, TCP_PORT, cmd_run
from vtt.colors import FORCE_SCALE
from vtt.errors import VttError

#: Sources played back rather than run.
RECORDED = (".mcap", ".npz")


def cmd_view(args: argparse.Namespace) -> None:
    path = Path(args.source)
    if path.suffix.lower() not in RECORDED:
        run = argparse.Namespace(
            task=args.source,
            backend=args.backend,
            port=None,
            duration=args.duration,
            log=args.log,
            json=False,
            view=True,
            view_port=args.port,
            view_speed=args.speed,
            view_force_scale=args.force_scale,
        )
        cmd_run(run)
        return
    from vtt.viewer.server import TrussViewer
    from vtt.viewer.sources import load_log, load_recording

    if not path.is_file():
        raise VttError(f"{path}: no such file")
    truss = load_config_or_file(args.truss) if args.truss else None
    nodes = tuple(n for n in args.nodes.split(",") if n) if args.nodes else None
    if path.suffix.lower() == ".mcap":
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
    p = add_command(
        sub, "view", cmd_view, "Show a task live, or a run's log or recording, in the browser."
    )
    p.add_argument(
        "source", help="library task or task file (run live), run log (.mcap) or recording (.npz)"
    )
    p.add_argument(
        "--port", type=TCP_PORT, help="port on 127.0.0.1 to serve on (default: a free one)"
    )
    p.add_argument(
        "--force-scale",
        type=POSITIVE_FORCE,
        default=FORCE_SCALE,
        help=f"member force drawn fully red/blue [N] (default {FORCE_SCALE:g})",
    )
    recorded = p.add_argument_group("a recording (.npz)")
    recorded.add_argument("--truss", help="its truss, name or file (unless its metadata names it)")
    recorded.add_argument("--nodes", help="its controlled nodes, comma-separated (for targets)")
    task = p.add_argument_group("a task (run live, as vtt run TASK --view)")
    task.add_argument("--backend", default="sim", choices=("sim", "emulator"), help="default sim")
    task.add_argument(
        "--duration",
        type=float_in(0.02, MAX_DURATION),
        help="run this long [s] instead of the task's (at least one 0.02 s control period)",
    )
    task.add_argument("--log", help="write the run's log to this file")
    task.add_argument(
        "--speed",
        type=finite_non_negative_float,
        default=1.0,
        help="times real time (0: as fast as it goes; default 1)",
    )
