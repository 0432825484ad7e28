"""Markdown pieces of the report, shared by the report and each experiment's section."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: A cell agrees with the paper when ours is within this factor of it (issue 5's aim: 2-3).
AGREEMENT_FACTOR = 2.0
LOOSE_AGREEMENT_FACTOR = 3.0


def fmt(value: Any, digits: int = 3) -> str:
    """A number for a table: fixed digits, '-' for missing or not finite."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else "-"
    return str(value)


def table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A Markdown table's lines."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def image_lines(figures: Sequence[tuple[str, Path]]) -> list[str]:
    """Markdown images with their captions (paths relative to the report)."""
    out = []
    for caption, path in figures:
        out += [f"![{caption}]({Path(path).as_posix()})", "", f"*{caption}*", ""]
    return out


def section(lines: Sequence[str], figures: Sequence[tuple[str, Path]]) -> str:
    """An experiment's report section: its ``lines``, then its figures with captions."""
    return "\n".join([*lines, "", *image_lines(figures)]).rstrip() + "\n"


def ratio(ours: Any, paper: Any) -> float | None:
    """ours / paper, or None when either is missing or the paper's is zero."""
    if not isinstance(ours, (int, float)) or not isinstance(paper, (int, float)) or not paper:
        return None
    return float(ours) / float(paper)


def verdict(r: float | None) -> str:
    """How a ratio ours/paper compares with the aim of a factor 2-3."""
    if r is None or not math.isfinite(r):
        return "not measured"
    factor = max(r, 1.0 / r) if r > 0 else math.inf
    if factor <= AGREEMENT_FACTOR:
        return "within 2x"
    if factor <= LOOSE_AGREEMENT_FACTOR:
        return "within 3x"
    return f"outside 3x ({'higher' if r > 1 else 'lower'})"
