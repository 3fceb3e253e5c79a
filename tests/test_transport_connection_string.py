"""Pure tests of :func:`link.connection_string.parse_connection_string`."""

from __future__ import annotations

import pytest

from link.connection_string import (
    ACCEPTED_FORMS,
    ConnectionSpec,
    parse_connection_string,
)
from quadii.errors import LinkError


@pytest.mark.parametrize(
    ("conn", "expected"),
    [
        ("udpin:0.0.0.0:14550", ConnectionSpec("udpin", host="0.0.0.0", port=14550)),
        ("udpin:127.0.0.1:0", ConnectionSpec("udpin", host="127.0.0.1", port=0)),
        ("udp:127.0.0.1:14550", ConnectionSpec("udpin", host="127.0.0.1", port=14550)),
        ("UDPIN:localhost:14550", ConnectionSpec("udpin", host="localhost", port=14550)),
        ("udpout:127.0.0.1:14550", ConnectionSpec("udpout", host="127.0.0.1", port=14550)),
        ("udpout:drone.local:14555", ConnectionSpec("udpout", host="drone.local", port=14555)),
        ("tcp:127.0.0.1:5760", ConnectionSpec("tcp", host="127.0.0.1", port=5760)),
        ("tcpin:0.0.0.0:5760", ConnectionSpec("tcpin", host="0.0.0.0", port=5760)),
        ("tcpin:127.0.0.1:0", ConnectionSpec("tcpin", host="127.0.0.1", port=0)),
        ("serial:/dev/ttyUSB0:57600", ConnectionSpec("serial", path="/dev/ttyUSB0", baud=57600)),
        ("serial:/dev/ttyUSB0,57600", ConnectionSpec("serial", path="/dev/ttyUSB0", baud=57600)),
        ("serial:/dev/ttyUSB0", ConnectionSpec("serial", path="/dev/ttyUSB0")),
        ("serial:COM4:115200", ConnectionSpec("serial", path="COM4", baud=115200)),
        ("/dev/ttyUSB0:57600", ConnectionSpec("serial", path="/dev/ttyUSB0", baud=57600)),
        ("/dev/ttyACM0,115200", ConnectionSpec("serial", path="/dev/ttyACM0", baud=115200)),
        ("/dev/ttyUSB0", ConnectionSpec("serial", path="/dev/ttyUSB0")),
        ("./ttyS0:9600", ConnectionSpec("serial", path="./ttyS0", baud=9600)),
        ("COM3:57600", ConnectionSpec("serial", path="COM3", baud=57600)),
        ("com12,921600", ConnectionSpec("serial", path="com12", baud=921600)),
        ("COM3", ConnectionSpec("serial", path="COM3")),
        (r"\\.\COM10:57600", ConnectionSpec("serial", path=r"\\.\COM10", baud=57600)),
        ("loop://", ConnectionSpec("serial", path="loop://")),
        ("loop://?logging=debug", ConnectionSpec("serial", path="loop://?logging=debug")),
        ("socket://127.0.0.1:7777", ConnectionSpec("serial", path="socket://127.0.0.1:7777")),
        ("serial:loop://", ConnectionSpec("serial", path="loop://")),
        ("  udpin:0.0.0.0:14550\n", ConnectionSpec("udpin", host="0.0.0.0", port=14550)),
        # A by-path name with colons in it: the suffix is not all digits, so no baud.
        (
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0-port0",
            ConnectionSpec(
                "serial", path="/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0-port0"
            ),
        ),
        (
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0-port0,57600",
            ConnectionSpec(
                "serial",
                path="/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0-port0",
                baud=57600,
            ),
        ),
    ],
)
def test_parse_accepted_forms(conn: str, expected: ConnectionSpec) -> None:
    assert parse_connection_string(conn) == expected


@pytest.mark.parametrize(
    ("conn", "reason"),
    [
        ("", "empty"),
        ("   ", "empty"),
        ("udpin:14550", "expected udpin:HOST:PORT"),
        ("udpin::14550", "expected udpin:HOST:PORT"),
        ("udpin:127.0.0.1:", "port '' is not a number"),
        ("udpin:127.0.0.1:abc", "port 'abc' is not a number"),
        ("udpin:127.0.0.1:70000", "out of range 0-65535"),
        ("udpout:127.0.0.1:0", "out of range 1-65535"),
        ("tcp:127.0.0.1:0", "out of range 1-65535"),
        ("udpin:127.0.0.1:14550:57600", "contains ':'"),
        ("udpin:[::1]:14550", "IPv6"),
        ("tcp:bad host:5760", "not a host name"),
        ("udpout://:14550", "expected udpout:HOST:PORT"),      # nobody to send to
        ("udp://127.0.0.1:14550/path", "no path after the port"),
        ("serial://", "expected serial://PATH"),
        ("http://example.com", "unknown URL scheme 'http'"),
        ("127.0.0.1:14550", "bare HOST:PORT is ambiguous"),
        ("ttyUSB0", "unrecognised form"),
        ("serial:", "path is empty"),
        ("serial:,57600", "path is empty"),
        ("/dev/ttyUSB0:0", "baud rate 0 must be > 0"),
        ("bluetooth:aa:bb", "unrecognised form"),
    ],
)
def test_parse_rejects_bad_strings(conn: str, reason: str) -> None:
    with pytest.raises(LinkError) as info:
        parse_connection_string(conn)
    message = str(info.value)
    assert repr(conn) in message
    assert reason in message
    assert ACCEPTED_FORMS in message


def test_accepted_forms_lists_every_prefix() -> None:
    for form in (
        "udpin:",
        "udp:",
        "udpout:",
        "tcp:",
        "tcpin:",
        "serial:",
        "/dev/",
        "COM",
        "loop://",
    ):
        assert form in ACCEPTED_FORMS


@pytest.mark.parametrize(
    ("conn", "canonical"),
    [
        ("udp:127.0.0.1:14550", "udpin:127.0.0.1:14550"),
        ("TCP:host:5760", "tcp:host:5760"),
        ("/dev/ttyUSB0,57600", "serial:/dev/ttyUSB0:57600"),
        ("/dev/ttyUSB0", "serial:/dev/ttyUSB0"),
        ("loop://", "loop://"),
    ],
)
def test_canonical_round_trips(conn: str, canonical: str) -> None:
    spec = parse_connection_string(conn)
    assert spec.canonical() == canonical
    assert parse_connection_string(canonical) == spec


def test_spec_is_frozen_and_flags_urls() -> None:
    spec = parse_connection_string("loop://")
    assert spec.is_url
    assert not parse_connection_string("/dev/ttyUSB0").is_url
    assert not parse_connection_string("udpin:0.0.0.0:1").is_url
    with pytest.raises(AttributeError):
        spec.baud = 9600  # type: ignore[misc]


@pytest.mark.parametrize(
    ("conn", "expected"),
    [   # MAVSDK's URLs (issue #13: they were rejected)
        ("udp://:14540", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
        ("udpin://0.0.0.0:14540", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
        ("udpin://:14540", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
        ("udpout://192.168.4.1:14550", ConnectionSpec("udpout", host="192.168.4.1", port=14550)),
        ("serial:///dev/ttyUSB0:57600", ConnectionSpec("serial", path="/dev/ttyUSB0", baud=57600)),
        ("serial:///dev/ttyACM0", ConnectionSpec("serial", path="/dev/ttyACM0")),
        ("serial://COM3:57600", ConnectionSpec("serial", path="COM3", baud=57600)),
        ("tcp://127.0.0.1:5760", ConnectionSpec("tcp", host="127.0.0.1", port=5760)),
        ("tcpout://sitl:5760", ConnectionSpec("tcp", host="sitl", port=5760)),
        ("tcpin://:5760", ConnectionSpec("tcpin", host="0.0.0.0", port=5760)),
        ("UDPIN://0.0.0.0:14540", ConnectionSpec("udpin", host="0.0.0.0", port=14540)),
    ],
)
def test_parse_mavsdk_urls(conn: str, expected: ConnectionSpec) -> None:
    assert parse_connection_string(conn) == expected


@pytest.mark.parametrize(("path", "resolved", "cdc"), [
    ("/dev/ttyACM0", "/dev/ttyACM0", True),
    ("/dev/serial/by-id/usb-Bitcraze_Crazyflie-if00", "/dev/ttyACM3", True),
    ("/dev/cu.usbmodem01", "/dev/cu.usbmodem01", True),
    ("/dev/ttyUSB0", "/dev/ttyUSB0", False),       # a USB-UART adapter: its baud rate is real
    ("/dev/ttyAMA0", "/dev/ttyAMA0", False),
])
def test_usb_cdc_devices_are_recognised(path: str, resolved: str, cdc: bool) -> None:
    from link.connection_string import is_usb_cdc

    assert is_usb_cdc(path, realpath=lambda p: resolved if p == path else p) is cdc


class _Serial:
    baudrate = 57600      # what the transport opened with: the default, when the string gave none


@pytest.mark.parametrize(("conn", "explicit", "expected"), [
    ("/dev/ttyACM0", None, None),                 # USB CDC without a baud rate: no budget to check (#13)
    ("serial:///dev/ttyACM1", None, None),
    ("/dev/ttyACM0:57600", None, 57600),          # a baud rate given is checked
    ("/dev/ttyACM0", 115200, 57600),
    ("/dev/ttyUSB0", None, 57600),                # a UART adapter: its baud rate is the link's
])
def test_the_link_budget_of_a_usb_cdc_device_has_no_baud_limit(conn: str, explicit: int | None,
                                                               expected: int | None) -> None:
    from quadii.ground.fly_command import budget_baud

    assert budget_baud(conn, explicit, _Serial()) == expected
    assert budget_baud("udpin:0.0.0.0:14550", None, object()) is None
