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
  UDP). It raises :class:`~quadii.errors.LinkError` if the transport is closed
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

import errno
import logging
import math
import os
import select
import socket
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass
from types import TracebackType
from typing import NamedTuple, TypeVar

import serial

from link.connection_string import (
    DEFAULT_BAUD,
    ConnectionSpec,
    parse_connection_string,
)
from link.errors import LinkError
from link.faults import (
    NO_FAULTS,
    Clock,
    FaultChannel,
    FaultConfig,
    FaultConfigError,
    FaultCounters,
    LinkFaultStats,
    Rng,
    wait_step,
)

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

_log = logging.getLogger(__name__)

_T = TypeVar("_T", bound="Transport")

_UDP_MAX_DATAGRAM = 65535  # bytes
_TCP_READ_CHUNK = 65536  # bytes
_SERIAL_READ_CHUNK = 4096  # bytes
_POLL_STEP_S = 0.001  # seconds; polling period where no descriptor can be waited on
_MAX_TIMEOUT_S = 1e6  # seconds; longer recv timeouts (e.g. math.inf) are cut to this
_EMPTY_READS_BEFORE_DEAD = 3  # "readable but empty" serial reads in a row that mean unplugged

# UDP send errors that lose one datagram but do not mean the link is dead.
_TRANSIENT_UDP_SEND_ERRNOS = frozenset(
    {errno.EAGAIN, errno.EWOULDBLOCK, errno.ENOBUFS, errno.ECONNREFUSED, errno.EINTR}
)


# --------------------------------------------------------------------------------------
# statistics and the interface
# --------------------------------------------------------------------------------------
@dataclass
class TransportStats:
    """Counters kept by every transport (all start at 0 and only grow).

    Attributes:
        bytes_sent: Bytes handed to the link (OS, device or loopback queue).
        packets_sent: ``send`` calls whose data was handed to the link.
        bytes_received: Bytes returned by ``recv``.
        packets_received: Non-empty chunks returned by ``recv`` (datagrams for
            UDP/loopback, reads for TCP/serial).
        send_errors: Send attempts the OS refused, fatal or transient.
        dropped: Packets discarded by this transport: sends with no peer yet,
            transient UDP send errors, and packets lost by fault injection
            (either direction for :class:`FaultyTransport`).
        dropped_tx: The part of ``dropped`` that came from ``send`` calls.
        corrupted_bytes: Bytes altered by fault injection.
    """

    bytes_sent: int = 0
    packets_sent: int = 0
    bytes_received: int = 0
    packets_received: int = 0
    send_errors: int = 0
    dropped: int = 0
    dropped_tx: int = 0
    corrupted_bytes: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain mapping (for logs and telemetry)."""
        return asdict(self)


class Transport(ABC):
    """A bidirectional byte link; see the module docstring for the full contract.

    Subclasses implement :meth:`_send`, :meth:`_recv`, :meth:`_close` and
    :meth:`fileno`; the public methods here check the state, validate the
    timeout and keep :attr:`stats`.

    Attributes:
        description: Human-readable name of the link, used in every error
            message, e.g. ``"udpin:127.0.0.1:14550"``.
        stats: Traffic counters.
    """

    description: str
    stats: TransportStats

    def __init__(self, description: str) -> None:
        self.description = description
        self.stats = TransportStats()
        self._closed = False
        self._released = False
        self._dead: str | None = None

    # -- public API -------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    @property
    def dead(self) -> bool:
        """True once the link has been reported dead (see :meth:`recv`)."""
        return self._dead is not None

    def send(self, data: bytes) -> None:
        """Send ``data`` (bytes) as one packet.

        Raises:
            LinkError: The transport is closed or the link is dead / failed.
                Sends with nobody to send to yet are dropped and counted instead.
        """
        self._check_usable()
        if not data:
            return
        try:
            handed_over = self._send(data)
        except LinkError:
            self.stats.send_errors += 1
            raise
        if handed_over:
            self.stats.packets_sent += 1
            self.stats.bytes_sent += len(data)
        else:
            self.stats.dropped += 1
            self.stats.dropped_tx += 1

    def recv(self, timeout: float = 0.0) -> bytes:
        """Return the bytes available, waiting at most ``timeout`` seconds.

        Args:
            timeout: Longest wait in seconds; ``0`` (default) polls. Negative
                values and NaN count as ``0``; longer than 10^6 s (e.g.
                ``math.inf``) counts as 10^6 s.

        Returns:
            The bytes received, or ``b""`` if none arrived within ``timeout``.

        Raises:
            LinkError: The transport is closed or the link is dead.
        """
        self._check_usable()
        if math.isnan(timeout) or timeout < 0.0:
            timeout = 0.0
        timeout = min(float(timeout), _MAX_TIMEOUT_S)
        data = self._recv(timeout)
        if data:
            self.stats.packets_received += 1
            self.stats.bytes_received += len(data)
        return data

    def close(self) -> None:
        """Release the link. Idempotent; ``send``/``recv`` afterwards raise LinkError."""
        if self._closed:
            return
        self._closed = True
        try:
            self._release()
        finally:
            _log.debug("%s: closed (%s)", self.description, self.stats)

    @abstractmethod
    def fileno(self) -> int | None:
        """File descriptor that becomes readable when data arrives, or ``None``."""

    def __enter__(self: _T) -> _T:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else ("dead" if self._dead else "open")
        return f"<{type(self).__name__} {self.description} {state}>"

    # -- for subclasses ---------------------------------------------------------------
    @abstractmethod
    def _send(self, data: bytes) -> bool:
        """Send non-empty ``data``; return False if it was dropped (no peer yet, ...)."""

    @abstractmethod
    def _recv(self, timeout: float) -> bytes:
        """Receive with ``timeout`` >= 0 seconds; ``b""`` if nothing arrived."""

    @abstractmethod
    def _close(self) -> None:
        """Release OS resources (called once)."""

    def _release(self) -> None:
        if not self._released:
            self._released = True
            self._close()

    def _check_usable(self) -> None:
        if self._closed:
            raise LinkError(f"{self.description}: transport is closed")
        if self._dead is not None:
            raise LinkError(self._dead)

    def _die(self, reason: str) -> LinkError:
        """Mark the link dead, release its resources, and return the error to raise."""
        message = f"{self.description}: {reason}"
        if self._dead is None:
            self._dead = message
            # INFO, not WARNING: the caller gets this message as the LinkError and reports it
            # (``quadii fly`` shows it once, as a link failsafe)
            _log.info("%s", message)
            try:
                self._release()
            except Exception:  # releasing a dead link must not mask why it died
                _log.debug("%s: error while releasing a dead link", self.description, exc_info=True)
        return LinkError(message)


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def _wait_readable(fds: list[int], timeout: float) -> list[int]:
    """Wait up to ``timeout`` seconds for any of ``fds``; return the readable ones."""
    if hasattr(select, "poll"):
        poller = select.poll()
        for fd in fds:
            poller.register(fd, select.POLLIN | select.POLLPRI)
        # poll() takes milliseconds; round up so a short timeout is not a busy poll.
        events = poller.poll(math.ceil(timeout * 1000.0) if timeout > 0 else 0)
        return [fd for fd, _ in events]
    readable, _, _ = select.select(fds, [], [], timeout)
    return list(readable)


def _wait_writable(fd: int, timeout: float) -> bool:
    """Wait up to ``timeout`` seconds for ``fd`` to accept more bytes."""
    if hasattr(select, "poll"):
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        return bool(poller.poll(math.ceil(timeout * 1000.0) if timeout > 0 else 0))
    _, writable, _ = select.select([], [fd], [], timeout)
    return bool(writable)


def _os_reason(err: BaseException) -> str:
    """A short OS reason ("Connection refused") for an exception."""
    if isinstance(err, OSError) and err.errno is not None and err.strerror:
        return err.strerror
    return str(err) or type(err).__name__


def _bind_error(description: str, err: OSError) -> LinkError:
    if isinstance(err, socket.gaierror):
        hint = f"cannot resolve host ({_os_reason(err)})"
    elif err.errno == errno.EADDRINUSE:
        hint = "address already in use (is another ground station or simulator running?)"
    elif err.errno == errno.EADDRNOTAVAIL:
        hint = "address not available (it is not an address of this machine)"
    elif err.errno == errno.EACCES:
        hint = "permission denied (ports below 1024 need privileges)"
    else:
        hint = f"cannot bind: {_os_reason(err)}"
    return LinkError(f"{description}: {hint}")


def _resolve_ipv4(description: str, host: str, port: int, socktype: int) -> tuple[str, int]:
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socktype)
    except OSError as err:
        raise LinkError(f"{description}: cannot resolve host {host!r}: {_os_reason(err)}") from err
    address = infos[0][4]
    return str(address[0]), int(address[1])


def _send_stream(sock: socket.socket, data: bytes, timeout: float) -> None:
    """Write all of ``data`` to a non-blocking stream socket within ``timeout`` seconds.

    Raises OSError from the socket, or TimeoutError if the peer stops reading.
    """
    view = memoryview(data)
    deadline = time.monotonic() + timeout
    while view:
        try:
            sent = sock.send(view)
        except (BlockingIOError, InterruptedError):
            sent = 0
        view = view[sent:]
        if view:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not _wait_writable(sock.fileno(), remaining):
                raise TimeoutError(
                    f"send stalled for {timeout:g} s with {len(view)} of {len(data)} bytes unsent"
                )


def _format_address(address: tuple[str, int]) -> str:
    return f"{address[0]}:{address[1]}"


# --------------------------------------------------------------------------------------
# UDP
# --------------------------------------------------------------------------------------
class _UdpBase(Transport):
    """Shared UDP socket handling (IPv4).

    Send errors: "would block", "no buffer space" and ICMP-reported "connection
    refused" lose the datagram and count in ``stats.send_errors`` and
    ``stats.dropped``; any other OS error raises :class:`LinkError` naming the
    destination, and the socket stays usable.
    """

    def __init__(self, description: str, sock: socket.socket) -> None:
        super().__init__(description)
        self._sock = sock

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) the socket is bound to."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int | None:
        """The socket's descriptor (``None`` once closed)."""
        return None if self._closed else self._sock.fileno()

    def _sendto(self, data: bytes, address: tuple[str, int]) -> bool:
        try:
            self._sock.sendto(data, address)
        except OSError as err:
            if err.errno in _TRANSIENT_UDP_SEND_ERRNOS:
                self.stats.send_errors += 1
                _log.debug("%s: datagram to %s lost: %s", self.description, address, err)
                return False
            raise LinkError(
                f"{self.description}: cannot send {len(data)} bytes to "
                f"{_format_address(address)}: {_os_reason(err)}"
            ) from err
        return True

    def _recvfrom(self, timeout: float) -> tuple[bytes, tuple[str, int]] | None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                data, address = self._sock.recvfrom(_UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as err:
                # ICMP errors reported on a later receive (Windows, connected sockets):
                # the peer is not there yet; that is not a dead local socket.
                if err.errno not in (errno.ECONNREFUSED, errno.ECONNRESET):
                    raise self._die(f"receive failed: {_os_reason(err)}") from err
            else:
                if data:
                    return data, (str(address[0]), int(address[1]))
                continue  # an empty datagram carries nothing: keep waiting
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not _wait_readable([self._sock.fileno()], remaining):
                return None

    def _close(self) -> None:
        self._sock.close()


class UdpIn(_UdpBase):
    """``udpin:HOST:PORT``: bind to ``HOST:PORT`` and answer the last peer heard.

    Semantics of pymavlink's ``udpin``: every received datagram makes its
    sender the peer that :meth:`send` answers. Before the first datagram there
    is no peer and sends are dropped (counted in ``stats.dropped``). The socket
    does *not* set ``SO_REUSEADDR``, so a second process on the same port is an
    error instead of silently splitting the traffic.

    Args:
        host: Local address to bind, e.g. ``"0.0.0.0"`` (all interfaces) or
            ``"127.0.0.1"``.
        port: Local UDP port; ``0`` lets the OS choose (see :attr:`local_address`).

    Raises:
        LinkError: The address is in use, not local, or cannot be resolved.
    """

    def __init__(self, host: str, port: int) -> None:
        requested = f"udpin:{host}:{port}"
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as err:
            sock.close()
            raise _bind_error(requested, err) from err
        sock.setblocking(False)
        bound_port = int(sock.getsockname()[1])
        super().__init__(f"udpin:{host}:{bound_port}", sock)
        self._peer: tuple[str, int] | None = None
        self._warned_no_peer = False
        #: None: every datagram makes its sender the peer. Else only a datagram this accepts
        #: does (with MAVLink signing: one signed with the key, see link.signing); the others
        #: are still returned, for the codec to reject and count.
        self.accept_peer: Callable[[bytes], bool] | None = None
        _log.info("%s: listening", self.description)

    @property
    def peer(self) -> tuple[str, int] | None:
        """(host, port) of the sender heard most recently, or ``None`` before any."""
        return self._peer

    def _send(self, data: bytes) -> bool:
        if self._peer is None:
            if not self._warned_no_peer:
                self._warned_no_peer = True
                _log.info("%s: no peer heard yet; dropping sends until one is", self.description)
            return False
        return self._sendto(data, self._peer)

    def _recv(self, timeout: float) -> bytes:
        got = self._recvfrom(timeout)
        if got is None:
            return b""
        data, address = got
        if self.accept_peer is not None and not self.accept_peer(data):
            return data
        if address != self._peer:
            _log.info("%s: now answering %s", self.description, _format_address(address))
            self._peer = address
        return data


class UdpOut(_UdpBase):
    """``udpout:HOST:PORT``: send datagrams to ``HOST:PORT``, read replies on the same socket.

    The socket is bound to an ephemeral local port (all interfaces) so the
    remote end can answer. Replies are accepted from any sender, as in
    pymavlink; filtering by system id is the MAVLink layer's job. The host name
    is resolved once, here.

    Args:
        host: Remote host name or IPv4 address.
        port: Remote UDP port (1-65535).

    Raises:
        LinkError: The host cannot be resolved or the socket cannot be bound.
    """

    def __init__(self, host: str, port: int) -> None:
        description = f"udpout:{host}:{port}"
        target = _resolve_ipv4(description, host, port, socket.SOCK_DGRAM)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("0.0.0.0", 0))
        except OSError as err:
            sock.close()
            raise _bind_error(description, err) from err
        sock.setblocking(False)
        super().__init__(description, sock)
        self._target = target
        _log.info("%s: sending from local port %d", self.description, self.local_address[1])

    @property
    def target(self) -> tuple[str, int]:
        """The resolved (IPv4 address, port) datagrams are sent to."""
        return self._target

    def _send(self, data: bytes) -> bool:
        return self._sendto(data, self._target)

    def _recv(self, timeout: float) -> bytes:
        got = self._recvfrom(timeout)
        return b"" if got is None else got[0]


# --------------------------------------------------------------------------------------
# TCP
# --------------------------------------------------------------------------------------
def _tune_stream(sock: socket.socket) -> None:
    sock.setblocking(False)
    # Control messages are small and latency-critical: do not let Nagle batch them.
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class TcpClient(Transport):
    """``tcp:HOST:PORT``: a TCP client connection.

    Args:
        host: Remote host name or IPv4 address.
        port: Remote TCP port.
        connect_timeout_s: Longest wait for the connection, in seconds.
        send_timeout_s: Longest time, in seconds, one :meth:`send` may wait for
            the peer to accept the bytes before the link is declared dead.

    Raises:
        LinkError: The peer cannot be reached; the message names ``host:port``
            and the OS reason (e.g. "Connection refused").
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        connect_timeout_s: float = 5.0,
        send_timeout_s: float = 1.0,
    ) -> None:
        description = f"tcp:{host}:{port}"
        try:
            sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as err:
            reason = _os_reason(err)
            if isinstance(err, socket.timeout):
                reason = f"timed out after {connect_timeout_s:g} s"
            raise LinkError(f"{description}: cannot connect to {host}:{port}: {reason}") from err
        _tune_stream(sock)
        super().__init__(description)
        self._sock = sock
        self._send_timeout_s = send_timeout_s
        _log.info("%s: connected", self.description)

    def fileno(self) -> int | None:
        """The socket's descriptor (``None`` once closed or dead)."""
        return None if self._closed or self._dead else self._sock.fileno()

    def _send(self, data: bytes) -> bool:
        try:
            _send_stream(self._sock, data, self._send_timeout_s)
        except OSError as err:
            raise self._die(f"send failed: {_os_reason(err)}") from err
        return True

    def _recv(self, timeout: float) -> bytes:
        if timeout > 0.0 and not _wait_readable([self._sock.fileno()], timeout):
            return b""
        try:
            data = self._sock.recv(_TCP_READ_CHUNK)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as err:
            raise self._die(f"connection lost: {_os_reason(err)}") from err
        if not data:
            raise self._die("connection closed by peer")
        return data

    def _close(self) -> None:
        self._sock.close()


class TcpServer(Transport):
    """``tcpin:HOST:PORT``: listen for one TCP client at a time.

    Pending connections are accepted during :meth:`recv` (and :meth:`send`);
    a newly accepted client replaces the current one, whose connection is
    closed. Before any client, and after a client left, sends are dropped and
    counted. When the client closes or resets the connection, :meth:`recv`
    raises :class:`LinkError` once and the server goes back to waiting; the
    transport stays usable. ``SO_REUSEADDR`` is set (on Linux it only allows
    rebinding over ``TIME_WAIT`` connections, not two listeners).

    Args:
        host: Local address to listen on.
        port: Local TCP port; ``0`` lets the OS choose (see :attr:`local_address`).
        send_timeout_s: Longest time, in seconds, one :meth:`send` may wait for
            the client to accept the bytes before it is dropped.

    Raises:
        LinkError: The address is in use, not local, or cannot be resolved.
    """

    def __init__(self, host: str, port: int, *, send_timeout_s: float = 1.0) -> None:
        requested = f"tcpin:{host}:{port}"
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            if os.name == "posix":
                listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((host, port))
            listener.listen(1)
        except OSError as err:
            listener.close()
            raise _bind_error(requested, err) from err
        listener.setblocking(False)
        super().__init__(f"tcpin:{host}:{int(listener.getsockname()[1])}")
        self._listener = listener
        self._client: socket.socket | None = None
        self._client_address: tuple[str, int] | None = None
        self._send_timeout_s = send_timeout_s
        self._warned_no_client = False
        _log.info("%s: listening", self.description)

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) the server listens on."""
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    @property
    def client_address(self) -> tuple[str, int] | None:
        """(host, port) of the connected client, or ``None``."""
        return self._client_address

    def fileno(self) -> int | None:
        """The client's descriptor if one is connected, else the listener's.

        It changes when a client connects or leaves: ask again before each
        ``select``. ``None`` once closed.
        """
        if self._closed:
            return None
        return self._client.fileno() if self._client is not None else self._listener.fileno()

    def _accept_pending(self) -> None:
        while True:
            try:
                conn, address = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:  # e.g. ECONNABORTED, EMFILE: keep listening
                _log.warning("%s: accept failed: %s", self.description, _os_reason(err))
                return
            _tune_stream(conn)
            new_address = (str(address[0]), int(address[1]))
            if self._client is not None:
                _log.info(
                    "%s: client %s replaces %s",
                    self.description,
                    _format_address(new_address),
                    _format_address(self._client_address or ("?", 0)),
                )
                self._client.close()
            else:
                _log.info("%s: client %s connected", self.description, _format_address(new_address))
            self._client, self._client_address = conn, new_address

    def _lose_client(self, reason: str) -> LinkError:
        address = _format_address(self._client_address or ("?", 0))
        if self._client is not None:
            self._client.close()
        self._client = None
        self._client_address = None
        message = f"{self.description}: client {address} {reason}"
        _log.warning("%s", message)
        return LinkError(message)

    def _send(self, data: bytes) -> bool:
        self._accept_pending()
        if self._client is None:
            if not self._warned_no_client:
                self._warned_no_client = True
                _log.info("%s: no client yet; dropping sends until one connects", self.description)
            return False
        try:
            _send_stream(self._client, data, self._send_timeout_s)
        except OSError as err:
            raise self._lose_client(f"lost: {_os_reason(err)}") from err
        return True

    def _recv(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            self._accept_pending()
            if self._client is not None:
                try:
                    data = self._client.recv(_TCP_READ_CHUNK)
                except (BlockingIOError, InterruptedError):
                    pass
                except OSError as err:
                    raise self._lose_client(f"lost: {_os_reason(err)}") from err
                else:
                    if not data:
                        raise self._lose_client("closed the connection")
                    return data
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return b""
            fds = [self._listener.fileno()]
            if self._client is not None:
                fds.append(self._client.fileno())
            if not _wait_readable(fds, remaining):
                return b""

    def _close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        self._listener.close()


# --------------------------------------------------------------------------------------
# serial
# --------------------------------------------------------------------------------------
def _serial_open_error(path: str, err: BaseException) -> LinkError:
    code = getattr(err, "errno", None)
    if code == errno.ENOENT:
        reason = "No such file or directory (check the cable / --connect)"
    elif code == errno.EACCES:
        reason = "Permission denied (is your user in the 'dialout' group?)"
    elif code in (errno.EBUSY, errno.EWOULDBLOCK):
        reason = "device busy (is another program, e.g. a ground station, using it?)"
    elif isinstance(code, int):
        reason = os.strerror(code)
    else:
        reason = str(err) or type(err).__name__
    return LinkError(f"serial port {path}: {reason}")


class SerialTransport(Transport):
    """A serial port or pyserial URL, opened with ``serial.serial_for_url``.

    ``path`` may be a device (``/dev/ttyUSB0``, ``COM3``) or a pyserial URL
    (``loop://``, ``socket://HOST:PORT``, ...). The port is opened non-blocking
    (``timeout=0``) and, where supported, with an exclusive lock.

    Disconnect detection: a vanished device (pty master closed, USB adapter
    unplugged) shows up as an OS error, or as a descriptor that is readable but
    yields no bytes; both raise :class:`LinkError` from :meth:`recv` (and
    :meth:`send`) instead of returning ``b""`` forever.

    Args:
        path: Device path or pyserial URL.
        baudrate: Line rate in bit/s (also used by the link budget).
        write_timeout_s: Longest time, in seconds, one :meth:`send` may block
            because the device does not drain (e.g. flow control stuck).
        exclusive: Lock the device so a second program cannot open it too.

    Raises:
        LinkError: The port cannot be opened, e.g. ``serial port /dev/ttyUSB9:
            No such file or directory (check the cable / --connect)``.
    """

    def __init__(
        self,
        path: str,
        baudrate: int = DEFAULT_BAUD,
        *,
        write_timeout_s: float = 1.0,
        exclusive: bool = True,
    ) -> None:
        if baudrate <= 0:
            raise LinkError(f"serial port {path}: baud rate {baudrate} must be > 0 (bit/s)")
        is_url = "://" in path
        description = f"{path} ({baudrate} baud)" if is_url else f"serial:{path}:{baudrate}"
        try:
            port = serial.serial_for_url(
                path,
                baudrate=baudrate,
                timeout=0,
                write_timeout=write_timeout_s,
                exclusive=exclusive,
            )
        except (OSError, ValueError) as err:  # SerialException is an OSError
            raise _serial_open_error(path, err) from err
        super().__init__(description)
        self._port = port
        self._path = path
        self.baudrate: int = baudrate
        """Line rate in bit/s."""
        self._fd = self._port_fileno(port)
        self._empty_reads = 0
        _log.info("%s: opened", self.description)

    @staticmethod
    def _port_fileno(port: serial.SerialBase) -> int | None:
        try:
            fd = port.fileno()
        except (OSError, ValueError, AttributeError):  # io.UnsupportedOperation: loop:// ...
            return None
        return fd if isinstance(fd, int) else None

    @property
    def path(self) -> str:
        """The device path or URL this transport was opened with."""
        return self._path

    def fileno(self) -> int | None:
        """The device descriptor, or ``None`` for URLs without one (``loop://``)."""
        return None if self._closed or self._dead else self._fd

    def _send(self, data: bytes) -> bool:
        try:
            written = self._port.write(data)
        except serial.SerialTimeoutException as err:
            raise self._die(
                "write timed out (device not draining: flow control or a hung adapter?)"
            ) from err
        except (OSError, ValueError) as err:  # SerialException, raw OSError, port closed
            raise self._die(f"device lost on write ({err})") from err
        if written is not None and written != len(data):
            raise self._die(f"short write: {written} of {len(data)} bytes")
        return True

    def _recv(self, timeout: float) -> bytes:
        try:
            if self._fd is not None:
                readable = bool(_wait_readable([self._fd], timeout))
                data = self._port.read(_SERIAL_READ_CHUNK) if readable else b""
            else:
                readable = False
                data = self._read_polling(timeout)
        except (OSError, ValueError) as err:  # SerialException, raw OSError, port closed
            raise self._die(f"device lost ({err})") from err
        if data:
            self._empty_reads = 0
            return bytes(data)
        if readable:
            # pyserial raises on this itself for POSIX ports; this is the backstop.
            self._empty_reads += 1
            if self._empty_reads >= _EMPTY_READS_BEFORE_DEAD:
                raise self._die("device readable but returns no data (disconnected?)")
        return b""

    def _read_polling(self, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            waiting = int(self._port.in_waiting)
            if waiting:
                data: bytes = self._port.read(min(waiting, _SERIAL_READ_CHUNK))
                return data
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return b""
            time.sleep(min(_POLL_STEP_S, remaining))

    def _close(self) -> None:
        try:
            self._port.close()
        except (OSError, ValueError):  # the device may already be gone
            _log.debug("%s: error while closing", self.description, exc_info=True)


# --------------------------------------------------------------------------------------
# fault injection and the in-process loopback (the fault model itself is in link.faults)
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# opening from a connection string
# --------------------------------------------------------------------------------------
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
