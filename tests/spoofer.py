"""A hostile process for tests/test_hostile_input.py (run as a script, not collected).

    python tests/spoofer.py GROUND_PORT MODE START_S OFFSET_S X Y Z

Sends unsigned LOCAL_POSITION_NED frames that claim to come from the vehicle (system 1,
component 1) to 127.0.0.1:GROUND_PORT, starting START_S wall seconds after it starts:

* ``future``: one frame stamped time_boot_ms = 4e9 (about 46 days ahead).
* ``drift``: 100 Hz, a position that starts at (X, Y, Z) (world ENU, m) and drifts +1 m/s in x
  while reporting zero velocity, stamped 2 ms ahead of the vehicle's clock, which it guesses as
  ``time.monotonic() + OFFSET_S`` (the test passes the real-time simulator's offset: an attacker
  on the radio would read it off the vehicle's own frames).
* ``drift-consistent``: the same, reporting the drift's own velocity (1 m/s in x).

Prints "ready" when it starts and the number of frames sent when it stops (SIGTERM or 30 s).
"""

from __future__ import annotations

import signal
import socket
import sys
import time

from pymavlink.dialects.v20 import common as mav


def main() -> int:
    port, mode, start_s, offset_s = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    x0, y0, z0 = (float(v) for v in sys.argv[5:8])
    link = mav.MAVLink(None, 1, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    print("ready", flush=True)
    t_start = time.monotonic() + start_s
    sent = 0
    while not stop[0] and time.monotonic() < t_start + 30.0:
        now = time.monotonic()
        if now < t_start:
            time.sleep(min(0.01, t_start - now))
            continue
        if mode == "future":
            msg = link.local_position_ned_encode(4_000_000_000, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0)
            sock.sendto(msg.pack(link), ("127.0.0.1", port))
            sent += 1
            break
        dt = now - t_start
        vx = 1.0 if mode == "drift-consistent" else 0.0
        t_ms = int((now + offset_s + 0.002) * 1000)
        # ENU (x, y, z) -> NED (y, x, -z); velocity likewise
        msg = link.local_position_ned_encode(t_ms, y0, x0 + 1.0 * dt, -z0, 0.0, vx, 0.0)
        sock.sendto(msg.pack(link), ("127.0.0.1", port))
        sent += 1
        time.sleep(0.01)
    print(sent, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
