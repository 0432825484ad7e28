"""The task library: one task file per trial type of the paper, shipped with the package.

``vtt tasks`` lists them; ``vtt run NAME`` runs one. A name that is not in the
library is read as a task file's path.
"""

from __future__ import annotations

from pathlib import Path

from vtt.tasks.io import load_task
from vtt.tasks.spec import Task, TaskError

LIBRARY_DIR = Path(__file__).with_name("library")


def task_names() -> tuple[str, ...]:
    """Names of the library's tasks, sorted."""
    return tuple(sorted(p.stem for p in LIBRARY_DIR.glob("*.yaml")))


def library_path(name: str) -> Path:
    """The file of library task ``name``."""
    path = LIBRARY_DIR / f"{name}.yaml"
    if not path.is_file():
        raise TaskError(f"unknown task '{name}'; library tasks: {list(task_names())}")
    return path


def find_task(spec: str) -> Task:
    """A library task by name, or a task file by path."""
    if spec in task_names():
        return load_task(library_path(spec))
    path = Path(spec)
    if path.suffix.lower() in (".yaml", ".yml", ".json") or path.exists():
        return load_task(path)
    raise TaskError(
        f"'{spec}' is neither a library task ({', '.join(task_names())}) "
        "nor a task file (.yaml, .yml, .json)"
    )
