"""When the next SET_ATTITUDE_TARGET is due, and whether the stream is healthy.

Sans-I/O: the runner asks :meth:`SetpointStreamer.poll` with its clock's ``now`` and
sends a setpoint when it answers True. Slots lie on a fixed grid ``t0 + k / rate`` so
the rate does not drift with loop jitter; slots missed during a stall are skipped (and
counted), never sent as a burst.

Why the health check matters: PX4 accepts OFFBOARD only after setpoints have streamed at
>= 2 Hz for more than about 1 s, and fails safe after COM_OF_LOSS_T (1 s by default)
without one; ArduPilot GUIDED_NOGPS times out after GUID_TIMEOUT (3 s).
"""

from __future__ import annotations

import math

from link.errors import ConfigError

__all__ = ["SetpointStreamer"]


class SetpointStreamer:
    """Schedules setpoints at ``rate_hz``.

    Args:
        rate_hz: setpoint rate, Hz (e.g. 100 for the paper's position loop, MAVSDK uses 20).
        min_rate_hz: slowest rate that still counts as "streaming" (PX4: 2 Hz).
        min_duration: seconds of continuous streaming before :meth:`ready_for_offboard`.
    """

    def __init__(
        self, rate_hz: float, *, min_rate_hz: float = 2.0, min_duration: float = 1.0
    ) -> None:
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ConfigError(f"setpoint rate_hz = {rate_hz}: expected a finite number > 0 (Hz)")
        if not min_rate_hz > 0.0:
            raise ConfigError(f"setpoint min_rate_hz = {min_rate_hz}: expected a number > 0 (Hz)")
        self.rate_hz = rate_hz
        self.period = 1.0 / rate_hz
        self._max_gap = 1.0 / min_rate_hz
        self._min_duration = min_duration
        self._t0: float | None = None
        self._k = 0
        self._last_sent: float | None = None
        self._stream_start: float | None = None
        self.sent = 0
        self.missed = 0

    @property
    def next_due(self) -> float | None:
        """``now`` at or after which the next setpoint is due (None before the first poll)."""
        return None if self._t0 is None else self._t0 + self._k * self.period

    @property
    def last_sent(self) -> float | None:
        return self._last_sent

    def poll(self, now: float) -> bool:
        """True if a setpoint should be sent at ``now`` (and books it as sent)."""
        if self._t0 is None:
            self._t0 = now
            self._k = 0
        due = self._t0 + self._k * self.period
        if now < due:
            return False
        # The next slot strictly after now; every slot in between is missed.
        k_next = math.floor((now - self._t0) * self.rate_hz) + 1
        # Guard against floating-point rounding putting the slot at or before now.
        while self._t0 + k_next * self.period <= now:
            k_next += 1
        self.missed += max(0, k_next - self._k - 1)
        self._k = k_next
        if self._last_sent is None or now - self._last_sent > self._max_gap:
            self._stream_start = now
        self._last_sent = now
        self.sent += 1
        return True

    def stop(self) -> None:
        """Forget the schedule; the next :meth:`poll` starts a new stream."""
        self._t0 = None
        self._k = 0
        self._last_sent = None
        self._stream_start = None

    def streaming_for(self, now: float) -> float:
        """Seconds the stream has run without a gap longer than 1 / min_rate_hz (0 if not)."""
        if self._stream_start is None or self._last_sent is None:
            return 0.0
        if now - self._last_sent > self._max_gap:
            return 0.0
        return now - self._stream_start

    def ready_for_offboard(self, now: float) -> bool:
        """True once setpoints have streamed continuously for more than ``min_duration``."""
        return self.streaming_for(now) > self._min_duration
