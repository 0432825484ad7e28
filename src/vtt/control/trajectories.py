"""Reference trajectories: small immutable objects sampled at times [s].

Every trajectory has a ``duration`` [s] and ``position(t)``, ``velocity(t)``,
``acceleration(t)``, vectorised over an array of times: the result has shape
``t.shape + trajectory.shape`` (``shape`` is ``()`` for a scalar such as a force
set point, ``(3,)`` for a point). Before ``t = 0`` and after ``duration`` a
trajectory holds its end value at rest (zero velocity and acceleration), so a
runner may sample past the end.

"Position" is the trajectory's value whatever its unit: a :class:`ForceRamp`'s
``position`` is a force [N] and its ``velocity`` a force rate [N/s].

The paper's double-tetrahedron trajectories (its Tables 1-2) come from
:func:`paper_trajectory`; their unstated speeds live in :data:`PAPER_TRAJECTORIES`.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np

from vtt.errors import ControlError

#: Type of the array fields: any array-like on input, stored as a read-only float ndarray.
Array = Any

CONTINUITY_TOL = 1e-9  # [m or N], relative to max(1, |value|): allowed jump between segments


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _value(value: object, what: str) -> np.ndarray:
    """A finite scalar or 3-vector as a read-only float array."""
    try:
        out = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControlError(f"{what} must be a number or 3 numbers, got {value!r}") from exc
    if out.shape not in ((), (3,)):
        raise ControlError(f"{what} must be a number or 3 numbers (x, y, z), got shape {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ControlError(f"{what} must be finite, got {value!r}")
    return _readonly(out)


def _point(value: object, what: str) -> np.ndarray:
    out = _value(value, what)
    if out.shape != (3,):
        raise ControlError(f"{what} must be 3 numbers (x, y, z), got {value!r}")
    return out


def _unit(value: object, what: str) -> np.ndarray:
    out = _point(value, what)
    norm = float(np.linalg.norm(out))
    if norm < 1e-12:
        raise ControlError(f"{what} must be a non-zero vector, got {value!r}")
    return _readonly(out / norm)


def _positive(value: object, what: str, allow_zero: bool = False) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ControlError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(out) or out < 0 or (out == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ControlError(f"{what} must be finite and {bound}, got {value!r}")
    return out


AXES = MappingProxyType({"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)})


def _axis(value: object, what: str) -> np.ndarray:
    """'x', 'y', 'z' or a non-zero 3-vector, as a unit vector."""
    if isinstance(value, str):
        if value not in AXES:
            valid = f"{sorted(AXES)} or a vector"
            raise ControlError(f"{what} {value!r} is not an axis; valid: {valid}")
        return _readonly(np.array(AXES[value]))
    return _unit(value, what)


class Trajectory(ABC):
    """A reference over ``[0, duration]`` [s]; see the module docstring."""

    duration: float

    @property
    @abstractmethod
    def shape(self) -> tuple[int, ...]:
        """Shape of one sample: ``()`` for a scalar, ``(3,)`` for a point."""

    @abstractmethod
    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        """The ``order``-th time derivative at 1-D times inside ``[0, duration]``."""

    def _at(self, t: float, order: int) -> np.ndarray:
        """:meth:`_derivative` at one time inside ``[0, duration]``, shape :attr:`shape`.

        The trajectories a runner samples every tick compute it with scalar
        arithmetic, a few times faster than arrays of one element (and tested
        against :meth:`_derivative`).
        """
        return self._derivative(np.array([t]), order)[0]

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Value at ``t`` [s] (m for a point, N for a force)."""
        return self._evaluate(t, 0)

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """First time derivative at ``t`` [unit/s]."""
        return self._evaluate(t, 1)

    def acceleration(self, t: float | np.ndarray) -> np.ndarray:
        """Second time derivative at ``t`` [unit/s^2] (zero at the corners of a ramp)."""
        return self._evaluate(t, 2)

    def _evaluate(self, t: float | np.ndarray, order: int) -> np.ndarray:
        if isinstance(t, (float, int)):  # one time, as a runner asks once per tick
            t = float(t)
            if not math.isfinite(t):
                raise ControlError(f"trajectory times must be finite, got {t!r}")
            if order > 0 and not 0.0 <= t <= self.duration:
                return np.zeros(self.shape)
            return self._at(min(max(t, 0.0), self.duration), order)
        times = np.asarray(t, dtype=float)
        flat = times.ravel()
        if not np.all(np.isfinite(flat)):
            raise ControlError(f"trajectory times must be finite, got {t!r}")
        out = np.array(self._derivative(np.clip(flat, 0.0, self.duration), order), dtype=float)
        if order > 0:
            out[(flat < 0.0) | (flat > self.duration)] = 0.0
        return out.reshape(times.shape + self.shape)


# --- time profiles: s(tau) on tau in [0, 1] with s(0) = 0, s(1) = 1 -------------------------


#: Normalised time of a profile: one time (a float) or many (an array); a profile gives
#: the same kind back.
Times = TypeVar("Times", float, np.ndarray)


def minimum_jerk_profile(tau: Times, order: int) -> Times:
    """The quintic minimum-jerk profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` or a derivative.

    Zero velocity and acceleration at both ends (Flash & Hogan, 1985); peak
    velocity 15/8 at ``tau = 1/2``.
    """
    if order == 0:
        return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    if order == 1:
        return 30.0 * tau**2 * (1.0 - tau) ** 2
    return 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)


def linear_profile(tau: Times, order: int) -> Times:
    """Constant speed ``s = tau`` (jumps in velocity at both ends)."""
    if order == 0:
        return tau + 0.0  # a copy, of an array or a number
    return 0.0 * tau + (1.0 if order == 1 else 0.0)


def cruise_profile(tau: Times, order: int, ramp_fraction: float) -> Times:
    """Constant speed with raised-cosine speed ramps over ``ramp_fraction`` at each end.

    The speed is ``V (1 - cos(pi tau / rho)) / 2`` on ``[0, rho]``, ``V`` in the
    middle and the mirror image at the end, with ``V = 1 / (1 - rho)`` so that
    ``s(1) = 1``. Velocity and acceleration are continuous and zero at both ends.
    """
    rho = ramp_fraction
    if not 0.0 <= rho <= 0.5:
        raise ControlError(f"ramp fraction must be in [0, 0.5], got {rho}")
    cruise = 1.0 / (1.0 - rho)
    if isinstance(tau, float):  # one time: the same by branches, without arrays
        mirrored = tau > 0.5
        u = 1.0 - tau if mirrored else tau
        phase = math.pi * u / (rho if rho > 0 else 1.0)
        if order == 0:
            if u < rho:
                out = cruise * (u / 2.0 - rho / (2.0 * math.pi) * math.sin(phase))
            else:
                out = cruise * (u - rho / 2.0)
            return 1.0 - out if mirrored else out
        if order == 1:
            return cruise * (1.0 - math.cos(phase)) / 2.0 if u < rho else cruise
        out = (
            cruise * math.pi / (2.0 * (rho if rho > 0 else 1.0)) * math.sin(phase)
            if u < rho
            else 0.0
        )
        return -out if mirrored else out
    mirrored = tau > 0.5
    u = np.where(mirrored, 1.0 - tau, tau)  # the ramp-down is the ramp-up mirrored
    in_ramp = u < rho
    phase = math.pi * u / (rho if rho > 0 else 1.0)
    if order == 0:
        ramp = cruise * (u / 2.0 - rho / (2.0 * math.pi) * np.sin(phase))
        out = np.where(in_ramp, ramp, cruise * (u - rho / 2.0))
        return np.where(mirrored, 1.0 - out, out)
    if order == 1:
        return np.where(in_ramp, cruise * (1.0 - np.cos(phase)) / 2.0, cruise)
    ramp = cruise * math.pi / (2.0 * (rho if rho > 0 else 1.0)) * np.sin(phase)
    out = np.where(in_ramp, ramp, 0.0)
    return np.where(mirrored, -out, out)


# --- concrete trajectories -------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Constant(Trajectory):
    """A value held for ``duration`` [s] (a scalar or a point)."""

    value: Array
    duration: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _value(self.value, "constant value"))
        object.__setattr__(self, "duration", _positive(self.duration, "duration", True))

    @property
    def shape(self) -> tuple[int, ...]:
        return self.value.shape

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        sample = self.value if order == 0 else np.zeros_like(self.value)
        return np.broadcast_to(sample, t.shape + self.shape)

    def _at(self, t: float, order: int) -> np.ndarray:
        return self.value.copy() if order == 0 else np.zeros(self.shape)


@dataclass(frozen=True, eq=False)
class ForceRamp(Trajectory):
    """A force set point ramping at ``rate`` from ``start`` to ``hold_value``, then holding.

    The paper's force-tracking protocol (experiments 1-2): 10 N/s ramps to
    10-200 N, then hold. With ``direction`` (a 3-vector, normalised) the value
    is ``force * direction`` (a node force ramp along x or z).

    Attributes:
        hold_value: Force held after the ramp [N].
        hold_time: How long it is held [s].
        rate: Ramp slope magnitude [N/s].
        start: Force at ``t = 0`` [N] (the ramp goes up or down to ``hold_value``).
        direction: ``None`` for a scalar set point, else the force direction.
    """

    hold_value: float
    hold_time: float = 0.0
    rate: float = 10.0
    start: float = 0.0
    direction: Array | None = None
    duration: float = field(init=False)

    def __post_init__(self) -> None:
        hold_value = float(_value(self.hold_value, "hold value"))
        start = float(_value(self.start, "ramp start"))
        object.__setattr__(self, "hold_value", hold_value)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "rate", _positive(self.rate, "ramp rate"))
        object.__setattr__(self, "hold_time", _positive(self.hold_time, "hold time", True))
        if self.direction is not None:
            object.__setattr__(self, "direction", _unit(self.direction, "force direction"))
        object.__setattr__(self, "duration", self.ramp_time + self.hold_time)

    @property
    def ramp_time(self) -> float:
        """Time to reach ``hold_value`` [s]."""
        return abs(self.hold_value - self.start) / self.rate

    @property
    def shape(self) -> tuple[int, ...]:
        return () if self.direction is None else (3,)

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        slope = math.copysign(self.rate, self.hold_value - self.start)
        ramping = t < self.ramp_time
        if order == 0:
            out = np.where(ramping, self.start + slope * t, self.hold_value)
        elif order == 1:
            out = np.where(ramping, slope, 0.0)
        else:
            out = np.zeros_like(t)
        return out if self.direction is None else out[:, None] * self.direction

    def _at(self, t: float, order: int) -> np.ndarray:
        slope = math.copysign(self.rate, self.hold_value - self.start)
        ramping = t < self.ramp_time
        if order == 0:
            value = self.start + slope * t if ramping else self.hold_value
        else:
            value = slope if ramping and order == 1 else 0.0
        return np.array(value) if self.direction is None else value * self.direction


@dataclass(frozen=True, eq=False)
class _Segment(Trajectory):
    """From ``start`` to ``goal`` in ``duration`` [s] along a time profile."""

    start: Array
    goal: Array
    duration: float

    def __post_init__(self) -> None:
        start, goal = _value(self.start, "start"), _value(self.goal, "goal")
        if start.shape != goal.shape:
            raise ControlError(f"start {start.tolist()} and goal {goal.tolist()} differ in shape")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "duration", _positive(self.duration, "duration"))

    @property
    def shape(self) -> tuple[int, ...]:
        return self.start.shape

    @staticmethod
    @abstractmethod
    def _profile(tau: Times, order: int) -> Times: ...

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        s = self._profile(t / self.duration, order) / self.duration**order
        delta = self.goal - self.start
        offset = s[:, None] * delta if self.shape else s * delta
        return offset + self.start if order == 0 else offset

    def _at(self, t: float, order: int) -> np.ndarray:
        s = float(self._profile(t / self.duration, order)) / self.duration**order
        offset = s * (self.goal - self.start)
        return np.asarray(offset + self.start if order == 0 else offset)  # 0-d stays an array


class MinimumJerk(_Segment):
    """The quintic minimum-jerk segment: at rest (zero velocity and acceleration) at both ends.

    ``p(t) = start + (goal - start) s(t / T)``, ``s`` = :func:`minimum_jerk_profile`.
    """

    _profile = staticmethod(minimum_jerk_profile)


class Linear(_Segment):
    """A constant-speed segment (velocity jumps at its ends)."""

    _profile = staticmethod(linear_profile)


@dataclass(frozen=True, eq=False)
class Piecewise(Trajectory):
    """Segments played one after another; each segment starts where the previous ended.

    A jump between consecutive segments (larger than :data:`CONTINUITY_TOL`) is
    refused. Zero-duration segments only take part in that check.
    """

    segments: tuple[Trajectory, ...]
    duration: float = field(init=False)
    starts: np.ndarray = field(init=False, repr=False)
    _start_list: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        segments = tuple(self.segments)
        if not segments:
            raise ControlError("a piecewise trajectory needs at least one segment")
        for i, segment in enumerate(segments):
            if not isinstance(segment, Trajectory):
                raise ControlError(f"segment {i} is not a Trajectory: {segment!r}")
            if segment.shape != segments[0].shape:
                raise ControlError(
                    f"segment {i} has sample shape {segment.shape}, segment 0 has "
                    f"{segments[0].shape}; all segments must agree"
                )
        for i in range(1, len(segments)):
            end = segments[i - 1].position(segments[i - 1].duration)
            begin = segments[i].position(0.0)
            jump = float(np.max(np.abs(end - begin)))
            if jump > CONTINUITY_TOL * max(1.0, float(np.max(np.abs(end)))):
                raise ControlError(
                    f"segment {i} starts at {np.round(begin, 9).tolist()} but segment {i - 1} "
                    f"ends at {np.round(end, 9).tolist()}; segments must join without a jump"
                )
        timed = tuple(s for s in segments if s.duration > 0.0) or segments[-1:]
        durations = np.array([s.duration for s in timed])
        object.__setattr__(self, "segments", timed)
        object.__setattr__(self, "starts", _readonly(np.concatenate([[0.0], np.cumsum(durations)])))
        object.__setattr__(self, "_start_list", self.starts.tolist())
        object.__setattr__(self, "duration", float(self.starts[-1]))

    @property
    def shape(self) -> tuple[int, ...]:
        return self.segments[0].shape

    def segment_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the segment playing at each time [s] (a boundary belongs to the later one)."""
        index = np.searchsorted(self.starts[1:-1], np.asarray(t, dtype=float), side="right")
        return np.asarray(index)

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        out = np.empty(t.shape + self.shape)
        index = self.segment_index(t)
        for i in np.unique(index):
            mask = index == i
            out[mask] = self.segments[i]._evaluate(t[mask] - self.starts[i], order)
        return out

    def _at(self, t: float, order: int) -> np.ndarray:
        starts = self._start_list
        i = bisect.bisect_right(starts, t, 1, len(starts) - 1) - 1  # as segment_index does
        return self.segments[i]._evaluate(t - starts[i], order)


def _circle_basis(plane: str | Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In-plane unit vectors (u, v) and the normal u x v of a named or oblique plane."""
    named = {"xy": ("x", "y"), "yz": ("y", "z"), "xz": ("x", "z")}
    if isinstance(plane, str):
        if plane not in named:
            raise ControlError(
                f"circle plane {plane!r} is unknown; valid: {sorted(named)} or a normal vector"
            )
        u, v = (np.array(AXES[a]) for a in named[plane])
        return u, v, np.cross(u, v)
    normal = _unit(plane, "circle plane normal")
    # u = z x n is horizontal and v = n x u = (z - n_z n) / |z x n| points as far up as the
    # plane allows, so phase -pi/2 is always the circle's lowest point.
    horizontal = np.cross([0.0, 0.0, 1.0], normal)
    if np.linalg.norm(horizontal) < 1e-9:  # a horizontal plane: fall back to the xy basis
        horizontal = np.array([1.0, 0.0, 0.0])
    u = horizontal / np.linalg.norm(horizontal)
    return u, np.cross(normal, u), normal


@dataclass(frozen=True, eq=False)
class Circle(Trajectory):
    """Around a circle, starting and ending at rest at the point ``start_phase``.

    ``p = center + radius (cos(theta) u + sin(theta) v)`` with ``(u, v)`` the
    plane's basis: ``"xy"`` (x, y), ``"yz"`` (y, z), ``"xz"`` (x, z), or, for a
    normal vector n (normalised), ``u = z x n / |z x n|`` (horizontal) and
    ``v = n x u``. The angle follows :func:`cruise_profile`: the angular speed
    rises smoothly from rest to ``2 pi / period`` over ``ramp_time``, holds, and
    falls back to rest over ``ramp_time`` on reaching the start point again
    after ``cycles`` turns. No lead-in off the circle is needed: the whole path
    lies on the circle. ``duration = cycles * period + ramp_time``.

    Attributes:
        center: Circle centre [m].
        radius: Radius [m].
        plane: ``"xy"``, ``"yz"``, ``"xz"`` or a normal vector.
        period: Time of one turn at full angular speed [s].
        cycles: Number of turns (may be fractional).
        start_phase: Angle of the start point from u towards v [rad].
        ramp_time: Time of each speed ramp [s]; ``None`` gives ``period / 4``.
    """

    center: Array
    radius: float
    plane: str | tuple[float, float, float]
    period: float
    cycles: float = 1.0
    start_phase: float = 0.0
    ramp_time: float | None = None
    duration: float = field(init=False)
    basis: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)
    normal: np.ndarray = field(init=False, repr=False)
    _plane: np.ndarray = field(init=False, repr=False)  # the rows u and v

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.center, "circle centre"))
        object.__setattr__(self, "radius", _positive(self.radius, "circle radius"))
        object.__setattr__(self, "period", _positive(self.period, "circle period"))
        object.__setattr__(self, "cycles", _positive(self.cycles, "circle cycles"))
        object.__setattr__(self, "start_phase", float(_value(self.start_phase, "start phase")))
        ramp = self.period / 4.0 if self.ramp_time is None else self.ramp_time
        ramp = _positive(ramp, "circle ramp time", True)
        object.__setattr__(self, "ramp_time", ramp)
        if ramp > self.cycles * self.period:
            raise ControlError(
                f"circle ramp time {ramp} s exceeds cycles * period = "
                f"{self.cycles * self.period} s; the speed ramps would overlap"
            )
        if not isinstance(self.plane, str):
            object.__setattr__(self, "plane", tuple(float(c) for c in _point(self.plane, "plane")))
        u, v, normal = _circle_basis(self.plane)
        object.__setattr__(self, "basis", (_readonly(u), _readonly(v)))
        object.__setattr__(self, "_plane", _readonly(np.array([u, v], dtype=float)))
        object.__setattr__(self, "normal", _readonly(normal))
        object.__setattr__(self, "duration", self.cycles * self.period + ramp)

    @property
    def shape(self) -> tuple[int, ...]:
        return (3,)

    def point_at_phase(self, phase: float | np.ndarray) -> np.ndarray:
        """Circle point at angle ``phase`` [rad] from u towards v [m]."""
        phase = np.asarray(phase, dtype=float)[..., None]
        u, v = self.basis
        return self.center + self.radius * (np.cos(phase) * u + np.sin(phase) * v)

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        sweep = 2.0 * math.pi * self.cycles
        rho = (self.duration - self.cycles * self.period) / self.duration  # ramp / duration

        def angle(k: int) -> np.ndarray:
            return sweep * cruise_profile(t / self.duration, k, rho)[:, None] / self.duration**k

        theta = self.start_phase + angle(0)
        u, v = self.basis
        radial = np.cos(theta) * u + np.sin(theta) * v
        tangent = -np.sin(theta) * u + np.cos(theta) * v
        if order == 0:
            return self.center + self.radius * radial
        if order == 1:
            return self.radius * angle(1) * tangent
        return self.radius * (angle(2) * tangent - angle(1) ** 2 * radial)

    def _at(self, t: float, order: int) -> np.ndarray:
        sweep = 2.0 * math.pi * self.cycles
        rho = (self.duration - self.cycles * self.period) / self.duration
        tau = t / self.duration

        def angle(k: int) -> float:
            return sweep * cruise_profile(tau, k, rho) / self.duration**k

        theta = self.start_phase + angle(0)
        c, s = math.cos(theta), math.sin(theta)
        if order == 0:  # (radial, tangent) components in the plane's (u, v) basis
            uv = (self.radius * c, self.radius * s)
        elif order == 1:
            w = self.radius * angle(1)
            uv = (-w * s, w * c)
        else:
            a, w2 = self.radius * angle(2), self.radius * angle(1) ** 2
            uv = (-a * s - w2 * c, a * c - w2 * s)
        out = np.dot(uv, self._plane)
        return out + self.center if order == 0 else out


@dataclass(frozen=True, eq=False)
class LinearBackAndForth(Trajectory):
    """Back and forth along an axis, starting and ending at ``center`` at rest.

    ``amplitude`` is either ``a`` (the offsets range over ``[-a, +a]``) or a pair
    ``(low, high)`` of offsets from ``center`` along ``axis`` [m]. One cycle
    visits ``center -> high -> low -> center`` (legs of zero length are
    skipped: ``(0, 0.5)`` gives ``0 -> 0.5 -> 0``). With ``smooth`` each leg is a
    :class:`MinimumJerk` segment, so the motion is at rest at the start, the
    turning points and the end; otherwise legs are at constant speed. Leg times
    are proportional to leg lengths (the same mean speed on every leg).

    Attributes:
        center: Where the motion starts and ends [m] (the object's start).
        axis: ``"x"``, ``"y"``, ``"z"`` or a direction vector.
        amplitude: ``a`` or ``(low, high)`` [m].
        period: Time of one cycle [s].
        cycles: Number of cycles (a positive integer).
        smooth: Minimum-jerk legs (default) or constant-speed legs.
    """

    center: Array
    axis: str | tuple[float, float, float]
    amplitude: float | tuple[float, float]
    period: float
    cycles: int = 1
    smooth: bool = True
    duration: float = field(init=False)
    path: Piecewise = field(init=False, repr=False)

    def __post_init__(self) -> None:
        center = _point(self.center, "line centre")
        direction = _axis(self.axis, "line axis")
        if isinstance(self.amplitude, (list, tuple)):
            low, high = (float(_value(a, "line offset")) for a in self.amplitude)
        else:
            high = _positive(self.amplitude, "line amplitude")
            low = -high
        if not low <= high:
            raise ControlError(f"line offsets (low, high) = ({low}, {high}) need low <= high")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "amplitude", (low, high))
        period = _positive(self.period, "line period")
        if isinstance(self.cycles, bool) or int(self.cycles) != self.cycles or self.cycles < 1:
            raise ControlError(f"line cycles must be a positive integer, got {self.cycles!r}")
        stops = [0.0, high, low, 0.0]
        legs = [(a, b) for a, b in zip(stops, stops[1:], strict=False) if b != a]
        if not legs:
            raise ControlError("line offsets (0, 0) give no motion; give a non-zero amplitude")
        travel = sum(abs(b - a) for a, b in legs)
        shape = MinimumJerk if self.smooth else Linear
        cycle = [
            shape(center + a * direction, center + b * direction, period * abs(b - a) / travel)
            for a, b in legs
        ]
        object.__setattr__(self, "path", Piecewise(tuple(cycle * int(self.cycles))))
        object.__setattr__(self, "duration", self.path.duration)

    @property
    def shape(self) -> tuple[int, ...]:
        return (3,)

    def _derivative(self, t: np.ndarray, order: int) -> np.ndarray:
        return self.path._derivative(t, order)

    def _at(self, t: float, order: int) -> np.ndarray:
        return self.path._at(t, order)


# --- the paper's double-tetrahedron trajectories ------------------------------------------------

#: The paper's grasp trajectories (Tables 1-2) as offsets of the object's centre from its start.
#: The paper gives the extents (x between +-0.5 m, y between +-0.35 m, z from 0 to +0.5 m and
#: back, circles of radius 0.2 m) but no speeds. Chosen here:
#: - lines: mean speed 0.01 m/s, the octahedron's stated "average manipulation speed"; a cycle
#:   0 -> +a -> -a -> 0 travels 4a (x: 2.0 m -> 200 s; y: 1.4 m -> 140 s), the z line
#:   0 -> 0.5 -> 0 travels 1.0 m -> 100 s. Minimum-jerk legs peak at 15/8 of that, 0.019 m/s.
#: - circles: the xyz-circle snapshots (Fig. 14) run 0:00-1:57, so one turn takes 117 s:
#:   105 s at full speed (0.012 m/s on a 1.26 m circumference) plus 12 s for the speed ramps.
#:   The object starts at the circle's lowest point (phase -pi/2 from u towards v), so, like the
#:   z line, it never goes below its start height; in the xy plane that point is on the -y side.
#: - the paper's "xyz" circle lies in the plane of normal (1, 1, 1)/sqrt(3): the plane that
#:   makes equal angles with the three axes, so all three coordinates move by the same amount.
#: One cycle each: the paper repeats each trajectory in separate trials.
PAPER_TRAJECTORIES = MappingProxyType(
    {
        "x_line": {"axis": "x", "amplitude": 0.5, "period": 200.0},
        "y_line": {"axis": "y", "amplitude": 0.35, "period": 140.0},
        "z_line": {"axis": "z", "amplitude": (0.0, 0.5), "period": 100.0},
        "xy_circle": {"plane": "xy", "radius": 0.2, "period": 105.0, "ramp_time": 12.0},
        "yz_circle": {"plane": "yz", "radius": 0.2, "period": 105.0, "ramp_time": 12.0},
        "xz_circle": {"plane": "xz", "radius": 0.2, "period": 105.0, "ramp_time": 12.0},
        "oblique_circle": {
            "plane": tuple(float(c) for c in np.ones(3) / math.sqrt(3.0)),
            "radius": 0.2,
            "period": 105.0,
            "ramp_time": 12.0,
        },
    }
)

PAPER_CIRCLE_START_PHASE = -math.pi / 2  # [rad] the lowest point of the circle; see above


def paper_trajectory(name: str, start: Sequence[float]) -> Trajectory:
    """The paper's trajectory ``name`` of the grasped object's centre, from ``start`` [m].

    ``name`` is one of :data:`PAPER_TRAJECTORIES` (``x_line``, ``y_line``, ``z_line``,
    ``xy_circle``, ``yz_circle``, ``xz_circle``, ``oblique_circle``). The trajectory
    begins and ends at ``start`` at rest; a circle's centre lies 0.2 m from it.
    """
    if name not in PAPER_TRAJECTORIES:
        raise ControlError(f"unknown paper trajectory {name!r}; valid: {list(PAPER_TRAJECTORIES)}")
    spec: dict[str, Any] = dict(PAPER_TRAJECTORIES[name])
    origin = _point(start, "trajectory start")
    if "axis" in spec:
        return LinearBackAndForth(origin, **spec)
    u, v, _ = _circle_basis(spec["plane"])
    offset = spec["radius"] * (
        math.cos(PAPER_CIRCLE_START_PHASE) * u + math.sin(PAPER_CIRCLE_START_PHASE) * v
    )
    return Circle(origin - offset, start_phase=PAPER_CIRCLE_START_PHASE, **spec)
