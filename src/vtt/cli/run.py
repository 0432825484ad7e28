"""``vtt run TASK``: a task on the twin, the emulator or a robot, under the supervisor."""

from __future__ import annotations

import argparse
import json
import signal
import sys

from vtt.cli.common import add_command, float_in

#: Longest run `--duration` takes [s]: a day of robot time.
MAX_DURATION = 86400.0

#: Exit status of a run that ended with a fault, or was stopped from outside.
EXIT_FAULT = 1
EXIT_STOPPED = 130


def cmd_run(args: argparse.Namespace) -> None:
    from vtt.session import StopRequest, print_summary, run_task
    from vtt.tasks.library import find_task

    task = find_task(args.task)
    stop = StopRequest()

    def on_signal(number, frame) -> None:
        stop(signal.Signals(number).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        result = run_task(
            task,
            args.backend,
            port=args.port,
            duration=args.duration,
            log=args.log,
            stop=stop,
            progress=sys.stderr,
        )
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print_summary(result, sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(result.summary(), default=float))
    if not result.ok:
        raise SystemExit(EXIT_STOPPED if result.stopped else EXIT_FAULT)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "run", cmd_run, "Run a task (library name or file) under the supervisor.")
    p.add_argument("task", help="library task (see `vtt tasks`) or task file")
    p.add_argument(
        "--backend", default="sim", help="sim (default), emulator, or a robot file (ROBOT.yaml)"
    )
    p.add_argument("--port", help="serial port of the master (with a robot file)")
    p.add_argument(
        "--duration",
        type=float_in(0.02, MAX_DURATION),
        help="run this long [s] instead of the task's (at least one 0.02 s control period)",
    )
    p.add_argument("--log", help="write the run's log to this file")
    p.add_argument("--json", action="store_true", help="print one summary object last on stdout")
