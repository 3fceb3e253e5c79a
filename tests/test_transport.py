"""Real-I/O transport tests: UDP and TCP on 127.0.0.1, serial over a pty and ``loop://``.

Every wait is bounded; ports are picked by binding port 0.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from link.transport import (
    SerialTransport,
    TcpClient,
    TcpServer,
    Transport,
    UdpIn,
    UdpOut,
    open_transport,
)
from quadii.errors import LinkError

WAIT_S = 2.0  # longest wait for anything that should happen "at once", seconds

posix_only = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs os.openpty")


def recv_exact(transport: Transport, size: int, timeout: float = WAIT_S) -> bytes:
    """Read until ``size`` bytes arrived (streams may split writes) or fail after ``timeout`` s."""
    data = b""
    deadline = time.monotonic() + timeout
    while len(data) < size:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"got {data!r} of {size} bytes"
        data += transport.recv(min(remaining, 0.1))
    return data


def read_master(fd: int, size: int, timeout: float = WAIT_S) -> bytes:
    data = b""
    deadline = time.monotonic() + timeout
    while len(data) < size:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"got {data!r} of {size} bytes"
        readable, _, _ = select.select([fd], [], [], remaining)
        if readable:
            data += os.read(fd, size - len(data))
    return data


def raises_within(call: object, timeout: float = WAIT_S) -> LinkError:
    """Call ``call()`` until it raises LinkError; fail if it has not after ``timeout`` s."""
    assert callable(call)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            call()
        except LinkError as err:
            return err
    pytest.fail(f"no LinkError within {timeout} s")


@contextlib.contextmanager
def closing_all(*transports: Transport) -> Iterator[None]:
    try:
        yield
    finally:
        for t in transports:
            t.close()


# -- UDP ----------------------------------------------------------------------------------
@pytest.mark.integration
def test_udpin_udpout_round_trip_both_ways() -> None:
    server = open_transport("udpin:127.0.0.1:0")
    assert isinstance(server, UdpIn)
    port = server.local_address[1]
    assert server.description == f"udpin:127.0.0.1:{port}"
    client = open_transport(f"udpout:127.0.0.1:{port}")
    assert isinstance(client, UdpOut)
    with closing_all(server, client):
        # Nobody heard yet: udpin drops and counts instead of raising.
        server.send(b"into the void")
        assert server.stats.dropped == 1 and server.stats.packets_sent == 0
        assert server.peer is None

        client.send(b"ping")
        assert server.recv(WAIT_S) == b"ping"
        assert server.peer == ("127.0.0.1", client.local_address[1])
        server.send(b"pong")
        assert client.recv(WAIT_S) == b"pong"

        # Datagrams stay units: two sends are two recvs.
        client.send(b"one")
        client.send(b"two")
        assert server.recv(WAIT_S) == b"one"
        assert server.recv(WAIT_S) == b"two"
        assert server.recv(0.0) == b""

        assert client.stats.packets_sent == 3 and client.stats.bytes_sent == 10
        assert client.stats.packets_received == 1 and client.stats.bytes_received == 4
        assert server.stats.packets_received == 3 and server.stats.bytes_received == 10
        assert server.stats.packets_sent == 1 and server.stats.dropped == 1
        assert server.stats.send_errors == client.stats.send_errors == 0
        assert isinstance(server.fileno(), int) and isinstance(client.fileno(), int)


@pytest.mark.integration
def test_udpin_answers_the_peer_it_last_heard() -> None:
    server = UdpIn("127.0.0.1", 0)
    port = server.local_address[1]
    first = UdpOut("127.0.0.1", port)
    second = UdpOut("127.0.0.1", port)
    with closing_all(server, first, second):
        first.send(b"hi from 1")
        assert server.recv(WAIT_S) == b"hi from 1"
        second.send(b"hi from 2")
        assert server.recv(WAIT_S) == b"hi from 2"
        server.send(b"reply")
        assert second.recv(WAIT_S) == b"reply"
        assert first.recv(0.1) == b""
        first.send(b"me again")
        assert server.recv(WAIT_S) == b"me again"
        server.send(b"reply 2")
        assert first.recv(WAIT_S) == b"reply 2"
        assert second.recv(0.1) == b""


@pytest.mark.integration
def test_udp_oversized_datagram_raises_but_the_socket_survives() -> None:
    server = UdpIn("127.0.0.1", 0)
    client = UdpOut("127.0.0.1", server.local_address[1])
    with closing_all(server, client):
        with pytest.raises(LinkError, match=r"cannot send 70000 bytes to 127\.0\.0\.1:\d+"):
            client.send(b"x" * 70000)
        assert client.stats.send_errors == 1 and client.stats.packets_sent == 0
        assert not client.dead
        client.send(b"small")
        assert server.recv(WAIT_S) == b"small"


@pytest.mark.integration
def test_udp_prefix_means_udpin() -> None:
    with open_transport("udp:127.0.0.1:0") as transport:
        assert isinstance(transport, UdpIn)


@pytest.mark.integration
def test_udp_recv_timeout_is_bounded() -> None:
    with UdpIn("127.0.0.1", 0) as server:
        start = time.monotonic()
        assert server.recv(0.05) == b""
        assert 0.04 <= time.monotonic() - start < 1.0
        start = time.monotonic()
        assert server.recv(0.0) == b""
        assert server.recv(-1.0) == b""
        assert time.monotonic() - start < 0.5


@pytest.mark.integration
def test_udpin_address_in_use() -> None:
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        with pytest.raises(LinkError) as info:
            open_transport(f"udpin:127.0.0.1:{port}")
        assert str(info.value) == (
            f"udpin:127.0.0.1:{port}: address already in use "
            "(is another ground station or simulator running?)"
        )
    finally:
        holder.close()


def test_udpout_unresolvable_host() -> None:
    with pytest.raises(LinkError, match=r"udpout:no-such-host\.invalid:14550: cannot resolve host"):
        UdpOut("no-such-host.invalid", 14550)


@pytest.mark.integration
def test_closed_transport_raises_and_close_is_idempotent() -> None:
    transport = UdpIn("127.0.0.1", 0)
    transport.close()
    transport.close()
    assert transport.closed and transport.fileno() is None
    with pytest.raises(LinkError, match="transport is closed"):
        transport.send(b"x")
    with pytest.raises(LinkError, match="transport is closed"):
        transport.recv()


# -- TCP ----------------------------------------------------------------------------------
def connected_pair() -> tuple[TcpServer, TcpClient]:
    server = open_transport("tcpin:127.0.0.1:0")
    assert isinstance(server, TcpServer)
    client = open_transport(f"tcp:127.0.0.1:{server.local_address[1]}")
    assert isinstance(client, TcpClient)
    return server, client


@pytest.mark.integration
def test_tcp_round_trip_both_ways() -> None:
    server, client = connected_pair()
    with closing_all(server, client):
        client.send(b"hello server")
        assert recv_exact(server, 12) == b"hello server"
        assert server.client_address is not None
        assert server.client_address[1] == client._sock.getsockname()[1]
        server.send(b"hello client")
        assert recv_exact(client, 12) == b"hello client"
        assert client.stats.packets_sent == 1 and client.stats.bytes_sent == 12
        assert client.stats.bytes_received == 12
        assert server.stats.bytes_received == 12 and server.stats.bytes_sent == 12
        assert server.fileno() == server._client.fileno()  # type: ignore[union-attr]


@pytest.mark.integration
def test_tcp_server_drops_before_any_client() -> None:
    with TcpServer("127.0.0.1", 0) as server:
        server.send(b"nobody")
        server.send(b"there")
        assert server.stats.dropped == 2 and server.stats.packets_sent == 0
        assert server.recv(0.05) == b""
        assert server.fileno() is not None


@pytest.mark.integration
def test_tcp_peer_close_raises_on_the_client() -> None:
    server, client = connected_pair()
    with closing_all(server, client):
        port = server.local_address[1]
        client.send(b"x")
        assert recv_exact(server, 1) == b"x"  # the server has accepted
        server.close()
        err = raises_within(lambda: client.recv(0.1))
        assert str(err) == f"tcp:127.0.0.1:{port}: connection closed by peer"
        assert client.dead and client.fileno() is None
        # Every later call reports the same dead link.
        with pytest.raises(LinkError, match="connection closed by peer"):
            client.send(b"y")
        with pytest.raises(LinkError, match="connection closed by peer"):
            client.recv(0.0)
        assert client.stats.packets_sent == 1


@pytest.mark.integration
def test_tcp_client_close_is_reported_once_by_the_server_which_keeps_listening() -> None:
    server, client = connected_pair()
    with closing_all(server, client):
        client.send(b"x")
        assert recv_exact(server, 1) == b"x"
        client.close()
        err = raises_within(lambda: server.recv(0.1))
        assert "closed the connection" in str(err)
        assert not server.dead and server.client_address is None
        server.send(b"nobody now")
        assert server.stats.dropped == 1
        # The next client is served.
        with TcpClient("127.0.0.1", server.local_address[1]) as again:
            again.send(b"back")
            assert recv_exact(server, 4) == b"back"
            server.send(b"welcome")
            assert recv_exact(again, 7) == b"welcome"


@pytest.mark.integration
def test_tcp_new_client_replaces_the_old_one() -> None:
    server, first = connected_pair()
    with closing_all(server, first):
        first.send(b"1")
        assert recv_exact(server, 1) == b"1"
        with TcpClient("127.0.0.1", server.local_address[1]) as second:
            second.send(b"2")
            assert recv_exact(server, 1) == b"2"
            assert server.client_address == second._sock.getsockname()
            server.send(b"to second")
            assert recv_exact(second, 9) == b"to second"
            err = raises_within(lambda: first.recv(0.1))
            assert "closed by peer" in str(err)


@pytest.mark.integration
def test_tcp_unreachable_names_host_port_and_reason() -> None:
    # A bound socket that is not listening: connecting to it is refused.
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        with pytest.raises(LinkError) as info:
            open_transport(f"tcp:127.0.0.1:{port}")
        message = str(info.value)
        assert f"127.0.0.1:{port}" in message
        assert "Connection refused" in message
    finally:
        holder.close()


@pytest.mark.integration
def test_tcpin_address_in_use() -> None:
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        with pytest.raises(LinkError, match=f"tcpin:127.0.0.1:{port}: address already in use"):
            open_transport(f"tcpin:127.0.0.1:{port}")
    finally:
        holder.close()


# -- serial -------------------------------------------------------------------------------
@pytest.fixture
def pty() -> Iterator[tuple[int, str]]:
    """A pseudo-terminal: (master fd, slave path). The master is closed at the end if open."""
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.close(slave)  # the transport opens its own descriptor by path
    state = {"master": master}
    try:
        yield master, path
    finally:
        with contextlib.suppress(OSError):
            os.close(state["master"])


@pytest.mark.integration
@posix_only
def test_serial_over_pty_both_ways(pty: tuple[int, str]) -> None:
    master, path = pty
    with open_transport(f"{path}:115200") as transport:
        assert isinstance(transport, SerialTransport)
        assert transport.baudrate == 115200
        assert transport.description == f"serial:{path}:115200"
        assert transport.fileno() is not None
        assert transport.recv(0.05) == b""

        incoming = b"\xfd\x09from vehicle\r\n\x00\xff"
        os.write(master, incoming)
        assert recv_exact(transport, len(incoming)) == incoming
        outgoing = b"\xfd\x00to vehicle\r\n\x03\x04"  # raw: no CR/LF mangling, no ^C/^D
        transport.send(outgoing)
        assert read_master(master, len(outgoing)) == outgoing
        assert transport.stats.bytes_received == len(incoming)
        assert transport.stats.bytes_sent == len(outgoing)
        assert transport.stats.packets_sent == 1


@pytest.mark.integration
@posix_only
def test_serial_comma_form_and_baud_kwarg(pty: tuple[int, str]) -> None:
    _master, path = pty
    with open_transport(f"{path},57600") as transport:
        assert isinstance(transport, SerialTransport) and transport.baudrate == 57600
    with open_transport(path, baud=230400) as transport:
        assert isinstance(transport, SerialTransport) and transport.baudrate == 230400
    with open_transport(f"serial:{path}") as transport:
        assert isinstance(transport, SerialTransport) and transport.baudrate == 57600
    with pytest.raises(LinkError, match="contradicts baud=9600"):
        open_transport(f"{path}:57600", baud=9600)


@pytest.mark.integration
@posix_only
def test_serial_pty_master_closed_makes_recv_raise(pty: tuple[int, str]) -> None:
    master, path = pty
    with SerialTransport(path, 57600) as transport:
        os.write(master, b"ok")
        assert recv_exact(transport, 2) == b"ok"
        os.close(master)
        start = time.monotonic()
        err = raises_within(lambda: transport.recv(0.05))
        assert time.monotonic() - start < 1.0
        assert str(err).startswith(f"serial:{path}:57600: device lost")
        assert transport.dead and transport.fileno() is None
        # Reported again, not turned into empty reads.
        with pytest.raises(LinkError, match="device lost"):
            transport.recv(0.0)
        with pytest.raises(LinkError, match="device lost"):
            transport.send(b"x")


@pytest.mark.integration
@posix_only
def test_serial_pty_master_closed_makes_send_raise(pty: tuple[int, str]) -> None:
    master, path = pty
    with SerialTransport(path, 57600) as transport:
        os.close(master)
        with pytest.raises(LinkError, match="device lost on write"):
            transport.send(b"hello")
        assert transport.stats.send_errors == 1 and transport.stats.packets_sent == 0


@pytest.mark.integration
@posix_only
def test_serial_device_opened_twice_is_busy(pty: tuple[int, str]) -> None:
    _master, path = pty
    with SerialTransport(path, 57600), pytest.raises(LinkError) as info:
        SerialTransport(path, 57600)
    assert str(info.value) == (
        f"serial port {path}: device busy (is another program, e.g. a ground station, using it?)"
    )


def test_serial_readable_but_empty_device_is_declared_dead() -> None:
    """The backstop for ports that report readiness but read nothing (unplugged USB)."""

    class VanishedPort:
        def read(self, size: int) -> bytes:
            return b""

        def close(self) -> None:
            pass

    transport = SerialTransport("loop://")
    read_fd, write_fd = os.pipe()
    os.write(write_fd, b"!")  # keeps read_fd readable forever
    try:
        transport._port = VanishedPort()
        transport._fd = read_fd
        err = raises_within(lambda: transport.recv(0.01), timeout=1.0)
        assert "readable but returns no data" in str(err)
    finally:
        transport.close()
        os.close(read_fd)
        os.close(write_fd)


def test_serial_loop_url() -> None:
    with open_transport("loop://", baud=115200) as transport:
        assert isinstance(transport, SerialTransport)
        assert transport.baudrate == 115200
        assert transport.fileno() is None
        assert transport.description == "loop:// (115200 baud)"
        assert transport.recv(0.0) == b""
        start = time.monotonic()
        assert transport.recv(0.05) == b""
        assert 0.04 <= time.monotonic() - start < 1.0
        transport.send(b"echo")
        assert recv_exact(transport, 4) == b"echo"
        assert transport.stats.packets_sent == 1 and transport.stats.bytes_received == 4


def test_missing_serial_device(tmp_path: Path) -> None:
    path = tmp_path / "ttyUSB9"
    with pytest.raises(LinkError) as info:
        open_transport(f"{path}:57600")
    assert str(info.value) == (
        f"serial port {path}: No such file or directory (check the cable / --connect)"
    )


@pytest.mark.skipif(os.path.exists("/dev/ttyUSB9"), reason="/dev/ttyUSB9 exists here")
def test_missing_dev_ttyusb9() -> None:
    with pytest.raises(LinkError) as info:
        open_transport("/dev/ttyUSB9:57600")
    assert str(info.value) == (
        "serial port /dev/ttyUSB9: No such file or directory (check the cable / --connect)"
    )


def test_bad_connection_string_from_open_transport() -> None:
    with pytest.raises(LinkError, match=r"bad connection string 'carrier-pigeon'.*accepted forms"):
        open_transport("carrier-pigeon")
