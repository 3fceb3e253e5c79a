"""Cost of quadii's MAVLink link layer against pymavlink's bare codec, in the same run.

Command (from the repository root)::

    python benchmarks/bench_link.py [--repeat 15] [--batch 200] [--seconds 2] [--json out.json]

Target (from the issue): the link layer's encode+decode cost per message is at most
2x pymavlink's bare codec, measured in the same run. Nothing is asserted: a miss
prints ``MISS`` and the exit code is still 0.

What is timed, per message (six messages of a real offboard flight: SET_ATTITUDE_TARGET
ground -> vehicle; LOCAL_POSITION_NED, ATTITUDE_QUATERNION, HEARTBEAT, ATTITUDE_TARGET
and DEBUG_VECT vehicle -> ground; DEBUG_VECT alternates the simulator's "DOBS" and "ETA"
estimates):

* ``quadii enc``: ``MavlinkCodec.encode(typed message)`` -> bytes of one frame, i.e. the
  ENU/FLU -> NED/FRD conversion, building the pymavlink message, packing, CRC,
  sequence number and counters.
* ``bare enc``: what a bare pymavlink user does for the same wire values (already in
  NED/FRD): ``MAVLink_<msg>_message(*fields).pack(mav)`` on a ``MAVLink(None, ...)``,
  then ``mav.seq = (mav.seq + 1) % 256`` as ``MAVLink.send`` would. Both sides build a
  message object from field values, so neither gets a pre-built object for free.
  The two sides produce byte-identical frames (checked before timing).
* ``quadii dec``: ``MavlinkCodec.feed(frame)`` -> ``[Received]`` with the typed message in
  ENU/FLU (framing, CRC check, sequence tracking, field unpacking, the typed conversion
  and the non-finite check), on a vehicle codec for setpoints and a ground codec for
  telemetry.
* ``bare dec``: ``MAVLink(None).parse_buffer(frame)`` -> ``[pymavlink message]``
  (``parse_char`` framing, CRC check, unpacking; no frame conversion).
* ``e+d``: encode + decode, the sum of the two best-of-N costs.
* ``ratio``: quadii / bare. ``verdict``: PASS when the e+d ratio is <= 2.

Each cost is the time of a loop over ``--batch`` distinct pre-built messages (or
frames) of that type divided by the batch, in microseconds per message. The four
measurements of every message type are interleaved inside each of ``--repeat``
rounds (their order rotates from round to round), and the table shows the best
(lowest) round: the machines are shared and noise only ever slows a run. The
second table gives the median rounds. The garbage collector is paused inside the
timed loops (for both sides alike).

``mixed stream``: ``--seconds`` of realistic traffic, 100 Hz LOCAL_POSITION_NED +
100 Hz ATTITUDE_QUATERNION + 100 Hz SET_ATTITUDE_TARGET + 1 Hz HEARTBEAT. Encode:
every message in time order (telemetry by a vehicle codec, setpoints by a ground
codec). Decode: the frames as one byte stream cut into datagrams like the UDP
transport delivers them (per 10 ms tick one telemetry datagram with position +
attitude, plus the heartbeat once a second, and one setpoint datagram), each datagram
fed once (``MavlinkCodec.feed`` / ``MAVLink.parse_buffer``). Reported per message.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import random
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout without `pip install -e .`
    sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import common as dialect  # noqa: E402

from link.codec import MavlinkCodec  # noqa: E402
from link.messages import (  # noqa: E402
    AdaptiveBoundEstimate,
    AttitudeQuaternion,
    AttitudeTarget,
    DisturbanceEstimate,
    Heartbeat,
    LocalPosition,
    Message,
    SetAttitudeTarget,
)
from quadii.types import Quat, Vec3  # noqa: E402

TARGET_RATIO = 2.0
GROUND = (255, 190)
VEHICLE = (1, 1)
TICK_S = 0.01  # 100 Hz

# ----------------------------------------------------------------------------- inputs


def _quat(rng: random.Random) -> Quat:
    """A near-hover attitude (small roll/pitch, any yaw) as a unit quaternion."""
    roll, pitch, yaw = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _vec(rng: random.Random, scale: float) -> Vec3:
    return (rng.uniform(-scale, scale), rng.uniform(-scale, scale), rng.uniform(-scale, scale))


def make_message(kind: str, i: int, rng: random.Random) -> Message:
    """The i-th message of a kind, with flight-like values (time advances 10 ms per i)."""
    t = 10.0 + i * TICK_S
    if kind == "SET_ATTITUDE_TARGET":
        return SetAttitudeTarget(t=t, target_system=1, target_component=1, attitude=_quat(rng),
                                 body_rates=_vec(rng, 1.0), thrust=rng.uniform(0.3, 0.7), type_mask=0)
    if kind == "LOCAL_POSITION_NED":
        return LocalPosition(t=t, position=_vec(rng, 2.0), velocity=_vec(rng, 1.0))
    if kind == "ATTITUDE_QUATERNION":
        return AttitudeQuaternion(t=t, attitude=_quat(rng), body_rates=_vec(rng, 1.0))
    if kind == "HEARTBEAT":
        return Heartbeat(type=2, autopilot=12, base_mode=129 + (i % 2) * 8, custom_mode=6 << 16,
                         system_status=4)
    if kind == "ATTITUDE_TARGET":
        return AttitudeTarget(t=t, attitude=_quat(rng), body_rates=_vec(rng, 1.0),
                              thrust=rng.uniform(0.3, 0.7), type_mask=0)
    if kind == "DEBUG_VECT":
        if i % 2 == 0:
            return DisturbanceEstimate(t=t, d_hat=_vec(rng, 5.0))
        return AdaptiveBoundEstimate(t=t, eta_hat=(rng.uniform(0, 2), rng.uniform(0, 2), rng.uniform(0, 2)))
    raise ValueError(kind)


#: (message, direction, sender ids)
KINDS: tuple[tuple[str, str, tuple[int, int]], ...] = (
    ("SET_ATTITUDE_TARGET", "gnd->veh", GROUND),
    ("LOCAL_POSITION_NED", "veh->gnd", VEHICLE),
    ("ATTITUDE_QUATERNION", "veh->gnd", VEHICLE),
    ("HEARTBEAT", "veh->gnd", VEHICLE),
    ("ATTITUDE_TARGET", "veh->gnd", VEHICLE),
    ("DEBUG_VECT", "veh->gnd", VEHICLE),
)

BareItem = tuple[Any, list[Any]]  # (pymavlink message class, constructor arguments)


def bare_item(frame: bytes) -> BareItem:
    """The pymavlink class and constructor arguments (wire values) of a frame."""
    pm = dialect.MAVLink(None).decode(bytearray(frame))
    cls = type(pm)
    return cls, [getattr(pm, f"_{name}_raw", getattr(pm, name)) for name in cls.fieldnames]


@dataclass
class Inputs:
    """One kind's batch: typed messages, the same as bare items, and their frames."""

    kind: str
    direction: str
    sender: tuple[int, int]
    typed: list[Message]
    bare: list[BareItem]
    frames: list[bytes]


def build_inputs(kind: str, direction: str, sender: tuple[int, int], batch: int, seed: int) -> Inputs:
    rng = random.Random(seed)
    typed = [make_message(kind, i, rng) for i in range(batch)]
    codec = MavlinkCodec(*sender)
    frames = [codec.encode(m) for m in typed]
    bare = [bare_item(f) for f in frames]
    # The bare side must put exactly the same bytes on the wire, or the comparison is moot.
    mav = dialect.MAVLink(None, *sender)
    for (cls, args), frame in zip(bare, frames, strict=True):
        again = cls(*args).pack(mav)
        mav.seq = (mav.seq + 1) % 256
        if again != frame:
            raise RuntimeError(f"{kind}: bare pymavlink frame differs from quadii's")
    return Inputs(kind, direction, sender, typed, bare, frames)


# ---------------------------------------------------------------------------- timing
# Each timed function runs one plain loop so the per-item loop overhead is the same on
# both sides (and tiny next to a microsecond).


def t_quadii_encode(codec: MavlinkCodec, msgs: list[Message]) -> int:
    encode = codec.encode
    t0 = time.perf_counter_ns()
    for m in msgs:
        encode(m)
    return time.perf_counter_ns() - t0


def t_bare_encode(mav: Any, items: list[BareItem]) -> int:
    t0 = time.perf_counter_ns()
    for cls, args in items:
        cls(*args).pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return time.perf_counter_ns() - t0


def t_quadii_decode(codec: MavlinkCodec, chunks: list[bytes]) -> tuple[int, int]:
    feed = codec.feed
    n = 0
    t0 = time.perf_counter_ns()
    for chunk in chunks:
        n += len(feed(chunk))
    return time.perf_counter_ns() - t0, n


def t_bare_decode(mav: Any, chunks: list[bytes]) -> tuple[int, int]:
    parse = mav.parse_buffer
    n = 0
    t0 = time.perf_counter_ns()
    for chunk in chunks:
        got = parse(chunk)
        if got is not None:
            n += len(got)
    return time.perf_counter_ns() - t0, n


def _paused_gc(fn: Callable[[], Any]) -> Any:
    gc.collect()
    gc.disable()
    try:
        return fn()
    finally:
        gc.enable()


@dataclass
class Row:
    """Per-message microseconds of every round, quadii and bare, encode and decode."""

    name: str
    direction: str
    n_messages: int
    q_enc: list[float] = field(default_factory=list)
    b_enc: list[float] = field(default_factory=list)
    q_dec: list[float] = field(default_factory=list)
    b_dec: list[float] = field(default_factory=list)

    @staticmethod
    def _ratio(a: float, b: float) -> float:
        return a / b if b > 0 else math.inf

    def stats(self, pick: Callable[[list[float]], float]) -> dict[str, float]:
        qe, be, qd, bd = pick(self.q_enc), pick(self.b_enc), pick(self.q_dec), pick(self.b_dec)
        return {
            "quadii_encode_us": qe, "bare_encode_us": be, "encode_ratio": self._ratio(qe, be),
            "quadii_decode_us": qd, "bare_decode_us": bd, "decode_ratio": self._ratio(qd, bd),
            "quadii_total_us": qe + qd, "bare_total_us": be + bd,
            "total_ratio": self._ratio(qe + qd, be + bd),
        }

    @property
    def verdict(self) -> str:
        return "PASS" if self.stats(min)["total_ratio"] <= TARGET_RATIO else "MISS"

    def as_dict(self) -> dict[str, Any]:
        return {
            "message": self.name, "direction": self.direction, "messages_per_round": self.n_messages,
            "best": self.stats(min), "median": self.stats(statistics.median),
            "rounds_us": {"quadii_encode": self.q_enc, "bare_encode": self.b_enc,
                          "quadii_decode": self.q_dec, "bare_decode": self.b_dec},
            "target_ratio": TARGET_RATIO, "verdict": self.verdict,
        }


@dataclass
class Workload:
    """What one row times: encode inputs per sender, decode datagrams, message count."""

    name: str
    direction: str
    #: (sender ids, typed messages, the same as bare items) per encoding side
    encode_sides: list[tuple[tuple[int, int], list[Message], list[BareItem]]]
    datagrams: list[bytes]
    n_messages: int
    #: ids of the decoding codec (the vehicle for setpoints, else the ground)
    receiver: tuple[int, int] = GROUND


def workload_of(inp: Inputs) -> Workload:
    receiver = VEHICLE if inp.sender == GROUND else GROUND
    return Workload(inp.kind, inp.direction, [(inp.sender, inp.typed, inp.bare)], inp.frames,
                    len(inp.typed), receiver)


def mixed_workload(seconds: float, seed: int) -> Workload:
    """100 Hz position + attitude + setpoint, 1 Hz heartbeat, in time order and datagrams."""
    rng = random.Random(seed)
    ticks = max(1, round(seconds / TICK_S))
    vehicle, ground = MavlinkCodec(*VEHICLE), MavlinkCodec(*GROUND)
    veh_typed: list[Message] = []
    gnd_typed: list[Message] = []
    datagrams: list[bytes] = []
    for k in range(ticks):
        telemetry: list[Message] = []
        if k % 100 == 0:
            telemetry.append(make_message("HEARTBEAT", k, rng))
        telemetry.append(make_message("LOCAL_POSITION_NED", k, rng))
        telemetry.append(make_message("ATTITUDE_QUATERNION", k, rng))
        setpoint = make_message("SET_ATTITUDE_TARGET", k, rng)
        veh_typed += telemetry
        gnd_typed.append(setpoint)
        datagrams.append(b"".join(vehicle.encode(m) for m in telemetry))
        datagrams.append(ground.encode(setpoint))
    veh_bare = [bare_item(f) for f in _frames(veh_typed, VEHICLE)]
    gnd_bare = [bare_item(f) for f in _frames(gnd_typed, GROUND)]
    n = len(veh_typed) + len(gnd_typed)
    return Workload("mixed stream", "both", [(VEHICLE, veh_typed, veh_bare), (GROUND, gnd_typed, gnd_bare)],
                    datagrams, n)


def _frames(msgs: list[Message], sender: tuple[int, int]) -> list[bytes]:
    codec = MavlinkCodec(*sender)
    return [codec.encode(m) for m in msgs]


def measure_round(w: Workload, row: Row, order: int) -> None:
    """One round of the four measurements of a workload, in a rotating order."""

    def q_enc() -> None:
        ns = 0
        for sender, typed, _bare in w.encode_sides:
            codec = MavlinkCodec(*sender)
            ns += _paused_gc(lambda: t_quadii_encode(codec, typed))  # noqa: B023 (called at once)
        row.q_enc.append(ns / 1000.0 / w.n_messages)

    def b_enc() -> None:
        ns = 0
        for sender, _typed, bare in w.encode_sides:
            mav = dialect.MAVLink(None, *sender)
            ns += _paused_gc(lambda: t_bare_encode(mav, bare))  # noqa: B023 (called at once)
        row.b_enc.append(ns / 1000.0 / w.n_messages)

    def q_dec() -> None:
        codec = MavlinkCodec(*w.receiver)
        ns, n = _paused_gc(lambda: t_quadii_decode(codec, w.datagrams))
        if n != w.n_messages or codec.counters.crc_errors or codec.counters.decode_errors:
            raise RuntimeError(f"{w.name}: quadii decoded {n} of {w.n_messages} messages")
        row.q_dec.append(ns / 1000.0 / w.n_messages)

    def b_dec() -> None:
        mav = dialect.MAVLink(None)
        ns, n = _paused_gc(lambda: t_bare_decode(mav, w.datagrams))
        if n != w.n_messages:
            raise RuntimeError(f"{w.name}: pymavlink decoded {n} of {w.n_messages} messages")
        row.b_dec.append(ns / 1000.0 / w.n_messages)

    steps = [q_enc, b_enc, q_dec, b_dec]
    k = order % len(steps)
    for step in steps[k:] + steps[:k]:
        step()


def run(repeat: int, batch: int, seconds: float, seed: int) -> list[Row]:
    workloads = [workload_of(build_inputs(kind, d, s, batch, seed + i))
                 for i, (kind, d, s) in enumerate(KINDS)]
    workloads.append(mixed_workload(seconds, seed + 100))
    rows = [Row(w.name, w.direction, w.n_messages) for w in workloads]
    # Warm-up round (not recorded): imports, caches, branch predictors.
    scratch = [Row(w.name, w.direction, w.n_messages) for w in workloads]
    for w, r in zip(workloads, scratch, strict=True):
        measure_round(w, r, 0)
    for rnd in range(repeat):
        for i, (w, r) in enumerate(zip(workloads, rows, strict=True)):
            measure_round(w, r, rnd + i)
    return rows


# ---------------------------------------------------------------------------- report


def _fmt_table(rows: list[Row], pick: Callable[[list[float]], float], with_verdict: bool) -> str:
    head = (f"{'message':<20} {'dir':<8} {'quadii enc':>10} {'bare enc':>9} {'ratio':>6}"
            f" {'quadii dec':>10} {'bare dec':>9} {'ratio':>6} {'quadii e+d':>10} {'bare e+d':>9}"
            f" {'ratio':>6}")
    if with_verdict:
        head += f" {'verdict':>7}"
    lines = [head, "-" * len(head)]
    for r in rows:
        s = r.stats(pick)
        line = (f"{r.name:<20} {r.direction:<8} {s['quadii_encode_us']:>10.2f} {s['bare_encode_us']:>9.2f}"
                f" {s['encode_ratio']:>5.2f}x {s['quadii_decode_us']:>10.2f} {s['bare_decode_us']:>9.2f}"
                f" {s['decode_ratio']:>5.2f}x {s['quadii_total_us']:>10.2f} {s['bare_total_us']:>9.2f}"
                f" {s['total_ratio']:>5.2f}x")
        if with_verdict:
            line += f" {r.verdict:>7}"
        lines.append(line)
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--repeat", type=int, default=15, help="timed rounds (best and median reported)")
    ap.add_argument("--batch", type=int, default=200, help="distinct messages per type per round")
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds of mixed flight traffic")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)

    load0 = os.getloadavg()
    versions = {name: _version(name) for name in ("pymavlink", "fastcrc")}
    print(f"quadii link codec vs bare pymavlink  (python {platform.python_version()},"
          f" pymavlink {versions['pymavlink']}, fastcrc {versions['fastcrc']},"
          f" CRC {dialect.x25crc.__name__})")
    print(f"load average at start: {load0[0]:.2f}   repeat={args.repeat} batch={args.batch}"
          f" mixed={args.seconds:g} s")
    t0 = time.perf_counter()
    rows = run(args.repeat, args.batch, args.seconds, args.seed)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()

    print()
    print(f"microseconds per message, best of {args.repeat} interleaved rounds"
          f" (target: quadii e+d <= {TARGET_RATIO:g}x bare e+d)")
    print(_fmt_table(rows, min, with_verdict=True))
    print()
    print(f"median of {args.repeat} rounds")
    print(_fmt_table(rows, statistics.median, with_verdict=False))
    misses = [r.name for r in rows if r.verdict != "PASS"]
    overall = "PASS" if not misses else "MISS"
    print()
    print(f"overall: {overall} (target e+d ratio <= {TARGET_RATIO:g}x on every row"
          + (f"; missed: {', '.join(misses)})" if misses else ")"))
    print(f"load average at end: {load1[0]:.2f}   wall {wall:.1f} s")

    if args.json:
        out = {
            "benchmark": "bench_link", "python": platform.python_version(),
            "platform": platform.platform(), "versions": versions, "crc": dialect.x25crc.__name__,
            "repeat": args.repeat, "batch": args.batch, "mixed_seconds": args.seconds, "seed": args.seed,
            "loadavg_start": load0[0], "loadavg_end": load1[0], "wall_s": wall,
            "target_ratio": TARGET_RATIO, "overall": overall, "rows": [r.as_dict() for r in rows],
        }
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


if __name__ == "__main__":
    raise SystemExit(main())
