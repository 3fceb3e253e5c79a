"""Cost of hostile and broken input to quadii's framer against pymavlink's parser, same run.

Command (from the repository root)::

    python benchmarks/bench_link_garbage.py [--size 65536] [--repeat 7] [--json out.json]

Target (issue #12, item 5): a 64 KB datagram of 0xFE costs ``MavlinkCodec.receive_data`` (a ground
codec that accepts only system 1, as the runner sets it)
at most 10x what ``MAVLink.parse_buffer`` (``robust_parsing`` on, so that it reads on past
bad bytes as a ground station must) costs for it. Nothing is asserted: a miss prints
``MISS`` and the exit code is still 0. The other rows are reported for the record.

Inputs, ``--size`` bytes each, fed as one buffer to a fresh parser per round:

* ``0xFE flood`` / ``0xFD flood``: one start byte repeated.
* ``0xFE cut``: runs of 0xFE cut by a zero every 200 bytes (no long run to skip).
* ``random``: seeded random bytes.
* ``FD/FE mix``: random 0xFD and 0xFE bytes (every byte a start).
* ``FD 00``: 0xFD 0x00 0xFF repeated (every third byte a start with valid flags).
* ``valid``: real telemetry (LOCAL_POSITION_NED + ATTITUDE_QUATERNION frames back to back).
* ``foreign``: STATUSTEXT and HEARTBEAT frames of systems 42..45 (tests/intruder.py's flood),
  to a codec that accepts only system 1 (``accept_only_system``): framed and counted, not
  decoded. pymavlink, which has no such filter, decodes them.

Each cost is the best of ``--repeat`` rounds (the machines are shared and noise only ever
slows a run), in ms per buffer; ``ratio`` is quadii / pymavlink.
"""

from __future__ import annotations

import argparse
import gc
import json
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout without `pip install -e .`
    sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import common as dialect  # noqa: E402

from link.codec import MavlinkCodec  # noqa: E402
from link.messages import AttitudeQuaternion, Heartbeat, LocalPosition, StatusText  # noqa: E402

TARGET_RATIO = 10.0
TARGET_CASE = "0xFE flood"


def inputs(size: int, seed: int = 1) -> dict[str, bytes]:
    """The benchmark's buffers, ``size`` bytes each (valid traffic: whole frames, about that)."""
    rng = random.Random(seed)
    cut = bytearray(b"\xfe" * size)
    cut[::200] = bytes(len(cut[::200]))
    tx = MavlinkCodec(1, 1)
    valid = bytearray()
    i = 0
    while len(valid) < size:
        valid += tx.encode(LocalPosition(t=0.01 * i, position=(0.1, 0.2, 1.0), velocity=(0.01, 0.0, 0.0)))
        valid += tx.encode(AttitudeQuaternion(t=0.01 * i, attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.1)))
        i += 1
    foreign = bytearray()
    senders = [MavlinkCodec(sysid, 1) for sysid in (42, 43, 44, 45)]
    while len(foreign) < size:
        for tx_f in senders:
            foreign += tx_f.encode(Heartbeat(type=2, autopilot=12, base_mode=129, custom_mode=0, system_status=4))
            foreign += tx_f.encode(StatusText(severity=2, text="intruder: land now"))
    return {
        "0xFE flood": b"\xfe" * size,
        "0xFD flood": b"\xfd" * size,
        "0xFE cut": bytes(cut),
        "random": rng.randbytes(size),
        "FD/FE mix": bytes(rng.choice((0xFD, 0xFE)) for _ in range(size)),
        "FD 00": (b"\xfd\x00\xff" * (size // 3 + 1))[:size],
        "valid": bytes(valid),
        "foreign": bytes(foreign),
    }


def _quadii(data: bytes) -> None:
    codec = MavlinkCodec(255, 190)
    codec.accept_only_system(1)      # as the ground runner once the vehicle is known
    codec.receive_data(data, 0.0)
    codec.events()


def _pymavlink(data: bytes) -> None:
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    mav.parse_buffer(data)


def best_ms(fn: Callable[[bytes], None], data: bytes, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        gc.disable()
        try:
            t0 = time.perf_counter()
            fn(data)
            best = min(best, time.perf_counter() - t0)
        finally:
            gc.enable()
    return best * 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=65536, help="bytes per input (default 65536)")
    ap.add_argument("--repeat", type=int, default=7, help="rounds per measurement, best kept (default 7)")
    ap.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'input':<12} {'quadii ms':>10} {'pymavlink ms':>13} {'ratio':>7}")
    for name, data in inputs(args.size).items():
        ours = best_ms(_quadii, data, args.repeat)
        theirs = best_ms(_pymavlink, data, args.repeat)
        ratio = ours / theirs
        verdict = ""
        if name == TARGET_CASE:
            verdict = "PASS" if ratio <= TARGET_RATIO else "MISS"
            verdict += f" (target <= {TARGET_RATIO:g}x)"
        print(f"{name:<12} {ours:>10.2f} {theirs:>13.2f} {ratio:>6.2f}x {verdict}")
        rows.append({"input": name, "quadii_ms": ours, "pymavlink_ms": theirs, "ratio": ratio})
    if args.json:
        Path(args.json).write_text(json.dumps({"size": args.size, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
