"""Link fault injection: the seeded, clock-driven fault model behind the faulty transports.

This module holds the sans-I/O part: :class:`FaultConfig` (what to inject),
:class:`FaultChannel` (one direction of a faulty link: admit a packet at time
``now``, hand out the packets due at time ``now``) and its
:class:`FaultCounters`. (Reading them from a scenario's ``link_faults:`` mapping and
``quadii sim --fault KEY=VALUE`` is quadii's: :mod:`quadii.fault_config`.) The transports that use it live in
:mod:`link.transport` (which re-exports the public names): the in-process
:func:`~link.transport.loopback_pair` and :class:`~link.transport.FaultyTransport`,
a wrapper around any transport (e.g. a real UDP link between two processes) that
degrades both directions.

Semantics
---------

Everything below is per direction and per packet (one ``send`` = one packet; for
the receive side of :class:`~link.transport.FaultyTransport`, one chunk returned
by the wrapped transport). Each direction has its own state (burst chain, queue,
counters). A packet offered at time ``t`` (the injected clock) goes through, in
this order:

1. **Cut** (``cut_at_s`` + ``cut_for_s``, and any number of extra windows in
   ``cuts``): the link is down during ``[epoch + at, epoch + at + for)``. A
   packet is dropped (``dropped_cut``) if its time on the link, from ``t`` to its
   delivery time, overlaps a window: nothing is sent, and nothing in flight
   arrives, while the link is down. With no delay this is exactly "sent inside
   the window". ``epoch`` is the clock reading when the link was made, unless
   given (``quadii sim`` passes 0 with the simulated world's clock, so cut
   times are the vehicle's simulated seconds, ``time_boot_ms / 1000``). A cut
   applies to both directions whenever both directions have the same
   :class:`FaultConfig` (the default of both transports).
2. **Burst loss**, a Gilbert-Elliott two-state chain advanced once per packet
   (not per second): in the good state the chain enters the bad state with
   probability ``burst_loss_enter``, in the bad state it returns to good with
   probability ``burst_loss_exit``; the transition happens *before* the packet
   is judged, and a packet in the bad state is lost with probability
   ``burst_loss_bad`` (1 by default) -> ``dropped_burst``. With
   ``burst_loss_bad = 1`` a burst is a geometric run of lost packets of mean
   length ``1 / burst_loss_exit``; the long-run fraction of packets in the bad
   state is ``enter / (enter + exit)``. ``bursts`` counts entries into the bad state.
3. **Independent loss**: lost with probability ``loss`` -> ``dropped_loss``.
4. **Latency**: ``delay_s`` plus jitter: with ``jitter_distribution: uniform``
   (default) a uniform draw in ``[-jitter_s, +jitter_s]``, with ``normal`` a normal
   draw of standard deviation ``jitter_s``; the sum is clipped at 0 (so a jitter
   larger than the delay piles some packets up at zero delay). ``delayed``
   counts packets held for a time > 0.
5. **Reordering**, from two sources, both counted in ``reordered``: (a) *explicit*:
   with probability ``reorder`` a packet is held back an extra ``reorder_delay_s``
   (default 0.05 s) so that the packets sent during that time overtake it;
   (b) *from jitter*: packets are delivered in the order of their delivery times
   (ties in send order), so a jitter larger than the spacing of the packets
   reorders them, as on a multipath network. Without jitter and ``reorder`` the
   order is preserved. ``reordered`` counts packets actually delivered after a
   packet that was sent later than them (a held packet nobody overtook does not count).
6. **Duplication**: with probability ``duplicate`` a second copy is delivered
   right after the original (same delivery time) -> ``duplicated``.
7. **Corruption**: each byte of each delivered copy is altered with probability
   ``corrupt_per_byte`` (XOR with a random non-zero mask) -> ``corrupted_bytes``.
   MAVLink's CRC catches it at the receiver (``CodecCounters.crc_errors``).

All randomness comes from a caller-seeded ``random.Random`` or
``numpy.random.Generator`` (never the global one); a draw is made only for a
fault that is switched on, so a configuration with only ``loss`` and
``corrupt_per_byte`` draws exactly what it drew before bursts, jitter,
reordering and duplication existed. Fixed delays and cuts need no generator.
:func:`fault_rngs` makes the two independent streams ``quadii sim`` uses (one per
direction, from the scenario seed, separate from the world's disturbance stream),
so one direction's fault pattern does not depend on the other's traffic.

Time comes from an injected clock (seconds). With ``time.monotonic`` a waiting
``recv(timeout)`` sleeps exactly until the next delayed packet is due (or data
arrives); with any other clock (simulated time) it cannot know when that clock
will get there and re-reads it every millisecond while a delayed packet is
pending (blocking on the wrapped transport meanwhile, never spinning); with
nothing pending it just blocks for the whole timeout. Simulated clocks that only
move between ``recv`` calls (the sim vehicle's world clock) deliver a delayed
packet at the first ``recv``/``send`` after it is due.
"""

from __future__ import annotations

import heapq
import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import KW_ONLY, asdict, dataclass, fields
from typing import Literal, TypeAlias

import numpy as np

from link.errors import ConfigError, LinkError

__all__ = [
    "FAULT_KEYS",
    "NO_FAULTS",
    "PROBABILITY_KEYS",
    "Clock",
    "FaultChannel",
    "FaultConfig",
    "FaultConfigError",
    "FaultCounters",
    "JitterDistribution",
    "LinkFaultStats",
    "Rng",
    "corrupt_bytes",
    "fault_rngs",
    "wait_step",
]

Clock: TypeAlias = Callable[[], float]
"""A clock: returns the current time in seconds (monotonic, arbitrary origin)."""

Rng: TypeAlias = random.Random | np.random.Generator
"""A caller-seeded random source (never the global one)."""

JitterDistribution: TypeAlias = Literal["uniform", "normal"]
JITTER_DISTRIBUTIONS: tuple[JitterDistribution, ...] = ("uniform", "normal")

#: The ``link_faults:`` / ``--fault`` keys and what they mean (for help texts and errors).
FAULT_KEYS: dict[str, str] = {
    "loss": "probability that a packet is lost, independently",
    "burst_loss_enter": "Gilbert-Elliott: per-packet probability good -> bad",
    "burst_loss_exit": "Gilbert-Elliott: per-packet probability bad -> good (mean burst 1/exit packets)",
    "burst_loss_bad": "probability that a packet is lost in the bad state",
    "delay_s": "added latency, s",
    "jitter_s": "latency jitter, s (half-width of a uniform draw, or standard deviation)",
    "jitter_distribution": "uniform or normal",
    "reorder": "probability that a packet is held back reorder_delay_s so later ones overtake it",
    "reorder_delay_s": "how long a reordered packet is held back, s",
    "duplicate": "probability that a packet is delivered twice",
    "corrupt_per_byte": "probability that each byte is altered",
    "cut_at_s": "start of a link cut, s from the start of the link (simulated time in quadii sim)",
    "cut_for_s": "length of that cut, s",
    "cuts": "more cuts: a list of {at_s, for_s} (--fault cuts=AT:FOR,AT:FOR)",
}

#: The keys that are probabilities (0..1).
PROBABILITY_KEYS = _PROBABILITIES = (
    "loss", "burst_loss_enter", "burst_loss_exit", "burst_loss_bad", "reorder", "duplicate", "corrupt_per_byte",
)
_LINK_FAULT_STREAM = 0x4C494E4B  # "LINK": keeps the fault draws apart from the world's disturbance draws
_POLL_STEP_S = 0.001  # seconds; how often a simulated clock is re-read while a delayed packet is pending


class FaultConfigError(LinkError, ConfigError):
    """A :class:`FaultConfig` value is out of range.

    It is a :class:`~link.errors.LinkError` (what the transports have always
    raised) and a :class:`~link.errors.ConfigError` (a user's bad input).

    Attributes:
        field: The offending field, e.g. ``"loss"`` or ``"cuts[1].for_s"``.
        value: The value found.
        expected: What was expected, e.g. ``"a probability in [0, 1]"``.
    """

    def __init__(self, field: str, value: object, expected: str) -> None:
        super().__init__(f"FaultConfig.{field} = {value!r}: expected {expected}")
        self.field = field
        self.value = value
        self.expected = expected


def _check_probability(name: str, value: object) -> None:
    if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
        raise FaultConfigError(name, value, "a probability in [0, 1]")


def _check_seconds(name: str, value: object, *, positive: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
    if not ok:
        raise FaultConfigError(name, value, "seconds > 0" if positive else "seconds >= 0")


@dataclass(frozen=True)
class FaultConfig:
    """Faults applied to every packet crossing a link in one direction (see the module docstring).

    The first three fields may be given by position (as before); the rest by keyword.

    Attributes:
        loss: Probability in [0, 1] that a packet (one ``send``) is lost, independently.
        delay_s: Added delivery delay in seconds (>= 0) on the injected clock.
        corrupt_per_byte: Probability in [0, 1] that each byte of a delivered
            packet is altered (XOR with a random non-zero mask).
        burst_loss_enter: Gilbert-Elliott per-packet probability good -> bad (0 = no bursts).
        burst_loss_exit: Per-packet probability bad -> good, > 0 when bursts are on
            (mean burst length ``1 / burst_loss_exit`` packets; default 0.2: 5 packets).
        burst_loss_bad: Loss probability in the bad state (default 1).
        jitter_s: Jitter in seconds (>= 0): half-width of a uniform draw or standard
            deviation of a normal one, added to ``delay_s``; the sum is clipped at 0.
        jitter_distribution: ``"uniform"`` (default) or ``"normal"``.
        reorder: Probability in [0, 1] that a packet is held back ``reorder_delay_s``
            longer, so that the packets sent meanwhile overtake it.
        reorder_delay_s: Extra hold of a reordered packet, seconds > 0 (default 0.05).
        duplicate: Probability in [0, 1] that a packet is delivered twice.
        cut_at_s: Start of a link cut, seconds (>= 0) after the link's epoch, or ``None``.
        cut_for_s: Length of that cut, seconds (> 0 exactly when ``cut_at_s`` is set).
        cuts: More cuts, as ``(at_s, for_s)`` pairs (at_s >= 0, for_s > 0).

    Raises:
        FaultConfigError: A value is out of range (a LinkError and a ConfigError).
    """

    loss: float = 0.0
    delay_s: float = 0.0
    corrupt_per_byte: float = 0.0
    _: KW_ONLY
    burst_loss_enter: float = 0.0
    burst_loss_exit: float = 0.2
    burst_loss_bad: float = 1.0
    jitter_s: float = 0.0
    jitter_distribution: JitterDistribution = "uniform"
    reorder: float = 0.0
    reorder_delay_s: float = 0.05
    duplicate: float = 0.0
    cut_at_s: float | None = None
    cut_for_s: float = 0.0
    cuts: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in _PROBABILITIES:
            _check_probability(name, getattr(self, name))
        if self.burst_loss_enter > 0.0 and self.burst_loss_exit <= 0.0:
            raise FaultConfigError("burst_loss_exit", self.burst_loss_exit,
                                   "a probability in (0, 1] when burst_loss_enter > 0 (0 never ends a burst)")
        _check_seconds("delay_s", self.delay_s)
        _check_seconds("jitter_s", self.jitter_s)
        _check_seconds("reorder_delay_s", self.reorder_delay_s, positive=True)
        if self.jitter_distribution not in JITTER_DISTRIBUTIONS:
            raise FaultConfigError("jitter_distribution", self.jitter_distribution, "'uniform' or 'normal'")
        _check_seconds("cut_for_s", self.cut_for_s)
        if self.cut_at_s is None:
            if self.cut_for_s > 0.0:
                raise FaultConfigError("cut_at_s", None, "the start of the cut (s) when cut_for_s is set")
        else:
            _check_seconds("cut_at_s", self.cut_at_s)
            if self.cut_for_s <= 0.0:
                raise FaultConfigError("cut_for_s", self.cut_for_s, "seconds > 0 when cut_at_s is set")
        if not isinstance(self.cuts, (tuple, list)):
            raise FaultConfigError("cuts", self.cuts, "a sequence of (at_s, for_s) pairs")
        cuts: list[tuple[float, float]] = []
        for i, pair in enumerate(self.cuts):
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
                raise FaultConfigError(f"cuts[{i}]", pair, "an (at_s, for_s) pair")
            _check_seconds(f"cuts[{i}].at_s", pair[0])
            _check_seconds(f"cuts[{i}].for_s", pair[1], positive=True)
            cuts.append((float(pair[0]), float(pair[1])))
        object.__setattr__(self, "cuts", tuple(cuts))  # lists become a hashable tuple

    @property
    def cut_windows(self) -> tuple[tuple[float, float], ...]:
        """Every cut as ``(start_s, end_s)`` after the epoch, sorted by start."""
        windows = [(at, at + length) for at, length in self.cuts]
        if self.cut_at_s is not None:
            windows.append((self.cut_at_s, self.cut_at_s + self.cut_for_s))
        return tuple(sorted(windows))

    @property
    def needs_rng(self) -> bool:
        """True if applying these faults draws random numbers."""
        return (self.loss > 0.0 or self.burst_loss_enter > 0.0 or self.jitter_s > 0.0 or self.reorder > 0.0
                or self.duplicate > 0.0 or self.corrupt_per_byte > 0.0)

    @property
    def delays_packets(self) -> bool:
        """True if packets wait for the clock to move on (delay, jitter, reordering)."""
        return self.delay_s > 0.0 or self.jitter_s > 0.0 or self.reorder > 0.0

    @property
    def holds_packets(self) -> bool:
        """True if packets can wait in the link: :attr:`delays_packets`, or a duplicate behind its original.

        A transport with such faults has no ``fileno()``: its caller must poll.
        """
        return self.delays_packets or self.duplicate > 0.0

    @property
    def is_clean(self) -> bool:
        """True if these faults change nothing."""
        return not self.needs_rng and self.delay_s == 0.0 and not self.cut_windows

    def describe(self) -> str:
        """The fields that differ from the defaults, ``key=value`` separated by spaces ("none" if clean)."""
        parts = []
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "_" or value == f.default:
                continue
            if f.name == "cuts":
                parts.append("cuts=" + ",".join(f"{at:g}:{length:g}" for at, length in value))
            elif isinstance(value, float):
                parts.append(f"{f.name}={value:g}")
            else:
                parts.append(f"{f.name}={value}")
        return " ".join(parts) if not self.is_clean else "none"


NO_FAULTS = FaultConfig()
"""A perfect link."""


@dataclass
class FaultCounters:
    """What fault injection did to one direction of a link (all start at 0 and only grow).

    Attributes:
        offered: Packets offered to the link.
        delivered: Copies handed out (duplicates included).
        dropped_loss: Lost by the independent ``loss``.
        dropped_burst: Lost in the bad state of the burst chain.
        dropped_cut: Dropped because their time on the link overlapped a cut.
        bursts: Entries into the bad state of the burst chain.
        duplicated: Extra copies made.
        reordered: Packets delivered after a packet sent later than them.
        corrupted_bytes: Bytes altered.
        delayed: Packets held for a time > 0 (delay, jitter, reordering).
    """

    offered: int = 0
    delivered: int = 0
    dropped_loss: int = 0
    dropped_burst: int = 0
    dropped_cut: int = 0
    bursts: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted_bytes: int = 0
    delayed: int = 0

    @property
    def dropped(self) -> int:
        """Packets dropped for any reason."""
        return self.dropped_loss + self.dropped_burst + self.dropped_cut

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain mapping (for logs and telemetry)."""
        return asdict(self)

    def describe(self) -> str:
        """The non-zero counters, ``key=value`` separated by spaces."""
        return " ".join(f"{k}={v}" for k, v in self.as_dict().items() if v) or "nothing"


@dataclass(frozen=True)
class LinkFaultStats:
    """The fault counters of both directions as one end of a link sees them.

    Attributes:
        tx: What happened to the packets this end sent.
        rx: What happened to the packets sent to this end.
    """

    tx: FaultCounters
    rx: FaultCounters

    def as_dict(self) -> dict[str, dict[str, int]]:
        return {"tx": self.tx.as_dict(), "rx": self.rx.as_dict()}


def _uniform(rng: Rng) -> float:
    """One uniform draw in [0, 1)."""
    return float(rng.random())


def _normal(rng: Rng) -> float:
    """One standard normal draw."""
    if isinstance(rng, np.random.Generator):
        return float(rng.standard_normal())
    return rng.gauss(0.0, 1.0)


def corrupt_bytes(data: bytes, probability: float, rng: Rng) -> tuple[bytes, int]:
    """Alter each byte with ``probability``; return the new bytes and how many changed."""
    out = bytearray(data)
    if isinstance(rng, np.random.Generator):
        hits = np.flatnonzero(rng.random(len(out)) < probability)
        masks = rng.integers(1, 256, size=len(hits))
        for index, mask in zip(hits.tolist(), masks.tolist(), strict=True):
            out[index] ^= mask
        return bytes(out), len(hits)
    count = 0
    for index in range(len(out)):
        if rng.random() < probability:
            out[index] ^= rng.randrange(1, 256)
            count += 1
    return bytes(out), count


class FaultChannel:
    """One direction of a faulty link, without I/O: time is passed in.

    :meth:`push` admits a packet at time ``now`` (it may be dropped, corrupted,
    duplicated, delayed); :meth:`pop_due` hands out the packets whose delivery
    time has come, earliest first (ties in the order admitted). Not thread-safe.

    Args:
        faults: What to inject.
        rng: Seeded generator; required when ``faults.needs_rng``.
        epoch: Clock time (s) the cut windows are measured from.

    Raises:
        LinkError: Random faults were requested without an ``rng``.
    """

    def __init__(self, faults: FaultConfig, rng: Rng | None, *, epoch: float = 0.0) -> None:
        if faults.needs_rng and rng is None:
            raise LinkError(
                "fault injection with loss, bursts, jitter, reordering, duplication or corruption needs a "
                "seeded rng (random.Random or numpy.random.Generator)"
            )
        self.faults = faults
        self.counters = FaultCounters()
        self.epoch = float(epoch)
        self._rng = rng
        self._windows = tuple((epoch + start, epoch + end) for start, end in faults.cut_windows)
        self._bad = False                                  # burst chain state
        self._queue: list[tuple[float, int, int, bytes]] = []  # (due, admission order, packet seq, data)
        self._admitted = 0
        self._next_seq = 0
        self._last_seq_out = -1

    def in_cut(self, start: float, end: float | None = None) -> bool:
        """True if the time span ``[start, end]`` (one instant if ``end`` is None) overlaps a cut."""
        end = start if end is None else end
        return any(start < w_end and end >= w_start for w_start, w_end in self._windows)

    def push(self, data: bytes, now: float) -> tuple[bool, int]:
        """Admit a packet sent at ``now`` (s); return (kept, number of bytes corrupted)."""
        faults, rng, c = self.faults, self._rng, self.counters
        c.offered += 1
        if self._windows and self.in_cut(now):
            c.dropped_cut += 1
            return False, 0
        if rng is None:  # only fixed delays and cuts: nothing random
            return self._admit_copies(data, now, faults.delay_s, 1)
        if faults.burst_loss_enter > 0.0:
            if self._bad:
                self._bad = _uniform(rng) >= faults.burst_loss_exit
            elif _uniform(rng) < faults.burst_loss_enter:
                self._bad = True
                c.bursts += 1
            if self._bad and (faults.burst_loss_bad >= 1.0 or _uniform(rng) < faults.burst_loss_bad):
                c.dropped_burst += 1
                return False, 0
        if faults.loss > 0.0 and _uniform(rng) < faults.loss:
            c.dropped_loss += 1
            return False, 0
        delay = faults.delay_s
        if faults.jitter_s > 0.0:
            if faults.jitter_distribution == "normal":
                delay += faults.jitter_s * _normal(rng)
            else:
                delay += faults.jitter_s * (2.0 * _uniform(rng) - 1.0)
            delay = max(0.0, delay)
        if faults.reorder > 0.0 and _uniform(rng) < faults.reorder:
            delay += faults.reorder_delay_s
        copies = 2 if faults.duplicate > 0.0 and _uniform(rng) < faults.duplicate else 1
        return self._admit_copies(data, now, delay, copies)

    def _admit_copies(self, data: bytes, now: float, delay: float, copies: int) -> tuple[bool, int]:
        faults, rng, c = self.faults, self._rng, self.counters
        if delay > 0.0 and self._windows and self.in_cut(now, now + delay):
            c.dropped_cut += 1
            return False, 0
        if delay > 0.0:
            c.delayed += 1
        c.duplicated += copies - 1
        seq, self._next_seq = self._next_seq, self._next_seq + 1
        corrupted = 0
        for _ in range(copies):
            copy = data
            if faults.corrupt_per_byte > 0.0 and rng is not None:
                copy, count = corrupt_bytes(data, faults.corrupt_per_byte, rng)
                corrupted += count
            heapq.heappush(self._queue, (now + delay, self._admitted, seq, copy))
            self._admitted += 1
        c.corrupted_bytes += corrupted
        return True, corrupted

    def pop_due(self, now: float) -> bytes | None:
        """The earliest packet whose delivery time is <= ``now`` (s), or ``None``."""
        if not self._queue or self._queue[0][0] > now:
            return None
        _, _, seq, data = heapq.heappop(self._queue)
        self.counters.delivered += 1
        if seq < self._last_seq_out:
            self.counters.reordered += 1
        else:
            self._last_seq_out = seq
        return data

    def next_due(self) -> float | None:
        """Clock time (s) at which the earliest pending packet is due, or ``None``."""
        return self._queue[0][0] if self._queue else None

    def __len__(self) -> int:
        return len(self._queue)


def wait_step(clock: Clock, channels: Sequence[FaultChannel], remaining: float) -> float:
    """Real seconds to wait before looking at the channels' queues again, at most ``remaining``.

    With ``time.monotonic`` this is exactly until the earliest pending packet is
    due; with another (simulated) clock, whose relation to real time is unknown,
    at most :data:`_POLL_STEP_S` while something is pending. With nothing pending:
    ``remaining``.
    """
    dues = [due for ch in channels if (due := ch.next_due()) is not None]
    if not dues:
        return remaining
    if clock is time.monotonic:
        return max(0.0, min(remaining, min(dues) - clock()))
    return min(remaining, _POLL_STEP_S)


def fault_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Two independent generators (send side, receive side) for the link faults of a run with ``seed``.

    They come from their own seed sequence (``[seed, "LINK"]``), so switching link
    faults on does not change the disturbances or sensor noise drawn from ``seed``.
    """
    tx, rx = np.random.SeedSequence([seed, _LINK_FAULT_STREAM]).spawn(2)
    return np.random.default_rng(tx), np.random.default_rng(rx)
