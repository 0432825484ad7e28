"""The recorder: columns declared before the first tick, one row per tick, none ever dropped.

A :class:`Column` says what a signal is (name, per-tick shape, dtype, unit,
description); :class:`Recorder` takes a row of exactly those columns per tick
and gives a :class:`Recording`. Anything else that consumes rows (a streaming
log writer) implements :class:`RowSink` and gets the same columns up front and
the same rows from the runner.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from vtt.core.signals import Diagnostics
from vtt.errors import RecordingError

#: The dtypes a column may have (numpy names); "str" columns hold text such as a reason.
DTYPES = ("float64", "int64", "bool", "str")


@dataclass(frozen=True)
class Column:
    """One recorded signal.

    Attributes:
        name: Key of the signal in the recording.
        shape: Shape of one tick's value (``()`` for a scalar, ``(M,)`` per member...).
        dtype: One of :data:`DTYPES`.
        unit: SI unit ("m", "N", "s", "m/s"), "" for a pure number, or what the
            number counts ("PWM", "bits").
        description: One line saying what it is.
    """

    name: str
    shape: tuple[int, ...]
    dtype: str
    unit: str
    description: str

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise RecordingError(f"column '{self.name}': dtype {self.dtype!r}; valid: {DTYPES}")
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "shape": list(self.shape)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Column:
        return cls(**{f.name: data[f.name] for f in fields(cls)})

    def empty(self, rows: int) -> np.ndarray:
        """An array for ``rows`` ticks of this column (NaN, 0, False or "")."""
        shape = (rows, *self.shape)
        if self.dtype == "str":
            return np.full(shape, "", dtype=object)
        if self.dtype == "float64":
            return np.full(shape, np.nan)
        return np.zeros(shape, dtype=self.dtype)


def diagnostics_columns(template: Diagnostics) -> tuple[Column, ...]:
    """The columns of a controller's diagnostics, from one instance (its shapes) and the
    unit and description each field declares (:func:`vtt.core.signals.signal`)."""
    columns = []
    for f in fields(template):
        value = getattr(template, f.name)
        if isinstance(value, str):
            shape, dtype = (), "str"
        else:
            array = np.asarray(value)
            shape = array.shape
            dtype = {"b": "bool", "i": "int64", "u": "int64"}.get(array.dtype.kind, "float64")
        unit = f.metadata.get("unit", "")
        columns.append(Column(f.name, shape, dtype, unit, f.metadata.get("description", "")))
    return tuple(columns)


class RowSink(Protocol):
    """Something that takes a run's rows: :meth:`open` with the columns before the first
    tick, :meth:`write` once per tick with a value for every column, :meth:`close` at
    the end (also after an error)."""

    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None: ...

    def write(self, row: Mapping[str, Any]) -> None: ...

    def close(self) -> None: ...


@dataclass
class Recording:
    """Every signal of a run, one row per control tick.

    ``signals`` maps each column's name to an array whose first axis is time;
    ``columns`` says what each one is (docs/results-format.md lists them).
    """

    members: tuple[str, ...]
    signals: dict[str, np.ndarray]
    metadata: dict[str, Any] = field(default_factory=dict)
    columns: tuple[Column, ...] = ()

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def member(self, signal: str, member: str) -> np.ndarray:
        return self.signals[signal][:, self.members.index(member)]

    def column(self, name: str) -> Column:
        for column in self.columns:
            if column.name == name:
                return column
        raise RecordingError(f"no column '{name}'; columns: {[c.name for c in self.columns]}")

    def add(self, column: Column, values: np.ndarray) -> None:
        """Add a signal derived after the run (one row per tick), declared like the others."""
        values = np.asarray(values)
        if values.shape != (len(self.signals["time"]), *column.shape):
            raise RecordingError(
                f"column '{column.name}' needs shape {(len(self.signals['time']), *column.shape)}"
                f", got {values.shape}"
            )
        self.columns = tuple(c for c in self.columns if c.name != column.name) + (column,)
        self.signals[column.name] = values

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz of the signals, with the members, metadata and columns as
        JSON inside)."""
        path = Path(path).with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        header = json.dumps(
            {
                "members": list(self.members),
                "metadata": self.metadata,
                "columns": [c.to_json() for c in self.columns],
            }
        )
        arrays: dict[str, Any] = {"__header__": np.array(header), **self.signals}
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                header = json.loads(str(data["__header__"]))
                signals = {k: data[k] for k in data.files if k != "__header__"}
        except (OSError, ValueError, KeyError) as exc:
            raise RecordingError(f"cannot read the recording {path}: {exc}") from exc
        columns = tuple(Column.from_json(c) for c in header.get("columns", ()))
        return cls(tuple(header["members"]), signals, header["metadata"], columns)


class Recorder:
    """Keeps the rows of a run in preallocated arrays, one per declared column.

    Args:
        columns: Every column, declared before the first tick (unique names).
        capacity: Ticks to allocate for; more rows grow the arrays.

    A row must have a value for every column, of the column's shape: a missing or
    misshapen value raises :class:`~vtt.errors.RecordingError` naming the column,
    so a recording never silently lacks a signal.
    """

    def __init__(self, columns: Iterable[Column], capacity: int = 0) -> None:
        self.columns = tuple(columns)
        names = [c.name for c in self.columns]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise RecordingError(f"columns declared twice: {duplicated}")
        self._arrays = {c.name: c.empty(max(capacity, 1)) for c in self.columns}
        self.rows = 0
        self.metadata: dict[str, Any] = {}

    # RowSink
    def open(self, columns: Sequence[Column], metadata: Mapping[str, Any]) -> None:
        if tuple(columns) != self.columns:
            raise RecordingError("the run's columns differ from the recorder's")
        self.metadata = dict(metadata)

    def write(self, row: Mapping[str, Any]) -> None:
        if len(row) != len(self._arrays) or not row.keys() == self._arrays.keys():
            missing = sorted(set(self._arrays) - set(row))
            extra = sorted(set(row) - set(self._arrays))
            raise RecordingError(
                f"tick {self.rows}: missing columns {missing}, undeclared columns {extra}"
            )
        k = self.rows
        if k == len(self._arrays[self.columns[0].name]):
            self._grow()
        for name, array in self._arrays.items():
            try:
                array[k] = row[name]
            except (ValueError, TypeError) as exc:
                raise RecordingError(
                    f"tick {k}: column '{name}' expects shape {array.shape[1:]}: {exc}"
                ) from exc
        self.rows = k + 1

    def close(self) -> None:
        pass

    def _grow(self) -> None:
        for name, array in self._arrays.items():
            self._arrays[name] = np.concatenate([array, np.empty_like(array)])

    def recording(self, members: tuple[str, ...]) -> Recording:
        """The rows so far as a :class:`Recording` with the recorder's metadata."""
        signals = {}
        for column in self.columns:
            values = self._arrays[column.name][: self.rows]
            signals[column.name] = values.astype(str if column.dtype == "str" else column.dtype)
        return Recording(members, signals, dict(self.metadata), self.columns)
