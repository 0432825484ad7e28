"""The member module's sensors: an HX711 load cell and a quadrature tooth counter.

Both models are vectorised over the members and seeded with a
``numpy.random.Generator``. They output what the hardware gives the module
logic (raw ADC counts, a quadrature count), not physical units: converting to
newtons and metres, and taring, is the module logic's job, as on the ESP32.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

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
    """

    sample_rate: float = 80.0
    scale: float = 1.0 / NEWTONS_PER_COUNT
    offset: float = 20_000.0
    offset_std: float = 5_000.0
    noise_std: float = 0.05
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
        object.__setattr__(self, "period", 1.0 / self.sample_rate)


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


class LoadCell:
    """The HX711s of ``n_members`` members: free-running conversions, sample and hold.

    Each HX711 converts on its own clock, with a random phase drawn at power-on
    (``start_time``). Call :meth:`update` with the true member forces at every
    physics (or module) step: a conversion takes the force at the first update
    that sees it due, and of several that fell due between two updates only the
    latest is kept, as the HX711 overwrites its output register.
    The digital filter's settling (4 conversions after a step, datasheet) is
    not modelled: each conversion is a point sample.
    """

    def __init__(
        self,
        params: LoadCellParams,
        n_members: int,
        rng: np.random.Generator,
        start_time: float = 0.0,
    ) -> None:
        if n_members < 1:
            raise SimulationParameterError(f"n_members must be >= 1, got {n_members!r}")
        self.params = params
        self._rng = rng
        self.offset = params.offset + params.offset_std * rng.standard_normal(n_members)
        self.next_sample_time = start_time + params.period * rng.uniform(0.0, 1.0, n_members)
        self._counts = np.zeros(n_members, dtype=np.int64)
        self._time = np.full(n_members, np.nan)

    def update(self, now: float, force: np.ndarray) -> LoadCellReading:
        """Advance to ``now`` [s] with the true member forces [N] (positive compression)."""
        due = self.next_sample_time <= now
        if due.any():
            # Every member is converted and the members not due keep their register: fewer
            # operations on a dozen members than picking the due ones out first.
            period = self.params.period
            # Only the latest conversion survives when several fell due since the last call.
            missed = np.floor((now - self.next_sample_time) / period)
            latest = self.next_sample_time + missed * period
            self._time = np.where(due, latest, self._time)
            self.next_sample_time = np.where(due, latest + period, self.next_sample_time)
            self._counts = np.where(
                due, self.raw_counts(np.asarray(force, dtype=float)), self._counts
            )
        return LoadCellReading(self._counts, self._time, due)

    def raw_counts(
        self, force: np.ndarray, members: np.ndarray | slice = slice(None)
    ) -> np.ndarray:
        """One conversion of ``force`` [N] for ``members``: noisy, quantised, saturated."""
        p = self.params
        analog = p.noise_std * self._rng.standard_normal(np.shape(force))
        analog += force
        analog *= p.scale
        analog += self.offset[members]
        np.floor(analog, out=analog)
        np.minimum(analog, HX711_MAX, out=analog)
        np.maximum(analog, HX711_MIN, out=analog)
        return analog.astype(np.int64)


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
    """

    length_per_tooth: float = COUNTS_PER_TOOTH * METRES_PER_COUNT
    initial_count: int = 0

    def __post_init__(self) -> None:
        step = positive(self.length_per_tooth, "length_per_tooth")
        object.__setattr__(self, "length_per_tooth", step)
        if isinstance(self.initial_count, bool) or not isinstance(
            self.initial_count, (int, np.integer)
        ):
            raise SimulationParameterError(
                f"initial_count must be an integer, got {self.initial_count!r}"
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
        self._fraction = rng.uniform(0.0, 1.0, n)
        self._state = rng.integers(0, COUNTS_PER_TOOTH, n)

    def _position(self, length: np.ndarray) -> np.ndarray:
        """Quadrature edges passed since power-on (signed, integer)."""
        moved = np.asarray(length, dtype=float) - self.reference_length
        return np.floor(moved / self.params.length_per_count + self._fraction).astype(np.int64)

    def count(self, length: np.ndarray) -> np.ndarray:
        """The counter's value [counts] with the members at ``length`` [m]."""
        return self._position(length) + self.params.initial_count

    def channels(self, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The photointerrupters' outputs (A, B) with the members at ``length`` [m]."""
        return quadrature_channels(self._position(length) + self._state)
