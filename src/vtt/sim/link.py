r"""An ESP-NOW-like radio link: latency, jitter, loss (with bursts), duplication, order.

One link of a :class:`RadioLinks` bank is one direction between the master ESP32
and one member module (so a truss of M members has 2 M links in two banks; the links
of a bank draw independent numbers from the bank's generator). Messages are opaque
payloads; the link only decides when, and whether, each one arrives.

Latency of a message of ``n`` payload bytes:

.. math::

    t_{arrive} - t_{send} = t_{proc} + t_{pre} + 8 (n + n_{ovh}) / R + J,
    \qquad J \sim \mathrm{Exponential}(\text{mean } \bar J),

the fixed software path, the PHY preamble and header, the frame's airtime at
bit rate ``R``, and a random wait ``J``. ``J`` is exponential because it
gathers CSMA/CA back-off, MAC-level retransmissions after a missing ACK and
task scheduling on both ESP32s: mostly short, with a long tail.

Order: ESP-NOW sends one frame at a time from one queue and retransmits the
head of line, so frames of one link arrive in order in practice; with
``preserve_order`` (the default) a message never overtakes an earlier one (it
waits behind it). Without it, each arrival is independent, and messages
reorder exactly when the jitter exceeds the gap between their sends.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vtt.sim.checks import (
    SimulationParameterError,
    finite,
    fraction,
    non_negative,
    positive,
)


@dataclass(frozen=True)
class LinkParams:
    """One direction of an ESP-NOW link between the master and a module.

    Source of each value ([datasheet/standard], or [estimate] = a value that
    calibration may fit from measured round trips):

    Attributes:
        processing_latency: Fixed software path from ``esp_now_send`` to the
            receive callback, excluding airtime [s]. [estimate] Reported
            one-way ESP-NOW latencies are 1-2 ms for small frames; 1 ms here.
        bit_rate: PHY rate [bit/s]. [datasheet] ESP-NOW's default is 1 Mbit/s.
        preamble_time: PHY preamble and header [s]. [standard] 192 us: the
            802.11b long preamble at 1 Mbit/s.
        frame_overhead: Bytes around the payload [bytes]. [standard] MAC header
            (24) + action category, OUI and random value (8) + vendor element
            header (7) + FCS (4) = 43.
        max_payload: Largest payload [bytes]. [datasheet] 250 for ESP-NOW v1.
        jitter_mean: Mean of the exponential extra wait [s]. [estimate] 0.3 ms:
            a few back-off slots and an occasional retry.
        loss_probability: Probability that a message is lost outside bursts,
            after the MAC's retries. [estimate] 1 %: short range, line of sight.
        burst_start_probability: Per message, probability that a loss burst
            (all messages lost) begins. [estimate] 0 (off) by default.
        burst_mean_length: Mean number of messages a burst lasts (geometric).
            [estimate] 5 messages, e.g. a 50 ms fade at 100 Hz.
        duplicate_probability: Probability that a delivered message arrives a
            second time (a retransmission whose first copy was received but
            whose ACK was lost, not filtered). [estimate] 0 by default: the
            MAC filters duplicates by sequence number.
        preserve_order: Keep arrivals in send order (see the module docstring).
    """

    processing_latency: float = 1.0e-3
    bit_rate: float = 1.0e6
    preamble_time: float = 192e-6
    frame_overhead: int = 43
    max_payload: int = 250
    jitter_mean: float = 0.3e-3
    loss_probability: float = 0.01
    burst_start_probability: float = 0.0
    burst_mean_length: float = 5.0
    duplicate_probability: float = 0.0
    preserve_order: bool = True

    def __post_init__(self) -> None:
        for name in ("processing_latency", "preamble_time", "jitter_mean"):
            object.__setattr__(self, name, non_negative(getattr(self, name), name))
        object.__setattr__(self, "bit_rate", positive(self.bit_rate, "bit_rate"))
        for name in ("loss_probability", "burst_start_probability", "duplicate_probability"):
            object.__setattr__(self, name, fraction(getattr(self, name), name))
        length = finite(self.burst_mean_length, "burst_mean_length")
        if length < 1.0:
            raise SimulationParameterError(
                f"burst_mean_length must be >= 1 message, got {self.burst_mean_length!r}"
            )
        object.__setattr__(self, "burst_mean_length", length)
        for name in ("frame_overhead", "max_payload"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise SimulationParameterError(f"{name} must be an integer >= 0, got {value!r}")
        if not isinstance(self.preserve_order, bool):
            raise SimulationParameterError(
                f"preserve_order must be True or False, got {self.preserve_order!r}"
            )

    def airtime(self, size_bytes: int) -> float:
        """Time on air of a frame carrying ``size_bytes`` of payload [s]."""
        return self.preamble_time + 8.0 * (size_bytes + self.frame_overhead) / self.bit_rate

    def fixed_latency(self, size_bytes: int) -> float:
        """The latency without jitter [s]: the smallest any message of this size sees."""
        return self.processing_latency + self.airtime(size_bytes)

    @property
    def mean_loss(self) -> float:
        """Long-run fraction of messages lost (independent losses and bursts)."""
        burst_end = 1.0 / self.burst_mean_length
        in_burst = self.burst_start_probability / (self.burst_start_probability + burst_end)
        return in_burst + (1.0 - in_burst) * self.loss_probability


@dataclass(frozen=True)
class LinkStatistics:
    """Counts and latencies of one link so far.

    Attributes:
        sent: Messages handed to :meth:`RadioLinks.send`.
        delivered: Copies returned by :meth:`RadioLinks.deliver` (duplicates included).
        lost: Messages that will never arrive.
        duplicated: Extra copies created.
        in_flight: Copies not yet delivered.
        latencies: Arrival minus send time of each delivered copy [s], in delivery order.
    """

    sent: int
    delivered: int
    lost: int
    duplicated: int
    in_flight: int
    latencies: np.ndarray

    @property
    def loss_rate(self) -> float:
        """Lost / sent (NaN before anything was sent)."""
        return self.lost / self.sent if self.sent else math.nan

    @property
    def mean_latency(self) -> float:
        """Mean latency of the delivered copies [s] (NaN if none)."""
        return float(self.latencies.mean()) if self.latencies.size else math.nan

    def latency_percentile(self, q: float) -> float:
        """The ``q``-th percentile (0-100) of the delivered copies' latency [s]."""
        if not 0.0 <= q <= 100.0:
            raise SimulationParameterError(f"percentile must be in [0, 100], got {q!r}")
        return float(np.percentile(self.latencies, q)) if self.latencies.size else math.nan


class RadioLinks:
    """``n`` independent links of one direction (one per module), seeded by ``rng``.

    Each link has its own loss and burst state, its own order and its own
    statistics; the random draws of a batch of sends come from ``rng`` at once,
    which is what makes twelve links cost about as much as one.
    """

    def __init__(self, params: LinkParams, n: int, rng: np.random.Generator) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise SimulationParameterError(f"number of links must be an integer >= 1, got {n!r}")
        self.params = params
        self.n = int(n)
        self._rng = rng
        self._all = np.arange(self.n)
        # One queue for every link: (arrival, seq, link, sent, payload). Arrivals of one
        # link never tie out of order: seq breaks ties in send order.
        self._queue: list[tuple[float, int, int, float, Any]] = []
        self._seq = 0
        self._last_send = np.full(self.n, -math.inf)
        self._last_arrival = [-math.inf] * self.n  # per link, for preserve_order
        self._in_burst = np.zeros(self.n, dtype=bool)
        self._bursting = False  # any link in a burst
        self._sent = np.zeros(self.n, dtype=np.int64)
        self._lost = np.zeros(self.n, dtype=np.int64)
        self._duplicated = np.zeros(self.n, dtype=np.int64)
        self._latencies: list[list[float]] = [[] for _ in range(self.n)]

    def send(
        self,
        now: float,
        payloads: Sequence[Any],
        size_bytes: int,
        links: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        """Hand ``payloads[j]`` (``size_bytes`` each) to link ``links[j]`` at time ``now`` [s].

        ``links`` defaults to every link, in order (one payload per link).
        """
        p = self.params
        now = finite(now, "send time")
        index = self._all if links is None else np.asarray(links, dtype=np.intp)
        if len(payloads) != index.size or (links is not None and len(set(links)) != index.size):
            raise SimulationParameterError(
                f"{len(payloads)} payloads for links {index.tolist()}: give one payload per "
                "link, each link once"
            )
        if (
            isinstance(size_bytes, bool)
            or not isinstance(size_bytes, (int, np.integer))
            or not 0 <= size_bytes <= p.max_payload
        ):
            raise SimulationParameterError(
                f"payload size must be 0..{p.max_payload} bytes (ESP-NOW), got {size_bytes!r}"
            )
        if index.size == 0:
            return
        every = links is None  # whole-array operations, cheaper than indexing
        last_send = self._last_send if every else self._last_send[index]
        if last_send.max() > now:
            raise SimulationParameterError(
                f"send time {now} is before a previous send ({last_send.max()}); "
                "time must not go backwards"
            )
        if every:
            self._last_send.fill(now)
            self._sent += 1
        else:
            self._last_send[index] = now
            self._sent[index] += 1
        rng = self._rng
        k = index.size
        lost = rng.random(k) < p.loss_probability
        if p.burst_start_probability > 0.0 or self._bursting:
            # Gilbert-Elliott: each link's burst state changes once per message.
            draw = rng.random(k)
            was = self._in_burst[index]
            burst = np.where(was, draw >= 1.0 / p.burst_mean_length,
                             draw < p.burst_start_probability)  # fmt: skip
            self._in_burst[index] = burst
            self._bursting = bool(self._in_burst.any())
            lost |= burst
        arrival = now + p.fixed_latency(size_bytes) + rng.exponential(p.jitter_mean, k)
        duplicate = (
            rng.random(k) < p.duplicate_probability if p.duplicate_probability > 0.0 else None
        )
        kept = payloads
        if np.count_nonzero(lost):
            np.add.at(self._lost, index[lost], 1)
            keep = ~lost
            arrival, index = arrival[keep], index[keep]
            kept = [payloads[j] for j in np.flatnonzero(keep).tolist()]
            duplicate = None if duplicate is None else duplicate[keep]
        self._enqueue(now, arrival, index, kept)
        if duplicate is not None and duplicate.any():
            # The retransmission follows the first copy by one more frame and wait.
            again = arrival[duplicate] + p.airtime(size_bytes)
            again += rng.exponential(p.jitter_mean, again.size)
            np.add.at(self._duplicated, index[duplicate], 1)
            copies = [kept[j] for j in np.flatnonzero(duplicate).tolist()]
            self._enqueue(now, again, index[duplicate], copies)

    def _enqueue(self, sent: float, arrival: np.ndarray, index: np.ndarray, payloads) -> None:
        """Queue one copy of ``payloads[j]`` on link ``index[j]`` arriving at ``arrival[j]``."""
        queue, seq, push = self._queue, self._seq, heapq.heappush
        last = self._last_arrival if self.params.preserve_order else None
        for t, i, payload in zip(arrival.tolist(), index.tolist(), payloads, strict=True):
            if last is not None:  # never before the link's previous arrival
                if t < last[i]:
                    t = last[i]
                last[i] = t
            push(queue, (t, seq, i, sent, payload))
            seq += 1
        self._seq = seq

    def deliver(self, now: float) -> list[tuple[int, Any]]:
        """``(link, payload)`` of the copies arrived by ``now`` [s], in arrival order."""
        out = []
        queue = self._queue
        latencies = self._latencies
        while queue and queue[0][0] <= now:
            arrival, _, link, sent, payload = heapq.heappop(queue)
            latencies[link].append(arrival - sent)
            out.append((link, payload))
        return out

    def next_arrival(self) -> float:
        """Arrival time of the next copy in flight on any link [s] (inf if none)."""
        return self._queue[0][0] if self._queue else math.inf

    def statistics(self, link: int) -> LinkStatistics:
        """Counts and latencies of link ``link`` so far."""
        if not 0 <= link < self.n:
            raise SimulationParameterError(f"link must be in 0..{self.n - 1}, got {link!r}")
        latencies = np.array(self._latencies[link])
        return LinkStatistics(
            sent=int(self._sent[link]),
            delivered=latencies.size,
            lost=int(self._lost[link]),
            duplicated=int(self._duplicated[link]),
            in_flight=sum(1 for item in self._queue if item[2] == link),
            latencies=latencies,
        )
