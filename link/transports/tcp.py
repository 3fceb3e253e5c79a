"""TCP transports: ``tcp`` (:class:`TcpClient`) and ``tcpin`` (:class:`TcpServer`, one client
at a time). The contract is in :mod:`link.transport`.
"""

from __future__ import annotations

import logging
import os
import socket
import time

from link.errors import LinkError
from link.transports.base import (
    _TCP_READ_CHUNK,
    Transport,
    _bind_error,
    _format_address,
    _os_reason,
    _send_stream,
    _wait_readable,
)

_log = logging.getLogger("link.transport")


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
