"""``vtt tasks``: the task library (one task per trial type of the paper)."""

from __future__ import annotations

import argparse
import json

from vtt.cli.common import add_command


def cmd_tasks(args: argparse.Namespace) -> None:
    from vtt.tasks.library import find_task, library_path, task_names
    from vtt.tasks.preflight import preflight

    rows: list[dict[str, object]] = []
    for name in task_names():
        task = find_task(name)
        duration = preflight(task).duration if args.check else task.duration
        rows.append(
            {
                "name": name,
                "truss": task.truss,
                "controller": task.controller.name,
                "reference": task.reference.kind,
                "duration_s": duration,
                "description": task.description,
                "file": str(library_path(name)),
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    width = max(len(str(r["name"])) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['description']}")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "tasks", cmd_tasks, "List the task library (run one with `vtt run NAME`).")
    p.add_argument("--json", action="store_true", help="print JSON, with each task's file")
    p.add_argument(
        "--check", action="store_true", help="run the pre-flight of every task (and its duration)"
    )
