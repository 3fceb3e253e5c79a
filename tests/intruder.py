"""A hostile process for tests/test_nobody_else_flies.py (run as a script, not collected).

    python tests/intruder.py VEHICLE_PORT GROUND_PORT KEY_HEX SECONDS

Floods 127.0.0.1:VEHICLE_PORT with arm, forced disarm, DO_SET_MODE and SET_ATTITUDE_TARGET
frames that claim to come from the ground (system 255, component 190): unsigned, signed
with a wrong key, and signed with the right key but stale timestamps (replays). Floods
127.0.0.1:GROUND_PORT with fake vehicle telemetry from system 1 (unsigned and wrongly
signed) and with correctly signed positions from another vehicle, system 42. Uses
pymavlink's generated MAVLink 2 code directly (not mavutil: its MAVLink 1 -> 2 switch
would drop the wrong-key signing). Prints "ready" when it starts and the number of
frames sent when it stops (SIGTERM or SECONDS).

    python tests/intruder.py flood GROUND_PORT SECONDS [FRAMES_PER_S]

Floods 127.0.0.1:GROUND_PORT with unsigned STATUSTEXT and flight-controller HEARTBEATs of
systems 42..45 and echoes of the ground's own system 255 (default 20,000 frames/s, in
datagrams of 40 frames), for tests/test_link_flood.py.
"""

from __future__ import annotations

import signal
import socket
import sys
import time
from typing import Any

from pymavlink.dialects.v20 import common as mav


def _signer(sysid: int, compid: int, key: bytes | None, timestamp: int) -> Any:
    m = mav.MAVLink(None, sysid, compid)
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = timestamp
    return m


def flood(ground_port: int, seconds: float, rate: float) -> int:
    """Foreign systems' STATUSTEXT and HEARTBEAT at ``rate`` frames/s (see the docstring)."""
    frames = []
    for sysid in (42, 43, 44, 45, 255):
        m = _signer(sysid, 1, None, 0)
        for msg in (mav.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3),
                    *(mav.MAVLink_statustext_message(2, f"intruder {sysid}: land now {i}".encode(), 0, 0)
                      for i in range(7))):
            frames.append(msg.pack(m))
            m.seq = (m.seq + 1) % 256
    datagram = b"".join(frames)
    per_s = rate / len(frames)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stop = False

    def on_term(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_term)
    sent = 0
    t0 = time.monotonic()
    print("ready", flush=True)
    while not stop and time.monotonic() - t0 < seconds:
        sock.sendto(datagram, ("127.0.0.1", ground_port))
        sent += len(frames)
        ahead = sent / len(frames) / per_s - (time.monotonic() - t0)
        if ahead > 0:
            time.sleep(ahead)
    print(f"sent {sent}", flush=True)
    return 0


def main() -> int:
    if sys.argv[1] == "flood":
        return flood(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]) if len(sys.argv) > 4 else 20000.0)
    vehicle_port, ground_port, key_hex, seconds = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
    key = bytes.fromhex(key_hex)
    now_ts = int((time.time() - 1_420_070_400) * 100_000)
    as_ground = [_signer(255, 190, None, 0), _signer(255, 190, bytes(32), now_ts),
                 _signer(255, 190, key, now_ts - 120 * 100_000)]          # unsigned, wrong key, stale
    as_vehicle = [_signer(1, 1, None, 0), _signer(1, 1, b"\x55" * 32, now_ts)]
    other_vehicle = _signer(42, 1, key, now_ts)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    stop = False

    def on_term(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_term)
    sent = 0
    end = time.monotonic() + seconds
    tilt = [0.92388, 0.38268, 0.0, 0.0]                                   # 45 deg roll
    print("ready", flush=True)
    while not stop and time.monotonic() < end:
        for m in as_ground:
            for msg in (mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),       # arm
                        mav.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),   # force disarm
                        mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 6, 0, 0, 0, 0),       # AUTO.LAND
                        mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, tilt, 0, 0, 0, 1.0)):
                sock.sendto(msg.pack(m), ("127.0.0.1", vehicle_port))
                m.seq = (m.seq + 1) % 256
                sent += 1
        for m in as_vehicle:
            for msg in (mav.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3),                         # disarmed
                        mav.MAVLink_local_position_ned_message(0, 5.0, -5.0, -3.0, 1, 1, 1)):
                sock.sendto(msg.pack(m), ("127.0.0.1", ground_port))
                m.seq = (m.seq + 1) % 256
                sent += 1
        # another vehicle with the key: no HEARTBEAT (the ground would fly the first autopilot it
        # hears, see the test), only positions, which the ground must not take for its vehicle's
        sock.sendto(mav.MAVLink_local_position_ned_message(0, 5.0, -5.0, -3.0, 1, 1, 1).pack(other_vehicle),
                    ("127.0.0.1", ground_port))
        other_vehicle.seq = (other_vehicle.seq + 1) % 256
        sent += 1
        time.sleep(0.01)
    print(f"sent {sent}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
