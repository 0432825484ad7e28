"""Putting the firmware on the robot: ``deploy`` copies files with mpremote, ``keygen`` makes
the robot key. See docs/firmware.md for flashing MicroPython with esptool and the pin map.

A member module gets ``vttmod/``, ``vttfw/``, ``main.py`` (``import vttfw.main``),
``vtt.json`` (its settings: role, robot id, member, its ModuleConfig values
from the robot file and its calibration file) and ``vtt.key``; the master gets
the same code and a ``vtt.json`` with ``role: master`` (it holds no key).

The two packages go to the board precompiled to ``.mpy`` bytecode by
``mpy-cross`` (the PyPI package, extra ``hw``): importing ``.py`` source makes the
board's compiler build each module's parse tree in the heap, the largest
allocation the firmware would ever make (docs/firmware.md, "Memory").
Bytecode-only ``.mpy`` files load on a board whose ``.mpy`` major version
(``sys.implementation._mpy & 0xff``) equals the file's second byte (MicroPython's
``py/persistentcode.c``: the minor version counts for native code only, which
these files have none of); ``deploy`` asks the board for its version and checks
that byte of every file before copying.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from vtt.backends.robot import Robot, format_mac, keygen, load_robot, parse_mac
from vtt.errors import BackendError, MissingDependencyError
from vttmod.module import ModuleConfig

SOURCE = Path(__file__).resolve().parents[1]  # src/: holds vttmod/ and vttfw/
PACKAGES = ("vttmod", "vttfw")
ROLES = ("member", "master")
MAIN_PY = "import vttfw.main  # noqa: F401  (starts the module or master program)\n"

__all__ = [
    "BoardInfo",
    "board_info",
    "compiler_version",
    "deploy",
    "device_files",
    "keygen",
    "precompile",
    "settings_for",
]

#: What the board is asked for: its MicroPython version and its .mpy version word.
BOARD_QUERY = (
    "import sys; i = sys.implementation; "
    "print('%d.%d.%d' % tuple(i.version[:3]), getattr(i, '_mpy', 0))"
)
VERSION = re.compile(r"^\d+\.\d+\.\d+$")
#: The oldest MicroPython whose compiler takes the firmware: mpy-cross 1.23.0 rejects its
#: f-strings (``!r`` conversions in implicitly joined f-strings), 1.24.1 compiles every file.
MIN_MICROPYTHON = (1, 24, 1)


@dataclass(frozen=True)
class BoardInfo:
    """What a board's MicroPython reports of itself.

    Attributes:
        micropython: Its version, ``"1.27.0"``.
        mpy_version: The ``.mpy`` major version it loads (``sys.implementation._mpy``'s low
            byte); 0 if the build does not say (before MicroPython 1.19).
    """

    micropython: str
    mpy_version: int

    @classmethod
    def parse(cls, text: str) -> BoardInfo:
        """From the board's answer to :data:`BOARD_QUERY`."""
        fields = text.strip().split()
        if len(fields) != 2 or not VERSION.match(fields[0]) or not fields[1].isdigit():
            raise BackendError(
                f"the board answered {text.strip()[:80]!r} when asked its MicroPython "
                "version; is MicroPython flashed (docs/firmware.md, Flash MicroPython)?"
            )
        return cls(fields[0], int(fields[1]) & 0xFF)

    @property
    def version(self) -> tuple[int, ...]:
        return tuple(int(part) for part in self.micropython.split("."))


def settings_for(robot: Robot, role: str, mac: bytes | None = None) -> dict:
    """The ``vtt.json`` of the module at ``mac`` (role "member") or of the master."""
    if role not in ROLES:
        raise BackendError(f"role {role!r}; valid: {list(ROLES)}")
    if role == "master":
        return {"role": "master", "robot_id": robot.robot_id}
    slot = None if mac is None else robot.slot_of_mac(mac)
    if slot is None:
        known = [format_mac(m.mac) for m in robot.modules]
        shown = "none given" if mac is None else format_mac(mac)
        raise BackendError(f"module MAC {shown} is not in the robot file; modules: {known}")
    module = robot.modules[slot]
    return {
        "role": "member",
        "robot_id": robot.robot_id,
        "member": module.member,
        "module": ModuleConfig(**module.config).to_dict(),
    }


def device_files(
    robot: Robot, role: str, mac: bytes | None, folder: Path, board: BoardInfo | None = None
) -> list[Path]:
    """Write into ``folder`` every file the device needs; returns the top-level entries.

    With ``board``, the packages are precompiled for it (:func:`precompile`); without, they
    are copied as source.
    """
    for package in PACKAGES:
        shutil.copytree(
            SOURCE / package,
            folder / package,
            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
        )
        if board is not None:
            precompile(folder / package, board)
    (folder / "main.py").write_text(MAIN_PY)
    (folder / "vtt.json").write_text(json.dumps(settings_for(robot, role, mac), indent=1))
    entries = [folder / p for p in PACKAGES] + [folder / "main.py", folder / "vtt.json"]
    if role == "member":
        (folder / "vtt.key").write_text(robot.read_key().hex())
        entries.append(folder / "vtt.key")
    return entries


def precompile(folder: Path, board: BoardInfo) -> list[Path]:
    """Replace every ``.py`` under ``folder`` by ``.mpy`` bytecode that ``board`` loads.

    Raises BackendError for a MicroPython older than :data:`MIN_MICROPYTHON` and when a
    file's ``.mpy`` major version is not the one the board loads. Returns the ``.mpy`` files.
    """
    if board.version < MIN_MICROPYTHON:
        oldest = ".".join(map(str, MIN_MICROPYTHON))
        raise BackendError(
            f"the board runs MicroPython {board.micropython}; the firmware needs {oldest} or "
            "newer: flash a newer ESP32_GENERIC image (docs/firmware.md, Flash MicroPython)"
        )
    if importlib.util.find_spec("mpy_cross") is None:
        raise MissingDependencyError("mpy-cross not found: pip install vtt-robot[hw]")
    compiled = []
    for source in sorted(folder.rglob("*.py")):
        target = source.with_suffix(".mpy")
        name = source.relative_to(folder.parent).as_posix()  # shown in tracebacks
        result = subprocess.run(
            [sys.executable, "-m", "mpy_cross", "-s", name, "-o", str(target), str(source)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        if result.returncode != 0 or not target.is_file():
            message = " ".join((result.stderr or result.stdout).split())[:160]
            raise BackendError(
                f"mpy-cross could not compile {name} for MicroPython {board.micropython}: {message}"
            )
        header = target.read_bytes()[:4]
        if header[:1] != b"M" or (board.mpy_version and header[1] != board.mpy_version):
            raise BackendError(
                f"mpy-cross made {name} as .mpy version {header[1:2].hex() or '?'}, the board "
                f"(MicroPython {board.micropython}) loads version {board.mpy_version}: "
                f'install the matching compiler (pip install "mpy-cross=={board.micropython}*") '
                "or deploy the source (--source)"
            )
        source.unlink()
        compiled.append(target)
    return compiled


def compiler_version() -> str:
    """What the installed mpy-cross says of itself ("MicroPython v1.27.0 ...; mpy-cross
    emitting mpy v6.3")."""
    if importlib.util.find_spec("mpy_cross") is None:
        raise MissingDependencyError("mpy-cross not found: pip install vtt-robot[hw]")
    result = subprocess.run(
        [sys.executable, "-m", "mpy_cross", "--version"], capture_output=True, text=True, timeout=60
    )
    return (
        (result.stdout or result.stderr).strip().splitlines()[0] if result.returncode == 0 else "?"
    )


def _mpremote() -> str:
    tool = shutil.which("mpremote")
    if tool is None:
        raise MissingDependencyError("mpremote not found: pip install vtt-robot[hw]")
    return tool


def _run(command: list[str]) -> str:
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise BackendError(
            f"`{' '.join(command)}` failed ({result.returncode}): "
            f"{(result.stderr or result.stdout).strip()} — is the board on "
            "that port, and not held by another program (a serial monitor)?"
        )
    return result.stdout


def device_mac(port: str) -> bytes:
    """The MAC of the ESP32 on ``port`` (asked with mpremote)."""
    out = _run(
        [
            _mpremote(),
            "connect",
            port,
            "exec",
            "import network; w = network.WLAN(network.STA_IF); w.active(True); "
            "print(w.config('mac').hex())",
        ]
    )
    return parse_mac(":".join(out.strip()[i : i + 2] for i in range(0, 12, 2)))


def board_info(port: str) -> BoardInfo:
    """The MicroPython version of the board on ``port`` (asked with mpremote)."""
    return BoardInfo.parse(_run([_mpremote(), "connect", port, "exec", BOARD_QUERY]))


def deploy(
    robot_file: str | Path,
    port: str,
    role: str = "member",
    mac: str | None = None,
    precompiled: bool = True,
) -> list[str]:
    """Copy the firmware for ``role`` to the board on ``port``; returns the files copied.

    For a member, the board's MAC (asked over mpremote unless ``mac`` is given)
    picks its entry in the robot file. The packages go as ``.mpy`` compiled for the
    MicroPython version the board reports (``precompiled=False``: as source). Then
    the board is reset so it starts.
    """
    if role not in ROLES:
        raise BackendError(f"role {role!r}; valid: {list(ROLES)}")
    robot = load_robot(robot_file)
    tool = _mpremote()
    board_mac = None
    if role == "member":
        board_mac = parse_mac(mac) if mac is not None else device_mac(port)
    board = board_info(port) if precompiled else None
    with tempfile.TemporaryDirectory() as tmp:
        entries = device_files(robot, role, board_mac, Path(tmp), board)
        for package in PACKAGES:
            # A .py left by an earlier deploy would shadow the new .mpy (MicroPython imports
            # the source first); absent folders make rm fail, which is fine.
            subprocess.run(
                [tool, "connect", port, "fs", "rm", "-r", f":{package}"],
                capture_output=True,
                timeout=120,
            )
        copied = []
        for entry in entries:
            recursive = ["-r"] if entry.is_dir() else []
            _run([tool, "connect", port, "fs", "cp", *recursive, str(entry), ":"])
            copied.append(entry.name)
        _run([tool, "connect", port, "reset"])
    return copied
