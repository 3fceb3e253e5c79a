"""Replay and plot speed on a 10-minute flight log.

Command::

    python benchmarks/bench_tools.py [--minutes 10] [--log PATH] [--repeat 3] [--json out.json]

Flies ``quadii fly --sim --lockstep`` for ``--minutes`` of trajectory (about 1.5 min of wall time
for 10 min of flight; or reuses ``--log``), then measures on that real log:

* ``quadii replay`` (the controller re-run of :func:`quadii.tools.replay.replay`, reading the log
  included): telemetry frames per second, best and median of ``--repeat`` runs; target >= 20,000;
* the same without reading (the re-run alone);
* ``quadii plot`` (:func:`quadii.tools.plot_command.plot_logs`, every figure, PNG): wall seconds.

Prints PASS/MISS against the targets; never asserts. The machine is shared: best-of-N is the speed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_FPS = 20_000.0


def fly(minutes: float, path: Path) -> None:
    cmd = [sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--duration", str(60.0 * minutes),
           "--log", str(path), "--quiet", "--max-time", "3600"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    print(f"flew {minutes:g} min of trajectory in {time.perf_counter() - t0:.0f} s wall -> {path} "
          f"({path.stat().st_size / 1e6:.1f} MB)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--log", type=Path, help="reuse this flight log instead of flying one")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from quadii.tools.plot_command import plot_logs
    from quadii.tools.replay import replay

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log or Path(tmp) / "long.mcap"
        if args.log is None:
            fly(args.minutes, log)
        rates, rerun, frames = [], [], 0
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = replay(log)
            wall = time.perf_counter() - t0
            frames = r.frames
            rates.append(r.frames / wall)
            rerun.append(r.frames_per_s)
            assert r.identical, "a fresh log must replay bit for bit"   # correctness, not timing
        plot_s = []
        for _ in range(max(1, args.repeat - 1)):
            out = Path(tmp) / "plots"
            t0 = time.perf_counter()
            files = plot_logs([log], out, "png")
            plot_s.append(time.perf_counter() - t0)
    verdict = "PASS" if max(rates) >= TARGET_FPS else "MISS"
    print(f"\nquadii tools benchmark: {frames} control steps in the log; load average {load0:.2f} at start, "
          f"{os.getloadavg()[0]:.2f} at end (shared machine: best of {args.repeat} is the speed)")
    print(f"{'measure':<42}{'best':>12}{'median':>12}  target      verdict")
    print(f"{'replay incl. reading (frames/s)':<42}{max(rates):>12,.0f}{statistics.median(rates):>12,.0f}  "
          f">= {TARGET_FPS:,.0f}  {verdict}")
    print(f"{'replay re-run only (frames/s)':<42}{max(rerun):>12,.0f}{statistics.median(rerun):>12,.0f}")
    print(f"{'plot, all figures, PNG (s)':<42}{min(plot_s):>12.2f}{statistics.median(plot_s):>12.2f}  "
          f"({len(files)} files)")
    if args.json:
        args.json.write_text(json.dumps({"frames": frames, "replay_fps": rates, "rerun_fps": rerun,
                                         "plot_s": plot_s, "verdict": verdict}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
