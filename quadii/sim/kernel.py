"""The simulated world's inner loop: physics, disturbances, sensors and the onboard loop.

:func:`advance_steps` runs the physics steps between two calls of the world (the 10 steps
between ground ticks at 1 kHz / 100 Hz) over the world's records (:mod:`quadii.records`):
the rigid body and its drive (:data:`~quadii.model.dynamics.BODY`,
:data:`~quadii.model.dynamics.DRIVE`), the onboard loop (:data:`~quadii.onboard.ONBOARD`)
and its law (:data:`~quadii.control.attitude_law.LAW_STATE`), plus the onboard noise blocks
and the telemetry sensor's ring. It is a :func:`quadii.jit.jit` function calling the
model's and the laws' own functions: compiled where numba is installed, the same code
interpreted where not.

It never raises: it returns the number of steps done and a status. A step is committed
whole or not at all (except that Theta_d may have been propagated before a law rejects its
inputs); the world raises the error of the status, or refills a used-up noise block from
its seeded generator and calls again.

Frames and units as in the model: world ENU, body FLU, SI units, quaternions (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from quadii import jit as jit_mod
from quadii.control.attitude_law import OK, LawConstants
from quadii.jit import jit
from quadii.model.disturbances import DisturbanceTable, disturbance_at
from quadii.model.dynamics import DynamicsConstants, rk4_step
from quadii.model.sensing import perturbed_attitude
from quadii.onboard import OnboardConstants, onboard_update

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: statuses of :func:`advance_steps` beyond the onboard loop's (quadii.onboard, attitude_law)
NEED_NOISE, BAD_ESTIMATE, BAD_PHYSICS = 10, 11, 12
DONE = OK


class Noise(NamedTuple):
    """An onboard noise source: its block (rows of 3 samples), the cursor into it, on/off."""

    block: F64
    cursor: I64
    on: bool


class WorldRecords(NamedTuple):
    """Everything :func:`advance_steps` reads and changes (the world's own records, not copies)."""

    body: Any                   # the records' data containers (quadii.records)
    drive: Any
    dynamics: DynamicsConstants
    onboard_constants: OnboardConstants
    onboard: Any
    law_constants: LawConstants
    law: Any
    disturbance: DisturbanceTable
    attitude_noise: Noise
    gyro_noise: Noise
    ring: F64                   # the telemetry sensor's history (quadii.model.sensing)
    ring_count: F64


@jit
def _record(ring: F64, row: int, t: float, body: Any) -> None:
    """The true state at time t (s) into row ``row`` of the sensor ring."""
    ring[row, 0] = t
    ring[row, 1], ring[row, 2], ring[row, 3] = body.position[0], body.position[1], body.position[2]
    ring[row, 4], ring[row, 5], ring[row, 6] = body.velocity[0], body.velocity[1], body.velocity[2]
    ring[row, 7], ring[row, 8] = body.attitude[0], body.attitude[1]
    ring[row, 9], ring[row, 10] = body.attitude[2], body.attitude[3]
    ring[row, 11], ring[row, 12], ring[row, 13] = body.body_rates[0], body.body_rates[1], body.body_rates[2]


@jit
def advance_steps(r: WorldRecords, first: int, n: int, every: int, dt: float, motors: bool,
                  disturbed: bool) -> tuple[int, int]:
    """Run physics steps ``first .. first + n - 1`` (step k at time k dt, s) over ``r``.

    Every ``every`` steps the onboard loop (with ``motors``; else the rotors stop) sets the
    command from the noisy estimate; then the body is integrated under the disturbances
    (with ``disturbed``) and the new state recorded at (k + 1) dt. Returns (steps done,
    status): DONE, or the status of the first step not done.
    """
    # records and arrays bound once per call: inside the loop numba then counts no references
    body, drive, onb, law = r.body[0], r.drive[0], r.onboard[0], r.law[0]
    att, att_i, att_on = r.attitude_noise
    gyro, gyro_i, gyro_on = r.gyro_noise
    ring, count = r.ring, r.ring_count
    for i in range(n):
        k = first + i
        t = k * dt
        if k % every == 0:
            if not motors:
                drive.command[0], drive.command[1], drive.command[2], drive.command[3] = 0.0, 0.0, 0.0, 0.0
            else:
                a, g = att_i[0], gyro_i[0]
                if (att_on and a >= att.shape[0]) or (gyro_on and g >= gyro.shape[0]):
                    return i, NEED_NOISE
                q = (body.attitude[0], body.attitude[1], body.attitude[2], body.attitude[3])
                w = (body.body_rates[0], body.body_rates[1], body.body_rates[2])
                if att_on:                               # drawn attitude first, then gyro
                    q = perturbed_attitude(q, (att[a, 0], att[a, 1], att[a, 2]))
                    if q[0] != q[0]:
                        return i, BAD_ESTIMATE
                if gyro_on:
                    w = (w[0] + gyro[g, 0], w[1] + gyro[g, 1], w[2] + gyro[g, 2])
                c = drive.command
                status = onboard_update(r.onboard_constants, r.law_constants, onb, law, t, q, w,
                                        (c[0], c[1], c[2], c[3]))
                if status != OK:
                    return i, status
                att_i[0] += 1 if att_on else 0
                gyro_i[0] += 1 if gyro_on else 0
                c[0], c[1], c[2], c[3] = onb.command[0], onb.command[1], onb.command[2], onb.command[3]
        if disturbed:
            disturbance_at(r.disturbance, t, drive)
        else:
            drive.torque[0], drive.torque[1], drive.torque[2] = 0.0, 0.0, 0.0
            drive.force[0], drive.force[1], drive.force[2] = 0.0, 0.0, 0.0
        if not rk4_step(r.dynamics, body, drive, dt):
            return i, BAD_PHYSICS
        _record(ring, int(count[0]) % ring.shape[0], (k + 1) * dt, body)
        count[0] += 1.0
    return n, DONE


def _warm_up(fn: Callable[..., tuple[int, int]]) -> None:
    """Compile (first run on a machine) or load the cached code now: a zero-step call on
    records of the types the world passes, so no simulated vehicle stalls at its first step;
    and the onboard loop's Theta_d propagation that the vehicle's Python side calls (its first
    setpoint would otherwise wait for the compiler in flight)."""
    from quadii.control.attitude_law import new_law_state
    from quadii.control.gains import AttitudeGains
    from quadii.model.disturbances import DisturbanceModel
    from quadii.model.dynamics import BODY, DRIVE
    from quadii.model.params import VehicleParams
    from quadii.onboard import ONBOARD, propagate_to

    p = VehicleParams("warm-up", 0.03, 0.05, 9.81, (1e-5, 1e-5, 2e-5), 1e-7, 2.5e-7, 5e-9)
    noise = Noise(np.zeros((0, 3)), np.zeros(1, dtype=np.int64), False)
    r = WorldRecords(BODY.new().data, DRIVE.new().data, DynamicsConstants.of(p), OnboardConstants.of(p),
                     ONBOARD.new().data, LawConstants.of(0, p, AttitudeGains()), new_law_state().data,
                     DisturbanceModel().table(),
                     noise, noise, np.zeros((2, 14)), np.zeros(1))
    fn(r, 0, 0, 1, 0.001, False, False)
    propagate_to(ONBOARD.new().data, 0.0)


_READY = False
Stepper = Callable[[WorldRecords, int, int, int, float, bool, bool], tuple[int, int]]


def kernel() -> Stepper:
    """:func:`advance_steps`, built (compiled, or loaded from numba's cache) on the first call.

    Without numba (or with QUADII_JIT=0) it is the interpreted function, with one warning.
    """
    global _READY
    if not _READY:
        _READY = True
        if jit_mod.ENABLED:
            _warm_up(advance_steps)
        else:
            jit_mod.warn_if_interpreted()
    return advance_steps


def stepper(r: WorldRecords) -> Stepper:
    """:func:`advance_steps` for records of the types of ``r``, without per-call type dispatch.

    numba's dispatcher resolves the types of every argument on every call, which for the
    nested records costs more than the 10 steps themselves; the compiled entry point of the
    records' signature takes them as they are. Resolve it again for records built with other
    constants (new gains): the records' constructors keep every field's type fixed.
    """
    fn = kernel()
    if not jit_mod.ENABLED:
        return fn
    dispatcher: Any = fn
    sig = tuple(dispatcher.typeof_pyval(a) for a in (r, 0, 0, 1, 0.001, False, False))
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    return dispatcher.overloads[sig].entry_point  # type: ignore[no-any-return]
