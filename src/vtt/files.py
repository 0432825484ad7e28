"""Reading YAML and JSON input files so that any content fails with one clear error.

Every file a user hands VTT (truss, robot, calibration, results, lengths) is
read here. Whatever the file holds, the result is the parsed data or the
caller's error class (a :class:`vtt.errors.VttError`) with a one-line message
naming the file and the place, never another exception, a hang or a silent
guess:

- text that is not UTF-8;
- syntax errors (the first line of the parser's message);
- duplicate keys in a mapping, in YAML and in JSON (the parsers would keep
  the last one silently);
- integers of more than :data:`MAX_INTEGER_DIGITS` digits (no quantity in
  these files needs more, and converting longer ones costs quadratic time);
- nesting deeper than :data:`MAX_DEPTH`;
- YAML aliases that expand to more than :data:`MAX_NODES` values (an "alias
  bomb": a few lines of anchors that stand for billions of values);
- numbers beyond the float range (``1e400``, which the parsers would read as
  infinity), and JSON's non-standard ``NaN`` and ``Infinity``.

Values are checked by the callers (the truss model, the robot file...), whose
messages show them shortened (:func:`vtt.errors.shorten`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

from vtt.errors import VttError, clip, shorten

MAX_INTEGER_DIGITS = 30  # more than any count, id or quantity in SI units needs
MAX_DEPTH = 64  # truss files nest 4 deep
MAX_NODES = 1_000_000  # values after expanding YAML aliases: a 20-member robot has ~500


class _Refused(Exception):
    """Raised inside the parsers' hooks; becomes the caller's error."""


def _check_digits(text: str) -> str:
    digits = sum(c.isdigit() for c in text)
    if digits > MAX_INTEGER_DIGITS:
        raise _Refused(f"an integer of {digits} digits (at most {MAX_INTEGER_DIGITS})")
    return text


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader refusing deep nesting, duplicate keys and over-long integers."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        # Counted while composing, so the scanner stops at once (its cost per token grows
        # with the nesting: 20,000 levels would take seconds before any recursion limit).
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(f"nesting deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # merged keys may be overridden: that is what merging is for
                key = self.construct_object(key_node, deep=True)
                try:
                    earlier = first.setdefault(key, key_node)
                except TypeError:  # unhashable: the base class says so
                    continue
                if earlier is not key_node:
                    raise _Refused(
                        f"duplicate key {shorten(key)} on line {key_node.start_mark.line + 1} "
                        f"(first on line {earlier.start_mark.line + 1})"
                    )
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: yaml.Node) -> int:
        _check_digits(str(node.value))
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node: yaml.Node) -> float:
        value = super().construct_yaml_float(node)
        if math.isinf(value) and "inf" not in str(node.value).lower():
            raise _Refused(f"{_overflow(node.value)} on line {node.start_mark.line + 1}")
        return value


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml_float)


def _overflow(text: str) -> str:
    return f"the number {clip(text, 30)} is beyond the float range (write .inf or null)"


def _json_float(text: str) -> float:
    value = float(text)
    if math.isinf(value):
        raise _Refused(_overflow(text))
    return value


def _check_shape(root: Any, children: Any) -> None:
    """Refuse nesting deeper than MAX_DEPTH or more than MAX_NODES values in all.

    Iterative, and each shared node (a YAML alias) is sized once, so neither a
    deep file nor an alias bomb costs more than its text.
    """
    size: dict[int, int] = {}
    stack: list[tuple[Any, int, bool]] = [(root, 1, False)]
    while stack:
        item, depth, done = stack.pop()
        if depth > MAX_DEPTH:
            raise _Refused(f"nesting deeper than {MAX_DEPTH} levels")
        kids = children(item)
        if done:
            total = 1 + sum(size[id(kid)] for kid in kids)
            if total > MAX_NODES:
                raise _Refused(f"more than {MAX_NODES} values (YAML aliases expand to them)")
            size[id(item)] = total
        elif id(item) not in size:
            stack.append((item, depth, True))
            stack.extend((kid, depth + 1, False) for kid in kids if id(kid) not in size)


def _yaml_children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _json_children(value: Any) -> list[Any]:
    if isinstance(value, dict):
        return list(value.values())
    if isinstance(value, list):
        return value
    return []


def _json_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"duplicate key {shorten(key)}")
        out[key] = value
    return out


def _json_constant(name: str) -> float:
    raise _Refused(f"{name} is not JSON (write null, or a finite number)")


def _parse_yaml(text: str) -> Any:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_shape(node, _yaml_children)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _parse_json(text: str) -> Any:
    data = json.loads(
        text,
        object_pairs_hook=_json_object,
        parse_int=lambda digits: int(_check_digits(digits)),
        parse_float=_json_float,
        parse_constant=_json_constant,
    )
    _check_shape(data, _json_children)
    return data


def parse_text(text: str, fmt: str, error: type[VttError], where: str) -> Any:
    """The data in ``text`` (``fmt`` "yaml" or "json"), or ``error`` naming ``where``."""
    parse = _parse_json if fmt == "json" else _parse_yaml
    try:
        return parse(text)
    except _Refused as exc:
        raise error(f"{where}: {exc}") from None
    except RecursionError:
        raise error(f"{where}: nesting deeper than {MAX_DEPTH} levels") from None
    except (yaml.YAMLError, ValueError) as exc:  # JSONDecodeError is a ValueError
        lines = str(exc).strip().splitlines()
        first = " ".join(lines[:1]) or type(exc).__name__
        problem = getattr(exc, "problem", None)  # YAML: the line that says what is wrong
        mark = getattr(exc, "problem_mark", None)
        if problem and mark is not None:
            first = f"{problem} on line {mark.line + 1}, column {mark.column + 1}"
        raise error(f"cannot parse {where} as {fmt.upper()}: {clip(first)}") from None


def read_text(path: str | Path, error: type[VttError], what: str = "file") -> str:
    """The UTF-8 text of ``path``, or ``error`` saying why it cannot be read."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{what} {path} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None


def load_file(
    path: str | Path, error: type[VttError], what: str = "file", fmt: str | None = None
) -> Any:
    """The data of a YAML or JSON file (``fmt``; by default JSON for .json, else YAML)."""
    path = Path(path)
    if fmt is None:
        fmt = "json" if path.suffix.lower() == ".json" else "yaml"
    return parse_text(read_text(path, error, what), fmt, error, f"{what} {path}")
