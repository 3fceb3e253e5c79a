"""UDP transports: ``udpin`` (:class:`UdpIn`, answers the latest sender) and ``udpout``
(:class:`UdpOut`). The contract is in :mod:`link.transport`.
"""

from __future__ import annotations

import errno
import logging
import socket
import time
from collections.abc import Callable

from link.errors import LinkError
from link.transports.base import (
    _TRANSIENT_UDP_SEND_ERRNOS,
    _UDP_MAX_DATAGRAM,
    Transport,
    _bind_error,
    _format_address,
    _os_reason,
    _resolve_ipv4,
    _wait_readable,
)

_log = logging.getLogger("link.transport")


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
