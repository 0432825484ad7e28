"""The robot file: which module (MAC address) is which truss member, and the robot's key.

Format ``vtt-robot/1`` (YAML or JSON)::

    format: vtt-robot/1
    robot_id: 1                     # 0..255, in every radio frame
    key_file: ~/.config/vtt/robot1.key   # relative paths are relative to this file
    master: "24:0a:c4:00:00:aa"     # optional: the master's MAC (for deploy)
    calibration: robot1-calibration.yaml  # optional; relative to this file
    modules:                        # order = slot order; list them in truss order
      "24:0a:c4:00:00:01": {member: m03}
      "24:0a:c4:00:00:02": {member: m13, l_min: 0.62}

Each module entry names its member and may override any
:class:`vttmod.module.ModuleConfig` key (limits, calibration, gains), which
``vtt firmware deploy`` writes to the module and the host bridge uses to read
the module's length counts. The key itself is never in the robot file nor in
the repository: ``vtt firmware keygen PATH`` makes one.

The calibration file (format ``vtt-calibration/1``, written by
``vtt robot calibrate-load-cell``, editable by hand) holds the measured scales
of each member's sensors::

    format: vtt-calibration/1
    members:
      m03: {newtons_per_count: 2.31e-4, metres_per_count: 1.69e-4}

Its values join the module entries as if written there; a key in both places is
an error (one value per fact).
"""

from __future__ import annotations

import math
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vtt.errors import BackendError, clip, shorten
from vtt.files import load_file, read_text
from vttmod.module import ModuleConfig
from vttmod.protocol import MAC_SIZE, MAX_SLOTS
from vttmod.sensing import METRES_PER_COUNT

FORMAT = "vtt-robot/1"
TOP_KEYS = ("format", "robot_id", "key_file", "master", "calibration", "modules")
CALIBRATION_FORMAT = "vtt-calibration/1"
#: What a calibration file may hold per member: the scales of its two sensors.
CALIBRATION_KEYS = ("newtons_per_count", "metres_per_count")
KEY_SIZE = 32  # bytes of a robot key: the SHA-256 block's worth of secret is plenty


class RobotFileError(BackendError, ValueError):
    """A robot file is invalid; the message names the entry."""


def parse_mac(text: Any) -> bytes:
    """``"24:0a:c4:00:00:01"`` -> 6 bytes; RobotFileError for anything else."""
    parts = str(text).replace("-", ":").split(":")
    try:
        mac = bytes(int(part, 16) for part in parts)
    except ValueError:
        mac = b""
    if len(parts) != MAC_SIZE or len(mac) != MAC_SIZE or any(len(p) != 2 for p in parts):
        raise RobotFileError(
            f"bad MAC address {shorten(text)}; write six hex pairs, e.g. 24:0a:c4:00:00:01"
        )
    return mac


def format_mac(mac: bytes) -> str:
    return ":".join(f"{b:02x}" for b in mac)


@dataclass(frozen=True)
class RobotModule:
    """One member module: its MAC, the member it drives, its ModuleConfig overrides."""

    mac: bytes
    member: str
    config: Mapping[str, Any] = field(default_factory=dict)

    @property
    def metres_per_count(self) -> float:
        return float(self.config.get("metres_per_count", METRES_PER_COUNT))

    @property
    def label(self) -> str:
        return f"module {self.member} ({format_mac(self.mac)})"


@dataclass(frozen=True)
class Robot:
    """A robot file's content; module slot = index in ``modules``."""

    robot_id: int
    modules: tuple[RobotModule, ...]
    key_file: Path | None = None
    master: bytes | None = None
    calibration_file: Path | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.robot_id <= 255:
            raise RobotFileError(f"robot_id {shorten(self.robot_id)} is not in 0..255")
        if not 0 < len(self.modules) <= MAX_SLOTS:
            raise RobotFileError(
                f"{len(self.modules)} modules; a master serves 1..{MAX_SLOTS} (ESP-NOW peers)"
            )
        members = [m.member for m in self.modules]
        macs = [format_mac(m.mac) for m in self.modules]
        for what, values in (("member", members), ("MAC", macs)):
            repeated = sorted({v for v in values if values.count(v) > 1})
            if repeated:
                raise RobotFileError(f"{what} repeated in the robot file: {shorten(repeated)}")

    @property
    def member_names(self) -> tuple[str, ...]:
        return tuple(m.member for m in self.modules)

    def slot_of_mac(self, mac: bytes) -> int | None:
        for slot, module in enumerate(self.modules):
            if module.mac == bytes(mac):
                return slot
        return None

    def module(self, member: str) -> RobotModule:
        for module in self.modules:
            if module.member == member:
                return module
        raise RobotFileError(
            f"no module drives member {shorten(member)}; members: {list(self.member_names)}"
        )

    def read_key(self) -> bytes:
        if self.key_file is None:
            raise RobotFileError(
                "the robot file names no key_file; make one with "
                "`vtt firmware keygen PATH` and add `key_file: PATH`"
            )
        return read_key(self.key_file)


def robot_from_dict(data: Any, base: Path | None = None) -> Robot:
    """A :class:`Robot` from the parsed file (``base``: folder relative key paths start from)."""
    if not isinstance(data, Mapping):
        raise RobotFileError(f"a robot file is a mapping, got {type(data).__name__}")
    unknown = [key for key in data if key not in TOP_KEYS]
    if unknown:
        raise RobotFileError(
            f"unknown keys {shorten(unknown)} in the robot file; valid: {list(TOP_KEYS)}"
        )
    if data.get("format") != FORMAT:
        found = shorten(data.get("format"))
        raise RobotFileError(f"robot file format {found}; expected {FORMAT!r}")
    robot_id = data.get("robot_id")
    if isinstance(robot_id, bool) or not isinstance(robot_id, int):
        raise RobotFileError(f"robot_id must be an integer in 0..255, got {shorten(robot_id)}")
    modules_data = data.get("modules")
    if not isinstance(modules_data, Mapping):
        raise RobotFileError("the robot file needs `modules:`, a mapping of MAC -> {member: ...}")
    if not 0 < len(modules_data) <= MAX_SLOTS:  # before checking each: a huge file is quick
        raise RobotFileError(
            f"{len(modules_data)} modules; a master serves 1..{MAX_SLOTS} (ESP-NOW peers)"
        )
    modules = []
    for mac_text, entry in modules_data.items():
        where = f"module {shorten(mac_text)}"
        if not isinstance(entry, Mapping) or not isinstance(entry.get("member"), str):
            raise RobotFileError(f"{where} needs `member: NAME`, got {shorten(entry)}")
        config = {k: v for k, v in entry.items() if k != "member"}
        try:
            ModuleConfig(**config)
        except ValueError as exc:
            raise RobotFileError(f"{where}: {clip(str(exc))}") from exc
        modules.append(RobotModule(parse_mac(mac_text), entry["member"], config))
    key_file = _path(data.get("key_file"), base)
    calibration_file = _path(data.get("calibration"), base)
    if calibration_file is not None:
        modules = _calibrated(modules, load_calibration(calibration_file))
    master = data.get("master")
    master_mac = None if master is None else parse_mac(master)
    return Robot(robot_id, tuple(modules), key_file, master_mac, calibration_file)


def _path(value: Any, base: Path | None) -> Path | None:
    if value is None:
        return None
    path = Path(os.path.expanduser(str(value)))
    return base / path if not path.is_absolute() and base is not None else path


def _calibrated(
    modules: list[RobotModule], calibration: Mapping[str, Mapping[str, float]]
) -> list[RobotModule]:
    """The module entries with the calibration file's values added."""
    by_member = {m.member: m for m in modules}
    unknown = sorted(set(calibration) - set(by_member))
    if unknown:
        raise RobotFileError(
            f"calibration for members {unknown} that no module drives; members: {list(by_member)}"
        )
    out = []
    for module in modules:
        values = calibration.get(module.member, {})
        both = sorted(set(values) & set(module.config))
        if both:
            raise RobotFileError(
                f"module {module.member}: {both} set in both the robot file and the "
                "calibration file; keep one"
            )
        out.append(RobotModule(module.mac, module.member, {**module.config, **values}))
    return out


def load_calibration(path: str | Path) -> dict[str, dict[str, float]]:
    """A calibration file's ``members``: member -> {``newtons_per_count``, ``metres_per_count``}."""
    path = Path(path)
    data = load_file(path, RobotFileError, "calibration file")
    if not isinstance(data, Mapping) or data.get("format") != CALIBRATION_FORMAT:
        found = data.get("format") if isinstance(data, Mapping) else type(data).__name__
        raise RobotFileError(
            f"calibration file {path}: format {shorten(found, 40)}; expected {CALIBRATION_FORMAT!r}"
        )
    unknown = [shorten(key, 40) for key in data if key not in ("format", "members")]
    members = data.get("members", {})
    if unknown or not isinstance(members, Mapping):
        raise RobotFileError(
            f"calibration file {path}: needs `members:` (a mapping) and nothing else "
            f"besides `format`; found {unknown or type(members).__name__}"
        )
    out: dict[str, dict[str, float]] = {}
    for member, values in members.items():
        where = f"calibration file {path}, member {shorten(member, 40)}"
        if not isinstance(values, Mapping) or not values:
            raise RobotFileError(f"{where}: give {list(CALIBRATION_KEYS)}")
        entry = {}
        for key, value in values.items():
            if key not in CALIBRATION_KEYS:
                raise RobotFileError(
                    f"{where}: unknown key {shorten(key, 40)}; valid: {list(CALIBRATION_KEYS)}"
                )
            number = value if isinstance(value, (int, float)) else None
            if isinstance(value, bool) or number is None or not 0 < abs(number) < 1:
                hint = ""
                if isinstance(value, str) and "e" in value.lower():
                    hint = " (YAML reads 2e-4 as text: write 2.0e-4)"
                raise RobotFileError(
                    f"{where}: {key} must be a nonzero number of magnitude below 1, "
                    f"got {shorten(value, 40)}{hint}"
                )
            entry[key] = float(number)
        out[str(member)] = entry
    return out


def load_lengths(path: str | Path) -> dict[str, float]:
    """A lengths file: a YAML or JSON mapping of member name to length [m]."""
    path = Path(path)
    data = load_file(path, RobotFileError, "lengths file")
    if not isinstance(data, Mapping) or not data:
        raise RobotFileError(f"lengths file {path} must map member names to metres, e.g. m03: 1.2")
    lengths = {}
    for name, value in data.items():
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (math.isfinite(value) and value > 0)
        ):
            raise RobotFileError(
                f"lengths file {path}, member {shorten(name, 40)}: the length must be a "
                f"positive number of metres, got {shorten(value, 40)}"
            )
        lengths[str(name)] = float(value)
    return lengths


def write_calibration(path: str | Path, members: Mapping[str, Mapping[str, float]]) -> Path:
    """Write a calibration file (members in the given order); returns its path."""
    path = Path(path)
    text = yaml.safe_dump(
        {
            "format": CALIBRATION_FORMAT,
            "members": {
                m: {k: float(v) for k, v in values.items()} for m, values in members.items()
            },
        },
        sort_keys=False,
    )
    path.write_text(text)
    load_calibration(path)  # what was written reads back
    return path


def load_robot(path: str | Path) -> Robot:
    """Read a robot file (YAML or JSON)."""
    path = Path(path)
    data = load_file(path, RobotFileError, "robot file")
    try:
        return robot_from_dict(data, path.parent)
    except RobotFileError as exc:
        raise RobotFileError(f"robot file {path}: {exc}") from None


def read_key(path: str | Path) -> bytes:
    """The robot key in ``path`` (hex text, as ``keygen`` writes it)."""
    path = Path(path)
    text = read_text(path, RobotFileError, "key file (make one with `vtt firmware keygen PATH`)")
    try:
        key = bytes.fromhex(text.strip())
    except ValueError as exc:
        raise RobotFileError(f"key file {path} is not hex text") from exc
    if len(key) < 16:
        raise RobotFileError(f"key in {path} has {len(key)} bytes; at least 16 are needed")
    return key


def keygen(path: str | Path, overwrite: bool = False) -> Path:
    """Write a fresh random robot key (hex) to ``path``, readable by its owner only."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise RobotFileError(
            f"{path} exists; a new key locks out modules flashed with the old "
            "one (pass overwrite=True / --force to replace it)"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    # A new file, private from its first byte, then renamed over the old one: an existing
    # file keeps its mode when truncated, and a world-readable old key would leave the new
    # secret readable too.
    temporary = path.with_name(f".{path.name}.{os.getpid()}.new")
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, stat.S_IRUSR | stat.S_IWUSR)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(os.urandom(KEY_SIZE).hex() + "\n")
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path
