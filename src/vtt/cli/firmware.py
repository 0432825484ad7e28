"""``vtt firmware keygen|deploy|mac``: set up the member modules and the master."""

from __future__ import annotations

import argparse

from vtt.cli.common import Parser


def cmd_firmware_keygen(args: argparse.Namespace) -> None:
    from vtt.backends.robot import keygen

    print(f"wrote {keygen(args.path, args.force)} (keep it secret; every module needs it)")


def cmd_firmware_deploy(args: argparse.Namespace) -> None:
    from vtt.firmware import deploy

    files = deploy(args.robot, args.port, role=args.role, mac=args.mac, precompiled=not args.source)
    if not args.source:
        from vtt.firmware import compiler_version

        print(f"compiled to .mpy by {compiler_version()}")
    print(f"copied {len(files)} files to the {args.role} on {args.port}:")
    for name in files:
        print(f"    {name}")


def cmd_firmware_mac(args: argparse.Namespace) -> None:
    from vtt.backends.robot import format_mac
    from vtt.firmware import device_mac

    print(format_mac(device_mac(args.port)))


def register(sub: argparse._SubParsersAction) -> None:
    fw = sub.add_parser(
        "firmware",
        help="Flash and set up the member modules and the master.",
        description="Firmware of the member modules and the master ESP32.",
    )
    fw_sub = fw.add_subparsers(dest="firmware_command", required=True, parser_class=Parser)
    p = fw_sub.add_parser("keygen", help="Write a fresh robot key (authenticates every frame).")
    p.set_defaults(func=cmd_firmware_keygen)
    p.add_argument("path", help="key file to write")
    p.add_argument("--force", action="store_true", help="replace an existing key")
    p = fw_sub.add_parser(
        "deploy", help="Copy the firmware and the module's settings to a board with mpremote."
    )
    p.set_defaults(func=cmd_firmware_deploy)
    p.add_argument("robot", help="robot file (vtt-robot/1: MAC to member, robot id, key file)")
    p.add_argument("port", help="serial port of the board, e.g. /dev/ttyUSB0")
    p.add_argument("--role", choices=("member", "master"), default="member")
    p.add_argument("--mac", help="the board's MAC (default: asked from the board)")
    p.add_argument(
        "--source",
        action="store_true",
        help="copy .py source instead of .mpy compiled for the board's MicroPython (debugging)",
    )
    p = fw_sub.add_parser("mac", help="Print the MAC of the board on a serial port.")
    p.set_defaults(func=cmd_firmware_mac)
    p.add_argument("port", help="serial port of the board")
