"""Replay and plot speed on a 10-minute flight log.

Command::

    python benchmarks/bench_tools.py [--minutes 10] [--log PATH] [--repeat 3] [--json out.json]
                                     [--baseline TREE [--baseline-log PATH]]

Flies ``quadii fly --sim --lockstep`` for ``--minutes`` of trajectory (about 1.5 min of wall time
for 10 min of flight; or reuses ``--log``), then measures on that real log:

* ``quadii replay`` (the controller re-run of :func:`quadii.tools.replay.replay`, reading the log
  included): telemetry frames per second, best and median of ``--repeat`` runs; target >= 20,000;
* the same without reading (the re-run alone);
* ``quadii plot`` (:func:`quadii.tools.plot_command.plot_logs`, every figure, PNG): wall seconds.

With ``--baseline TREE`` (another checkout, e.g. ``git worktree add /tmp/base <commit>``) the
replay is also timed A/B: ``--repeat`` rounds, each running the replay once in a fresh process
from this tree and once from TREE (alternating which goes first), on the same log, so that both
see the same load on a shared machine. A tree from before log format 2 (quadii-flightlog/2) cannot
replay a format-2 log bit for bit (it does not round the float32 fields back): give it a log it
wrote itself with ``--baseline-log`` (a 10-minute flight of that tree), and each tree replays its
own log.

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


#: one replay (reading included) in a fresh process: prints frames / wall seconds
_ONE_REPLAY = ("import sys, time\nfrom quadii.tools.replay import replay\nt0 = time.perf_counter()\n"
               "r = replay(sys.argv[1])\nwall = time.perf_counter() - t0\nassert r.identical\n"
               "print(r.frames / wall)\n")


def replay_fps_in(tree: Path, log: Path) -> float:
    """Replay frames/s of the source tree ``tree`` (its packages first on the path), in a child process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", _ONE_REPLAY, str(log)], cwd=tree, env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def ab_replay(baseline: Path, log: Path, rounds: int, baseline_log: Path | None = None) -> dict[str, list[float]]:
    """Replay frames/s of this tree and of ``baseline``, interleaved (the first of each round alternates).

    ``baseline_log``: the log the baseline replays (default: ``log``, the one this tree replays).
    """
    trees = {"this tree": (ROOT, log), f"baseline {baseline}": (baseline, baseline_log or log)}
    rates: dict[str, list[float]] = {name: [] for name in trees}
    for k in range(rounds):
        for name, (tree, its_log) in (list(trees.items()) if k % 2 == 0 else list(trees.items())[::-1]):
            rates[name].append(replay_fps_in(tree, its_log))
    return rates


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--log", type=Path, help="reuse this flight log instead of flying one")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--baseline", type=Path, help="another source tree to time the replay against (A/B)")
    ap.add_argument("--baseline-log", type=Path, help="with --baseline: the log the baseline tree replays "
                    "(one it wrote; default: the same log as this tree)")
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
        ab = ab_replay(args.baseline.resolve(), log, args.repeat, args.baseline_log) if args.baseline else {}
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
    for name, fps in ab.items():
        print(f"{'A/B replay, ' + name:<42}{max(fps):>12,.0f}{statistics.median(fps):>12,.0f}  "
              f"(fresh process per run, {len(fps)} runs interleaved)")
    if args.json:
        args.json.write_text(json.dumps({"frames": frames, "replay_fps": rates, "rerun_fps": rerun,
                                         "plot_s": plot_s, "verdict": verdict, "ab_replay_fps": ab}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
