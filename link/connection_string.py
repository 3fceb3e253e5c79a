"""Connection strings: the ``--connect`` argument, parsed without touching the OS.

quadii accepts the connection strings of MAVProxy / pymavlink (a subset, plus
pyserial URLs). Parsing is pure: :func:`parse_connection_string` turns a string
into a :class:`ConnectionSpec` or raises :class:`~quadii.errors.LinkError`;
:func:`link.transport.open_transport` then opens it.

Accepted forms
--------------

``udpin:HOST:PORT``
    Listen for UDP datagrams on ``HOST:PORT`` (``0.0.0.0`` = every interface)
    and answer the peer heard from most recently, as pymavlink does. Until a
    datagram has arrived there is nobody to answer: sends are dropped and
    counted. ``PORT`` may be ``0`` to let the OS pick a free port.
    Example: ``udpin:0.0.0.0:14550`` (what a simulator or telemetry bridge
    sending to the standard ground-station port needs).
``udp:HOST:PORT``
    Same as ``udpin:HOST:PORT`` (pymavlink's meaning of ``udp:``).
``udpout:HOST:PORT``
    Send UDP datagrams to ``HOST:PORT``; replies are read on the same socket,
    which is bound to an ephemeral local port. Example: ``udpout:192.168.4.1:14550``.
``tcp:HOST:PORT``
    Connect as a TCP client to ``HOST:PORT``. Example: ``tcp:127.0.0.1:5760``
    (ArduPilot SITL).
``tcpin:HOST:PORT``
    Listen for one TCP client on ``HOST:PORT``; a new client replaces the
    previous one, and until a client is connected sends are dropped and
    counted. ``PORT`` may be ``0``.
``serial:PATH[:BAUD]`` or ``serial:PATH[,BAUD]``
    A serial device. Example: ``serial:/dev/ttyUSB0:57600``.
``PATH[:BAUD]`` or ``PATH[,BAUD]`` with ``PATH`` starting with ``/`` or ``.``
    A serial device given bare, as MAVProxy accepts it:
    ``/dev/ttyUSB0:57600``, ``/dev/ttyACM0,115200`` (the comma is MAVProxy's
    spelling), ``/dev/ttyUSB0`` (baud rate from ``--baud`` or the default).
``COMn[:BAUD]`` or ``COMn[,BAUD]``
    A Windows serial port: ``COM3:57600``.
MAVSDK's URLs (``mavsdk.System().connect(system_address=...)``), the same links:

``udp://[HOST]:PORT``, ``udpin://[HOST]:PORT``
    Listen on ``HOST:PORT`` = ``udpin:`` (an empty ``HOST`` is every interface, 0.0.0.0):
    ``udp://:14540``, ``udpin://0.0.0.0:14540``.
``udpout://HOST:PORT``
    = ``udpout:HOST:PORT``.
``tcp://HOST:PORT``, ``tcpout://HOST:PORT``
    Connect as a TCP client = ``tcp:HOST:PORT``.
``tcpin://[HOST]:PORT``
    Listen for a TCP client = ``tcpin:`` (empty ``HOST``: 0.0.0.0).
``serial://PATH[:BAUD]``
    A serial device = ``serial:PATH[:BAUD]``: ``serial:///dev/ttyUSB0:57600``, ``serial://COM3:57600``.

``SCHEME://...``
    A pyserial URL, passed verbatim to ``serial.serial_for_url``: ``loop://``
    (bytes written are read back; handy for tests), ``socket://HOST:PORT``,
    ``rfc2217://HOST:PORT``, ``spy://PATH``, ``hwgrep://REGEX``, ``alt://PATH``,
    ``cp2110://PATH``. The baud rate comes from ``--baud`` or the default.

Rules and limits
----------------

* The prefix (``udpin:``, ``tcp:``, ...) is case-insensitive; ``BAUD`` is a
  positive integer in bit/s; ``PORT`` is 1-65535 (0 only for ``udpin``,
  ``udp`` and ``tcpin``).
* ``HOST`` is an IPv4 address or a host name; IPv6 is not supported.
* A ``:BAUD`` / ``,BAUD`` suffix is recognised only when it is all digits, so
  ``/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0-port0`` is a path
  without a baud rate. If a path itself ends in ``:<digits>``, write the baud
  rate explicitly (``PATH,57600``).
* A bare ``HOST:PORT`` (which pymavlink takes as UDP) is rejected: say
  ``udpin:`` or ``udpout:`` so the direction is explicit. pymavlink's
  ``udpbcast:``, ``mcast:`` and log-file forms are not supported.
* Leading and trailing white space is ignored.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from link.errors import LinkError

__all__ = [
    "ACCEPTED_FORMS",
    "DEFAULT_BAUD",
    "PYSERIAL_URL_SCHEMES",
    "ConnectionKind",
    "ConnectionSpec",
    "is_usb_cdc",
    "parse_connection_string",
]

ConnectionKind = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]
"""The transport a connection string selects (``udp:`` is normalised to ``udpin``)."""

DEFAULT_BAUD = 57600
"""Baud rate (bit/s) used for serial ports when neither the string nor ``--baud`` gives one.

57600 is the default of SiK telemetry radios and of MAVProxy.
"""

PYSERIAL_URL_SCHEMES = frozenset({"loop", "socket", "rfc2217", "spy", "hwgrep", "alt", "cp2110"})
"""URL schemes understood by ``serial.serial_for_url`` (pyserial 3.5)."""

ACCEPTED_FORMS = (
    "udpin:HOST:PORT, udp:HOST:PORT (= udpin), udpout:HOST:PORT, tcp:HOST:PORT, "
    "tcpin:HOST:PORT, serial:PATH[:BAUD], /dev/PATH[:BAUD], /dev/PATH[,BAUD], "
    "COMn[:BAUD], MAVSDK's udp://[HOST]:PORT, udpin://, udpout://, tcp://, tcpin://, serial://PATH[:BAUD], "
    "or a pyserial URL such as loop://"
)
"""One-line summary of the accepted forms, used in error messages."""

_NET_PREFIXES: dict[str, ConnectionKind] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
}
_LISTENING_KINDS = frozenset({"udpin", "tcpin"})

_URL_RE = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")
_HOST_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_COM_RE = re.compile(r"^(?:\\\\\.\\)?COM[0-9]+$", re.IGNORECASE)
_BAUD_SUFFIX_RE = re.compile(r"^(.*)[:,]([0-9]+)$", re.DOTALL)


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string.

    Attributes:
        kind: Which transport to open.
        host: Host name or IPv4 address for the network kinds, else ``None``.
        port: TCP/UDP port for the network kinds (``0`` = OS-chosen, listening
            kinds only), else ``None``.
        path: Device path or pyserial URL for ``serial``, else ``None``.
        baud: Baud rate in bit/s if the string gave one, else ``None`` (the
            opener then uses ``--baud`` or :data:`DEFAULT_BAUD`).
    """

    kind: ConnectionKind
    host: str | None = None
    port: int | None = None
    path: str | None = None
    baud: int | None = None

    @property
    def is_url(self) -> bool:
        """True if this is a serial spec whose path is a pyserial URL (``loop://``...)."""
        return (
            self.kind == "serial" and self.path is not None and _URL_RE.match(self.path) is not None
        )

    def canonical(self) -> str:
        """The spec written back as a connection string, e.g. ``udpin:0.0.0.0:14550``.

        ``udp:`` comes back as ``udpin:``; URLs come back verbatim (their baud
        rate, if any, is not part of the URL).
        """
        if self.kind != "serial":
            return f"{self.kind}:{self.host}:{self.port}"
        path = self.path or ""
        if self.is_url:
            return path
        return f"serial:{path}" if self.baud is None else f"serial:{path}:{self.baud}"


_USB_CDC_NAME_RE = re.compile(r"^(ttyACM[0-9]+|cu\.usbmodem.*|tty\.usbmodem.*)$")


def is_usb_cdc(path: str, realpath: Callable[[str], str] = os.path.realpath) -> bool:
    """True if ``path`` is a USB CDC ACM serial device (``/dev/ttyACM0``, a ``/dev/serial/by-id/``
    link to one, macOS ``/dev/cu.usbmodem*``): a virtual serial port of the flight controller's
    own USB, whose speed is USB's, not the baud rate (which it ignores). A link budget of such a
    device has no baud rate to check. ``realpath`` resolves symbolic links (injected in tests).
    """
    return bool(_USB_CDC_NAME_RE.match(os.path.basename(realpath(path))))


def _bad(conn: str, reason: str) -> LinkError:
    return LinkError(f"bad connection string {conn!r}: {reason}; accepted forms: {ACCEPTED_FORMS}")


def _parse_port(conn: str, text: str, *, allow_zero: bool) -> int:
    if not (text.isascii() and text.isdigit()):
        raise _bad(conn, f"port {text!r} is not a number")
    port = int(text)
    lowest = 0 if allow_zero else 1
    if not lowest <= port <= 65535:
        raise _bad(conn, f"port {port} is out of range {lowest}-65535")
    return port


def _parse_baud(conn: str, text: str) -> int:
    baud = int(text)
    if baud <= 0:
        raise _bad(conn, f"baud rate {baud} must be > 0 (bit/s)")
    return baud


def _parse_host_port(conn: str, kind: ConnectionKind, rest: str) -> ConnectionSpec:
    if rest.startswith("["):
        raise _bad(conn, "IPv6 addresses are not supported")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise _bad(conn, f"expected {kind}:HOST:PORT")
    if ":" in host:
        raise _bad(conn, f"host {host!r} contains ':' (extra field, or IPv6, which is unsupported)")
    if not _HOST_RE.match(host):
        raise _bad(conn, f"host {host!r} is not a host name or IPv4 address")
    port = _parse_port(conn, port_text, allow_zero=kind in _LISTENING_KINDS)
    return ConnectionSpec(kind=kind, host=host, port=port)


def _parse_serial(conn: str, rest: str) -> ConnectionSpec:
    if _URL_RE.match(rest):
        return ConnectionSpec(kind="serial", path=rest)
    match = _BAUD_SUFFIX_RE.match(rest)
    path, baud = (match.group(1), _parse_baud(conn, match.group(2))) if match else (rest, None)
    if not path:
        raise _bad(conn, "the serial device path is empty")
    return ConnectionSpec(kind="serial", path=path, baud=baud)


_MAVSDK_SCHEMES: dict[str, ConnectionKind] = {
    "udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpout": "tcp", "tcpin": "tcpin",
    "serial": "serial",
}


def _parse_mavsdk(conn: str, scheme: str, rest: str) -> ConnectionSpec:
    """A MAVSDK URL after its ``SCHEME://``: ``[HOST]:PORT`` or, for ``serial``, ``PATH[:BAUD]``."""
    kind = _MAVSDK_SCHEMES[scheme]
    if kind == "serial":
        if not rest:
            raise _bad(conn, "expected serial://PATH[:BAUD], e.g. serial:///dev/ttyUSB0:57600")
        return _parse_serial(conn, rest)
    if rest.startswith(":") and kind in _LISTENING_KINDS:
        rest = "0.0.0.0" + rest          # MAVSDK: an empty bind host is every interface
    if "/" in rest:
        raise _bad(conn, f"expected {scheme}://HOST:PORT (no path after the port)")
    return _parse_host_port(conn, kind, rest)


def parse_connection_string(conn: str) -> ConnectionSpec:
    """Parse a connection string (see the module docstring for every form).

    Pure: no socket or device is opened and no name is resolved.

    Raises:
        LinkError: The string matches no accepted form; the message quotes the
            string, says what is wrong and lists the accepted forms.
    """
    text = conn.strip()
    if not text:
        raise _bad(conn, "it is empty")

    url = _URL_RE.match(text)
    if url:
        scheme = url.group(1).lower()
        if scheme in PYSERIAL_URL_SCHEMES:
            return ConnectionSpec(kind="serial", path=text)
        if scheme in _MAVSDK_SCHEMES:
            return _parse_mavsdk(conn, scheme, text[url.end():])
        raise _bad(conn, f"unknown URL scheme {scheme!r}")

    prefix, sep, rest = text.partition(":")
    lowered = prefix.lower()
    if sep and lowered in _NET_PREFIXES:
        return _parse_host_port(conn, _NET_PREFIXES[lowered], rest)
    if sep and lowered == "serial":
        return _parse_serial(conn, rest)

    if text.startswith(("/", ".")):
        return _parse_serial(conn, text)
    match = _BAUD_SUFFIX_RE.match(text)
    device = match.group(1) if match else text
    if _COM_RE.match(device):
        return _parse_serial(conn, text)

    if match and _HOST_RE.match(device):
        raise _bad(conn, "a bare HOST:PORT is ambiguous: write udpin:HOST:PORT or udpout:HOST:PORT")
    raise _bad(conn, "unrecognised form")
