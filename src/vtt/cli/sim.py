"""``vtt sim export|snapshot``: the MuJoCo digital twin of a truss."""

from __future__ import annotations

import argparse

from vtt.cli.common import Parser, float_in, int_in, load_config_or_file


def cmd_sim_export(args: argparse.Namespace) -> None:
    from vtt.sim.mjcf import build_model, export_mjcf
    from vtt.sim.scene import Scene

    truss = load_config_or_file(args.truss)
    scene = Scene(truss)
    build_model(scene)  # refuse, with MuJoCo's reason, a model it would not load
    path = export_mjcf(scene, args.output)
    print(f"wrote {path} ({truss.num_nodes} nodes, {truss.num_members} member tendons)")


def cmd_sim_snapshot(args: argparse.Namespace) -> None:
    from vtt.core.signals import MemberCommand
    from vtt.sim.backend import SimBackend
    from vtt.sim.render import TrussRenderer
    from vtt.sim.scene import Scene

    truss = load_config_or_file(args.truss)
    backend = SimBackend(Scene(truss), seed=0)
    hold = {m: MemberCommand.hold() for m in truss.member_names}
    for _ in range(max(0, round(args.settle / 0.02))):  # let gravity load the members
        backend.write(hold)
        backend.advance(0.02)
    plant = backend.plant
    with TrussRenderer(plant.model, plant.index, args.width, args.height) as renderer:
        path = renderer.save_png(plant.data, args.output)
    print(f"wrote {path} (members coloured by force: compression red, tension blue)")


def register(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("sim", help="The MuJoCo digital twin.", description="The digital twin.")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, parser_class=Parser)
    p = sim_sub.add_parser("export", help="Write the MuJoCo model (MJCF) of a truss's scene.")
    p.set_defaults(func=cmd_sim_export)
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("-o", "--output", required=True, help="MJCF file to write (.xml)")
    p = sim_sub.add_parser("snapshot", help="Render a truss standing under gravity to a PNG.")
    p.set_defaults(func=cmd_sim_snapshot)
    p.add_argument("truss", help="configuration name or truss file")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    p.add_argument(
        "--settle", type=float_in(0.0, 600.0), default=1.0, help="simulated seconds first [s]"
    )
    p.add_argument("--width", type=int_in(16, 8192), default=640, help="image width [px]")
    p.add_argument("--height", type=int_in(16, 8192), default=480, help="image height [px]")
