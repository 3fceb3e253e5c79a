"""Byte transports behind one small interface (serial, UDP, TCP, in-process loopback).

A :class:`Transport` moves raw bytes; MAVLink framing is done elsewhere. The
shape follows python-can's ``BusABC`` and its virtual bus: every concrete link
(:class:`UdpIn`, :class:`UdpOut`, :class:`TcpClient`, :class:`TcpServer`,
:class:`SerialTransport`) and the in-process :func:`loopback_pair` offer the
same five operations, so the MAVLink layer and the tests do not care which one
they hold::

    with open_transport("udpin:0.0.0.0:14550") as link:
        link.send(frame)                 # bytes
        data = link.recv(timeout=0.02)   # seconds; b"" if nothing arrived

Contract shared by all transports
---------------------------------

* ``send(data)`` hands ``data`` to the link in one piece (one datagram for
  UDP). It raises :class:`~link.errors.LinkError` if the transport is closed
  or the link is dead. Where there is nobody to send to yet (``udpin`` before
  the first datagram, ``tcpin`` before a client) the packet is *dropped and
  counted* in ``stats.dropped`` rather than raising; transient UDP errors
  (socket buffer full, ICMP "port unreachable" echoes) are counted in
  ``stats.send_errors`` and ``stats.dropped``. Other UDP send errors (network
  unreachable, datagram too large) raise :class:`LinkError` but leave the
  socket usable: UDP has no connection to lose. Sending ``b""`` does nothing.
* ``recv(timeout)`` returns the bytes available now, waiting at most
  ``timeout`` seconds (``0`` = poll) and returning ``b""`` if none came. A
  datagram transport (UDP, loopback) returns at most one datagram per call, so
  a truncated datagram cannot swallow the start of the next; call again with
  ``timeout=0`` to drain. A stream transport (TCP, serial) returns whatever
  is buffered, up to 64 KiB (TCP) or 4 KiB (serial). ``recv`` raises
  :class:`LinkError` when the link is dead: TCP peer closed or reset, serial
  device gone (pty master closed, USB adapter unplugged). It never turns a
  dead device into an endless stream of ``b""``.
* Once a transport has reported a dead link, every later ``send``/``recv``
  raises the same :class:`LinkError`. :class:`TcpServer` is the exception:
  a lost client is reported once and the server goes back to waiting.
* ``close()`` is idempotent; ``send``/``recv`` after it raise
  :class:`LinkError`. Transports are context managers.
* ``fileno()`` gives a descriptor for ``select``-style runners, or ``None``
  (loopback, ``loop://``, fault wrappers that can hold packets - delay,
  jitter, reordering, duplication: poll with a timeout instead).
  :class:`TcpServer`'s descriptor changes when a client connects; ask again
  before each ``select``.
* ``stats`` (:class:`TransportStats`) counts bytes and packets. Invariant:
  ``packets_sent + dropped_tx`` equals the number of non-empty ``send``
  calls that returned normally.
* Transports are not thread-safe, except that the two ends of a
  :func:`loopback_pair` may be used from two different threads.

Fault injection
---------------

:class:`FaultConfig` (independent and Gilbert-Elliott burst loss, delay with
uniform or normal jitter, reordering, duplication, per-byte corruption, link
cuts; the semantics are in :mod:`link.faults`, which holds the fault model and
whose public names are re-exported here) drives both the in-process
:func:`loopback_pair` and :class:`FaultyTransport`, a wrapper that applies the
same faults, both ways, around any other transport (e.g. a real UDP link
between two processes). Randomness comes only from a ``random.Random`` or
``numpy.random.Generator`` the caller seeds; time comes from an injectable
clock (``time.monotonic`` by default), so tests and the simulated vehicle can
run on simulated time. ``fault_stats`` on both counts what each fault did.

Connection strings are parsed by :mod:`link.connection_string`;
:func:`open_transport` opens one.
"""

from __future__ import annotations

from link.connection_string import (
    DEFAULT_BAUD,
    ConnectionSpec,
    parse_connection_string,
)
from link.errors import LinkError
from link.faults import (
    Clock,
    FaultConfig,
    FaultConfigError,
    FaultCounters,
    LinkFaultStats,
    Rng,
)
from link.transports.base import Transport, TransportStats
from link.transports.loopback import FaultyTransport, LoopbackPair, LoopbackTransport, loopback_pair
from link.transports.serial_port import SerialTransport
from link.transports.tcp import TcpClient, TcpServer
from link.transports.udp import UdpIn, UdpOut

__all__ = [
    "Clock",
    "FaultConfig",
    "FaultConfigError",
    "FaultCounters",
    "FaultyTransport",
    "LinkFaultStats",
    "LoopbackPair",
    "LoopbackTransport",
    "Rng",
    "SerialTransport",
    "TcpClient",
    "TcpServer",
    "Transport",
    "TransportStats",
    "UdpIn",
    "UdpOut",
    "loopback_pair",
    "open_spec",
    "open_transport",
]


def open_spec(spec: ConnectionSpec, *, baud: int | None = None) -> Transport:
    """Open the transport a parsed :class:`ConnectionSpec` describes.

    Args:
        spec: The parsed connection string.
        baud: Serial baud rate in bit/s when the string has none (ignored for
            network kinds); :data:`~link.connection_string.DEFAULT_BAUD` if
            neither gives one.

    Raises:
        LinkError: The link cannot be opened, or ``baud`` contradicts the
            baud rate written in the string.
    """
    if spec.kind == "serial":
        path = spec.path or ""
        if spec.baud is not None and baud is not None and baud != spec.baud:
            raise LinkError(
                f"{spec.canonical()}: baud rate {spec.baud} in the connection string "
                f"contradicts baud={baud}; give it once"
            )
        rate = spec.baud if spec.baud is not None else (baud if baud is not None else DEFAULT_BAUD)
        return SerialTransport(path, rate)
    host = spec.host or ""
    port = spec.port if spec.port is not None else 0
    if spec.kind == "udpin":
        return UdpIn(host, port)
    if spec.kind == "udpout":
        return UdpOut(host, port)
    if spec.kind == "tcp":
        return TcpClient(host, port)
    return TcpServer(host, port)


def open_transport(conn: str, *, baud: int | None = None) -> Transport:
    """Parse a connection string and open its transport.

    See :mod:`link.connection_string` for every accepted form, e.g.
    ``udpin:0.0.0.0:14550``, ``tcp:127.0.0.1:5760``, ``/dev/ttyUSB0:57600``,
    ``loop://``.

    Args:
        conn: The connection string.
        baud: Serial baud rate in bit/s if the string has none (e.g. from
            ``--baud``); ignored for network links.

    Raises:
        LinkError: Bad string (the message lists the accepted forms), address
            in use, unreachable peer, missing device, ...
    """
    return open_spec(parse_connection_string(conn), baud=baud)
