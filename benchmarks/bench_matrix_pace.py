"""How many of the degradation matrix's real-time flights a machine flies at once within their bounds.

Command (from the repository root)::

    python benchmarks/bench_matrix_pace.py [--parallel 4] [--stagger 0.7]

Flies the rows of ``tests/test_degradation.py`` (the short flights of the suite, through
``tests.degradation_harness.fly_all``, as its fixture does) ``--parallel`` at a time, starts
``--stagger`` wall s apart, then judges each row with the test's own checks. Prints one line per
row (wall s, RMS cm, extra RMS over its baseline, the verdict) and the matrix's wall time: the
figure the suite's time depends on (the fixture holds every xdist worker while it flies).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests import test_degradation as matrix  # noqa: E402  (the checkout's tests package)
from tests.degradation_harness import fly_all  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--parallel", type=int, default=4, help="flights at a time (default 4, the suite's)")
    p.add_argument("--stagger", type=float, default=0.7, help="wall s between starts (default 0.7, the suite's)")
    args = p.parse_args()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="matrix-pace-") as tmp:
        results = fly_all(matrix.CASES, Path(tmp), max_parallel=args.parallel, stagger_s=args.stagger)
    wall = time.monotonic() - t0
    failed = 0
    print(f"{'row':38s} {'wall s':>7s} {'RMS cm':>7s} {'extra':>7s}  verdict")
    for case in matrix.CASES:
        r = results[case.name]
        verdict = "ok"
        if case.name != matrix.LOCKSTEP_DUPLICATE:       # judged through its baseline's row in the test
            try:
                matrix.test_degradation_row(results, case.name)
            except AssertionError as err:
                failed += 1
                verdict = "FAIL " + str(err).splitlines()[0][:120]
        extra = r.rms_cm - matrix._baseline(results, case).rms_cm
        print(f"{case.name:38s} {r.wall_s:7.1f} {r.rms_cm:7.2f} {extra:+7.2f}  {verdict}")
    print(f"parallel {args.parallel}, stagger {args.stagger:g} s: matrix {wall:.1f} s wall, "
          f"{failed} of {len(matrix.CASES) - 1} rows failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
