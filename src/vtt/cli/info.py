"""``vtt info``: nodes, members, lengths, rigidity and masses of a truss."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from vtt.cli.common import add_command, json_text, load_config_or_file
from vtt.truss.model import Truss


def info_dict(truss: Truss) -> dict[str, Any]:
    from vtt.truss.kinematics import lengths_from_positions
    from vtt.truss.rigidity import rigidity_analysis

    lengths = lengths_from_positions(truss)
    report = rigidity_analysis(truss)
    return {
        "name": truss.name,
        "nodes": {
            n.name: {"position": list(n.position), "mass": n.mass, "support": n.support}
            for n in truss.nodes
        },
        "members": {
            m.name: {
                "nodes": list(m.nodes),
                "length": float(lengths[i]),
                "length_limits": [float(v) for v in m.length_limits],
                "force_limits": [float(v) for v in m.force_limits],
                "mass": m.mass,
                "stiffness": m.stiffness,
            }
            for i, m in enumerate(truss.members)
        },
        "rigidity": report.as_dict(),
        "total_mass": truss.total_mass,
    }


def _support_text(support: object) -> str:
    if isinstance(support, list):
        return "fixed " + "".join(a for a, f in zip("xyz", support, strict=True) if f)
    return str(support)


def print_info(truss: Truss, out=None) -> None:
    out = out or sys.stdout
    data = info_dict(truss)
    rig = data["rigidity"]
    print(
        f"{truss.name}: {truss.num_nodes} nodes, {truss.num_members} members, "
        f"{truss.total_mass:.2f} kg",
        file=out,
    )
    print(
        f"  rigidity: {rig['classification']} (rank {rig['rank']}, "
        f"{rig['mechanisms']} mechanisms, {rig['self_stress_states']} self-stress states, "
        f"smallest singular value {rig['smallest_singular_value']:.3g})",
        file=out,
    )
    print("  nodes:", file=out)
    for name, n in data["nodes"].items():
        x, y, z = n["position"]
        print(
            f"    {name:>8}  ({x:8.4f}, {y:8.4f}, {z:8.4f}) m  {n['mass']:.2f} kg  "
            f"{_support_text(n['support'])}",
            file=out,
        )
    print("  members:", file=out)
    for name, m in data["members"].items():
        lo, hi = m["length_limits"]
        print(
            f"    {name:>8}  {m['nodes'][0]}–{m['nodes'][1]}  {m['length']:.4f} m "
            f"in [{lo:g}, {hi:g}]  {m['mass']:.2f} kg",
            file=out,
        )


def cmd_info(args: argparse.Namespace) -> None:
    truss = load_config_or_file(args.truss)
    if args.json:
        print(json_text(info_dict(truss)))
    else:
        print_info(truss)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub, "info", cmd_info, "Describe a truss: nodes, members, lengths, rigidity, masses."
    )
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("--json", action="store_true", help="print JSON")
