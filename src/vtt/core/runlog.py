"""A run's log: every recorded signal, and the robot as ROS 2 topics, in one MCAP file.

Topics (all ``cdr``-encoded ROS 2 messages, stamped in the backend's time), each
from the recorder's columns of the same tick:

- ``/vtt/member_states`` (``sensor_msgs/msg/JointState``): name = member, position =
  ``length`` [m], velocity = its rate over the last tick [m/s], effort = ``force`` [N,
  compression positive];
- ``/tf`` (``tf2_msgs/msg/TFMessage``): ``node_positions``, one frame per node, child of
  the world frame;
- ``/vtt/nodes/<node>/wrench`` (``geometry_msgs/msg/WrenchStamped``): ``F_meas``, the force
  of each controlled node; ``/vtt/nodes/<node>/force_command``, ``reference_position`` and
  ``reference_force`` (``Vector3Stamped``, ``PointStamped``): ``F_cmd``, ``P_des``, ``F_des``;
- ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``): each module's ``mode`` and
  ``status``, when they change and at least once a second;
- ``/vtt/markers`` (``visualization_msgs/msg/MarkerArray``): members coloured by force,
  nodes and their labels, ten times a second;
- ``/vtt/signals/<column>`` (``std_msgs/msg/Float64MultiArray``): every column, exactly.

The ``/vtt/signals`` topics hold every column of the recorder, losslessly (its
dtype and shape in the channel's metadata), so that :func:`read_log` gives back
the recording itself; the other topics are the views a ROS 2 tool understands.
The file also carries the :class:`LogLayout` and the run's metadata as MCAP
metadata records. See docs/logs.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np

from vtt.core import cdr
from vtt.core.mcapio import CHUNK_SECONDS, McapWriter, read_records
from vtt.core.ros2msg import schema_text
from vtt.errors import LogFileError
from vttmod.modes import MODE_NAMES, STATUS_FAULTS, status_names

#: Name of the MCAP metadata records the log carries.
LAYOUT_RECORD = "vtt.layout"
RUN_RECORD = "vtt.run"
RESULT_RECORD = "vtt.result"
#: Prefix of the lossless per-column topics.
SIGNAL_PREFIX = "/vtt/signals/"
#: Period of the marker and (at the least) diagnostics messages [s]: what a viewer needs.
MARKER_PERIOD = 0.1
DIAGNOSTICS_PERIOD = 1.0
#: Integers up to this size are exact in the float64 of a Float64MultiArray.
_EXACT_INT = 2**53


@dataclass(frozen=True)
class LogLayout:
    """The robot as the log names it.

    Attributes:
        members: Member names, in the order of the per-member columns.
        nodes: Node names, in the order of ``node_positions``.
        member_nodes: Indices into ``nodes`` of each member's two ends.
        controlled_nodes: Nodes whose force and references the controller reports
            (the order of ``F_meas``, ``F_cmd``, ``P_des``, ``F_des``).
        force_scale: Member force [N] at which the marker colour saturates.
        frame: The world frame's id.
    """

    members: tuple[str, ...]
    nodes: tuple[str, ...] = ()
    member_nodes: tuple[tuple[int, int], ...] = ()
    controlled_nodes: tuple[str, ...] = ()
    force_scale: float = 100.0
    frame: str = "world"

    @classmethod
    def of_truss(cls, truss: Any, controlled_nodes: Iterable[str] = ()) -> LogLayout:
        """The layout of a :class:`vtt.truss.Truss`; colours saturate at its largest force limit."""
        limits = np.abs(np.asarray(truss.force_limits, dtype=float))
        finite = limits[np.isfinite(limits)]
        return cls(
            members=tuple(truss.member_names),
            nodes=tuple(truss.node_names),
            member_nodes=tuple((int(a), int(b)) for a, b in truss.member_nodes),
            controlled_nodes=tuple(controlled_nodes),
            force_scale=float(finite.max()) if finite.size else 100.0,
        )

    @classmethod
    def from_json(cls, text: str) -> LogLayout:
        data = json.loads(text)
        return cls(
            members=tuple(data["members"]),
            nodes=tuple(data["nodes"]),
            member_nodes=tuple((int(a), int(b)) for a, b in data["member_nodes"]),
            controlled_nodes=tuple(data["controlled_nodes"]),
            force_scale=float(data["force_scale"]),
            frame=str(data["frame"]),
        )


def force_colour(force: float, scale: float) -> tuple[float, float, float, float]:
    """RGBA of a member carrying ``force`` [N]: grey at 0, red in compression, blue in tension.

    Linear in ``|force| / scale`` and saturated at ``scale`` [N]; NaN is black.
    """
    if not math.isfinite(force):
        return (0.0, 0.0, 0.0, 1.0)
    share = min(abs(force) / scale, 1.0) if scale > 0 else 1.0
    grey = 0.75 * (1.0 - share)
    if force >= 0:
        return (grey + share, grey, grey, 1.0)
    return (grey, grey, grey + share, 1.0)


def _jsonable(value: Any) -> Any:
    """JSON for the numpy values a run's metadata may hold."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, tuple | set | frozenset):
        return list(value)
    raise TypeError(f"metadata value {value!r} is not JSON-serialisable")


def _json(mapping: Mapping[str, Any] | None) -> dict[str, str]:
    return {"json": json.dumps(dict(mapping or {}), default=_jsonable)}


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _xyz(v: Iterable[float]) -> dict[str, float]:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


@dataclass
class _SignalChannel:
    channel: int
    dtype: np.dtype
    shape: tuple[int, ...]
    layout: dict[str, Any] = field(default_factory=dict)


class RobotTopics:
    """The robot as ROS 2 topics, one :meth:`topics` call per control tick.

    Builds the messages of the module docstring (member states, tf, node vectors,
    diagnostics, markers) from a tick's recorder columns and hands each to
    :meth:`publish`: the MCAP log writes them to its file (:class:`RunLog`), the
    ROS 2 node to DDS. One composition of the topics for both.

    Args:
        layout: Names and shape of the robot.
    """

    def __init__(self, layout: LogLayout) -> None:
        self.layout = layout
        self._previous: tuple[float, np.ndarray] | None = None
        self._last_markers = -math.inf
        self._last_diagnostics = -math.inf
        self._last_status: tuple[tuple[int, ...], tuple[int, ...]] | None = None

    def publish(self, topic: str, type_name: str, t: float, message: Mapping[str, Any]) -> None:
        """Send one ``type_name`` message on ``topic`` at backend time ``t`` [s]."""
        raise NotImplementedError

    def topics(self, t: float, row: Mapping[str, Any]) -> None:
        """Publish the topics of one tick at time ``t`` [s]; ``row`` maps columns to values."""
        header = {"stamp": _stamp(t), "frame_id": self.layout.frame}
        if "length" in row and "force" in row:
            self._member_states(t, header, row)
        if "node_positions" in row:
            self._tf(t, np.asarray(row["node_positions"], dtype=float))
        for column, suffix, type_name in (
            ("F_meas", "wrench", "geometry_msgs/msg/WrenchStamped"),
            ("F_cmd", "force_command", "geometry_msgs/msg/Vector3Stamped"),
            ("P_des", "reference_position", "geometry_msgs/msg/PointStamped"),
            ("F_des", "reference_force", "geometry_msgs/msg/Vector3Stamped"),
        ):
            if column in row:
                self._node_vectors(t, header, column, suffix, type_name, row[column])
        if "mode" in row and "status" in row:
            self._diagnostics(t, header, row)
        if (
            "node_positions" in row
            and "force" in row
            and t - self._last_markers >= MARKER_PERIOD - 1e-9
        ):
            self._markers(t, header, np.asarray(row["node_positions"], float), row["force"])
            self._last_markers = t

    # --- the topics ------------------------------------------------------------------------
    def _member_states(self, t: float, header: dict[str, Any], row: Mapping[str, Any]) -> None:
        length = np.asarray(row["length"], dtype=float)
        if self._previous is not None and t > self._previous[0]:
            rate = (length - self._previous[1]) / (t - self._previous[0])
        else:
            rate = np.zeros_like(length)
        self._previous = (t, length)
        self.publish(
            "/vtt/member_states",
            "sensor_msgs/msg/JointState",
            t,
            {
                "header": {"stamp": header["stamp"], "frame_id": ""},
                "name": list(self.layout.members),
                "position": length,
                "velocity": rate,
                "effort": np.asarray(row["force"], dtype=float),
            },
        )

    def _tf(self, t: float, positions: np.ndarray) -> None:
        stamp = _stamp(t)
        transforms = [
            {
                "header": {"stamp": stamp, "frame_id": self.layout.frame},
                "child_frame_id": node,
                "transform": {"translation": _xyz(p), "rotation": {"w": 1.0}},
            }
            for node, p in zip(self.layout.nodes, positions, strict=True)
        ]
        self.publish("/tf", "tf2_msgs/msg/TFMessage", t, {"transforms": transforms})

    def _node_vectors(
        self,
        t: float,
        header: dict[str, Any],
        column: str,
        suffix: str,
        type_name: str,
        value: Any,
    ) -> None:
        vectors = np.asarray(value, dtype=float).reshape(-1, 3)
        if len(vectors) != len(self.layout.controlled_nodes):
            return  # the controller reports no vector per controlled node this run
        for node, v in zip(self.layout.controlled_nodes, vectors, strict=True):
            if suffix == "wrench":
                body: dict[str, Any] = {"wrench": {"force": _xyz(v), "torque": _xyz((0, 0, 0))}}
            elif suffix == "reference_position":
                body = {"point": _xyz(v)}
            else:
                body = {"vector": _xyz(v)}
            self.publish(f"/vtt/nodes/{node}/{suffix}", type_name, t, {"header": header, **body})

    def _diagnostics(self, t: float, header: dict[str, Any], row: Mapping[str, Any]) -> None:
        modes = tuple(int(m) for m in np.asarray(row["mode"]).ravel())
        statuses = tuple(int(s) for s in np.asarray(row["status"]).ravel())
        changed = (modes, statuses) != self._last_status
        if not changed and t - self._last_diagnostics < DIAGNOSTICS_PERIOD - 1e-9:
            return
        self._last_status = (modes, statuses)
        self._last_diagnostics = t
        status = []
        for member, mode, bits in zip(self.layout.members, modes, statuses, strict=True):
            names = status_names(bits)
            status.append(
                {
                    "level": 2 if bits & STATUS_FAULTS else (1 if bits else 0),
                    "name": f"vtt/modules/{member}",
                    "message": ", ".join(names) if names else "ok",
                    "hardware_id": member,
                    "values": [
                        {"key": "mode", "value": MODE_NAMES.get(mode, str(mode))},
                        {"key": "status", "value": str(bits)},
                    ],
                }
            )
        self.publish(
            "/diagnostics",
            "diagnostic_msgs/msg/DiagnosticArray",
            t,
            {"header": header, "status": status},
        )

    def _markers(
        self, t: float, header: dict[str, Any], positions: np.ndarray, forces: Any
    ) -> None:
        scale = self.layout.force_scale
        points, colours = [], []
        for (a, b), force in zip(self.layout.member_nodes, np.asarray(forces, float), strict=True):
            r, g, bl, alpha = force_colour(float(force), scale)
            for end in (a, b):
                points.append(_xyz(positions[end]))
                colours.append({"r": r, "g": g, "b": bl, "a": alpha})
        members = {
            "header": header,
            "ns": "members",
            "id": 0,
            "type": 5,  # LINE_LIST
            "pose": {},
            "scale": {"x": 0.02, "y": 0.0, "z": 0.0},
            "color": {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0},
            "points": points,
            "colors": colours,
        }
        nodes = {
            "header": header,
            "ns": "nodes",
            "id": 0,
            "type": 7,  # SPHERE_LIST
            "pose": {},
            "scale": {"x": 0.05, "y": 0.05, "z": 0.05},
            "color": {"r": 0.2, "g": 0.2, "b": 0.2, "a": 1.0},
            "points": [_xyz(p) for p in positions],
        }
        labels = [
            {
                "header": header,
                "ns": "labels",
                "id": k,
                "type": 9,  # TEXT_VIEW_FACING
                "pose": {"position": _xyz(positions[k] + (0.0, 0.0, 0.06))},
                "scale": {"z": 0.05},
                "color": {"r": 0.1, "g": 0.1, "b": 0.1, "a": 1.0},
                "text": node,
            }
            for k, node in enumerate(self.layout.nodes)
        ]
        self.publish(
            "/vtt/markers",
            "visualization_msgs/msg/MarkerArray",
            t,
            {"markers": [members, nodes, *labels]},
        )


class RunLog(RobotTopics):
    """Stream a run into an MCAP log, one :meth:`tick` per control tick.

    Args:
        path: The ``.mcap`` file to write (replaced if it exists).
        layout: Names and shape of the robot.
        metadata: The run's description (JSON-serialisable), written at once.
        chunk_seconds: Longest span of data a chunk holds, the most a kill loses [s].
    """

    def __init__(
        self,
        path: str | Path,
        layout: LogLayout,
        metadata: Mapping[str, Any] | None = None,
        chunk_seconds: float = CHUNK_SECONDS,
    ) -> None:
        super().__init__(layout)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream: BinaryIO = self.path.open("wb")
        self._writer = McapWriter(self._stream, chunk_seconds=chunk_seconds)
        self._writer.add_metadata(LAYOUT_RECORD, _json(asdict(layout)))
        self._writer.add_metadata(RUN_RECORD, _json(metadata))
        self._channels: dict[str, int] = {}
        self._signals: dict[str, _SignalChannel] = {}
        self.ticks = 0
        self.closed = False

    # --- writing ---------------------------------------------------------------------------
    def _channel(self, topic: str, type_name: str) -> int:
        if topic not in self._channels:
            schema = self._writer.add_schema(type_name, "ros2msg", schema_text(type_name).encode())
            self._channels[topic] = self._writer.add_channel(topic, schema, "cdr")
        return self._channels[topic]

    def publish(self, topic: str, type_name: str, t: float, message: Mapping[str, Any]) -> None:
        """Write one ``type_name`` message on ``topic`` at backend time ``t`` [s]."""
        if not t >= 0:
            raise LogFileError(f"{self.path}: message time must be >= 0 s, got {t}")
        self._writer.write(
            self._channel(topic, type_name), round(t * 1e9), cdr.encode(type_name, message)
        )

    def tick(self, row: Mapping[str, Any]) -> None:
        """Log one control tick: ``row`` maps each recorder column to its value, with ``time``."""
        if "time" not in row:
            raise LogFileError(f"{self.path}: a tick needs its 'time' column")
        t = float(row["time"])
        for name, value in row.items():
            self._signal(name, t, value)
        self.topics(t, row)
        self.ticks += 1

    def close(self, result: Mapping[str, Any] | None = None) -> None:
        """Finish the file (summary, index, footer), with the run's ``result`` metadata."""
        if self.closed:
            return
        self.closed = True
        try:
            if result is not None:
                self._writer.add_metadata(RESULT_RECORD, _json(result))
            self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _signal(self, name: str, t: float, value: Any) -> None:
        array = np.asarray(value)
        if array.dtype.kind not in "biuf":
            raise LogFileError(f"{self.path}: column {name!r} is not numeric ({array.dtype})")
        if array.dtype.kind in "iu" and array.size and np.abs(array).max() >= _EXACT_INT:
            raise LogFileError(f"{self.path}: column {name!r} holds integers beyond 2**53")
        signal = self._signals.get(name)
        if signal is None:
            dims = [
                {"label": f"axis{i}", "size": size, "stride": int(np.prod(array.shape[i:]))}
                for i, size in enumerate(array.shape)
            ]
            topic = SIGNAL_PREFIX + name
            schema = self._writer.add_schema(
                "std_msgs/msg/Float64MultiArray",
                "ros2msg",
                schema_text("std_msgs/msg/Float64MultiArray").encode(),
            )
            metadata = {"column": name, "dtype": array.dtype.str, "shape": json.dumps(array.shape)}
            channel = self._writer.add_channel(topic, schema, "cdr", metadata)
            signal = _SignalChannel(
                channel, array.dtype, array.shape, {"dim": dims, "data_offset": 0}
            )
            self._signals[name] = signal
        elif array.shape != signal.shape:
            raise LogFileError(
                f"{self.path}: column {name!r} changed shape from {signal.shape} to {array.shape}"
            )
        message = {"layout": signal.layout, "data": array.astype(np.float64).ravel()}
        self._writer.write(
            signal.channel,
            round(t * 1e9),
            cdr.encode("std_msgs/msg/Float64MultiArray", message),
        )


# --- reading ------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogData:
    """What :func:`read_log` finds.

    Attributes:
        layout: The robot's names and shape.
        signals: Every column seen at every tick, ``time`` first axis, in its recorded dtype.
        metadata: The run's metadata, with its result's when the run finished.
        complete: False for a log cut short (read up to its last complete chunk).
    """

    layout: LogLayout
    signals: dict[str, np.ndarray]
    metadata: dict[str, Any]
    complete: bool


def read_log(path: str | Path) -> LogData:
    """Read a log written by :class:`RunLog` (finished or cut short) back into its columns."""
    contents = read_records(path)
    if LAYOUT_RECORD not in contents.metadata:
        raise LogFileError(f"{path}: not a VTT run log (no {LAYOUT_RECORD!r} metadata record)")
    layout = LogLayout.from_json(contents.metadata[LAYOUT_RECORD]["json"])
    metadata = json.loads(contents.metadata.get(RUN_RECORD, {}).get("json", "{}"))
    metadata.update(json.loads(contents.metadata.get(RESULT_RECORD, {}).get("json", "{}")))
    columns = {c.id: c for c in contents.channels.values() if c.topic.startswith(SIGNAL_PREFIX)}
    rows: dict[int, list[np.ndarray]] = {cid: [] for cid in columns}
    for message in contents.messages:
        if message.channel_id in rows:
            data = cdr.decode("std_msgs/msg/Float64MultiArray", message.data)["data"]
            rows[message.channel_id].append(data)
    by_name = {c.metadata["column"]: c for c in columns.values()}
    ticks = len(rows[by_name["time"].id]) if "time" in by_name else 0
    signals: dict[str, np.ndarray] = {}
    for name, channel in by_name.items():
        values = rows[channel.id]
        if len(values) != ticks:
            continue  # a column missing on some ticks (the recorder leaves those out too)
        shape = tuple(json.loads(channel.metadata["shape"]))
        dtype = np.dtype(channel.metadata["dtype"])
        stacked = np.array(values, dtype=np.float64).reshape((ticks, *shape))
        signals[name] = stacked.astype(dtype)
    if "time" in signals:
        signals = {"time": signals.pop("time"), **signals}
    return LogData(layout, signals, metadata, contents.complete)


def write_columns(
    path: str | Path,
    layout: LogLayout,
    signals: Mapping[str, np.ndarray],
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Log a finished recording's columns (each with time as its first axis), tick by tick."""
    if "time" not in signals:
        raise LogFileError(f"{path}: the columns need 'time'")
    arrays = {name: np.asarray(value) for name, value in signals.items()}
    with RunLog(path, layout, metadata) as log:
        for k in range(len(arrays["time"])):
            log.tick({name: value[k] for name, value in arrays.items()})
    return log.path
