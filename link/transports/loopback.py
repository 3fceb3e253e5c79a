"""The in-process loopback (:func:`loopback_pair`) and the fault wrapper around any
transport (:class:`FaultyTransport`); the fault model itself is in :mod:`link.faults`.
The contract is in :mod:`link.transport`.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import NamedTuple

from link.faults import (
    NO_FAULTS,
    Clock,
    FaultChannel,
    FaultConfig,
    LinkFaultStats,
    Rng,
    wait_step,
)
from link.transports.base import (
    Transport,
)

_log = logging.getLogger("link.transport")


class _Pipe:
    """One direction of a loopback pair."""

    def __init__(self, channel: FaultChannel) -> None:
        self.channel = channel
        self.writer_closed = False
        self.reader_closed = False


class LoopbackTransport(Transport):
    """One end of an in-process link made by :func:`loopback_pair`.

    Datagram semantics: each ``send`` on one end is one ``recv`` result on the
    other (unless lost; twice if duplicated). Closing one end makes the other
    end's :meth:`send` raise :class:`LinkError` and its :meth:`recv` raise once
    the packets already in flight have been delivered, like a TCP peer closing.

    With a simulated clock, ``recv(timeout)`` still waits ``timeout`` *real*
    seconds at most; use ``timeout=0`` and advance the clock instead.
    """

    def __init__(
        self,
        description: str,
        tx: _Pipe,
        rx: _Pipe,
        cond: threading.Condition,
        clock: Clock,
    ) -> None:
        super().__init__(description)
        self._tx = tx
        self._rx = rx
        self._cond = cond
        self._clock = clock

    @property
    def fault_stats(self) -> LinkFaultStats:
        """Fault counters: ``tx`` of the packets this end sent, ``rx`` of those sent to it (live objects)."""
        return LinkFaultStats(tx=self._tx.channel.counters, rx=self._rx.channel.counters)

    def fileno(self) -> int | None:
        """Always ``None``: an in-process queue cannot be ``select``-ed."""
        return None

    def _send(self, data: bytes) -> bool:
        with self._cond:
            if self._tx.reader_closed:
                raise self._die("loopback peer closed")
            kept, corrupted = self._tx.channel.push(bytes(data), self._clock())
            self.stats.corrupted_bytes += corrupted
            if kept:
                self._cond.notify_all()
        return kept

    def _recv(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                data = self._rx.channel.pop_due(self._clock())
                if data is not None:
                    return data
                if self._rx.writer_closed and not len(self._rx.channel):
                    raise self._die("loopback peer closed")
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return b""
                self._cond.wait(wait_step(self._clock, (self._rx.channel,), remaining))

    def _close(self) -> None:
        with self._cond:
            self._tx.writer_closed = True
            self._rx.reader_closed = True
            self._cond.notify_all()


class LoopbackPair(NamedTuple):
    """The two ends returned by :func:`loopback_pair` (unpack as ``a, b``)."""

    a: LoopbackTransport
    b: LoopbackTransport


def loopback_pair(
    faults: FaultConfig | None = None,
    *,
    faults_b_to_a: FaultConfig | None = None,
    rng: Rng | None = None,
    rng_b_to_a: Rng | None = None,
    clock: Clock = time.monotonic,
    epoch: float | None = None,
    name: str = "loopback",
) -> LoopbackPair:
    """Make two connected in-process transports: what ``a`` sends ``b`` receives, and back.

    Args:
        faults: Faults on the a -> b direction, and on b -> a unless
            ``faults_b_to_a`` is given. ``None`` = a perfect link.
        faults_b_to_a: Faults on the b -> a direction (``None`` = same as ``faults``).
        rng: Seeded ``random.Random`` or ``numpy.random.Generator``; required
            when a fault draws random numbers (:attr:`FaultConfig.needs_rng`).
            Never the global RNG.
        rng_b_to_a: Generator of the b -> a direction (``None`` = share ``rng``).
        clock: Time source in seconds for delays and cuts (``time.monotonic`` by
            default; pass a simulated clock in tests).
        epoch: Clock time the cut windows count from (``None`` = ``clock()`` now).
        name: Prefix of the two descriptions (``"<name>:a"``, ``"<name>:b"``).

    Lost packets count in the *sender's* ``stats.dropped``; corrupted bytes in
    the sender's ``stats.corrupted_bytes``; every fault in
    :attr:`LoopbackTransport.fault_stats`.

    Raises:
        LinkError: Random faults were requested without an ``rng``.
    """
    a_to_b = faults if faults is not None else NO_FAULTS
    b_to_a = faults_b_to_a if faults_b_to_a is not None else a_to_b
    start = clock() if epoch is None else epoch
    cond = threading.Condition()
    pipe_ab = _Pipe(FaultChannel(a_to_b, rng, epoch=start))
    pipe_ba = _Pipe(FaultChannel(b_to_a, rng_b_to_a if rng_b_to_a is not None else rng, epoch=start))
    a = LoopbackTransport(f"{name}:a", tx=pipe_ab, rx=pipe_ba, cond=cond, clock=clock)
    b = LoopbackTransport(f"{name}:b", tx=pipe_ba, rx=pipe_ab, cond=cond, clock=clock)
    return LoopbackPair(a, b)


class FaultyTransport(Transport):
    """Wrap any transport and inject :class:`FaultConfig` faults in both directions.

    Outgoing packets are dropped / corrupted / duplicated before they reach
    ``inner``; delayed ones are held and handed to ``inner`` by a later
    :meth:`send` or :meth:`recv` once due (so keep calling :meth:`recv`).
    Incoming chunks from ``inner`` get the receive-side faults; each inner
    ``recv`` result counts as one packet. So one wrapper on one end (e.g. the
    simulated vehicle's UDP socket) degrades the link both ways, between two
    processes. Counters in :attr:`stats` are this wrapper's view;
    ``inner.stats`` keeps the real link's; :attr:`fault_stats` says what each
    fault did. Closing the wrapper closes ``inner``.

    ``recv(timeout)`` returns as soon as a packet is due: with the default
    ``time.monotonic`` clock it sleeps (on ``inner``) exactly until the next
    delayed packet is due; with a simulated clock it re-reads that clock every
    millisecond while a packet is pending (see :mod:`link.faults`).

    Args:
        inner: The transport to wrap (it is owned from now on).
        faults: Faults on sends, and on receives unless ``rx_faults`` is given.
        rng: Seeded ``random.Random`` or ``numpy.random.Generator``; required
            when a fault draws random numbers.
        clock: Time source in seconds for delays and cuts.
        rx_faults: Faults on receives (``None`` = same as ``faults``; pass
            ``FaultConfig()`` for a clean receive side).
        rx_rng: Generator of the receive side (``None`` = share ``rng``).
        epoch: Clock time the cut windows count from (``None`` = ``clock()`` now).

    Raises:
        LinkError: Random faults were requested without an ``rng``.
    """

    _MAX_DRAIN = 64  # inner chunks pulled per recv call, so a flood cannot stall us

    def __init__(
        self,
        inner: Transport,
        faults: FaultConfig,
        rng: Rng | None = None,
        clock: Clock = time.monotonic,
        *,
        rx_faults: FaultConfig | None = None,
        rx_rng: Rng | None = None,
        epoch: float | None = None,
    ) -> None:
        super().__init__(f"{inner.description} (with faults)")
        self.inner = inner
        self._clock = clock
        start = clock() if epoch is None else epoch
        self._tx = FaultChannel(faults, rng, epoch=start)
        self._rx = FaultChannel(rx_faults if rx_faults is not None else faults,
                                rx_rng if rx_rng is not None else rng, epoch=start)

    @property
    def faults(self) -> FaultConfig:
        """The send-side faults."""
        return self._tx.faults

    @property
    def rx_faults(self) -> FaultConfig:
        """The receive-side faults."""
        return self._rx.faults

    @property
    def fault_stats(self) -> LinkFaultStats:
        """Fault counters of the send (``tx``) and receive (``rx``) sides (live objects)."""
        return LinkFaultStats(tx=self._tx.counters, rx=self._rx.counters)

    def fileno(self) -> int | None:
        """``inner.fileno()`` unless packets can be held (delay, jitter, reordering,
        duplication): then ``None``, poll with a timeout instead."""
        if self._tx.faults.holds_packets or self._rx.faults.holds_packets:
            return None
        return self.inner.fileno()

    def _flush_tx(self) -> None:
        now = self._clock()
        while (data := self._tx.pop_due(now)) is not None:
            self.inner.send(data)

    def _send(self, data: bytes) -> bool:
        kept, corrupted = self._tx.push(data, self._clock())
        self.stats.corrupted_bytes += corrupted
        self._flush_tx()
        return kept

    def _admit(self, chunk: bytes) -> None:
        kept, corrupted = self._rx.push(chunk, self._clock())
        self.stats.corrupted_bytes += corrupted
        if not kept:
            self.stats.dropped += 1

    def _recv(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            self._flush_tx()
            for _ in range(self._MAX_DRAIN):
                chunk = self.inner.recv(0.0)
                if not chunk:
                    break
                self._admit(chunk)
            data = self._rx.pop_due(self._clock())
            if data is not None:
                return data
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return b""
            chunk = self.inner.recv(wait_step(self._clock, (self._rx, self._tx), remaining))
            if chunk:
                self._admit(chunk)

    def _close(self) -> None:
        self.inner.close()
