"""Run many closed-loop scenarios and score each: the interface every sweep backend calls.

:func:`run_batch` takes scenarios (each already carries its laws, seed and duration) and
returns one :class:`RunScore` per scenario, in order. A run's numbers depend only on its
scenario: not on which other runs share the batch, the batch's size or order, the process
or the machine (the sweep's tables are identical whatever the backend and worker count).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from quadii.sim.closed_loop import ClosedLoopSim
from quadii.sim.scenario import Scenario

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class RunScore:
    """One run's score. Errors are true position minus reference, world ENU, m, after
    ``score_after_s`` (NaN when the run ended before it).

    Attributes:
        rms_error_m: RMS error per axis (x, y, z), m.
        max_error_m: largest |error| per axis, m.
        mb_estimate: the law's final m/b, kg rad^2/(N s^2) (the nominal m_N/b_N for eq. 47).
        mb_true: the simulated vehicle's m/b.
        sim_seconds: simulated time reached, s (less than the duration when it diverged).
        vehicle_steps: physics steps simulated.
        diverged: the run left the envelope (quadii.sim.closed_loop: 5 m, 80 deg, non-finite).
        diverged_reason: why, with the time ('' when it did not).
        wall_seconds: wall time attributed to the run, s (its batch's time shared out: the only
            number that depends on the machine).
    """

    rms_error_m: Vec3
    max_error_m: Vec3
    mb_estimate: float
    mb_true: float
    sim_seconds: float
    vehicle_steps: int
    diverged: bool
    diverged_reason: str
    wall_seconds: float

    @property
    def rms_xy_m(self) -> float:
        """sqrt(rms_x^2 + rms_y^2): the horizontal RMS error, m."""
        return math.hypot(self.rms_error_m[0], self.rms_error_m[1])

    @property
    def mb_error_ratio(self) -> float:
        """m/b estimate over the true m/b, minus 1."""
        return self.mb_estimate / self.mb_true - 1.0


def run_batch(scenarios: Sequence[Scenario]) -> list[RunScore]:
    """Score every scenario's closed loop (``quadii simulate``'s semantics), in order."""
    out: list[RunScore] = []
    for sc in scenarios:
        wall0 = time.perf_counter()
        r = ClosedLoopSim(sc).run()
        steps = round(r.sim_seconds * sc.rates.physics_hz)
        out.append(RunScore(r.rms_error_m, r.max_error_m, r.mb_estimate, r.mb_true, r.sim_seconds, steps,
                            r.diverged, r.diverged_reason, time.perf_counter() - wall0))
    return out
