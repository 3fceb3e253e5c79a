"""What the paper's DO attitude law adds over a stock autopilot's: case 1 and case 2 (realistic).

    python benchmarks/bench_onboard_laws.py [--mavlink] [--duration S]

Rows: the ground's position law (I&I of eqs. 14-19, or the nominal eq. 47) over each onboard
attitude law the simulated vehicle can run: the paper's DO law (section III-B), the nominal
eq. (32), and PX4's attitude and rate controller (``--attitude-law px4``). In process through
``quadii simulate``'s loop (the true position against the reference, scored after 10 s), and
with ``--mavlink`` also over MAVLink (``quadii fly --sim --lockstep``: the ground's score of the
measured position). Prints one table: xy and z RMS (cm), max xy error (cm), diverged or not.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadii.sim.closed_loop import ClosedLoopSim  # noqa: E402
from quadii.sim.scenario import load_scenario  # noqa: E402

SCENARIOS = {"case 1": ("paper-case1-realistic", "paper-case1"), "case 2": ("paper-case2-realistic", "paper-case2")}
PAIRS = [("ii", "do"), ("ii", "nominal"), ("ii", "px4"), ("nominal", "nominal"), ("nominal", "px4")]


def in_process(scenario: str, position_law: str, attitude_law: str, duration: float | None) -> dict[str, float | bool]:
    sc = load_scenario(ROOT / "configs" / "scenarios" / f"{scenario}.yaml").with_laws(position_law, attitude_law)
    r = ClosedLoopSim(sc).run(duration)
    return {"x": r.rms_error_m[0], "y": r.rms_error_m[1], "z": r.rms_error_m[2],
            "max": math.hypot(r.max_error_m[0], r.max_error_m[1]), "diverged": r.diverged}


def over_mavlink(scenario: str, trajectory: str, position_law: str, attitude_law: str,
                 duration: float | None) -> dict[str, float | bool]:
    cmd = [sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json", "--no-log",
           "--sim-scenario", scenario, "--trajectory", trajectory, "--controller", position_law,
           "--sim-attitude-law", attitude_law]
    # the trajectory phase as long as the in-process run (a finite trajectory would end at its last
    # waypoint, before the score's first 10 s are over)
    seconds = duration if duration is not None else load_scenario(
        ROOT / "configs" / "scenarios" / f"{scenario}.yaml").duration_s
    cmd += ["--duration", f"{seconds:g}"]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    s = json.loads(out.stdout)
    rms, mx = s["rms_error_m"], s["max_error_m"]
    nan = float("nan")
    return {"x": rms[0] if rms[0] is not None else nan, "y": rms[1] if rms[1] is not None else nan,
            "z": rms[2] if rms[2] is not None else nan,
            "max": math.hypot(mx[0], mx[1]) if None not in mx[:2] else nan,
            "diverged": bool(s["diverged"]) or s["exit_code"] != 0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mavlink", action="store_true", help="also fly each row over MAVLink (lockstep)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    args = ap.parse_args()
    print(f"{'case':7} {'ground':8} {'onboard':8} {'path':8} {'x cm':>7} {'y cm':>7} {'z cm':>7} {'max xy cm':>10} "
          f"{'diverged':>9}")
    for case, (scenario, trajectory) in SCENARIOS.items():
        for pos, att in PAIRS:
            rows = [("process", in_process(scenario, pos, att, args.duration))]
            if args.mavlink:
                rows.append(("mavlink", over_mavlink(scenario, trajectory, pos, att, args.duration)))
            for path, r in rows:
                print(f"{case:7} {pos:8} {att:8} {path:8} {100 * r['x']:7.2f} {100 * r['y']:7.2f} "
                      f"{100 * r['z']:7.2f} {100 * r['max']:10.2f} {r['diverged']!s:>9}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
