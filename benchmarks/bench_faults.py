"""The degradation matrix, longer: paper case 1 over a faulty MAVLink link, one flight per fault and level.

Command (from the repository root)::

    python benchmarks/bench_faults.py [--duration 30] [--parallel 4] [--only SUBSTRING] [--json out.json]
        [--max-rtt S] [--busy N]

``--busy N`` runs N processes that burn CPU (a busy loop each, niced 0, ended with the run) beside
the flights: ``--only none-0-realtime --parallel 1 --busy 2`` is the fault-free flight on a machine
whose two cores are taken.

Each row is one flight of ``quadii fly --connect udpout:127.0.0.1:PORT --json`` (the CLI) against
the simulated vehicle of ``quadii sim`` in its own process (``tests/fault_vehicle.py``: the same
objects, plus a report of its failsafes in simulated time), ``paper-case1`` (0.7 m sinusoids at
1 m) for ``--duration`` s of trajectory phase over ``paper-case1-realistic.yaml``. The engine is
``tests/degradation_harness.py``, shared with ``tests/test_degradation.py`` (the short version).

Faults are injected on the vehicle's socket (``FaultyTransport`` on the simulated clock, as
``quadii sim --fault`` does), on **both directions** unless ``dir`` says ``up`` (ground ->
vehicle) or ``down`` (vehicle -> ground), from 4 simulated s after arming (about 0.2 s into the
trajectory phase) except the ``from start`` row; cuts start ``--cut-at`` s after that onset.
Latency is per direction. Rows run in **real time** (``rt``) unless marked ``ls`` (lockstep):
latency, jitter, reordering and cuts are simulated-clock times that lockstep holds still, and
every lost exchange costs lockstep a 0.1 s wall timeout; each row is compared with the baseline
of its own pacing.

Columns:

* ``outcome`` / ``exit``: the ground's outcome and exit code (0 completed, 7 failsafe landed,
  5 preflight refused);
* ``RMS cm``: 3-D position error (measured minus reference, from the flight log) in the
  trajectory phase from 10 s on (as ``quadii fly --json``); ``extra``: minus the baseline's;
* ``ground failsafes``: kind @ vehicle time s after the fault onset (for ``telemetry_stale``
  also the wall s of silence before it fired, setting 0.3 s);
* ``vehicle failsafes``: the vehicle's own offboard-loss failsafe @ simulated s after the onset
  (COM_OF_LOSS_T 0.5 s), and ``disarm@`` when it disarmed itself;
* ``exc g/v``: a traceback on the ground / vehicle side (``-`` none), ``stall``: the ground did
  not exit in time; ``landed``: the vehicle ended disarmed on the ground (its own report);
* ``wall s``: the flight's wall time (both processes' start to the ground's exit).

Nothing is asserted; the machine is shared, so real-time rows depend on its load (the load
average is printed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.degradation_harness import FaultCase, FlightResult, fly_all  # noqa: E402


def cases(cut_at_s: float) -> list[FaultCase]:
    cut1 = (f"cut_at_s={cut_at_s:g}", "cut_for_s=1")
    cut5 = (f"cut_at_s={cut_at_s:g}", "cut_for_s=5")
    return [
        FaultCase("none", "0"),
        FaultCase("loss", "5 %", ("loss=0.05",)),
        FaultCase("loss", "20 %", ("loss=0.2",)),
        FaultCase("loss", "50 %", ("loss=0.5",)),
        FaultCase("loss", "bursts 1 %/5 pkts", ("burst_loss_enter=0.01", "burst_loss_exit=0.2")),
        FaultCase("latency", "20 ms +- 5", ("delay_s=0.02", "jitter_s=0.005")),
        FaultCase("latency", "50 ms +- 10", ("delay_s=0.05", "jitter_s=0.01")),
        FaultCase("latency", "100 ms +- 20", ("delay_s=0.1", "jitter_s=0.02")),
        FaultCase("latency", "30 ms +- 5", ("delay_s=0.03", "jitter_s=0.005")),
        FaultCase("latency", "100 ms +- 10", ("delay_s=0.1", "jitter_s=0.01")),
        FaultCase("latency", "80 ms up, 10 ms down", ("delay_s=0.01", "jitter_s=0.005"), faults_up=("delay_s=0.08",)),
        FaultCase("latency", "50 ms +- 10, 5 % loss", ("delay_s=0.05", "jitter_s=0.01", "loss=0.05")),
        FaultCase("latency", "100 ms from start", ("delay_s=0.1", "jitter_s=0.02"), fault_after_arm_s=None),
        FaultCase("latency", "200 ms +- 10", ("delay_s=0.2", "jitter_s=0.01")),
        FaultCase("latency", "200 ms from start", ("delay_s=0.2", "jitter_s=0.01"), fault_after_arm_s=None),
        FaultCase("corrupt", "1e-4", ("corrupt_per_byte=1e-4",)),
        FaultCase("corrupt", "1e-3", ("corrupt_per_byte=1e-3",)),
        FaultCase("duplicate", "5 %", ("duplicate=0.05",)),
        FaultCase("reorder", "5 %", ("reorder=0.05",)),
        FaultCase("cut", "1 s", cut1),
        FaultCase("cut", "5 s", cut5),
        FaultCase("cut", "1 s", cut1, direction="up"),
        FaultCase("cut", "1 s", cut1, direction="down"),
        FaultCase("cut", "5 s", cut5, direction="down"),
        FaultCase("loss", "50 % from start", ("loss=0.5",), fault_after_arm_s=None),
        FaultCase("none", "0", lockstep=True),
        FaultCase("duplicate", "5 %", ("duplicate=0.05",), lockstep=True),
        FaultCase("corrupt", "1e-4", ("corrupt_per_byte=1e-4",), lockstep=True),
    ]


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def _failsafes(r: FlightResult) -> tuple[str, str]:
    onset = r.vehicle.get("fault_onset_s")
    origin = float(onset) if isinstance(onset, (int, float)) else 0.0
    ground = []
    for kind, t, silence in r.ground_failsafes:
        at = f"@{t - origin:.2f}" if isinstance(t, (int, float)) else ""
        extra = f" ({silence:.3f} s)" if math.isfinite(silence) else ""
        ground.append(f"{kind}{at}{extra}")
    vehicle = [f"offboard_loss@{t - origin:.2f}" for t, _ in r.vehicle_failsafes]
    vehicle += [f"disarm@{t - origin:.2f}" for t, text in r.vehicle.get("events", []) if "Landing detected" in text]
    return ", ".join(ground) or "-", ", ".join(vehicle) or "-"


def _row(r: FlightResult, base: FlightResult | None) -> list[str]:
    c = r.case
    extra = r.rms_cm - base.rms_cm if base is not None else math.nan
    ground, vehicle = _failsafes(r)
    exc = ("G" if r.ground_traceback else "-") + "/" + ("V" if r.vehicle_traceback else "-")
    return [c.fault, c.level, c.direction, "ls" if c.lockstep else "rt", r.outcome, str(r.ground_code),
            "-" if math.isnan(r.rms_cm) else f"{r.rms_cm:.2f}", "-" if math.isnan(extra) else f"{extra:+.2f}",
            ground, vehicle, exc, "yes" if r.stalled else "no", "yes" if r.vehicle_disarmed_on_ground else "NO",
            f"{r.wall_s:.0f}" + (" (2nd)" if r.retried else "")]


HEADER = ["fault", "level", "dir", "pace", "outcome", "exit", "RMS cm", "extra", "ground failsafes",
          "vehicle failsafes", "exc g/v", "stall", "landed", "wall s"]


def print_table(rows: list[list[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(HEADER)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(HEADER, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) + " |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="trajectory phase, vehicle s (default 30)")
    p.add_argument("--score-after", type=float, default=10.0, help="RMS from this long into it, s (default 10)")
    p.add_argument("--cut-at", type=float, default=5.0, help="cuts start this long after the fault onset, s")
    p.add_argument("--parallel", type=int, default=4, help="flights at a time (default 4)")
    p.add_argument("--only", help="run only the rows whose name contains this")
    p.add_argument("--keep", help="keep the flights' logs and stderr in this directory")
    p.add_argument("--json", help="write the rows here")
    p.add_argument("--max-rtt", type=float, metavar="S",
                   help="the ground's max_rtt_s (default: configs/ground.yaml's; 0: no latency failsafe, to see "
                        "what the delay does to the position loop)")
    p.add_argument("--busy", type=int, default=0, metavar="N",
                   help="run N CPU-burning processes beside the flights (a loaded machine)")
    args = p.parse_args()
    # each stops by itself after an hour even if this process is killed
    burn = "import time\nend = time.monotonic() + 3600\nwhile time.monotonic() < end: pass"
    hogs = [subprocess.Popen([sys.executable, "-c", burn]) for _ in range(max(args.busy, 0))]
    try:
        return _run(args)
    finally:
        for h in hogs:
            h.kill()
            h.wait()


def _run(args: argparse.Namespace) -> int:
    todo = [c for c in cases(args.cut_at) if not args.only or args.only in c.name]
    print(f"bench_faults: {len(todo)} flights, paper-case1 {args.duration:g} s, {args.parallel} at a time, "
          f"{args.busy} busy processes; load average {_loadavg()} (cpus {os.cpu_count()})", flush=True)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_faults_") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        ground_args: tuple[str, ...] = ()
        if args.max_rtt is not None:
            # the shipped ground settings with only max_rtt_s changed
            config = Path(tmp) / "ground.yaml"
            shipped = (ROOT / "configs" / "ground.yaml").read_text()
            config.write_text(re.sub(r"(?m)^max_rtt_s:.*$", f"max_rtt_s: {args.max_rtt!r}", shipped))
            ground_args = ("--config", str(config))
            print(f"bench_faults: max_rtt_s {args.max_rtt:g} s", flush=True)
        results = fly_all(todo, root, max_parallel=args.parallel, duration_s=args.duration,
                          score_after_s=args.score_after, trajectory="paper-case1",
                          max_wall_s=4 * args.duration + 120, extra_ground_args=ground_args)
    rows = []
    for r in results.values():
        base = results.get("none-0-lockstep" if r.case.lockstep else "none-0-realtime")
        rows.append(_row(r, base if base is not r else None))
    print_table(rows)
    print(f"total wall {time.monotonic() - t0:.0f} s; load average at the end {_loadavg()}")
    if args.json:
        Path(args.json).write_text(json.dumps([dict(zip(HEADER, r, strict=True)) for r in rows], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
