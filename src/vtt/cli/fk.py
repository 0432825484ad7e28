"""``vtt fk``: node positions from member lengths (forward kinematics)."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from vtt.cli.common import (
    add_command,
    finite_non_negative_float,
    json_text,
    load_config_or_file,
    non_negative_int,
    vec,
)
from vtt.errors import VttError, shorten
from vtt.files import parse_text, read_text
from vtt.truss.model import Truss


def _parse_lengths(spec: str, truss: Truss) -> np.ndarray:
    """Lengths [m] from a JSON object mapping member -> m, ``m01=1.2,m02=...``, or a file
    holding either; members left out keep the truss's own lengths."""
    text = spec.strip()
    where = "--lengths"
    if not text.startswith("{") and "=" not in text:  # neither form: a file name
        text = read_text(spec, VttError, "lengths file").strip()
        where = f"lengths file {spec}"
    from_text = not text.startswith("{")
    pairs: list[tuple[Any, Any]] | None
    if from_text:
        split = [part.split("=", 1) for part in text.split(",") if part.strip()]
        pairs = None if any(len(pair) != 2 for pair in split) else [(k, v) for k, v in split]
    else:
        data = parse_text(text, "json", VttError, where)
        pairs = list(data.items()) if isinstance(data, dict) else None
    if pairs is None:
        raise VttError(f"{where}: give a JSON object, a JSON file, or m01=1.2,m02=1.3,...")
    from vtt.truss.kinematics import lengths_from_positions

    lengths = lengths_from_positions(truss).copy()
    seen: set[str] = set()
    for raw_name, raw_value in pairs:
        name = str(raw_name).strip()
        if name in seen:
            raise VttError(f"{where}: member {shorten(name)} is given twice")
        seen.add(name)
        value = _length(raw_value, from_text)
        if value is None:
            raise VttError(
                f"{where}: the length of member {shorten(name)} must be a finite number > 0 "
                f"[m], got {shorten(raw_value)}"
            )
        lengths[truss.member_index(name)] = value
    return lengths


def _length(value: object, from_text: bool) -> float | None:
    """A length [m] from JSON (a number) or from ``m=...`` text, or None if it is not one."""
    if from_text and isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        length = float(value)
    except OverflowError:
        return None
    return length if math.isfinite(length) and length > 0 else None


def cmd_fk(args: argparse.Namespace) -> None:
    from vtt.truss.kinematics import forward_kinematics, lengths_from_positions

    truss = load_config_or_file(args.truss)
    if args.lengths:
        lengths = _parse_lengths(args.lengths, truss)
    else:
        lengths = lengths_from_positions(truss)
    guess = truss.positions.copy()
    if args.perturb:
        rng = np.random.default_rng(args.seed)
        free = truss.free_dofs.reshape(-1, 3)
        guess += args.perturb * rng.standard_normal(guess.shape) * free
    result = forward_kinematics(truss, lengths, guess=guess)
    data: dict[str, Any] = {
        "name": truss.name,
        "positions": {n: vec(p) for n, p in zip(truss.node_names, result.positions, strict=True)},
        "residual": float(result.residual),
        "iterations": int(result.iterations),
    }
    if args.json:
        print(json_text(data))
        return
    print(
        f"{truss.name}: {data['iterations']} iterations, RMS length residual "
        f"{data['residual']:.3g} m"
    )
    for name, (x, y, z) in data["positions"].items():
        print(f"    {name:>8}  ({x:9.6f}, {y:9.6f}, {z:9.6f}) m")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "fk", cmd_fk, "Node positions from member lengths (forward kinematics).")
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("--lengths", help="JSON object/file of member lengths [m], or m01=1.2,...")
    p.add_argument(
        "--perturb",
        type=finite_non_negative_float,
        default=0.0,
        help="start from a guess perturbed by this standard deviation [m]",
    )
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the perturbation (>= 0)"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
