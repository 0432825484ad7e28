"""``vtt video LOG -o run.mp4``: an offscreen video of a run, members coloured by force."""

from __future__ import annotations

import argparse

from vtt.cli.common import add_command, float_in, int_in


def cmd_video(args: argparse.Namespace) -> None:
    from vtt.tasks.figures import load_run, render_video

    path, frames = render_video(load_run(args.log), args.output, args.fps, args.speed)
    print(f"wrote {path} ({frames} frames at {args.fps} fps)")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "video", cmd_video, "Render a run's log to an MP4: members coloured by force."
    )
    p.add_argument("log", help="a run's log (.mcap)")
    p.add_argument("-o", "--output", required=True, help="video to write (.mp4)")
    p.add_argument("--fps", type=int_in(1, 120), default=20, help="frames per second (default 20)")
    p.add_argument(
        "--speed",
        type=float_in(1e-3, 1e4),
        default=1.0,
        help="simulated seconds per video second (default 1)",
    )
