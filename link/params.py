"""Reading and setting a vehicle's parameters (MAVLink parameter protocol), retried and confirmed.

Sans-I/O, ``now`` in seconds from the runner's monotonic clock, in the style of
:class:`link.commands.CommandSender`::

    client = ParamClient(target_system=1, target_component=1)
    client.read("GUID_OPTIONS", now)
    client.set("GUID_OPTIONS", 8, now, param_type=MAV_PARAM_TYPE_INT32)
    for msg in client.poll(now):              # first transmissions and retries
        transport.send(codec.encode(msg))
    for rx in codec.feed(data):
        client.on_message(rx, now)
    for result in client.results():           # ParamResult("GUID_OPTIONS", CONFIRMED, 8.0, ...)
        ...

Protocol (https://mavlink.io/en/services/parameter.html):

* a read sends PARAM_REQUEST_READ by name; a PARAM_VALUE from the target with that name
  answers it (status VALUE);
* a set sends PARAM_SET; it is CONFIRMED only by a PARAM_VALUE echoing the new value, compared
  as the parameter's type stores it (integers exactly, REAL32 to float32 precision). A
  PARAM_VALUE with another value (the vehicle kept the old one, or a stale answer) does not
  confirm: the set is retried, and when the tries are used up it ends MISMATCH with the value
  the vehicle holds;
* a try with no answer within ``timeout`` is resent, up to ``tries`` transmissions in all;
  then the request ends TIMED_OUT ("the vehicle did not answer");
* integer parameters travel as a float: cast (ArduPilot, the default) or bit for bit in the
  float's bytes (PX4, ``bytewise=True``).

One request per parameter name at a time (an answer names only the parameter).
"""

from __future__ import annotations

import enum
import logging
import math
import struct
from collections import deque
from dataclasses import dataclass

from link.errors import ConfigError, ProtocolError
from link.messages import Message, ParamRequestRead, ParamSet, ParamValue, Received

__all__ = [
    "MAV_PARAM_TYPE_INT8",
    "MAV_PARAM_TYPE_INT16",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
    "ParamClient",
    "ParamResult",
    "ParamStatus",
]

logger = logging.getLogger(__name__)

MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_UINT16 = 3
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INTEGER_FORMATS = {MAV_PARAM_TYPE_UINT8: "<I", MAV_PARAM_TYPE_INT8: "<i", MAV_PARAM_TYPE_UINT16: "<I",
                    MAV_PARAM_TYPE_INT16: "<i", MAV_PARAM_TYPE_UINT32: "<I", MAV_PARAM_TYPE_INT32: "<i"}
#: parameter names are at most this many ASCII characters
MAX_NAME_LENGTH = 16


class ParamStatus(enum.Enum):
    VALUE = "value"  # a read answered
    CONFIRMED = "confirmed"  # a set echoed with the new value
    MISMATCH = "mismatch"  # a set answered, but never with the new value (refused or out of range)
    TIMED_OUT = "timed_out"  # no answer after all tries


@dataclass(frozen=True, slots=True)
class ParamResult:
    """The end of one read or set.

    Attributes:
        name: the parameter.
        status: see :class:`ParamStatus`.
        value: the value the vehicle reported last (decoded for its type), None if it never answered.
        requested: the value a set asked for (None for a read).
        param_type: MAV_PARAM_TYPE the vehicle reported (or the set's), None if unknown.
        transmissions: how many times the request went out.
        t: ``now`` when decided, s.
        detail: one line for logs and the user.
    """

    name: str
    status: ParamStatus
    value: float | None
    requested: float | None
    param_type: int | None
    transmissions: int
    t: float
    detail: str

    @property
    def ok(self) -> bool:
        return self.status in (ParamStatus.VALUE, ParamStatus.CONFIRMED)


@dataclass(slots=True)
class _Request:
    name: str
    requested: float | None          # None: a read
    param_type: int | None
    transmissions: int = 0
    deadline: float = -math.inf      # the first poll sends it
    seen: float | None = None
    seen_type: int | None = None


def _float32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


class ParamClient:
    """Reads and sets parameters of one vehicle (see the module docstring).

    Args:
        target_system, target_component: the vehicle (answers from other senders are ignored;
            component 0 accepts any).
        timeout: seconds to wait for an answer per transmission.
        tries: transmissions in all, including the first.
        bytewise: integers are carried bit for bit in the float (PX4) instead of cast (ArduPilot).
    """

    def __init__(self, *, target_system: int, target_component: int = 1, timeout: float = 1.0,
                 tries: int = 3, bytewise: bool = False) -> None:
        if not timeout > 0.0:
            raise ConfigError(f"parameter timeout = {timeout}: expected a number > 0 (s)")
        if tries < 1:
            raise ConfigError(f"parameter tries = {tries}: expected an integer >= 1")
        self.target_system = target_system
        self.target_component = target_component
        self.timeout = timeout
        self.tries = tries
        self.bytewise = bytewise
        self._pending: dict[str, _Request] = {}
        self._results: deque[ParamResult] = deque()

    @property
    def busy(self) -> bool:
        """True while any request waits for its answer."""
        return bool(self._pending)

    def read(self, name: str, now: float) -> None:
        """Ask for ``name``'s value; it goes out at the next :meth:`poll`."""
        self._submit(_Request(self._checked(name), None, None), now)

    def set(self, name: str, value: float, now: float, *, param_type: int = MAV_PARAM_TYPE_REAL32) -> None:
        """Set ``name`` to ``value`` (of MAV_PARAM_TYPE ``param_type``); confirmed by its echo."""
        if not math.isfinite(value):
            raise ConfigError(f"parameter {name} = {value!r}: expected a finite number")
        if param_type in _INTEGER_FORMATS and value != round(value):
            raise ConfigError(f"parameter {name} = {value!r}: expected an integer (type {param_type})")
        self._submit(_Request(self._checked(name), float(value), param_type), now)

    def poll(self, now: float) -> list[Message]:
        """The requests to transmit at ``now`` (first tries and retries); also decides timeouts."""
        out: list[Message] = []
        for name, r in list(self._pending.items()):
            if now < r.deadline:
                continue
            if r.transmissions >= self.tries:
                del self._pending[name]
                self._finish(r, now)
                continue
            r.transmissions += 1
            r.deadline = now + self.timeout
            if r.transmissions > 1:
                logger.info("no answer for parameter %s, retry %d of %d", name, r.transmissions - 1, self.tries - 1)
            out.append(self._message(r))
        return out

    def on_message(self, rx: Received, now: float) -> None:
        """Feed every received frame; PARAM_VALUEs of the target answer the requests."""
        m = rx.message
        if not isinstance(m, ParamValue) or rx.sysid != self.target_system:
            return
        if self.target_component not in (0, rx.compid):
            return
        r = self._pending.get(m.param_id)
        if r is None:
            return
        r.seen = self._decode(m.value, m.param_type)
        r.seen_type = m.param_type
        if r.requested is None or self._same(r.requested, r.seen, m.param_type):
            del self._pending[m.param_id]
            self._finish(r, now)
        else:
            logger.info("parameter %s: vehicle reports %g, not the %g set", m.param_id, r.seen, r.requested)

    def results(self) -> list[ParamResult]:
        """Finished requests since the last call, oldest first."""
        out = list(self._results)
        self._results.clear()
        return out

    # ------------------------------------------------------------------ internal
    @staticmethod
    def _checked(name: str) -> str:
        if not name or len(name) > MAX_NAME_LENGTH or not name.isascii():
            raise ConfigError(f"parameter name {name!r}: expected 1 to {MAX_NAME_LENGTH} ASCII characters")
        return name

    def _submit(self, r: _Request, now: float) -> None:
        if r.name in self._pending:
            raise ProtocolError(f"parameter {r.name}: a request is still waiting for the vehicle")
        self._pending[r.name] = r
        logger.debug("parameter %s: %s at %.3f", r.name, "read" if r.requested is None else f"set {r.requested:g}", now)

    def _message(self, r: _Request) -> Message:
        if r.requested is None:
            return ParamRequestRead(self.target_system, self.target_component, r.name, -1)
        ptype = r.param_type if r.param_type is not None else MAV_PARAM_TYPE_REAL32
        return ParamSet(self.target_system, self.target_component, r.name, self._encode(r.requested, ptype), ptype)

    def _encode(self, value: float, param_type: int) -> float:
        fmt = _INTEGER_FORMATS.get(param_type)
        if fmt is None or not self.bytewise:
            return value
        return float(struct.unpack("<f", struct.pack(fmt, int(value)))[0])

    def _decode(self, wire: float, param_type: int) -> float:
        fmt = _INTEGER_FORMATS.get(param_type)
        if fmt is None or not self.bytewise:
            return wire
        return float(struct.unpack(fmt, struct.pack("<f", wire))[0])

    @staticmethod
    def _same(requested: float, seen: float, param_type: int) -> bool:
        """Equal as the vehicle stores it: integers exactly (after rounding), REAL32 as float32."""
        if param_type in _INTEGER_FORMATS:
            return round(requested) == round(seen)
        return _float32(requested) == _float32(seen)

    def _finish(self, r: _Request, now: float) -> None:
        if r.seen is None:
            status = ParamStatus.TIMED_OUT
            detail = (f"parameter {r.name}: the vehicle did not answer "
                      f"({r.transmissions} tries, {self.timeout:g} s each)")
        elif r.requested is None:
            status, detail = ParamStatus.VALUE, f"parameter {r.name} = {r.seen:g}"
        elif self._same(r.requested, r.seen, r.seen_type if r.seen_type is not None else MAV_PARAM_TYPE_REAL32):
            status, detail = ParamStatus.CONFIRMED, f"parameter {r.name} set to {r.seen:g} (confirmed)"
        else:
            status = ParamStatus.MISMATCH
            detail = f"parameter {r.name}: set to {r.requested:g} but the vehicle holds {r.seen:g}"
        level = logging.INFO if status in (ParamStatus.VALUE, ParamStatus.CONFIRMED) else logging.WARNING
        logger.log(level, "%s", detail)
        self._results.append(ParamResult(r.name, status, r.seen, r.requested,
                                         r.seen_type if r.seen_type is not None else r.param_type,
                                         r.transmissions, now, detail))
