"""Delay margins: paper case 1 in-process with latency each way x law x predictor on/off.

Command (from the repository root)::

    python benchmarks/bench_delay.py [--scenario configs/scenarios/paper-case1-realistic.yaml]
        [--duration 60] [--delays 0,20,30,50,75,100,150] [--json out.json]

Each row is one ``quadii simulate`` closed loop (:class:`quadii.sim.closed_loop.ClosedLoopSim`,
the scenario's world, controller and noise) with the given delay on the downlink
(``sensing.delay_s``: telemetry this old at the ground) and on the uplink
(``latency.uplink_s``: setpoints this late onboard), and a uniform jitter of +-``jitter`` on
every sample and setpoint (``latency.jitter_s``; +-5 ms up to 30 ms each way, +-10 ms above,
none at 0), flown with the I&I + DO law and with the nominal law (47) + DO, each with the
ground's state predictor off and on (the controller file's ``predictor:`` settings). Extra
rows: 80 ms up / 10 ms down (asymmetric) and, with ``--extra``, the predictor's variants.

Columns: RMS and max of the true position minus the reference (world ENU, cm, from
``score_after_s``), the final m/b estimate over the true one, and ``diverged`` (the run stopped:
more than 5 m off or 80 deg of tilt; ``-`` if not). Deterministic for a given seed: the numbers
do not depend on the machine's load. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadii.sim.closed_loop import ClosedLoopSim
from quadii.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENARIO = ROOT / "configs" / "scenarios" / "paper-case1-realistic.yaml"


def jitter_for(delay_s: float) -> float:
    """The jitter of a row: none at 0, +-5 ms up to 30 ms each way, +-10 ms above."""
    if delay_s <= 0.0:
        return 0.0
    return 0.005 if delay_s <= 0.03 + 1e-9 else 0.01


def run_row(base: Scenario, law: str, predictor: bool, down_s: float, up_s: float,
            jitter_s: float) -> dict[str, Any]:
    sc = base.with_laws(position_law=law).with_predictor(predictor).with_latency(down_s, up_s, jitter_s)
    r = ClosedLoopSim(sc).run()
    return {
        "law": law, "predictor": predictor, "down_ms": 1000 * down_s, "up_ms": 1000 * up_s,
        "jitter_ms": 1000 * jitter_s, "rms_cm": [100 * v for v in r.rms_error_m],
        "max_cm": [100 * v for v in r.max_error_m], "mb_ratio": r.mb_estimate / r.mb_true,
        "diverged": r.diverged_reason if r.diverged else "",
    }


def _fmt(row: dict[str, Any]) -> str:
    rms, mx = row["rms_cm"], row["max_cm"]
    cells = " ".join(f"{v:6.2f}" for v in rms) + "  " + " ".join(f"{v:6.1f}" for v in mx)
    div = row["diverged"][:38] or "-"
    return (f"{row['law']:8s} {'on ' if row['predictor'] else 'off'} {row['down_ms']:5.0f} {row['up_ms']:5.0f} "
            f"{row['jitter_ms']:4.0f}  {cells}  {row['mb_ratio']:5.2f}  {div}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s per row (default 60)")
    ap.add_argument("--delays", default="0,20,30,50,75,100,150", help="ms each way, comma-separated")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)
    base = load_scenario(args.scenario, duration_s=args.duration)
    delays = [float(x) / 1000.0 for x in args.delays.split(",") if x.strip()]
    print(f"bench_delay: {args.scenario.name}, {args.duration:g} s per row, load average "
          f"{os.getloadavg()[0]:.1f}")
    p = base.controller.predictor
    print(f"predictor: horizon {'auto' if p.horizon_s is None else p.horizon_s} hold {p.hold_s} s "
          f"lag {p.lag_s} s bias filter {p.bias_filter_s} s")
    print(f"{'law':8s} {'prd'} {'down':>5s} {'up':>5s} {'+-j':>4s}  {'RMS x':>6s} {'y':>6s} {'z':>6s}  "
          f"{'max x':>6s} {'y':>6s} {'z':>6s}  {'m/b':>5s}  diverged")
    rows = []
    t0 = time.perf_counter()
    cases = [(d, d, jitter_for(d)) for d in delays] + [(0.01, 0.08, 0.005)]
    for law in ("ii", "nominal"):
        for predictor in (False, True):
            for down, up, jit in cases:
                row = run_row(base, law, predictor, down, up, jit)
                rows.append(row)
                print(_fmt(row), flush=True)
    print(f"{len(rows)} rows in {time.perf_counter() - t0:.0f} s wall")
    if args.json:
        args.json.write_text(json.dumps({"scenario": str(args.scenario), "duration_s": args.duration,
                                         "predictor": {k: getattr(p, k) for k in p.__slots__},
                                         "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
