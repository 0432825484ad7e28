"""``vtt demo``: analyse every library configuration."""

from __future__ import annotations

import argparse

from vtt.cli.common import add_command
from vtt.cli.info import print_info
from vtt.cli.statics import statics_dict


def cmd_demo(args: argparse.Namespace) -> None:
    from vtt.truss.library import CONFIGURATIONS, configuration

    for name in CONFIGURATIONS:
        truss = configuration(name)
        print_info(truss)
        data = statics_dict(truss)
        worst = max(data["member_forces"].items(), key=lambda kv: abs(kv[1]))
        print(
            f"  statics under gravity: residual {data['residual']:.2g} N, "
            f"largest member force {worst[1]:.2f} N in {worst[0]}\n"
        )


def register(sub: argparse._SubParsersAction) -> None:
    add_command(sub, "demo", cmd_demo, "Analyse every library configuration.")
