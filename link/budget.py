"""Serial link budget: will the configured message rates fit the baud rate?

A UART at ``baud`` with 8N1 framing moves ``baud / 10`` bytes per second per direction
(start + 8 data + stop bits). Each MAVLink 2 frame costs its header and CRC (12 bytes)
plus its payload, plus 13 bytes when signed; :func:`link.codec.frame_length` takes the
lengths from the pinned dialect, worst case (no trailing-zero truncation).

The point is to tell the user *before* flying: at 57600 baud, 100 Hz of 51-byte
SET_ATTITUDE_TARGET frames is 5.1 kB/s of 5.76 kB/s, 88.5 %, over the default 80 % margin.

``half_duplex=True`` sums both directions against one capacity: SiK-style radios share
one air channel between both ends (time-division), so up- and downlink compete.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from link.codec import frame_length, message_name
from link.errors import ConfigError

__all__ = [
    "STANDARD_BAUDS",
    "DirectionBudget",
    "LinkBudget",
    "Stream",
    "StreamLoad",
    "link_budget",
]

#: Common UART / radio air rates, baud.
STANDARD_BAUDS: tuple[int, ...] = (
    9600,
    19200,
    38400,
    57600,
    115200,
    230400,
    460800,
    921600,
    1500000,
    3000000,
)


@dataclass(frozen=True, slots=True)
class Stream:
    """A message sent periodically: MAVLink message id and rate, Hz."""

    msg_id: int
    rate_hz: float


@dataclass(frozen=True, slots=True)
class StreamLoad:
    """One stream's share: frame length (bytes) and load (bytes/s)."""

    name: str
    msg_id: int
    rate_hz: float
    frame_bytes: int
    bytes_per_s: float


@dataclass(frozen=True, slots=True)
class DirectionBudget:
    """Load of one direction.

    Attributes:
        streams: each stream's load, largest first.
        bytes_per_s: total, bytes/s.
        utilisation: bytes_per_s / capacity (1.0 = saturated).
    """

    streams: tuple[StreamLoad, ...]
    bytes_per_s: float
    utilisation: float


@dataclass(frozen=True, slots=True)
class LinkBudget:
    """The verdict for a link.

    Attributes:
        baud: line rate, bit/s.
        capacity_bytes_per_s: baud / 10 (8N1), per direction.
        uplink, downlink: ground -> vehicle and vehicle -> ground loads.
        signed: whether frames carry the 13-byte signature.
        margin: highest acceptable utilisation (default 0.8).
        half_duplex: both directions share the capacity.
        fits: every direction (or the sum, half duplex) is within the margin.
        min_standard_baud: smallest :data:`STANDARD_BAUDS` entry that would fit, or None.
        message: a human summary.
    """

    baud: int
    capacity_bytes_per_s: float
    uplink: DirectionBudget
    downlink: DirectionBudget
    signed: bool
    margin: float
    half_duplex: bool
    fits: bool
    min_standard_baud: int | None
    message: str

    @property
    def utilisation(self) -> float:
        """The figure the verdict is based on: the worse direction, or the sum."""
        if self.half_duplex:
            return self.uplink.utilisation + self.downlink.utilisation
        return max(self.uplink.utilisation, self.downlink.utilisation)


def _streams(streams: Sequence[Stream | tuple[int, float]]) -> list[Stream]:
    out: list[Stream] = []
    for s in streams:
        st = s if isinstance(s, Stream) else Stream(int(s[0]), float(s[1]))
        if not (st.rate_hz >= 0.0 and math.isfinite(st.rate_hz)):
            raise ConfigError(
                f"{message_name(st.msg_id)} rate = {st.rate_hz}: expected a number >= 0 (Hz)"
            )
        out.append(st)
    return out


def _direction(streams: list[Stream], signed: bool, capacity: float) -> DirectionBudget:
    loads = []
    for s in streams:
        n = frame_length(s.msg_id, signed=signed)
        loads.append(StreamLoad(message_name(s.msg_id), s.msg_id, s.rate_hz, n, n * s.rate_hz))
    loads.sort(key=lambda x: x.bytes_per_s, reverse=True)
    total = sum(x.bytes_per_s for x in loads)
    return DirectionBudget(tuple(loads), total, total / capacity)


def _kbs(x: float) -> str:
    return f"{x / 1000.0:.2f} kB/s"


def link_budget(
    baud: int,
    uplink: Sequence[Stream | tuple[int, float]],
    downlink: Sequence[Stream | tuple[int, float]] = (),
    *,
    signed: bool = False,
    margin: float = 0.8,
    half_duplex: bool = False,
) -> LinkBudget:
    """Bytes per second each way at the configured rates, and whether it fits.

    Args:
        baud: serial line rate, bit/s (8N1 assumed).
        uplink: ground -> vehicle streams, e.g. ``[(MsgId.SET_ATTITUDE_TARGET, 100.0), (MsgId.HEARTBEAT, 1.0)]``.
        downlink: vehicle -> ground streams.
        signed: add the 13-byte signature to every frame.
        margin: acceptable utilisation, 0 < margin <= 1 (default 0.8).
        half_duplex: directions share the capacity (SiK radios).
    """
    if not baud > 0:
        raise ConfigError(f"baud = {baud}: expected an integer > 0 (bit/s)")
    if not 0.0 < margin <= 1.0:
        raise ConfigError(f"margin = {margin}: expected a fraction in (0, 1]")
    up_streams = _streams(uplink)
    down_streams = _streams(downlink)
    capacity = baud / 10.0
    up = _direction(up_streams, signed, capacity)
    down = _direction(down_streams, signed, capacity)

    def util(u: DirectionBudget, d: DirectionBudget) -> float:
        return u.utilisation + d.utilisation if half_duplex else max(u.utilisation, d.utilisation)

    worst = util(up, down)
    fits = worst <= margin

    # The smallest standard rate that would do: load scales as 1 / baud.
    total_needed = (
        up.bytes_per_s + down.bytes_per_s if half_duplex else max(up.bytes_per_s, down.bytes_per_s)
    )
    min_baud = next((b for b in STANDARD_BAUDS if total_needed <= margin * b / 10.0), None)

    parts = []
    for label, d in (("uplink", up), ("downlink", down)):
        if not d.streams:
            continue
        top = d.streams[0]
        parts.append(
            f"{label} {_kbs(d.bytes_per_s)} of {_kbs(capacity)} ({100.0 * d.utilisation:.1f} %; "
            f"{top.name} at {top.rate_hz:g} Hz is {_kbs(top.bytes_per_s)})"
        )
    detail = "; ".join(parts) if parts else "no streams"
    mode = ", half duplex" if half_duplex else ""
    sig = ", signed" if signed else ""
    if fits:
        message = f"fits at {baud} baud{sig}{mode}: {detail}"
    else:
        advice = (
            f" Use at least {min_baud} baud or lower the rates."
            if min_baud is not None and min_baud > baud
            else " Lower the rates."
        )
        message = (
            f"does NOT fit at {baud} baud{sig}{mode} with a {100.0 * margin:.0f} % margin: "
            f"{detail}.{advice}"
        )
    return LinkBudget(
        baud=baud,
        capacity_bytes_per_s=capacity,
        uplink=up,
        downlink=down,
        signed=signed,
        margin=margin,
        half_duplex=half_duplex,
        fits=fits,
        min_standard_baud=min_baud,
        message=message,
    )
