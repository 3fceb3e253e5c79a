"""The serial transport (:class:`SerialTransport`, pyserial; also pseudo-terminals and
pyserial URLs such as ``loop://``). The contract is in :mod:`link.transport`.
"""

from __future__ import annotations

import errno
import logging
import os
import time

import serial

from link.connection_string import DEFAULT_BAUD
from link.errors import LinkError
from link.transports.base import (
    _EMPTY_READS_BEFORE_DEAD,
    _POLL_STEP_S,
    _SERIAL_READ_CHUNK,
    Transport,
    _wait_readable,
)

_log = logging.getLogger("link.transport")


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
