"""The member module's sensors: an HX711 load cell and a quadrature tooth counter.

Each model is a plain function over the members' arrays (the digital twin's
kernel compiles them, see :mod:`vtt.compile`) and a class that owns the
arrays, seeded with a ``numpy.random.Generator``. They output what the hardware
gives the module logic (raw ADC counts, a quadrature count), not physical units:
converting to newtons and metres, and taring, is the module logic's job, as on
the ESP32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from vtt.compile import compiled
from vtt.errors import SimulationError
from vtt.sim.checks import SimulationParameterError, finite, non_negative, positive
from vttmod.sensing import (
    COUNTS_PER_TOOTH,
    HX711_MAX,
    HX711_MIN,
    METRES_PER_COUNT,
    NEWTONS_PER_COUNT,
)

#: Channel states (A, B) over one tooth, in the order seen while extending:
#: A leads B by a quarter tooth. The index is the quadrature position mod 4.
QUADRATURE_SEQUENCE = ((False, False), (True, False), (True, True), (False, True))


@dataclass(frozen=True)
class LoadCellParams:
    """The load-cell assembly of one member read by an HX711 (channel A, gain 128).

    Source of each value ([paper], [datasheet], or [estimate] = a value that
    calibration may fit):

    Attributes:
        sample_rate: Conversions per second [Hz]. [datasheet] The HX711 runs
            at 10 or 80 Hz (RATE pin); a 100 Hz force loop needs the 80 Hz
            setting, so the module sees a new force every 12.5 ms.
        scale: Raw counts per newton of compression [counts/N]. [estimate,
            calibrate] ``1 / vttmod.sensing.NEWTONS_PER_COUNT``, where the
            estimate and its reasoning live (the modules' nominal calibration).
        offset: Raw count at zero force, the tare the module must remove
            [counts]. [estimate] Zero balance of the cell plus the HX711's own
            offset and the assembly's preload: a few newtons' worth.
        offset_std: Spread of the offset from member to member [counts].
            [estimate] Each module's offset is drawn once, at power-on.
        noise_std: Standard deviation of the white noise on each conversion,
            expressed as a force [N]. [estimate, calibrate] The HX711's input
            noise at 80 Hz (90 nV rms, datasheet) is 0.013 N here; 0.05 N
            allows for pickup from the motor's PWM on the bench.
        settling_conversions: Conversion periods the HX711's digital filter takes to
            settle after a step of its input [-]. [datasheet] 50 ms at 80 Hz and 400 ms
            at 10 Hz: four periods at either rate. Modelled as the mean force over the
            last four periods (:func:`load_cell_settle`), a linear-phase filter of that
            length, whose delay, two periods (25 ms at 80 Hz), is the filter's; 1 makes
            each conversion a point sample.
        at_member_end: The cell sits at one end of its member, between the module and
            a node, and reads the axial force there
            (:func:`vtt.truss.statics.member_end_force`), not the
            force at the member's middle that the controller's statics use. [hardware]
            The middle of a member is its extending column; which end carries the cell
            is each module's assembly, not given: drawn per module from the seed.
            With the library's 1.5 kg members the difference is m g / 2 times the
            member's slope, up to 7.4 N. Experiment 1's flat member does not see it;
            experiment 2's benches tare the external cell with the node held;
            experiment 3 has no tare of position, and it is the one mechanism found
            that couples its axes at the paper's scale
            (docs/cross-axis-coupling.md). With it a node of the paper's controller
            sits up to centimetres off its reference, as the paper's robot's did.
            False reads the middle (a massless member).
    """

    sample_rate: float = 80.0
    scale: float = 1.0 / NEWTONS_PER_COUNT
    offset: float = 20_000.0
    offset_std: float = 5_000.0
    noise_std: float = 0.05
    settling_conversions: int = 4
    at_member_end: bool = True
    period: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sample_rate", positive(self.sample_rate, "sample_rate"))
        object.__setattr__(self, "scale", positive(self.scale, "scale"))
        offset = finite(self.offset, "offset")
        if not HX711_MIN <= offset <= HX711_MAX:
            raise SimulationParameterError(
                f"offset must be within the HX711's 24-bit range [{HX711_MIN}, {HX711_MAX}], "
                f"got {self.offset!r}"
            )
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "offset_std", non_negative(self.offset_std, "offset_std"))
        object.__setattr__(self, "noise_std", non_negative(self.noise_std, "noise_std"))
        settling = self.settling_conversions
        if (
            isinstance(settling, bool)
            or not isinstance(settling, (int, np.integer))
            or settling < 1
        ):
            raise SimulationParameterError(
                f"settling_conversions must be an integer >= 1, got {settling!r}"
            )
        if not isinstance(self.at_member_end, (bool, np.bool_)):
            raise SimulationParameterError(
                f"at_member_end must be True or False, got {self.at_member_end!r}"
            )
        object.__setattr__(self, "period", 1.0 / self.sample_rate)

    def settling_window(self, update_period: float) -> int:
        """Updates of period ``update_period`` [s] the settling filter averages over (>= 1)."""
        return max(1, round(self.settling_conversions * self.period / update_period))


class LoadCellReading(NamedTuple):
    """What the HX711s hold at one instant, one entry per member.

    The arrays are the register's own, replaced (never written in place) at the next
    conversion: a reading stays valid after later updates.

    Attributes:
        counts: Last conversion [raw counts], int64; 0 before the first one.
        time: When that conversion completed [s]; NaN before the first one.
        fresh: True where a conversion completed since the previous update.
    """

    counts: np.ndarray
    time: np.ndarray
    fresh: np.ndarray


#: Conversions' noise drawn ahead at once, per refill [conversions of every member].
NOISE_BATCH = 256


def load_cell_conversion(
    force: float, noise: float, noise_std: float, scale: float, offset: float
) -> int:
    """One HX711 conversion of ``force`` [N]: noisy (``noise`` a standard normal draw),
    quantised, saturated to the 24-bit range [raw counts]."""
    analog = noise_std * noise
    analog += force
    analog *= scale
    analog += offset
    analog = math.floor(analog)
    if analog > HX711_MAX:
        analog = HX711_MAX
    if analog < HX711_MIN:
        analog = HX711_MIN
    return int(analog)


def load_cell_settle(
    force: np.ndarray, history: np.ndarray, cursor: np.ndarray, out: np.ndarray
) -> None:
    """The HX711's digital filter: ``force`` [N] (one per member, this update's) joins
    ``history`` (the last ``window`` updates' forces, (window, M), oldest overwritten at
    row ``cursor[0]``), and ``out`` gets each member's mean over it [N]. A negative
    cursor marks an empty history, which the first force fills (the filter settled on it).
    """
    window = history.shape[0]
    row = cursor[0]
    if row < 0:
        for k in range(window):
            for i in range(force.shape[0]):
                history[k, i] = force[i]
        row = 0
    for i in range(force.shape[0]):
        history[row, i] = force[i]
    cursor[0] = (row + 1) % window
    for i in range(force.shape[0]):
        total = 0.0
        for k in range(window):
            total += history[k, i]
        out[i] = total / window


def load_cells_update(
    now: float,
    force: np.ndarray,
    offset: np.ndarray,
    next_sample_time: np.ndarray,
    sample_time: np.ndarray,
    counts: np.ndarray,
    fresh: np.ndarray,
    period: float,
    noise_std: float,
    scale: float,
    noise: np.ndarray,
    cursor: np.ndarray,
) -> None:
    """:meth:`LoadCell.update` on the arrays: the conversions due by ``now`` [s] of the
    true ``force`` [N] replace ``counts`` and ``sample_time``; ``fresh`` marks them.

    When any member is due, every member's noise comes from row ``cursor[0]`` of
    ``noise`` (one standard normal per member), and the cursor moves on: the draws
    of the array model this replaced, in the same order.
    """
    due = False
    for i in range(force.shape[0]):
        fresh[i] = next_sample_time[i] <= now
        due = due or fresh[i]
    if not due:
        return
    row = cursor[0]
    if row >= noise.shape[0]:
        raise SimulationError("load-cell noise used up: draw it ahead (LoadCell.noise_for)")
    cursor[0] = row + 1
    for i in range(force.shape[0]):
        if fresh[i]:
            # Only the latest conversion survives when several fell due since the last call.
            missed = math.floor((now - next_sample_time[i]) / period)
            latest = next_sample_time[i] + missed * period
            sample_time[i] = latest
            next_sample_time[i] = latest + period
            counts[i] = load_cell_conversion(force[i], noise[row, i], noise_std, scale, offset[i])


class LoadCell:
    """The HX711s of ``n_members`` members: free-running conversions, sample and hold.

    Each HX711 converts on its own clock, with a random phase drawn at power-on
    (``start_time``). Call :meth:`update` with the true member forces at every
    physics (or module) step: a conversion takes the force at the first update
    that sees it due, and of several that fell due between two updates only the
    latest is kept, as the HX711 overwrites its output register.
    A conversion reads the digital filter's output, the mean force over the last
    ``window`` updates (:func:`load_cell_settle`): call :meth:`update` at a fixed
    period ``T`` with ``window = params.settling_window(T)``; 1 (the default) makes
    each conversion a point sample.

    The arrays (``offset``, ``next_sample_time``, ``counts``, ``sample_time``,
    ``fresh``, the noise drawn ahead and its ``cursor``, the filter's ``history``,
    ``history_cursor`` and ``settled``) are what the twin's kernel updates in place;
    :meth:`noise_for` draws more noise ahead when it runs low.
    """

    def __init__(
        self,
        params: LoadCellParams,
        n_members: int,
        rng: np.random.Generator,
        start_time: float = 0.0,
        window: int = 1,
    ) -> None:
        if n_members < 1:
            raise SimulationParameterError(f"n_members must be >= 1, got {n_members!r}")
        self.params = params
        self._rng = rng
        self.offset = params.offset + params.offset_std * rng.standard_normal(n_members)
        self.next_sample_time = start_time + params.period * rng.uniform(0.0, 1.0, n_members)
        self.counts = np.zeros(n_members, dtype=np.int64)
        self.sample_time = np.full(n_members, np.nan)
        self.fresh = np.zeros(n_members, dtype=np.bool_)
        self.noise = np.zeros((0, n_members))
        self.cursor = np.zeros(1, dtype=np.int64)
        if window < 1:
            raise SimulationParameterError(f"window must be >= 1 update, got {window!r}")
        self.history = np.zeros((int(window), n_members))
        self.history_cursor = np.full(1, -1, dtype=np.int64)
        self.settled = np.zeros(n_members)

    def noise_for(self, updates: int) -> np.ndarray:
        """The noise rows, with at least ``updates`` left from the cursor (drawn ahead)."""
        left = self.noise.shape[0] - int(self.cursor[0])
        if left < updates:
            more = self._rng.standard_normal((max(NOISE_BATCH, updates), self.offset.size))
            self.noise = np.concatenate([self.noise[int(self.cursor[0]) :], more])
            self.cursor[0] = 0
        return self.noise

    def update(self, now: float, force: np.ndarray) -> LoadCellReading:
        """Advance to ``now`` [s] with the true member forces [N] (positive compression)."""
        p = self.params
        force = np.ascontiguousarray(force, dtype=float)
        compiled(load_cell_settle)(force, self.history, self.history_cursor, self.settled)
        compiled(load_cells_update)(
            now,
            self.settled,
            self.offset,
            self.next_sample_time,
            self.sample_time,
            self.counts,
            self.fresh,
            p.period,
            p.noise_std,
            p.scale,
            self.noise_for(1),
            self.cursor,
        )
        return LoadCellReading(self.counts.copy(), self.sample_time.copy(), self.fresh.copy())

    def raw_counts(
        self, force: np.ndarray, members: np.ndarray | slice = slice(None)
    ) -> np.ndarray:
        """One conversion now of ``force`` [N] for ``members``, outside the free-running
        clock (a bench reading): noisy, quantised, saturated."""
        p = self.params
        force = np.asarray(force, dtype=float)
        noise = self._rng.standard_normal(np.shape(force))
        offset = np.broadcast_to(self.offset[members], force.shape)
        convert = compiled(load_cell_conversion)
        out = [
            convert(f, z, p.noise_std, p.scale, o)
            for f, z, o in zip(force.flat, noise.flat, offset.flat, strict=True)
        ]
        return np.array(out, dtype=np.int64).reshape(force.shape)


@dataclass(frozen=True)
class ToothCounterParams:
    """The two OPB628 photointerrupters that count the band's teeth.

    Attributes:
        length_per_tooth: Member length change per tooth passing the sensors
            [m]. [estimate, calibrate] Four times
            ``vttmod.sensing.METRES_PER_COUNT``, where the estimate and its
            reasoning live (the modules' nominal calibration).
        initial_count: The counter's value at power-on [counts]. [datasheet]
            The ESP32's PCNT unit is cleared to 0; the module logic adds its
            reference length. The 1.8 m stroke is ~10 700 counts, inside the
            PCNT's 16-bit range, so no wrap-around is modelled.
        counts_band_feed: The counter follows the band fed into the column (the
            actuator's rest length), not the member's length under load. [hardware]
            The photointerrupters count teeth as the band passes them on its way into
            the column; the column's and the load cell's elastic shortening under load
            passes no tooth, so the module never sees it: a member in compression
            ``F`` is ``F / k`` shorter than its count says (1.5 mm at 30 N on the
            2e4 N/m member). False counts the member's length itself (an ideal
            length sensor).

    Missed counts are not modelled: the PCNT decodes the quadrature in hardware, its
    glitch filter is ~1 us, and at the 50 mm/s free speed the band gives 300 edges/s
    (0.17 mm per count), ten thousand times slower, so no edge is lost at speed; a
    quadrature decoder turns a vibrating edge into +1 -1, not a lost count.
    """

    length_per_tooth: float = COUNTS_PER_TOOTH * METRES_PER_COUNT
    initial_count: int = 0
    counts_band_feed: bool = True

    def __post_init__(self) -> None:
        step = positive(self.length_per_tooth, "length_per_tooth")
        object.__setattr__(self, "length_per_tooth", step)
        if isinstance(self.initial_count, bool) or not isinstance(
            self.initial_count, (int, np.integer)
        ):
            raise SimulationParameterError(
                f"initial_count must be an integer, got {self.initial_count!r}"
            )
        if not isinstance(self.counts_band_feed, (bool, np.bool_)):
            raise SimulationParameterError(
                f"counts_band_feed must be True or False, got {self.counts_band_feed!r}"
            )

    @property
    def length_per_count(self) -> float:
        """Member length per quadrature count [m]."""
        return self.length_per_tooth / COUNTS_PER_TOOTH


def quadrature_channels(position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Channel states (A, B) at integer quadrature ``position`` (counts, any integer).

    Increasing positions run through :data:`QUADRATURE_SEQUENCE`: A leads B
    while the member extends, B leads A while it retracts.
    """
    phase = np.mod(np.asarray(position, dtype=np.int64), COUNTS_PER_TOOTH)
    a = (phase == 1) | (phase == 2)
    b = phase >= 2
    return a, b


def tooth_counts(
    length: np.ndarray,
    reference_length: np.ndarray,
    fraction: np.ndarray,
    length_per_count: float,
    initial_count: int,
    out: np.ndarray,
) -> None:
    """:meth:`ToothCounter.count` on the arrays: each counter's value [counts] into ``out``,
    the members at ``length`` [m]."""
    for i in range(length.shape[0]):
        moved = length[i] - reference_length[i]
        out[i] = int(math.floor(moved / length_per_count + fraction[i])) + initial_count


class ToothCounter:
    """The quadrature counters (ESP32 PCNT, 4x decoding) of ``n_members`` members.

    At power-on each band sits at an unknown place within a tooth: a random
    fraction of a count (where the next edge falls) and a random channel state.
    The count then follows the true length change since power-on, signed
    (extension counts up), within one count.
    """

    def __init__(
        self,
        params: ToothCounterParams,
        initial_length: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        self.params = params
        self.reference_length = np.array(initial_length, dtype=float)
        n = self.reference_length.shape
        self.fraction = rng.uniform(0.0, 1.0, n)
        self._state = rng.integers(0, COUNTS_PER_TOOTH, n)

    def count(self, length: np.ndarray) -> np.ndarray:
        """The counter's value [counts] with the members at ``length`` [m]."""
        length = np.ascontiguousarray(
            np.broadcast_to(np.asarray(length, dtype=float), self.reference_length.shape)
        )
        out = np.empty(length.shape, dtype=np.int64)
        p = self.params
        compiled(tooth_counts)(
            length.reshape(-1),
            self.reference_length.reshape(-1),
            self.fraction.reshape(-1),
            p.length_per_count,
            int(p.initial_count),
            out.reshape(-1),
        )
        return out

    def channels(self, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The photointerrupters' outputs (A, B) with the members at ``length`` [m]."""
        position = self.count(length) - self.params.initial_count
        return quadrature_channels(position + self._state)
