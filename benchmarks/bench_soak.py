"""Soak: one long lockstep flight of the repeating case-1 path with mild random link faults (not in CI).

Command (from the repository root)::

    python benchmarks/bench_soak.py [--minutes 30] [--fault loss=0.002 --fault corrupt_per_byte=1e-5]
        [--window 5] [--sample-every 5] [--no-fence-check] [--keep DIR] [--json out.json]

What flies: ``quadii fly --connect udpout:127.0.0.1:PORT --json --log FILE --trajectory paper-case1
--duration MINUTES*60`` (the CLI) against the simulated vehicle of ``quadii sim --lockstep`` in
its own process (``tests/fault_vehicle.py``, engine ``tests/degradation_harness.py``), over
``paper-case1-realistic.yaml``. ``paper-case1`` is the paper's two sinusoids (0.5 and 0.3 rad/s):
an endless path that repeats every 2 pi / 0.1 = 62.8 s, so 30 minutes fly it 28.6 times; no new
trajectory option was needed (``--duration`` sets the length of the trajectory phase).

Faults (both directions, from 4 simulated s after arming): by default 0.2 % independent loss,
0.5 % duplication and 1e-5 corruption per byte. Lockstep rules out the rest of the "mild" set:
latency, jitter and reordering hold packets on the simulated clock, which lockstep stops while it
waits (every such packet would cost a 0.1 s wall timeout). Each lost exchange still costs one
0.1 s lockstep timeout, which is why the loss is low.

Printed:

* **memory**: resident set size (``VmRSS`` of ``/proc/PID/status``) of the ground and vehicle
  processes, sampled every ``--sample-every`` wall s: first sample, then one per tenth of the run,
  last; the growth from the first sample in the trajectory phase to the last, in MB and MB/h;
* **loop latency** per ``--window`` minutes of vehicle time of the trajectory phase: from a
  LOCAL_POSITION_NED frame's receive time (``/mavlink/rx`` log time, taken after decoding)
  to the SET_ATTITUDE_TARGET answering it (``/mavlink/tx`` with the same ``vehicle_time_s``):
  count, median, p90, p99, max in ms; first vs last window (drift);
* **log completeness**: messages per topic vs what the rates predict over the flight's vehicle
  (or wall) span, the writer's dropped count (last ``/ground/log_stats``), clean close, and
  ``quadii log info`` on the file (its exit code and output);
* the flight: outcome, exit codes, tracebacks, RMS, failsafes, lockstep timeouts, the faults' counters.

Ground settings: ``configs/ground.yaml`` as shipped (``--no-fence-check`` turns the preflight
plan-in-fence check off). The check samples the whole 30-minute plan (18,000 points) before arming;
the lockstep vehicle falls back to real time meanwhile and queues telemetry. Before the vehicle
matched setpoints to frames by their time stamps it took the backlog's answers as answers to its
latest frames and stayed that many 10 ms steps behind for the rest of the flight (the I&I estimate
hit its bound 0.6-3.2 s into the trajectory); this benchmark found it.

Nothing is asserted. A 30-minute run takes about 6.5 min of flight plus about 4 min reading the
265 MB log on the shared 2-core machine (2026-12-17).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.degradation_harness import FaultCase, FlightResult, fly  # noqa: E402

MSG_LOCAL_POSITION_NED = 32
MSG_SET_ATTITUDE_TARGET = 82


def rss_mb(pid: int) -> float | None:
    """Resident set size of ``pid`` in MB (None if it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class Sampler:
    """Memory of both processes over wall time: (wall s since start, ground MB, vehicle MB)."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.samples: list[tuple[float, float | None, float | None]] = []

    def __call__(self, vehicle_pid: int, ground_pid: int) -> None:
        self.samples.append((time.monotonic() - self.t0, rss_mb(ground_pid), rss_mb(vehicle_pid)))


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))]


def latencies(log: Path) -> list[tuple[float, float]]:
    """(vehicle t s, ms from a position frame's receive to its setpoint's send), every answered frame."""
    from quadii.flightlog.fastread import iter_topic_messages

    rx: dict[float, float] = {}
    out = []
    for topic, log_ns, p in iter_topic_messages(log, ["/mavlink/rx", "/mavlink/tx"]):
        vt = p.get("vehicle_time_s")
        if vt is None:
            continue
        # a frame's wall time is its log time (log format 1 also wrote it as wall_time_s)
        wall = p.get("wall_time_s", log_ns / 1e9)
        if topic == "/mavlink/rx" and p["msg_id"] == MSG_LOCAL_POSITION_NED:
            rx[vt] = wall
        elif topic == "/mavlink/tx" and p["msg_id"] == MSG_SET_ATTITUDE_TARGET and vt in rx:
            out.append((vt, 1000.0 * (wall - rx.pop(vt))))
    return out


def latency_windows(lat: list[tuple[float, float]], t0: float, t1: float, window_s: float) -> list[dict[str, float]]:
    rows = []
    start = t0
    while start < t1 - 1e-9:
        end = min(start + window_s, t1)
        ms = [v for t, v in lat if start <= t < end]
        if ms:
            rows.append({"from_min": (start - t0) / 60, "to_min": (end - t0) / 60, "n": len(ms),
                         "p50": statistics.median(ms), "p90": _pct(ms, 0.9), "p99": _pct(ms, 0.99), "max": max(ms)})
        start = end
    return rows


def log_completeness(r: FlightResult) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    from quadii.flightlog import read_log
    from quadii.flightlog.reader import topic_counts

    assert r.log_path is not None
    counts = topic_counts(r.log_path)
    stats = read_log(r.log_path, topics=["/ground/log_stats"]).payloads("/ground/log_stats")
    phases = r.summary.get("phases", [])
    vt = [p["t_vehicle_s"] for p in phases if p["t_vehicle_s"] is not None]
    v_span = vt[-1] - vt[0] if len(vt) >= 2 else 0.0
    w_span = phases[-1]["t_wall_s"] if phases else 0.0
    fs = r.vehicle.get("fault_stats") or {}
    down = fs.get("tx", {})
    delivered = down.get("delivered", 0) / down["offered"] if down.get("offered") else 1.0
    expected = {  # topic: (expected count, what it is from)
        "/vehicle/local_position": (100.0 * v_span * delivered, "100 Hz x vehicle span x datagrams delivered"),
        "/vehicle/attitude": (100.0 * v_span * delivered, "100 Hz x vehicle span x delivered"),
        "/vehicle/heartbeat": (1.0 * v_span * delivered, "1 Hz x vehicle span x delivered"),
        "/ground/setpoint": (float(counts.get("/vehicle/local_position", 0)), "one per position sample"),
        "/ground/link": (w_span, "1 Hz x wall span"),
        "/ground/log_stats": (w_span, "1 Hz x wall span"),
    }
    rows = []
    for topic, n in sorted(counts.items()):
        exp, why = expected.get(topic, (float("nan"), ""))
        rows.append({"topic": topic, "count": n, "expected": exp, "ratio": n / exp if exp and exp == exp else None,
                     "from": why})
    info = subprocess.run([sys.executable, "-m", "quadii.cli", "log", "info", str(r.log_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    extra = {"vehicle_span_s": v_span, "wall_span_s": w_span, "downlink_delivered": delivered,
             "dropped": stats[-1]["dropped"] if stats else None, "clean": r.log_clean,
             "log_info_exit": info.returncode, "log_info": info.stdout.strip() + info.stderr.strip(),
             "log_mb": r.log_path.stat().st_size / 1e6}
    return rows, extra


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="trajectory phase, simulated minutes (default 30)")
    p.add_argument("--fault", action="append", metavar="KEY=VALUE",
                   help="link faults (default loss=0.002, duplicate=0.005, corrupt_per_byte=1e-5)")
    p.add_argument("--window", type=float, default=5.0, help="latency window, simulated minutes (default 5)")
    p.add_argument("--sample-every", type=float, default=5.0, help="memory sample period, wall s (default 5)")
    p.add_argument("--no-fence-check", action="store_true",
                   help="turn the preflight plan-in-fence check off (configs/ground.yaml has it on)")
    p.add_argument("--keep", help="keep the log and stderr in this directory")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args()
    faults = tuple(args.fault or ["loss=0.002", "duplicate=0.005", "corrupt_per_byte=1e-5"])
    case = FaultCase("soak", f"{args.minutes:g} min", faults, lockstep=True)
    print(f"bench_soak: {args.minutes:g} simulated min lockstep, faults {' '.join(faults)} (both directions)",
          flush=True)
    sampler = Sampler()
    with tempfile.TemporaryDirectory(prefix="bench_soak_") as tmp:
        workdir = Path(args.keep) if args.keep else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        ground_cfg = workdir / "ground.yaml"
        text = (ROOT / "configs" / "ground.yaml").read_text()
        if args.no_fence_check:
            text = text.replace("check_plan_in_fence: true", "check_plan_in_fence: false")
        ground_cfg.write_text(text)
        r = fly(case, workdir, duration_s=60.0 * args.minutes, score_after_s=10.0, trajectory="paper-case1",
                max_wall_s=3600.0 + 60.0 * args.minutes, monitor=sampler, monitor_every_s=args.sample_every,
                extra_ground_args=("--config", str(ground_cfg)))
        report = analyse(r, sampler, args.window * 60.0)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=str))
    return 0


def chunk_index_memory(log: Path) -> tuple[int, float]:
    """The number of chunks in ``log`` and the MB its summary (mostly ChunkIndex records) takes in memory.

    mcap's writer keeps one ChunkIndex per chunk written (for the summary at close); reading the
    summary builds the same records, so tracemalloc around it measures what the writer holds.
    """
    import tracemalloc

    from mcap.reader import make_reader

    with log.open("rb") as f:
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            summary = make_reader(f).get_summary()
            held = tracemalloc.get_traced_memory()[0] - before
        finally:
            tracemalloc.stop()
    return (len(summary.chunk_indexes) if summary is not None else 0), held / 1e6


def analyse(r: FlightResult, sampler: Sampler, window_s: float) -> dict[str, Any]:
    s = r.summary
    runner = r.vehicle.get("runner", {})
    print(f"flight: outcome {r.outcome}, ground exit {r.ground_code}, vehicle exit {r.vehicle_code}, "
          f"tracebacks ground {r.ground_traceback} vehicle {r.vehicle_traceback}, stalled {r.stalled}, "
          f"wall {r.wall_s:.0f} s, simulated {s.get('sim_seconds', 0):.0f} s "
          f"({s.get('realtime_factor', 0):.1f}x real time over the whole flight)")
    print(f"  RMS {r.rms_cm:.2f} cm 3-D ({' / '.join(f'{a:.2f}' for a in r.rms_axes_cm)} x/y/z) from 10 s on, "
          f"max {r.max_cm:.2f} cm; ground failsafes {r.ground_failsafes or '-'}; vehicle failsafes "
          f"{r.vehicle_failsafes or '-'}; disarmed on the ground {r.vehicle_disarmed_on_ground}")
    print(f"  lockstep waits {runner.get('lockstep_waits')}, timeouts {runner.get('lockstep_timeouts')}; "
          f"faults {r.vehicle.get('fault_stats')}")
    # -- memory
    samples = [(t, g, v) for t, g, v in sampler.samples if g is not None and v is not None]
    phases = s.get("phases", [])
    traj_wall = next((p["t_wall_s"] for p in phases if p["phase"] == "trajectory"), 0.0)
    print("\nmemory (RSS, MB)\n| wall s | ground | vehicle |\n|---|---|---|")
    picks = sorted({0, len(samples) - 1, *(round(i * (len(samples) - 1) / 10) for i in range(11))}) if samples else []
    for i in picks:
        t, g, v = samples[i]
        print(f"| {t:.0f} | {g:.1f} | {v:.1f} |")
    mem: dict[str, Any] = {"samples": samples}
    in_flight = [x for x in samples if x[0] >= traj_wall + 10.0] or samples
    if len(in_flight) >= 2:
        (ta, ga, va), (tb, gb, vb) = in_flight[0], in_flight[-1]
        hours = max(tb - ta, 1e-9) / 3600.0
        mem.update(ground_start=ga, ground_end=gb, vehicle_start=va, vehicle_end=vb, wall_span_s=tb - ta)
        print(f"trajectory phase, {ta:.0f} s -> {tb:.0f} s wall: ground {ga:.1f} -> {gb:.1f} MB "
              f"({gb - ga:+.1f} MB, {(gb - ga) / hours:+.1f} MB/h), vehicle {va:.1f} -> {vb:.1f} MB "
              f"({vb - va:+.1f} MB, {(vb - va) / hours:+.1f} MB/h)")
    if r.log_path is not None:
        chunks, index_mb = chunk_index_memory(r.log_path)
        mem.update(chunks=chunks, chunk_index_mb=index_mb)
        print(f"the log's {chunks} chunks: their index records (with the schemas, channels and statistics) "
              f"take {index_mb:.2f} MB in memory, {1e3 * index_mb / max(chunks, 1):.2f} kB per chunk; mcap's "
              "writer holds them until close")
    # -- latency
    report: dict[str, Any] = {"memory": mem}
    if r.log_path is not None and r.trajectory_t0 is not None:
        t_end = next((p["t_vehicle_s"] for p in phases if p["phase"] == "land"), None) or r.trajectory_t0
        lat = latencies(r.log_path)
        rows = latency_windows(lat, r.trajectory_t0, t_end, window_s)
        print("\nloop latency (position frame received -> its setpoint sent, ms), trajectory phase\n"
              "| minutes | n | p50 | p90 | p99 | max |\n|---|---|---|---|---|---|")
        for w in rows:
            print(f"| {w['from_min']:.0f}-{w['to_min']:.0f} | {w['n']} | {w['p50']:.3f} | {w['p90']:.3f} | "
                  f"{w['p99']:.3f} | {w['max']:.1f} |")
        if len(rows) >= 2:
            print(f"first vs last window: p50 {rows[0]['p50']:.3f} -> {rows[-1]['p50']:.3f} ms, "
                  f"p99 {rows[0]['p99']:.3f} -> {rows[-1]['p99']:.3f} ms")
        report["latency_windows"] = rows
        # -- log completeness
        counts, extra = log_completeness(r)
        print(f"\nlog: {extra['log_mb']:.0f} MB, clean close {extra['clean']}, writer dropped {extra['dropped']}, "
              f"vehicle span {extra['vehicle_span_s']:.0f} s, wall span {extra['wall_span_s']:.0f} s, "
              f"downlink datagrams delivered {100 * extra['downlink_delivered']:.2f} %")
        print("| topic | count | expected | ratio | expected from |\n|---|---|---|---|---|")
        for c in counts:
            ratio = "-" if c["ratio"] is None else f"{c['ratio']:.4f}"
            exp = "-" if c["ratio"] is None else f"{c['expected']:.0f}"
            print(f"| `{c['topic']}` | {c['count']} | {exp} | {ratio} | {c['from']} |")
        print(f"\n`quadii log info` exit {extra['log_info_exit']}:\n{extra['log_info']}")
        report.update(log_counts=counts, log=extra)
    report["flight"] = {"outcome": r.outcome, "ground_code": r.ground_code, "vehicle_code": r.vehicle_code,
                        "rms_cm": r.rms_cm, "wall_s": r.wall_s, "summary": s, "vehicle": r.vehicle}
    return report


if __name__ == "__main__":
    sys.exit(main())
