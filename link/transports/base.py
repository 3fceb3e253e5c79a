"""The transport interface (:class:`Transport`, a python-can ``BusABC``-style template), its
statistics, and the socket/descriptor helpers the concrete transports share. The contract
of every transport is in :mod:`link.transport`.
"""

from __future__ import annotations

import errno
import logging
import math
import select
import socket
import time
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass
from types import TracebackType
from typing import TypeVar

from link.errors import LinkError

_log = logging.getLogger("link.transport")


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
