"""TIMESYNC (111): estimate the offset between our clock and the peer's, both roles.

As requester we send ``TIMESYNC(tc1=0, ts1=now_ns)``; the peer answers
``TIMESYNC(tc1=its_now_ns, ts1=<our ts1>)``. When the answer arrives at ``now_ns``::

    rtt    = now_ns - ts1
    offset = (2 * tc1 - ts1 - now_ns) / 2      # peer clock - our clock, ns

assuming the delay is the same both ways. As responder (the simulator; also the ground,
since PX4 sends its own requests) we answer every request from the peer.

The estimate is the offset of the sample with the smallest RTT among the last
``window`` samples: queueing only ever adds delay, so the fastest round trip is the least
asymmetric. Samples whose RTT exceeds ``rtt_threshold`` are flagged and counted but
still kept: over a slow radio every RTT is large, and PX4's habit of discarding them
(10 ms limit) would leave no estimate at all.

All times: ``now`` in seconds from the runner's clock, converted to integer ns.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

from link.errors import ConfigError
from link.messages import Received, Timesync

__all__ = ["TimeSync", "TimesyncCounters", "TimesyncSample", "timesync_offset_rtt"]

logger = logging.getLogger(__name__)


def _ns(t: float) -> int:
    return round(t * 1e9)


def timesync_offset_rtt(tc1: int, ts1: int, now_ns: int) -> tuple[float, int]:
    """(offset, rtt) in ns from an answer: offset = (2 tc1 - ts1 - now)/2, rtt = now - ts1."""
    return ((2 * tc1 - ts1 - now_ns) / 2.0, now_ns - ts1)


@dataclass(frozen=True, slots=True)
class TimesyncSample:
    """One completed exchange.

    Attributes:
        t: our ``now`` when the answer arrived, s.
        rtt_ns: round-trip time, ns.
        offset_ns: peer clock minus our clock, ns (this sample alone).
        over_threshold: RTT above the configured threshold (kept, but suspect).
    """

    t: float
    rtt_ns: int
    offset_ns: float
    over_threshold: bool


@dataclass(slots=True)
class TimesyncCounters:
    requests_sent: int = 0
    responses: int = 0
    over_threshold: int = 0
    unmatched: int = 0  # answers to no request of ours (another requester, or expired)
    invalid: int = 0  # negative RTT: our clock went backwards or a corrupt answer
    requests_answered: int = 0


class TimeSync:
    """TIMESYNC requester and responder.

    Args:
        own_sysid: our system id (our own requests echoed back are not answered).
        period: seconds between our requests (default 1.0; 28 bytes each).
        window: samples the minimum-RTT filter looks at (default 10).
        rtt_threshold: RTT in seconds above which a sample is flagged (default 0.1).
        request_expiry: seconds after which an unanswered request is forgotten.
        send_requests: False for a pure responder.
    """

    def __init__(
        self,
        *,
        own_sysid: int,
        period: float = 1.0,
        window: int = 10,
        rtt_threshold: float = 0.1,
        request_expiry: float = 10.0,
        send_requests: bool = True,
    ) -> None:
        if not period > 0.0:
            raise ConfigError(f"timesync period = {period}: expected a number > 0 (s)")
        if window < 1:
            raise ConfigError(f"timesync window = {window}: expected an integer >= 1")
        if not rtt_threshold > 0.0:
            raise ConfigError(
                f"timesync rtt_threshold = {rtt_threshold}: expected a number > 0 (s)"
            )
        self.own_sysid = own_sysid
        self.period = period
        self.rtt_threshold_ns = _ns(rtt_threshold)
        self.request_expiry_ns = _ns(request_expiry)
        self.send_requests = send_requests
        self.counters = TimesyncCounters()
        self._window: deque[TimesyncSample] = deque(maxlen=window)
        self._outstanding: dict[int, int] = {}  # ts1 -> ts1 (ns); kept for expiry
        self._next_request: float | None = None
        self._new: deque[TimesyncSample] = deque()

    # ---------------------------------------------------------------- results

    @property
    def best(self) -> TimesyncSample | None:
        """The minimum-RTT sample of the window."""
        if not self._window:
            return None
        return min(self._window, key=lambda s: s.rtt_ns)

    @property
    def offset_ns(self) -> float | None:
        """Peer clock minus our clock, ns (minimum-RTT filter), None before any answer."""
        b = self.best
        return None if b is None else b.offset_ns

    @property
    def rtt_ns(self) -> int | None:
        """RTT of the sample the estimate comes from, ns."""
        b = self.best
        return None if b is None else b.rtt_ns

    def recent_rtt_ns(self, n: int = 3) -> int | None:
        """Median RTT of the latest ``n`` samples (fewer while there are fewer), ns; None before any.

        What the link's delay is now, for supervision: the minimum-RTT filter answers how fast
        the link can be (for the offset), not how slow it has become; the median of a few keeps
        one late answer (a scheduling pause on either side) from counting.
        """
        if n < 1:
            raise ValueError(f"recent_rtt_ns(n={n}): expected a number of samples >= 1")
        latest = sorted(s.rtt_ns for s in list(self._window)[-n:])
        return latest[len(latest) // 2] if latest else None

    def to_peer_time(self, now: float) -> float | None:
        """Our ``now`` (s) expressed on the peer's clock, s; None before any answer."""
        off = self.offset_ns
        return None if off is None else now + off * 1e-9

    def samples(self) -> list[TimesyncSample]:
        """Samples completed since the last call (including flagged ones)."""
        out = list(self._new)
        self._new.clear()
        return out

    # ------------------------------------------------------------------ input

    def poll(self, now: float) -> list[Timesync]:
        """Our TIMESYNC request if one is due."""
        if not self.send_requests:
            return []
        if self._next_request is not None and now < self._next_request:
            return []
        self._next_request = now + self.period
        ts1 = _ns(now)
        # Forget requests that will never be answered so the table stays small.
        for k in [k for k in self._outstanding if ts1 - k > self.request_expiry_ns]:
            del self._outstanding[k]
        self._outstanding[ts1] = ts1
        self.counters.requests_sent += 1
        return [Timesync(tc1=0, ts1=ts1)]

    def on_message(self, rx: Received, now: float) -> list[Timesync]:
        """Feed every received frame; returns answers to the peer's requests."""
        m = rx.message
        if not isinstance(m, Timesync):
            return []
        now_ns = _ns(now)
        if m.tc1 == 0:
            if rx.sysid == self.own_sysid:
                return []  # our own request, echoed back by the link
            self.counters.requests_answered += 1
            return [Timesync(tc1=now_ns, ts1=m.ts1)]
        if self._outstanding.pop(m.ts1, None) is None:
            self.counters.unmatched += 1
            return []
        offset, rtt = timesync_offset_rtt(m.tc1, m.ts1, now_ns)
        if rtt < 0:
            self.counters.invalid += 1
            return []
        over = rtt > self.rtt_threshold_ns
        sample = TimesyncSample(t=now, rtt_ns=rtt, offset_ns=offset, over_threshold=over)
        self.counters.responses += 1
        if over:
            self.counters.over_threshold += 1
            logger.debug("timesync RTT %.1f ms above threshold", rtt / 1e6)
        self._window.append(sample)
        self._new.append(sample)
        return []
