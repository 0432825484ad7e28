"""The truss file format, version 1 (docs/design.md), in YAML or JSON.

An unbounded limit is written ``null`` (JSON has no infinity) and read back
as ±inf; save → load gives an equal :class:`~vtt.truss.model.Truss`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from vtt.errors import TrussError, TrussFileError, clip, shorten
from vtt.files import parse_text, read_text
from vtt.truss.model import FREE, Member, Node, Truss
from vtt.truss.parameters import MEMBER_AXIAL_STIFFNESS

FORMAT = "vtt-truss/1"
TOP_KEYS = ("format", "name", "nodes", "members", "loads")
NODE_KEYS = ("position", "mass", "support")
MEMBER_KEYS = ("nodes", "mass", "length", "force", "stiffness")
# Largest truss a file may describe: the analyses are dense (the rigidity matrix's SVD is
# M x 3N), which at 1000 nodes is a second, and at a million would never end.
MAX_NODES = 1000
MAX_MEMBERS = 5000


def _check_keys(entry: Mapping[str, Any], valid: tuple[str, ...], where: str) -> None:
    for key in entry:
        if key not in valid:
            raise TrussFileError(
                f"unknown key {shorten(key, 40)} in {where}; valid keys: {list(valid)}"
            )


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise TrussFileError(f"{where} must be a mapping, got {type(value).__name__}")
    return value


def truss_from_dict(data: Any) -> Truss:
    """Build a :class:`Truss` from the parsed file structure of docs/design.md."""
    data = _mapping(data, "the truss file")
    _check_keys(data, TOP_KEYS, "the truss file")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise TrussFileError(f"unsupported format {shorten(fmt)}; this version reads {FORMAT!r}")
    for key in ("nodes", "members"):
        if key not in data:
            raise TrussFileError(f"the truss file has no '{key}' section")
    for key, limit in (("nodes", MAX_NODES), ("members", MAX_MEMBERS)):
        count = len(data[key]) if isinstance(data[key], Mapping) else 0
        if count > limit:
            raise TrussFileError(f"{count} {key}; a truss file has at most {limit}")
    nodes = []
    for name, entry in _mapping(data["nodes"], "'nodes'").items():
        entry = _mapping(entry, f"node {shorten(str(name))}")
        _check_keys(entry, NODE_KEYS, f"node {shorten(str(name))}")
        if "position" not in entry:
            raise TrussFileError(f"node {shorten(str(name))} has no 'position'")
        nodes.append(
            Node(str(name), entry["position"], entry.get("mass", 0.0), entry.get("support", FREE))
        )
    members = []
    for name, entry in _mapping(data["members"] or {}, "'members'").items():
        entry = _mapping(entry, f"member {shorten(str(name))}")
        _check_keys(entry, MEMBER_KEYS, f"member {shorten(str(name))}")
        if "nodes" not in entry:
            raise TrussFileError(f"member {shorten(str(name))} has no 'nodes'")
        members.append(
            Member(
                str(name),
                tuple(entry["nodes"]) if isinstance(entry["nodes"], list) else entry["nodes"],
                entry.get("mass", 0.0),
                entry.get("length", (0.0, None)),
                entry.get("force", (None, None)),
                entry.get("stiffness", MEMBER_AXIAL_STIFFNESS),
            )
        )
    loads = _mapping(data.get("loads") or {}, "'loads'")
    return Truss(
        nodes, members, {str(k): v for k, v in loads.items()}, str(data.get("name", "truss"))
    )


def _bound(value: float) -> float | None:
    return None if math.isinf(value) else value


def truss_to_dict(truss: Truss) -> dict[str, Any]:
    """The file structure of ``truss`` (plain lists, dicts and floats)."""
    nodes: dict[str, Any] = {}
    for node in truss.nodes:
        entry: dict[str, Any] = {"position": list(node.position), "mass": node.mass}
        if node.support != "free":
            entry["support"] = node.support
        nodes[node.name] = entry
    members: dict[str, Any] = {}
    for m in truss.members:
        entry = {"nodes": list(m.nodes), "mass": m.mass}
        if m.length_limits != (0.0, math.inf):
            entry["length"] = [_bound(v) for v in m.length_limits]
        if m.force_limits != (-math.inf, math.inf):
            entry["force"] = [_bound(v) for v in m.force_limits]
        if m.stiffness != MEMBER_AXIAL_STIFFNESS:
            entry["stiffness"] = m.stiffness
        members[m.name] = entry
    out: dict[str, Any] = {"format": FORMAT, "name": truss.name, "nodes": nodes, "members": members}
    if truss.loads:
        out["loads"] = {k: list(v) for k, v in truss.loads.items()}
    return out


class _FlowDict(dict):
    """A mapping written on one line, like docs/design.md's node and member entries."""


class _FlowDumper(yaml.SafeDumper):
    """Writes lists and node/member entries inline so files read like docs/design.md's example."""


_FlowDumper.add_representer(
    list, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)
_FlowDumper.add_representer(
    _FlowDict, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v, flow_style=True)
)


def dumps_truss(truss: Truss, fmt: str = "yaml") -> str:
    """Serialise ``truss`` to a YAML or JSON string."""
    data = truss_to_dict(truss)
    if fmt == "json":
        return json.dumps(data, indent=2) + "\n"
    if fmt == "yaml":
        for section in ("nodes", "members"):
            data[section] = {k: _FlowDict(v) for k, v in data[section].items()}
        return yaml.dump(data, Dumper=_FlowDumper, sort_keys=False, width=120)
    raise TrussFileError(f"unknown truss file format {fmt!r}; valid: ['yaml', 'json']")


def loads_truss(text: str, fmt: str = "yaml") -> Truss:
    """Parse a truss from a YAML or JSON string (what :mod:`vtt.files` refuses, refused)."""
    data = parse_text(text, fmt, TrussFileError, "the truss file")
    try:
        return truss_from_dict(data)
    except TrussError:
        raise
    except (TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise TrussFileError(f"malformed truss file: {clip(str(exc))}") from exc


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".json":
        return "json"
    if suffix in (".yaml", ".yml"):
        return "yaml"
    raise TrussFileError(f"'{path}': unknown truss file type '{suffix}'; use .yaml, .yml or .json")


def load_truss(path: str | Path) -> Truss:
    """Read a truss file (.yaml, .yml or .json)."""
    path = Path(path)
    fmt = _format_of(path)
    text = read_text(path, TrussFileError, "truss file")
    try:
        return loads_truss(text, fmt)
    except TrussError as exc:
        raise type(exc)(f"{path.name}: {exc}") from exc


def save_truss(truss: Truss, path: str | Path) -> None:
    """Write ``truss`` to ``path``; the suffix (.yaml, .yml, .json) picks the format."""
    path = Path(path)
    path.write_text(dumps_truss(truss, _format_of(path)), encoding="utf-8")
