"""``vtt fk``: node positions from member lengths (forward kinematics)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from vtt.cli.common import add_command, load_config_or_file, vec
from vtt.errors import VttError
from vtt.truss.model import Truss


def _parse_lengths(spec: str, truss: Truss) -> np.ndarray:
    """Lengths from a JSON file/string mapping member → m, or 'm01=1.2,m02=...'."""
    text = Path(spec).read_text() if Path(spec).is_file() else spec
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        try:
            data = {k.strip(): float(v) for k, v in (p.split("=") for p in text.split(",") if p)}
        except ValueError:
            raise VttError(
                f"cannot read lengths {spec!r}: give a JSON object, a JSON file, or m01=1.2,..."
            ) from None
    if not isinstance(data, dict):
        raise VttError("lengths must map member names to metres")
    from vtt.truss.kinematics import lengths_from_positions

    lengths = lengths_from_positions(truss).copy()
    for name, value in data.items():
        lengths[truss.member_index(name)] = float(value)
    return lengths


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
    positions = {n: vec(p) for n, p in zip(truss.node_names, result.positions, strict=True)}
    data = {
        "name": truss.name,
        "positions": positions,
        "residual": float(result.residual),
        "iterations": int(result.iterations),
    }
    if args.json:
        print(json.dumps(data, indent=2))
        return
    print(
        f"{truss.name}: {data['iterations']} iterations, RMS length residual "
        f"{data['residual']:.3g} m"
    )
    for name, (x, y, z) in positions.items():
        print(f"    {name:>8}  ({x:9.6f}, {y:9.6f}, {z:9.6f}) m")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "fk", cmd_fk, "Node positions from member lengths (forward kinematics).")
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("--lengths", help="JSON object/file of member lengths [m], or m01=1.2,...")
    p.add_argument(
        "--perturb",
        type=float,
        default=0.0,
        help="start from a guess perturbed by this standard deviation [m]",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbation")
    p.add_argument("--json", action="store_true", help="print JSON")
