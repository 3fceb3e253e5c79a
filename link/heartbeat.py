"""HEARTBEAT: emit ours at 1 Hz, find the peer, notice when it goes quiet.

Sans-I/O: the runner passes ``now`` (seconds of any monotonic clock it owns; this
module never reads a clock) and sends what :meth:`HeartbeatSupervisor.poll` returns::

    hb = HeartbeatSupervisor(own=gcs_heartbeat())
    for msg in hb.poll(now):            # our HEARTBEAT when due
        transport.send(codec.encode(msg))
    for rx in codec.feed(data):
        hb.on_message(rx, now)
    for event in hb.events():           # PeerEvent(kind=FOUND/LOST/REGAINED, ...)
        ...

Defaults follow MAVSDK: 1 Hz heartbeat, peer lost after 3 s of silence.
"""

from __future__ import annotations

import enum
import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from link.errors import ConfigError
from link.messages import (
    Heartbeat,
    MavAutopilot,
    MavState,
    MavType,
    Received,
)

__all__ = [
    "HeartbeatSupervisor",
    "PeerEvent",
    "PeerEventKind",
    "gcs_heartbeat",
    "is_gcs_heartbeat",
    "is_vehicle_heartbeat",
]

logger = logging.getLogger(__name__)


def gcs_heartbeat() -> Heartbeat:
    """The HEARTBEAT a ground station sends: type GCS, autopilot INVALID, active."""
    return Heartbeat(
        type=int(MavType.GCS),
        autopilot=int(MavAutopilot.INVALID),
        base_mode=0,
        custom_mode=0,
        system_status=int(MavState.ACTIVE),
    )


def is_vehicle_heartbeat(rx: Received) -> bool:
    """True for a HEARTBEAT from a flight controller (not a GCS, radio or companion)."""
    m = rx.message
    return (
        isinstance(m, Heartbeat)
        and m.autopilot != MavAutopilot.INVALID
        and m.type not in (MavType.GCS, MavType.ONBOARD_CONTROLLER)
    )


def is_gcs_heartbeat(rx: Received) -> bool:
    """True for a HEARTBEAT from a ground station (what the simulator looks for)."""
    m = rx.message
    return isinstance(m, Heartbeat) and m.type == MavType.GCS


class PeerEventKind(enum.Enum):
    FOUND = "found"  # first heartbeat of the peer
    LOST = "lost"  # no heartbeat for longer than the timeout
    REGAINED = "regained"  # a heartbeat after LOST


@dataclass(frozen=True, slots=True)
class PeerEvent:
    """A change in the peer's presence.

    Attributes:
        kind: FOUND, LOST or REGAINED.
        sysid, compid: the peer.
        t: ``now`` at which it was detected, s.
        silence: seconds since the previous heartbeat (0 for FOUND).
    """

    kind: PeerEventKind
    sysid: int
    compid: int
    t: float
    silence: float


class HeartbeatSupervisor:
    """Our heartbeat out, the peer's heartbeat in.

    Args:
        own: the HEARTBEAT we send (change it later with :attr:`own`, e.g. the simulator
            updating base_mode when it arms).
        period: seconds between our heartbeats (default 1.0).
        timeout: seconds without a peer heartbeat before it counts as lost (default 3.0).
        accept: which heartbeats may be the peer; default :func:`is_vehicle_heartbeat`
            (the simulator passes :func:`is_gcs_heartbeat`).
        peer_sysid, peer_compid: lock onto this peer only; None takes the first
            accepted heartbeat's sender and then sticks to it.
        own_sysid: our system id; heartbeats carrying it (our own, echoed back by a
            broadcast UDP link) are never taken as the peer.
    """

    def __init__(
        self,
        own: Heartbeat | None = None,
        *,
        period: float = 1.0,
        timeout: float = 3.0,
        accept: Callable[[Received], bool] = is_vehicle_heartbeat,
        peer_sysid: int | None = None,
        peer_compid: int | None = None,
        own_sysid: int | None = None,
    ) -> None:
        if not period > 0.0:
            raise ConfigError(f"heartbeat period = {period}: expected a number > 0 (s)")
        if not timeout > 0.0:
            raise ConfigError(f"heartbeat timeout = {timeout}: expected a number > 0 (s)")
        self.own: Heartbeat = own if own is not None else gcs_heartbeat()
        self.period = period
        self.timeout = timeout
        self._accept = accept
        self._peer_sysid = peer_sysid
        self._peer_compid = peer_compid
        self._own_sysid = own_sysid
        self._next_send: float | None = None
        self._last_seen: float | None = None
        self._peer_heartbeat: Heartbeat | None = None
        self._connected = False
        self._found = False
        self._events: deque[PeerEvent] = deque()

    # ---------------------------------------------------------------- queries

    @property
    def peer(self) -> tuple[int, int] | None:
        """(sysid, compid) of the peer once found."""
        if self._found and self._peer_sysid is not None and self._peer_compid is not None:
            return (self._peer_sysid, self._peer_compid)
        return None

    @property
    def connected(self) -> bool:
        """True between FOUND/REGAINED and LOST."""
        return self._connected

    @property
    def peer_heartbeat(self) -> Heartbeat | None:
        """The latest HEARTBEAT of the peer."""
        return self._peer_heartbeat

    @property
    def last_seen(self) -> float | None:
        """``now`` of the latest peer heartbeat, s."""
        return self._last_seen

    def events(self) -> list[PeerEvent]:
        """Peer events since the last call, oldest first."""
        out = list(self._events)
        self._events.clear()
        return out

    # ------------------------------------------------------------------ input

    def poll(self, now: float) -> list[Heartbeat]:
        """Our HEARTBEAT if one is due at ``now`` (else []); also detects peer loss."""
        self._check_lost(now)
        out: list[Heartbeat] = []
        if self._next_send is None or now >= self._next_send:
            out.append(self.own)
            # Keep a steady 1 Hz grid, but after a stall (now far past the slot) do not
            # send a burst of catch-up heartbeats.
            nxt = (self._next_send if self._next_send is not None else now) + self.period
            self._next_send = nxt if nxt > now else now + self.period
        return out

    def on_message(self, rx: Received, now: float) -> None:
        """Feed every received frame; heartbeats of the peer refresh it."""
        if not isinstance(rx.message, Heartbeat):
            return
        if self._own_sysid is not None and rx.sysid == self._own_sysid:
            return
        if self._peer_sysid is not None and rx.sysid != self._peer_sysid:
            return
        if self._peer_compid is not None and rx.compid != self._peer_compid:
            return
        if not self._accept(rx):
            return
        silence = 0.0 if self._last_seen is None else now - self._last_seen
        self._peer_sysid, self._peer_compid = rx.sysid, rx.compid
        self._peer_heartbeat = rx.message
        self._last_seen = now
        if not self._found:
            self._found = True
            self._connected = True
            self._emit(PeerEventKind.FOUND, now, 0.0)
        elif not self._connected:
            self._connected = True
            self._emit(PeerEventKind.REGAINED, now, silence)

    # --------------------------------------------------------------- internal

    def _check_lost(self, now: float) -> None:
        if self._connected and self._last_seen is not None:
            silence = now - self._last_seen
            if silence > self.timeout:
                self._connected = False
                self._emit(PeerEventKind.LOST, now, silence)

    def _emit(self, kind: PeerEventKind, now: float, silence: float) -> None:
        assert self._peer_sysid is not None and self._peer_compid is not None
        event = PeerEvent(kind, self._peer_sysid, self._peer_compid, now, silence)
        level = logging.WARNING if kind is PeerEventKind.LOST else logging.INFO
        logger.log(
            level,
            "peer %d/%d %s (silence %.2f s)",
            event.sysid,
            event.compid,
            kind.value,
            silence,
        )
        self._events.append(event)
