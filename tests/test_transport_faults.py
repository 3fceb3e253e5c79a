"""The in-process loopback pair and fault injection (simulated time, seeded randomness)."""

from __future__ import annotations

import random
import threading
import time

import numpy as np
import pytest

from link.transport import (
    FaultConfig,
    FaultyTransport,
    LoopbackPair,
    Rng,
    Transport,
    UdpIn,
    UdpOut,
    loopback_pair,
)
from quadii.errors import LinkError


class FakeClock:
    """A simulated clock in seconds that only moves when told to."""

    def __init__(self, start: float = 100.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += dt


def drain(transport: Transport) -> list[bytes]:
    """Every packet currently deliverable on ``transport`` (polling, timeout 0)."""
    packets: list[bytes] = []
    while chunk := transport.recv(0.0):
        packets.append(chunk)
    return packets


# -- perfect loopback ---------------------------------------------------------------------
def test_loopback_both_directions_keeps_packets_and_counts() -> None:
    a, b = loopback_pair()
    a.send(b"hello")
    a.send(b"world")
    b.send(b"back")
    assert b.recv() == b"hello"
    assert b.recv() == b"world"
    assert b.recv() == b""
    assert a.recv() == b"back"
    assert a.stats.packets_sent == 2 and a.stats.bytes_sent == 10
    assert b.stats.packets_received == 2 and b.stats.bytes_received == 10
    assert a.stats.packets_received == 1 and a.stats.bytes_received == 4
    assert a.stats.dropped == 0
    assert a.fileno() is None
    assert a.description == "loopback:a" and b.description == "loopback:b"


def test_loopback_pair_is_a_named_tuple() -> None:
    pair = loopback_pair(name="sim")
    assert isinstance(pair, LoopbackPair)
    assert pair.a.description == "sim:a"
    pair.a.send(b"x")
    assert pair.b.recv() == b"x"


def test_loopback_empty_send_is_a_no_op() -> None:
    a, b = loopback_pair()
    a.send(b"")
    assert b.recv() == b""
    assert a.stats.packets_sent == 0


def test_loopback_recv_timeout_is_bounded() -> None:
    a, _b = loopback_pair()
    start = time.monotonic()
    assert a.recv(0.05) == b""
    elapsed = time.monotonic() - start
    assert 0.04 <= elapsed < 1.0


def test_loopback_recv_wakes_up_on_send_from_another_thread() -> None:
    a, b = loopback_pair()
    timer = threading.Timer(0.05, a.send, args=(b"late",))
    timer.start()
    try:
        start = time.monotonic()
        assert b.recv(2.0) == b"late"
        assert time.monotonic() - start < 1.5
    finally:
        timer.cancel()


def test_loopback_close_is_idempotent_and_peer_sees_link_error() -> None:
    a, b = loopback_pair()
    a.send(b"last words")
    a.close()
    a.close()
    assert a.closed
    with pytest.raises(LinkError, match="closed"):
        a.send(b"x")
    with pytest.raises(LinkError, match="closed"):
        a.recv()
    # What was in flight is still delivered, then the peer close is reported.
    assert b.recv() == b"last words"
    with pytest.raises(LinkError, match="loopback peer closed"):
        b.recv()
    assert b.dead
    with pytest.raises(LinkError, match="loopback peer closed"):
        b.send(b"x")


def test_loopback_send_to_closed_peer_raises_and_counts() -> None:
    a, b = loopback_pair()
    b.close()
    with pytest.raises(LinkError, match="loopback:a: loopback peer closed"):
        a.send(b"x")
    assert a.stats.send_errors == 1
    assert a.stats.packets_sent == 0


def test_context_manager_closes() -> None:
    a, b = loopback_pair()
    with a as entered:
        assert entered is a
    assert a.closed
    b.close()


# -- loss ---------------------------------------------------------------------------------
RNG_KINDS = pytest.mark.parametrize("rng_kind", ["random.Random", "numpy.Generator"])


def make_rng(kind: str, seed: int) -> Rng:
    """A seeded generator of either supported kind."""
    return random.Random(seed) if kind == "random.Random" else np.random.default_rng(seed)


@RNG_KINDS
def test_loss_is_close_to_expected_and_counted(rng_kind: str) -> None:
    n, loss = 4000, 0.25
    a, b = loopback_pair(FaultConfig(loss=loss), rng=make_rng(rng_kind, 1234))
    for i in range(n):
        a.send(i.to_bytes(2, "big"))
    received = drain(b)
    lost = n - len(received)
    # Binomial: sd = sqrt(n p (1 - p)) ~ 27; allow 5 sd.
    assert abs(lost - n * loss) < 5 * (n * loss * (1 - loss)) ** 0.5
    assert a.stats.dropped == lost == a.stats.dropped_tx
    assert a.stats.packets_sent == len(received)
    assert a.stats.packets_sent + a.stats.dropped_tx == n
    assert b.stats.packets_received == len(received)
    # Order is preserved among the survivors.
    values = [int.from_bytes(p, "big") for p in received]
    assert values == sorted(values)


def test_loss_is_reproducible_from_the_seed() -> None:
    def survivors(seed: int) -> list[bytes]:
        a, b = loopback_pair(FaultConfig(loss=0.5), rng=random.Random(seed))
        for i in range(200):
            a.send(bytes([i]))
        return drain(b)

    assert survivors(7) == survivors(7)
    assert survivors(7) != survivors(8)


def test_total_loss_and_per_direction_faults() -> None:
    a, b = loopback_pair(FaultConfig(loss=1.0), faults_b_to_a=FaultConfig(), rng=random.Random(0))
    for _ in range(10):
        a.send(b"lost")
        b.send(b"kept")
    assert drain(b) == []
    assert drain(a) == [b"kept"] * 10
    assert a.stats.dropped == 10 and b.stats.dropped == 0


def test_faults_needing_randomness_require_an_rng() -> None:
    with pytest.raises(LinkError, match="seeded rng"):
        loopback_pair(FaultConfig(loss=0.1))
    with pytest.raises(LinkError, match="seeded rng"):
        loopback_pair(FaultConfig(corrupt_per_byte=0.1))
    loopback_pair(FaultConfig(delay_s=0.1))  # delay alone is deterministic


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"loss": -0.1}, "loss"),
        ({"loss": 1.5}, "loss"),
        ({"loss": float("nan")}, "loss"),
        ({"corrupt_per_byte": 2.0}, "corrupt_per_byte"),
        ({"delay_s": -1.0}, "delay_s"),
        ({"delay_s": float("inf")}, "delay_s"),
    ],
)
def test_fault_config_validates(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(LinkError, match=f"FaultConfig.{field}"):
        FaultConfig(**kwargs)


def test_fault_config_is_frozen() -> None:
    faults = FaultConfig(loss=0.1)
    with pytest.raises(AttributeError):
        faults.loss = 0.2  # type: ignore[misc]
    assert faults.needs_rng and not faults.is_clean
    assert FaultConfig().is_clean


# -- delay --------------------------------------------------------------------------------
def test_delay_waits_for_the_simulated_clock() -> None:
    clock = FakeClock()
    a, b = loopback_pair(FaultConfig(delay_s=0.100), clock=clock)
    a.send(b"first")
    clock.advance(0.050)
    a.send(b"second")
    assert b.recv() == b""
    clock.advance(0.049)
    assert b.recv() == b""  # t = 0.099 s after the first send
    clock.advance(0.001)
    assert b.recv() == b"first"
    assert b.recv() == b""
    clock.advance(0.050)
    assert b.recv() == b"second"
    assert a.stats.packets_sent == 2 and b.stats.packets_received == 2


def test_delay_with_the_real_clock_delivers_after_the_delay() -> None:
    a, b = loopback_pair(FaultConfig(delay_s=0.05))
    start = time.monotonic()
    a.send(b"x")
    assert b.recv(0.0) == b""
    assert b.recv(2.0) == b"x"
    elapsed = time.monotonic() - start
    assert 0.04 <= elapsed < 1.5


def test_delayed_packets_still_arrive_after_the_sender_closes() -> None:
    clock = FakeClock()
    a, b = loopback_pair(FaultConfig(delay_s=1.0), clock=clock)
    a.send(b"in flight")
    a.close()
    assert b.recv() == b""  # not due yet, and not an error either
    clock.advance(1.0)
    assert b.recv() == b"in flight"
    with pytest.raises(LinkError):
        b.recv()


# -- corruption ---------------------------------------------------------------------------
@RNG_KINDS
def test_corruption_alters_about_the_expected_bytes(rng_kind: str) -> None:
    p, size, packets = 0.01, 250, 40
    a, b = loopback_pair(FaultConfig(corrupt_per_byte=p), rng=make_rng(rng_kind, 99))
    payload = bytes(range(250))
    for _ in range(packets):
        a.send(payload)
    received = drain(b)
    assert len(received) == packets
    assert all(len(r) == size for r in received)
    changed = sum(x != y for r in received for x, y in zip(r, payload, strict=True))
    n = size * packets
    assert abs(changed - n * p) < 5 * (n * p * (1 - p)) ** 0.5
    assert a.stats.corrupted_bytes == changed
    assert changed > 0


def test_corruption_probability_one_changes_every_byte() -> None:
    a, b = loopback_pair(FaultConfig(corrupt_per_byte=1.0), rng=random.Random(1))
    payload = b"\x00\xff" * 50
    a.send(payload)
    got = b.recv()
    assert len(got) == len(payload)
    assert all(x != y for x, y in zip(got, payload, strict=True))
    assert a.stats.corrupted_bytes == len(payload)


# -- FaultyTransport wrapper --------------------------------------------------------------
def test_faulty_wrapper_delays_both_directions_on_simulated_time() -> None:
    clock = FakeClock()
    inner_a, b = loopback_pair()
    a = FaultyTransport(inner_a, FaultConfig(delay_s=0.2), clock=clock)
    assert a.fileno() is None  # delayed packets need polling
    a.send(b"up")
    assert b.recv() == b""  # held by the wrapper
    clock.advance(0.2)
    assert a.recv() == b""  # flushes the due send
    assert b.recv() == b"up"
    b.send(b"down")
    assert a.recv() == b""  # arrived at the inner end, delayed by the wrapper
    clock.advance(0.2)
    assert a.recv() == b"down"
    assert a.stats.packets_sent == 1 and a.stats.packets_received == 1
    assert inner_a.stats.packets_sent == 1 and inner_a.stats.packets_received == 1
    a.close()
    assert inner_a.closed


def test_faulty_wrapper_receive_loss_and_clean_send() -> None:
    inner_a, b = loopback_pair()
    a = FaultyTransport(
        inner_a, FaultConfig(), rng=random.Random(5), rx_faults=FaultConfig(loss=1.0)
    )
    for _ in range(5):
        b.send(b"x")
        a.send(b"y")
    assert a.recv() == b""
    assert a.stats.dropped == 5 and a.stats.dropped_tx == 0
    assert drain(b) == [b"y"] * 5


@pytest.mark.integration
def test_faulty_wrapper_around_real_udp() -> None:
    server = UdpIn("127.0.0.1", 0)
    inner = UdpOut("127.0.0.1", server.local_address[1])
    client = FaultyTransport(inner, FaultConfig(loss=1.0), rng=np.random.default_rng(3))
    try:
        assert client.fileno() == inner.fileno()
        for _ in range(20):
            client.send(b"never")
        assert server.recv(0.1) == b""
        assert client.stats.dropped == 20
        assert inner.stats.packets_sent == 0
    finally:
        client.close()
        server.close()
