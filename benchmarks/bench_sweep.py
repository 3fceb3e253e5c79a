"""Vehicle-steps/s of ``quadii sweep`` against one ``quadii simulate`` of the same scenario, same run.

    python benchmarks/bench_sweep.py [--scenario paper-case2-realistic] [--duration 20]
                                     [--workers N] [--repeat 3] [--big 1000]
                                     [--crazyflow /path/to/python-with-crazyflow]

Measures, on this machine and in this run (best of ``--repeat``):

* **simulate**: ``quadii simulate SCENARIO --duration D --json`` in a subprocess. Its own
  figure is the closed loop's time (``wall_seconds``: no start-up), and the whole command's.
* **sweep, 48 runs**: a spec of the shape issue #16 judges (2 laws x 3 mass scales x 2
  delays x 4 seeds, D s each) through ``quadii sweep --json``: its ``vehicle_steps_per_s``
  (vehicle steps over the runs' compute span, start-up excluded like simulate's figure), and
  the whole command's (start-up, scenario building and workers included).
* **sweep, --big runs** (1,000 by default: 2 laws x 5 mass scales x 2 delays x 50 seeds).
* **memory per world**: the peak traced allocation of one in-process batch of 64 worlds,
  per world (a worker holds one batch at a time).
* **crazyflow** (optional, ``--crazyflow PYTHON``: an interpreter with crazyflow installed):
  its attitude-controlled drone-steps/s at 1,000 worlds, 500 Hz, on the same machine.

The ratios are sweep over simulate; issue #16's target is 10x (and >= 1M vehicle-steps/s).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CRAZYFLOW = """
import sys, time
import jax, jax.numpy as jnp
from crazyflow.sim import Sim
from crazyflow.control import Control
n = int(sys.argv[1])
sim = Sim(n_worlds=n, control=Control.attitude, freq=500, attitude_freq=500)
sim.reset()
sim.attitude_control(jnp.zeros((n, 1, 4)).at[..., 3].set(0.3))
sim.step(500); jax.block_until_ready(sim.data.states.pos)
best = 0.0
for _ in range(3):
    t = time.perf_counter(); sim.step(2000); jax.block_until_ready(sim.data.states.pos)
    best = max(best, n * 2000 / (time.perf_counter() - t))
print(best)
"""


def _quadii(*args: str) -> tuple[dict[str, object], float]:
    """Run ``quadii ARGS --json``; (its JSON, the command's wall time, s)."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "quadii.cli", *args, "--json"], cwd=ROOT, capture_output=True,
                         text=True, check=False)
    wall = time.perf_counter() - t0
    if out.returncode not in (0, 1):        # 1: the run diverged (simulate): still a measurement
        raise SystemExit(f"quadii {' '.join(args)}: exit {out.returncode}\n{out.stderr}")
    return json.loads(out.stdout), wall


def simulate_rate(scenario: str, duration: float, repeat: int) -> tuple[float, float]:
    """(best loop steps/s, best whole-command steps/s) of one quadii simulate."""
    loop = whole = 0.0
    for _ in range(repeat):
        r, wall = _quadii("simulate", scenario, "--duration", str(duration))
        steps = float(r["sim_seconds"]) * 1000.0      # type: ignore[arg-type]
        loop = max(loop, steps / float(r["wall_seconds"]))       # type: ignore[arg-type]
        whole = max(whole, steps / wall)
    return loop, whole


def _spec(path: Path, scenario: str, duration: float, masses: list[float], seeds: int) -> int:
    path.write_text(
        f"scenario: {scenario}\ncontrollers: [ii, nominal]\nseeds: {seeds}\nduration_s: {duration}\n"
        f"vary:\n  true_vehicle.mass_kg.scale: {masses}\n  sensing.delay_s: [0.0, 0.03]\n")
    return 2 * len(masses) * 2 * seeds


def sweep_rate(scenario: str, duration: float, masses: list[float], seeds: int, workers: int | None,
               repeat: int) -> tuple[int, float, float, dict[str, object]]:
    """(runs, best vehicle_steps_per_s, best whole-command steps/s, the last JSON) of quadii sweep."""
    best = whole = 0.0
    last: dict[str, object] = {}
    runs = 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            spec = Path(tmp) / "bench.yaml"
            runs = _spec(spec, scenario, duration, masses, seeds)
            extra = ["--workers", str(workers)] if workers else []
            last, wall = _quadii("sweep", str(spec), "--out", str(Path(tmp) / "out"), *extra)
        steps = float(last["vehicle_steps_per_s"]) * float(last.get("compute_s", last["wall_s"]))  # type: ignore[arg-type]
        best = max(best, float(last["vehicle_steps_per_s"]))     # type: ignore[arg-type]
        whole = max(whole, steps / wall)
    return runs, best, whole, last


def memory_per_world(scenario: str, duration: float, worlds: int = 64) -> float:
    """Peak traced bytes of one in-process batch of ``worlds`` runs, per world."""
    from quadii.configio import find_config
    from quadii.sim.scenario import load_scenario
    from quadii.sweep.engine import run_batch

    path = find_config(scenario, "scenarios", "scenario")
    scenarios = [load_scenario(path, duration_s=duration, seed=s) for s in range(worlds)]
    run_batch(scenarios[:1])                        # load the compiled loop first
    tracemalloc.start()
    run_batch(scenarios)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / worlds


def crazyflow_rate(python: str, worlds: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:      # (MuJoCo writes a log file where it runs)
        out = subprocess.run([python, "-c", CRAZYFLOW, str(worlds)], capture_output=True, text=True, check=True,
                             cwd=tmp)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper-case2-realistic")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s per run")
    ap.add_argument("--workers", type=int, help="sweep workers (default: every core)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big", type=int, default=1000, help="runs of the large sweep (0: skip)")
    ap.add_argument("--crazyflow", help="a Python interpreter with crazyflow installed (optional)")
    args = ap.parse_args()

    print(f"# bench_sweep on {os.cpu_count()} cores, {args.scenario}, {args.duration:g} s runs, "
          f"{time.strftime('%Y-%m-%d %H:%M')}")
    # compiled code built or loaded once, untimed (the first run after an edit compiles)
    simulate_rate(args.scenario, 1.0, 1)
    sweep_rate(args.scenario, 11.0, [1.0], 1, args.workers, 1)      # (score_after_s is 10 s)
    sim_loop, sim_whole = simulate_rate(args.scenario, args.duration, args.repeat)
    rows = [("quadii simulate (1 run)", 1, sim_loop, sim_whole)]
    runs, rate, whole, js = sweep_rate(args.scenario, args.duration, [1.0, 1.3, 1.6], 4, args.workers,
                                       args.repeat)
    rows.append((f"quadii sweep ({runs} runs)", runs, rate, whole))
    medians = js.get("median_rms_xy_m")
    if args.big:
        seeds = max(1, args.big // 20)
        runs_big, rate_big, whole_big, _ = sweep_rate(args.scenario, args.duration,
                                                      [0.8, 1.0, 1.2, 1.4, 1.6], seeds, args.workers, 1)
        rows.append((f"quadii sweep ({runs_big} runs)", runs_big, rate_big, whole_big))
    print()
    print("| what | runs | vehicle-steps/s (compute) | x simulate | vehicle-steps/s (whole command) | x simulate |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, n, r, w in rows:
        print(f"| {name} | {n} | {r:,.0f} | {r / sim_loop:.1f} | {w:,.0f} | {w / sim_whole:.1f} |")
    if args.crazyflow:
        cf = crazyflow_rate(args.crazyflow, 1000)
        print(f"| crazyflow, 1000 worlds (attitude control, 500 Hz; no ground law) | 1000 | {cf:,.0f} | | | |")
    print()
    print(f"memory per world (one batch of 64, {args.duration:g} s runs): "
          f"{memory_per_world(args.scenario, args.duration) / 1024:.0f} KiB")
    print(f"median xy RMS of the {runs}-run sweep, m: {medians}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
