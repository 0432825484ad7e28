"""``vtt statics``: member forces and support reactions under the truss's loads."""

from __future__ import annotations

import argparse
from typing import Any

from vtt.cli.common import add_command, json_text, load_config_or_file, vec
from vtt.truss.model import Truss


def statics_dict(truss: Truss, gravity: bool = True) -> dict[str, Any]:
    from vtt.truss.statics import solve_statics

    result = solve_statics(truss, gravity=gravity)
    return {
        "name": truss.name,
        "gravity": gravity,
        "member_forces": {
            m: float(f) for m, f in zip(truss.member_names, result.member_forces, strict=True)
        },
        "reactions": {n: vec(r) for n, r in result.reactions.items()},
        "self_stress_states": int(result.self_stress_states),
        "mechanisms": int(result.mechanisms),
        "residual": float(result.residual),
    }


def cmd_statics(args: argparse.Namespace) -> None:
    truss = load_config_or_file(args.truss)
    data = statics_dict(truss, gravity=not args.no_gravity)
    print(json_text(data) if args.json else statics_text(truss.name, data))


def statics_text(name: str, data: dict) -> str:
    """:func:`statics_dict`'s result for reading: forces and reactions, one per line."""
    out: list[str] = []
    out.append(
        f"{name}: statics {'with' if data['gravity'] else 'without'} gravity, "
        f"residual {data['residual']:.3g} N, "
        f"{data['self_stress_states']} self-stress states"
    )
    out.append("  member forces (N, + compression):")
    for member, f in data["member_forces"].items():
        out.append(f"    {member:>8}  {f:10.3f}")
    out.append("  support reactions (N):")
    for node, (x, y, z) in data["reactions"].items():
        out.append(f"    {node:>8}  ({x:9.3f}, {y:9.3f}, {z:9.3f})")
    return "\n".join(out)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "statics", cmd_statics, "Member forces and support reactions under the truss's loads."
    )
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--no-gravity", action="store_true", help="declared loads only")
