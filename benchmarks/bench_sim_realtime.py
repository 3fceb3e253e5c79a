"""CPU cost of the simulated vehicle in real time: reading the link every step vs every 4 steps.

Command (from the repository root)::

    python benchmarks/bench_sim_realtime.py [--duration 20] [--read-every 1,4] [--repeat 1]

Per setting, one real-time flight as users run it: ``quadii sim --connect udpin:127.0.0.1:PORT
--scenario configs/scenarios/paper-case1-realistic.yaml --read-every N`` (its own process) and
``quadii fly --connect udpout:127.0.0.1:PORT --no-log --json --duration D`` (paper-case1 path,
``configs/ground.yaml``). The CPU time of both processes (user + system, ``/proc/PID/stat``) is
read when the ground has started and when it exits; the table gives each as a fraction of one
core over that wall time, the ground's tracking RMS (3-D, from 10 s of trajectory on, or the
whole trajectory when shorter) and its outcome, and the vehicle's CPU relative to the first
setting's in the same run. The settings alternate when ``--repeat`` > 1 (machine load drifts).
Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "configs" / "scenarios" / "paper-case1-realistic.yaml"


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of ``pid`` so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def fly(read_every: int, duration_s: float) -> dict[str, object]:
    """One flight; the CPU fractions of both processes while the ground ran, and its summary."""
    port = free_udp_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    vehicle = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}",
                                "--scenario", str(SCENARIO), "--read-every", str(read_every)],
                               cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert vehicle.stdout is not None
        vehicle.stdout.readline()                    # its banner: the endpoint is open
        ground = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--connect", f"udpout:127.0.0.1:{port}",
                                   "--no-log", "--json", "--quiet", "--duration", f"{duration_s:g}"],
                                  cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        wall0, veh0 = time.monotonic(), cpu_s(vehicle.pid)
        gnd0 = cpu_s(ground.pid)
        gnd1 = gnd0
        while ground.poll() is None:                 # the last sample before it exits
            try:
                gnd1, veh1, wall1 = cpu_s(ground.pid), cpu_s(vehicle.pid), time.monotonic()
            except OSError:
                break
            time.sleep(0.2)
        out, _ = ground.communicate()
    finally:
        vehicle.kill()
        vehicle.wait()
    wall = wall1 - wall0
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    rms = summary.get("rms_error_m") or [math.nan] * 3
    return {"read_every": read_every, "vehicle_cpu": (veh1 - veh0) / wall, "ground_cpu": (gnd1 - gnd0) / wall,
            "wall_s": wall, "outcome": summary.get("outcome"), "rms_cm": 100.0 * math.sqrt(sum(r * r for r in rms))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0, help="trajectory phase, vehicle s (default 20)")
    p.add_argument("--read-every", default="1,4", help="settings to compare, physics steps (default 1,4)")
    p.add_argument("--repeat", type=int, default=1, help="flights per setting (default 1)")
    args = p.parse_args()
    settings = [int(x) for x in args.read_every.split(",")]
    print(f"bench_sim_realtime: paper-case1, {args.duration:g} s of trajectory, real time; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} (cpus {os.cpu_count()})", flush=True)
    rows = [fly(n, args.duration) for _ in range(args.repeat) for n in settings]
    first = [r["vehicle_cpu"] for r in rows if r["read_every"] == settings[0]]
    base = sum(first) / len(first)  # type: ignore[arg-type]
    print("| read every (steps) | vehicle CPU (core) | vs first | ground CPU (core) | wall s | outcome | RMS cm |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['read_every']} | {r['vehicle_cpu']:.3f} | {r['vehicle_cpu'] / base:.2f} "  # type: ignore[operator]
              f"| {r['ground_cpu']:.3f} | {r['wall_s']:.1f} | {r['outcome']} | {r['rms_cm']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
