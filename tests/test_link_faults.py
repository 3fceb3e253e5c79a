"""Link fault injection (link/faults.py): each fault's statistics on a seeded loopback and fake clock,
the scenario's ``link_faults:`` keys, ``quadii sim --fault``, and one two-process UDP smoke test."""

from __future__ import annotations

import contextlib
import random
import socket
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from link.codec import MavlinkCodec
from link.faults import (
    FAULT_KEYS,
    NO_FAULTS,
    FaultChannel,
    FaultConfig,
    FaultConfigError,
    fault_rngs,
)
from link.messages import Heartbeat, LocalPosition
from link.transport import FaultyTransport, Rng, Transport, UdpIn, UdpOut, loopback_pair
from quadii.cli import main
from quadii.errors import ConfigError, LinkError
from quadii.fault_config import parse_fault_overrides
from quadii.sim.scenario import load_scenario

from .conftest import ROOT, SCENARIOS


class FakeClock:
    """A simulated clock in seconds that only moves when told to."""

    def __init__(self, start: float = 100.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now


def drain(transport: Transport) -> list[bytes]:
    """Every packet currently deliverable on ``transport`` (polling, timeout 0)."""
    packets: list[bytes] = []
    while chunk := transport.recv(0.0):
        packets.append(chunk)
    return packets


def numbered(i: int) -> bytes:
    return i.to_bytes(4, "big")


def numbers(packets: list[bytes]) -> list[int]:
    return [int.from_bytes(p, "big") for p in packets]


def out_of_order(seq: list[int]) -> int:
    """Packets delivered after a packet sent later than them."""
    count, highest = 0, -1
    for s in seq:
        if s < highest:
            count += 1
        highest = max(highest, s)
    return count


RNG_KINDS = pytest.mark.parametrize("rng_kind", ["random.Random", "numpy.Generator"])


def make_rng(kind: str, seed: int) -> Rng:
    return random.Random(seed) if kind == "random.Random" else np.random.default_rng(seed)


# -- the configuration ----------------------------------------------------------------------
def test_fault_config_keeps_its_positional_fields_and_defaults() -> None:
    f = FaultConfig(0.1, 0.02, 0.001)
    assert (f.loss, f.delay_s, f.corrupt_per_byte) == (0.1, 0.02, 0.001)
    assert NO_FAULTS.is_clean and not NO_FAULTS.needs_rng and not NO_FAULTS.holds_packets
    assert NO_FAULTS.describe() == "none"
    assert FaultConfig(delay_s=0.1).holds_packets and not FaultConfig(delay_s=0.1).needs_rng
    assert FaultConfig(cut_at_s=1, cut_for_s=2).needs_rng is False
    assert not FaultConfig(cut_at_s=1, cut_for_s=2).is_clean
    assert FaultConfig(duplicate=0.1).holds_packets and not FaultConfig(duplicate=0.1).delays_packets
    assert FaultConfig(jitter_s=0.01).delays_packets and FaultConfig(reorder=0.1).delays_packets
    cuts = FaultConfig(cut_at_s=10, cut_for_s=2, cuts=[(30, 1), (5, 0.5)])  # type: ignore[arg-type]
    assert cuts.cuts == ((30.0, 1.0), (5.0, 0.5))  # stored as a hashable tuple
    assert cuts.cut_windows == ((5.0, 5.5), (10.0, 12.0), (30.0, 31.0))
    assert cuts.describe() == "cut_at_s=10 cut_for_s=2 cuts=30:1,5:0.5"
    assert set(FAULT_KEYS) >= {"loss", "burst_loss_enter", "burst_loss_exit", "delay_s", "jitter_s", "reorder",
                               "duplicate", "corrupt_per_byte", "cut_at_s", "cut_for_s", "cuts"}


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"burst_loss_enter": 1.5}, "burst_loss_enter"),
        ({"burst_loss_enter": 0.1, "burst_loss_exit": 0.0}, "burst_loss_exit"),
        ({"burst_loss_bad": -0.1}, "burst_loss_bad"),
        ({"jitter_s": -0.001}, "jitter_s"),
        ({"jitter_distribution": "gauss"}, "jitter_distribution"),
        ({"reorder": float("nan")}, "reorder"),
        ({"reorder_delay_s": 0.0}, "reorder_delay_s"),
        ({"duplicate": 2.0}, "duplicate"),
        ({"cut_at_s": 1.0}, "cut_for_s"),
        ({"cut_for_s": 1.0}, "cut_at_s"),
        ({"cut_at_s": -1.0, "cut_for_s": 1.0}, "cut_at_s"),
        ({"cuts": ((1.0, 0.0),)}, r"cuts\[0\].for_s"),
        ({"cuts": ((1.0, 1.0), (float("inf"), 1.0))}, r"cuts\[1\].at_s"),
        ({"cuts": ((1.0,),)}, r"cuts\[0\]"),
    ],
)
def test_fault_config_validates_new_fields(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(FaultConfigError, match=f"FaultConfig.{field}") as info:
        FaultConfig(**kwargs)  # type: ignore[arg-type]
    assert isinstance(info.value, LinkError) and isinstance(info.value, ConfigError)


def test_random_faults_require_an_rng() -> None:
    for faults in (FaultConfig(burst_loss_enter=0.1), FaultConfig(jitter_s=0.01), FaultConfig(reorder=0.1),
                   FaultConfig(duplicate=0.1)):
        with pytest.raises(LinkError, match="seeded rng"):
            loopback_pair(faults)
    loopback_pair(FaultConfig(delay_s=0.1, cut_at_s=1.0, cut_for_s=1.0))  # deterministic faults need none


# -- loss -----------------------------------------------------------------------------------
@RNG_KINDS
def test_independent_loss_rate_and_counters(rng_kind: str) -> None:
    n, loss = 5000, 0.2
    a, b = loopback_pair(FaultConfig(loss=loss), rng=make_rng(rng_kind, 11))
    for i in range(n):
        a.send(numbered(i))
    received = drain(b)
    lost = n - len(received)
    assert abs(lost - n * loss) < 5 * (n * loss * (1 - loss)) ** 0.5
    tx = a.fault_stats.tx
    assert tx.dropped_loss == lost == tx.dropped == a.stats.dropped_tx
    assert tx.offered == n and tx.delivered == len(received)
    assert tx.dropped_burst == tx.dropped_cut == tx.reordered == tx.duplicated == tx.delayed == 0
    assert b.fault_stats.rx is tx  # b sees the same direction as its receive side


@RNG_KINDS
def test_burst_loss_follows_the_gilbert_elliott_chain(rng_kind: str) -> None:
    n, enter, exit_ = 40000, 0.02, 0.25
    a, b = loopback_pair(FaultConfig(burst_loss_enter=enter, burst_loss_exit=exit_), rng=make_rng(rng_kind, 5))
    for i in range(n):
        a.send(numbered(i))
    got = set(numbers(drain(b)))
    runs: list[int] = []
    run = 0
    for i in range(n):
        if i in got:
            if run:
                runs.append(run)
            run = 0
        else:
            run += 1
    if run:
        runs.append(run)
    tx = a.fault_stats.tx
    assert tx.dropped_burst == n - len(got) and tx.dropped_loss == 0
    assert tx.bursts == len(runs)  # bursts are separated by at least one delivered packet
    # geometric burst lengths: mean 1/exit = 4 packets (sd 3.5; ~700 bursts -> se 0.13)
    assert statistics.mean(runs) == pytest.approx(1.0 / exit_, abs=0.5)
    assert max(runs) >= 12  # a geometric tail, not fixed-length bursts
    # long-run fraction of packets in the bad state: enter / (enter + exit)
    assert (n - len(got)) / n == pytest.approx(enter / (enter + exit_), rel=0.15)


def test_burst_loss_in_the_bad_state_can_be_partial() -> None:
    n = 20000
    a, b = loopback_pair(FaultConfig(burst_loss_enter=0.05, burst_loss_exit=0.05, burst_loss_bad=0.5),
                         rng=random.Random(9))
    for i in range(n):
        a.send(numbered(i))
    lost = n - len(drain(b))
    # half the time in the bad state, half of those packets lost: ~25 %
    assert lost / n == pytest.approx(0.25, abs=0.05)
    assert a.fault_stats.tx.dropped_burst == lost


# -- latency --------------------------------------------------------------------------------
def latencies(faults: FaultConfig, n: int, seed: int, step: float = 0.001) -> tuple[list[float], FaultChannel]:
    """Delivery latency of ``n`` packets sent 10 ms apart on a fake clock read every ``step`` s."""
    ch = FaultChannel(faults, np.random.default_rng(seed), epoch=0.0)
    sent = {i: 0.01 * i for i in range(n)}
    for i in range(n):
        ch.push(numbered(i), sent[i])
    out: list[float] = []
    k = 0
    while len(out) < n and k < 10**6:
        now = k * step
        while (data := ch.pop_due(now)) is not None:
            out.append(now - sent[int.from_bytes(data, "big")])
        k += 1
    return out, ch


def test_delay_and_uniform_jitter_bounds() -> None:
    lat, ch = latencies(FaultConfig(delay_s=0.05, jitter_s=0.02), 2000, seed=1)
    step = 0.001
    assert len(lat) == 2000
    assert min(lat) >= 0.03 - 1e-9 and max(lat) <= 0.07 + step + 1e-9
    assert min(lat) < 0.032 and max(lat) > 0.068  # uses the whole interval
    assert statistics.mean(lat) == pytest.approx(0.05 + step / 2, abs=0.002)
    # a uniform draw on [-j, j] has sd j / sqrt(3)
    assert statistics.stdev(lat) == pytest.approx(0.02 / 3**0.5, rel=0.1)
    assert ch.counters.delayed == 2000


def test_normal_jitter_is_clipped_at_zero() -> None:
    lat, ch = latencies(FaultConfig(delay_s=0.005, jitter_s=0.01, jitter_distribution="normal"), 2000, seed=2)
    assert min(lat) == 0.0  # clipped, never negative
    zero = sum(1 for x in lat if x == 0.0)
    assert 0.25 < zero / 2000 < 0.4  # P(N(5 ms, 10 ms) < 0) = 31 %
    assert ch.counters.delayed == 2000 - zero
    wide, _ = latencies(FaultConfig(delay_s=0.2, jitter_s=0.01, jitter_distribution="normal"), 2000, seed=3)
    assert statistics.mean(wide) == pytest.approx(0.2005, abs=0.001)
    assert statistics.stdev(wide) == pytest.approx(0.01, rel=0.1)


def test_fixed_delay_keeps_order_on_the_fake_clock() -> None:
    clock = FakeClock()
    a, b = loopback_pair(FaultConfig(delay_s=0.02), clock=clock)
    for i in range(50):
        a.send(numbered(i))
        clock.now += 0.01
    clock.now += 0.02
    assert numbers(drain(b)) == list(range(50))
    assert a.fault_stats.tx.delayed == 50 and a.fault_stats.tx.reordered == 0


# -- reordering -----------------------------------------------------------------------------
def test_explicit_reordering_holds_packets_back_behind_the_next_ones() -> None:
    clock = FakeClock()
    n = 2000
    a, b = loopback_pair(FaultConfig(reorder=0.1, reorder_delay_s=0.025), rng=random.Random(3), clock=clock)
    received: list[int] = []
    for i in range(n):
        a.send(numbered(i))
        clock.now += 0.01
        received += numbers(drain(b))
    clock.now += 1.0
    received += numbers(drain(b))
    assert sorted(received) == list(range(n))  # nothing lost, nothing duplicated
    tx = a.fault_stats.tx
    assert tx.reordered == out_of_order(received)
    assert tx.reordered == pytest.approx(0.1 * n, rel=0.25)
    # at 10 ms spacing every 25 ms hold is overtaken (bar one held at the very end)
    assert 0 <= tx.delayed - tx.reordered <= 2
    # a held packet comes out after the two packets sent during its hold (unless one of them was held too)
    pos = {s: k for k, s in enumerate(received)}
    held = [s for s in range(n - 3) if pos[s] > pos[s + 1]]
    assert len(held) > 100
    assert sum(pos[s] > pos[s + 2] for s in held) > 0.8 * len(held)


def test_jitter_larger_than_the_packet_spacing_reorders() -> None:
    lat_faults = FaultConfig(delay_s=0.05, jitter_s=0.03)
    ch = FaultChannel(lat_faults, random.Random(4), epoch=0.0)
    for i in range(1000):
        ch.push(numbered(i), 0.01 * i)
    seq = []
    while (data := ch.pop_due(100.0)) is not None:
        seq.append(int.from_bytes(data, "big"))
    assert sorted(seq) == list(range(1000))
    assert ch.counters.reordered == out_of_order(seq) > 100


# -- duplication ----------------------------------------------------------------------------
@RNG_KINDS
def test_duplicates_are_counted_and_follow_their_original(rng_kind: str) -> None:
    n, p = 4000, 0.1
    a, b = loopback_pair(FaultConfig(duplicate=p), rng=make_rng(rng_kind, 8))
    for i in range(n):
        a.send(numbered(i))
    got = numbers(drain(b))
    tx = a.fault_stats.tx
    assert len(got) == n + tx.duplicated
    assert abs(tx.duplicated - n * p) < 5 * (n * p * (1 - p)) ** 0.5
    assert got == sorted(got) and sorted(set(got)) == list(range(n))
    assert a.stats.packets_sent == n and b.stats.packets_received == len(got)
    assert tx.reordered == 0


# -- corruption, seen by the MAVLink codec -------------------------------------------------
def test_corruption_is_caught_by_the_mavlink_crc() -> None:
    n, p = 1000, 0.003
    vehicle = MavlinkCodec(1, 1)
    frames = [vehicle.encode(LocalPosition(t=0.01 * i, position=(i * 1e-3, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)))
              for i in range(n)]
    a, b = loopback_pair(FaultConfig(corrupt_per_byte=p), rng=np.random.default_rng(21))
    for frame in frames:
        a.send(frame)
    received = drain(b)
    assert len(received) == n
    corrupted = sum(r != f for r, f in zip(received, frames, strict=True))
    ground = MavlinkCodec(255, 190)
    delivered = [rx for r in received for rx in ground.feed(r)]
    counters = ground.counters
    assert a.fault_stats.tx.corrupted_bytes == a.stats.corrupted_bytes > 0
    assert corrupted > 50
    assert counters.crc_errors >= 0.8 * corrupted  # a hit on the start byte is garbage, not a CRC error
    # no corrupted LOCAL_POSITION_NED gets through; a hit on the message id makes an id the codec
    # does not know, whose CRC it cannot check: it is passed on as Unknown and counted
    positions = [rx for rx in delivered if isinstance(rx.message, LocalPosition)]
    assert len(positions) == n - corrupted
    intact = {bytes(f) for f in frames}
    assert all(rx.raw in intact for rx in positions)
    assert len(delivered) - len(positions) == counters.unknown_ids


# -- cuts -----------------------------------------------------------------------------------
def test_cut_window_drops_exactly_the_packets_inside_it_both_ways() -> None:
    clock = FakeClock(100.0)  # the epoch: cut times count from the pair's creation
    faults = FaultConfig(cut_at_s=1.0, cut_for_s=0.5, cuts=((2.0, 0.2),))
    a, b = loopback_pair(faults, clock=clock)
    to_b: list[int] = []
    to_a: list[int] = []
    for i in range(300):  # one packet each way every 10 ms, at 5, 15, 25 ... ms
        clock.now = 100.0 + 0.01 * i + 0.005
        a.send(numbered(i))
        b.send(numbered(i))
        to_b += numbers(drain(b))
        to_a += numbers(drain(a))
    inside = set(range(100, 150)) | set(range(200, 220))
    assert to_b == to_a == [i for i in range(300) if i not in inside]
    for stats in (a.fault_stats, b.fault_stats):
        assert stats.tx.dropped_cut == len(inside) == stats.rx.dropped_cut
        assert stats.tx.dropped == len(inside)


def test_a_cut_also_drops_what_is_in_flight() -> None:
    clock = FakeClock(0.0)
    a, b = loopback_pair(FaultConfig(delay_s=0.01, cut_at_s=1.0, cut_for_s=0.5), clock=clock)
    sent_at = {0: 0.985, 1: 0.995, 2: 1.2, 3: 1.5, 4: 1.6}
    for i, t in sent_at.items():
        clock.now = t
        a.send(numbered(i))
    clock.now = 10.0
    # 0 lands at 0.995 (before the cut); 1 would land at 1.005 (inside); 2 is sent inside;
    # 3 is sent at the end of the window (open at the end): delivered; so is 4
    assert numbers(drain(b)) == [0, 3, 4]
    assert a.fault_stats.tx.dropped_cut == 2


def test_wrapper_cut_on_the_simulated_time_of_its_clock_both_directions() -> None:
    sim = FakeClock(0.0)
    inner, ground = loopback_pair()
    vehicle = FaultyTransport(inner, FaultConfig(cut_at_s=10.0, cut_for_s=2.0), clock=sim, epoch=0.0)
    up: list[int] = []
    down: list[int] = []
    for i in range(200):  # 10 Hz over 20 s of simulated time
        sim.now = 0.1 * i + 0.05
        vehicle.send(numbered(i))
        ground.send(numbered(i))
        down += numbers(drain(ground))
        up += numbers(drain(vehicle))
    expected = [i for i in range(200) if not 100 <= i < 120]
    assert down == up == expected
    fs = vehicle.fault_stats
    assert fs.tx.dropped_cut == fs.rx.dropped_cut == 20
    assert vehicle.stats.dropped == 40 and vehicle.stats.dropped_tx == 20


# -- reproducibility and the wrapper's waiting ---------------------------------------------
EVERYTHING = FaultConfig(loss=0.05, burst_loss_enter=0.02, burst_loss_exit=0.3, delay_s=0.02, jitter_s=0.01,
                         reorder=0.05, duplicate=0.05, corrupt_per_byte=0.001)


def run_everything(seed: int) -> tuple[list[bytes], dict[str, int]]:
    clock = FakeClock()
    tx_rng, rx_rng = fault_rngs(seed)
    a, b = loopback_pair(EVERYTHING, rng=tx_rng, rng_b_to_a=rx_rng, clock=clock)
    out: list[bytes] = []
    for i in range(500):
        a.send(bytes(range(i % 200, i % 200 + 40)))
        clock.now += 0.01
        out += drain(b)
    clock.now += 1.0
    return out + drain(b), a.fault_stats.tx.as_dict()


def test_every_fault_is_reproducible_from_the_seed() -> None:
    first, stats = run_everything(1)
    assert (first, stats) == run_everything(1)
    assert first != run_everything(2)[0]
    assert all(stats[k] > 0 for k in ("dropped_loss", "dropped_burst", "duplicated", "reordered",
                                      "corrupted_bytes", "delayed", "bursts"))


def test_separate_direction_streams_do_not_depend_on_the_other_direction() -> None:
    def pattern(reverse_traffic: int) -> list[int]:
        tx_rng, rx_rng = fault_rngs(7)
        a, b = loopback_pair(FaultConfig(loss=0.3), rng=tx_rng, rng_b_to_a=rx_rng)
        for i in range(200):
            a.send(numbered(i))
            for _ in range(reverse_traffic):
                b.send(b"noise")
        return numbers(drain(b))

    assert pattern(0) == pattern(3)


class CountingTransport(Transport):
    """Wraps a loopback end and counts recv calls (to see whether a waiting wrapper spins)."""

    def __init__(self, inner: Transport) -> None:
        super().__init__("counting")
        self.inner = inner
        self.recv_calls = 0

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        self.inner.send(data)
        return True

    def _recv(self, timeout: float) -> bytes:
        self.recv_calls += 1
        return self.inner.recv(timeout)

    def _close(self) -> None:
        self.inner.close()


def test_wrapper_recv_wakes_when_the_delayed_packet_is_due_without_spinning() -> None:
    inner, peer = loopback_pair()
    counting = CountingTransport(inner)
    link = FaultyTransport(counting, FaultConfig(delay_s=0.1))
    assert link.fileno() is None
    peer.send(b"late")
    start = time.monotonic()
    assert link.recv(0.0) == b""  # admitted, not yet due
    assert link.recv(2.0) == b"late"
    elapsed = time.monotonic() - start
    assert 0.09 <= elapsed < 0.5
    assert counting.recv_calls < 12  # a sleep until due, not a busy poll
    # nothing pending: one blocking wait for the whole timeout
    counting.recv_calls = 0
    assert link.recv(0.1) == b""
    assert counting.recv_calls <= 3
    # a packet arriving during the wait is still delayed from its arrival
    timer = threading.Timer(0.05, peer.send, args=(b"second",))
    timer.start()
    try:
        start = time.monotonic()
        assert link.recv(2.0) == b"second"
        assert 0.14 <= time.monotonic() - start < 0.6
    finally:
        timer.cancel()
    link.close()


def test_wrapper_delays_sends_on_the_wall_clock_and_flushes_them_in_recv() -> None:
    inner, peer = loopback_pair()
    link = FaultyTransport(inner, FaultConfig(delay_s=0.05), rx_faults=NO_FAULTS)
    link.send(b"up")
    assert peer.recv(0.0) == b""
    start = time.monotonic()
    assert link.recv(0.2) == b""  # wakes at 50 ms to hand "up" to the inner link, then waits on
    assert peer.recv(0.0) == b"up"
    assert time.monotonic() - start >= 0.19
    link.close()


@pytest.mark.integration
def test_wrapper_with_only_loss_keeps_the_inner_descriptor() -> None:
    server = UdpIn("127.0.0.1", 0)
    client = FaultyTransport(UdpOut("127.0.0.1", server.local_address[1]), FaultConfig(loss=0.5),
                             rng=random.Random(1))
    try:
        assert client.fileno() == client.inner.fileno()
        assert FaultyTransport(UdpOut("127.0.0.1", 9), FaultConfig(jitter_s=0.01),
                               rng=random.Random(1)).fileno() is None
    finally:
        client.close()
        server.close()


# -- the scenario's link_faults: ------------------------------------------------------------
def write_scenario(tmp_path: Path, link_faults: str) -> Path:
    text = (SCENARIOS / "paper-case1.yaml").read_text().replace("../vehicles/", "").replace("../controllers/", "")
    path = tmp_path / "faulty.yaml"
    path.write_text(text + link_faults)
    return path


def test_shipped_scenarios_have_no_link_faults() -> None:
    assert load_scenario(SCENARIOS / "paper-case1.yaml").link_faults == NO_FAULTS


def test_scenario_link_faults_are_parsed(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, """
link_faults:
  loss: 0.05
  burst_loss_enter: 0.01
  burst_loss_exit: 0.25
  burst_loss_bad: 0.9
  delay_s: 0.02
  jitter_s: 5.0e-3
  jitter_distribution: normal
  reorder: 0.01
  reorder_delay_s: 0.03
  duplicate: 0.02
  corrupt_per_byte: 1e-4
  cut_at_s: 10
  cut_for_s: 2
  cuts: [{at_s: 30, for_s: 0.5}]
""")
    faults = load_scenario(path).link_faults
    assert faults == FaultConfig(loss=0.05, burst_loss_enter=0.01, burst_loss_exit=0.25, burst_loss_bad=0.9,
                                 delay_s=0.02, jitter_s=0.005, jitter_distribution="normal", reorder=0.01,
                                 reorder_delay_s=0.03, duplicate=0.02, corrupt_per_byte=1e-4, cut_at_s=10.0,
                                 cut_for_s=2.0, cuts=((30.0, 0.5),))
    empty = write_scenario(tmp_path, "link_faults: {}\n")
    assert load_scenario(empty).link_faults == NO_FAULTS


@pytest.mark.parametrize(
    ("yaml_text", "key"),
    [
        ("{loss: 1.5}", "link_faults.loss = 1.5"),
        ("{loss: lots}", "link_faults.loss = 'lots'"),
        ("{burst_loss_enter: -0.1}", "link_faults.burst_loss_enter"),
        ("{burst_loss_exit: 2}", "link_faults.burst_loss_exit"),
        ("{burst_loss_enter: 0.1, burst_loss_exit: 0}", "link_faults.burst_loss_exit = 0.0"),
        ("{burst_loss_bad: true}", "link_faults.burst_loss_bad"),
        ("{delay_s: -0.01}", "link_faults.delay_s"),
        ("{jitter_s: .inf}", "link_faults.jitter_s"),
        ("{jitter_distribution: gauss}", "link_faults.jitter_distribution"),
        ("{reorder: 1.01}", "link_faults.reorder"),
        ("{reorder_delay_s: 0}", "link_faults.reorder_delay_s"),
        ("{duplicate: -1}", "link_faults.duplicate"),
        ("{corrupt_per_byte: 2}", "link_faults.corrupt_per_byte"),
        ("{cut_at_s: -1, cut_for_s: 1}", "link_faults.cut_at_s"),
        ("{cut_at_s: 5}", "link_faults.cut_for_s"),
        ("{cut_for_s: 2}", "missing key link_faults.cut_at_s"),
        ("{cuts: [{at_s: 1}]}", "missing key link_faults.cuts[0].for_s"),
        ("{cuts: [{at_s: 1, for_s: 1, until_s: 3}]}", "link_faults.cuts[0].until_s"),
        ("{cuts: 3}", "link_faults.cuts"),
        ("{los: 0.1}", "unknown key link_faults.los"),
        ("0.1", "link_faults = 0.1"),
    ],
)
def test_scenario_link_faults_errors_name_the_key(tmp_path: Path, yaml_text: str, key: str) -> None:
    path = write_scenario(tmp_path, f"link_faults: {yaml_text}\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message and key in message, message
    assert "\n" not in message


# -- quadii sim --fault ---------------------------------------------------------------------
def test_fault_overrides_apply_over_the_scenario() -> None:
    base = FaultConfig(loss=0.1, cut_at_s=10, cut_for_s=2, cuts=((30.0, 1.0),))
    got = parse_fault_overrides(["loss=0.05", "delay_s=0.02", "jitter_s = 0.005", "cut_for_s=3", "loss=0.2"], base)
    assert got == replace(base, loss=0.2, delay_s=0.02, jitter_s=0.005, cut_for_s=3.0)
    assert parse_fault_overrides(["cuts=1:0.5, 4:2"]).cuts == ((1.0, 0.5), (4.0, 2.0))
    assert parse_fault_overrides(["cuts="], base).cuts == ()
    assert parse_fault_overrides([], base) == base
    assert parse_fault_overrides(["jitter_distribution=normal"]).jitter_distribution == "normal"


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["bad=1"], "--fault: unknown key bad"),
        (["loss"], "--fault 'loss': expected KEY=VALUE"),
        (["=1"], "expected KEY=VALUE"),
        (["loss=0.5.1"], "--fault: loss = '0.5.1'"),
        (["cut_at_s=10"], "--fault: cut_for_s"),
        (["cuts=10"], "--fault cuts=10: expected AT_S:FOR_S"),
        (["cuts=10:x"], "--fault: cuts[0].for_s = 'x'"),
    ],
)
def test_fault_override_errors(items: list[str], expected: str) -> None:
    with pytest.raises(ConfigError, match=expected.replace("[", r"\[").replace("]", r"\]")):
        parse_fault_overrides(items)


def test_quadii_sim_bad_fault_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--fault", "loss=0.1", "--fault", "bad=1", "--duration", "1"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "bad" in lines[0] and lines[0].startswith("quadii: config error:"), lines


@pytest.mark.integration
def test_quadii_sim_bad_fault_exit_code_as_a_process() -> None:
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "sim", "--fault", "bad=1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "unknown key bad" in out.stderr and "Traceback" not in out.stderr


# -- two processes over UDP -----------------------------------------------------------------
def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Listener:
    """A raw-socket ground: heartbeats to ``quadii sim --connect udpin`` until it answers, then counts."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.codec = MavlinkCodec(255, 190)
        self.heartbeat = self.codec.encode(Heartbeat(type=6, autopilot=8, base_mode=0, custom_mode=0,
                                                     system_status=4))
        self.positions = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        heard = False
        while not self.stop.is_set():
            if not heard:
                with contextlib.suppress(OSError):  # the simulator may not be listening yet
                    self.sock.sendto(self.heartbeat, ("127.0.0.1", self.port))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            heard = True
            self.positions += sum(isinstance(rx.message, LocalPosition) for rx in self.codec.feed(data))


@pytest.mark.integration
def test_two_process_udp_loss_reduces_the_telemetry_by_the_configured_fraction() -> None:
    runs: dict[str, tuple[Listener, subprocess.Popen[str]]] = {}
    for name, extra in (("clean", []), ("lossy", ["--fault", "loss=0.2"])):
        port = free_udp_port()
        listener = Listener(port)
        listener.thread.start()
        proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}",
                                 "--duration", "3", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        runs[name] = (listener, proc)
    outputs = {}
    try:
        for name, (listener, proc) in runs.items():
            outputs[name] = proc.communicate(timeout=60)
            assert proc.returncode == 0, outputs[name]
            time.sleep(0.1)
            listener.stop.set()
            listener.thread.join(timeout=5)
    finally:
        for listener, proc in runs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            listener.stop.set()
            listener.sock.close()
    clean, lossy = runs["clean"][0].positions, runs["lossy"][0].positions
    # LOCAL_POSITION_NED at 100 Hz for 3 simulated s: ~300 (less the few before the heartbeat arrived)
    assert 200 <= clean <= 305, outputs["clean"]
    assert 0.68 < lossy / clean < 0.92, (clean, lossy, outputs["lossy"])
    out = outputs["lossy"][0]
    assert "link faults loss=0.2" in out and "dropped_loss=" in out
    assert "link faults none" in outputs["clean"][0] and "dropped_loss" not in outputs["clean"][0]
