"""External disturbances: the gust model of eq. (8), a switched fan, and Remark 3's force.

* Torque gusts (eq. 8), body FLU, N m: ``d_i(t) = d_i0 + sum_k a_ik sin(w_ik t + q_ik)``.
* A switched "fan" (case 2 of section V): a constant body torque (N m) and/or a
  constant world force (N) between ``t_on_s`` and ``t_off_s``.
* A world-frame force disturbance (Remark 3: horizontal wind pushes the vehicle
  away from its position), N, bias plus sinusoids like eq. (8).

Phases can be drawn at random (``random_phases: true``) from the injected,
seeded generator, so a scenario is reproducible from its seed.

Gains scale a disturbance without retyping it (a sweep's ``vary:`` keys): ``gust_torque.gain``
and ``force.gain`` (default 1, >= 0) multiply that sum's bias and every amplitude;
``fan_gain`` (default 1, >= 0) multiplies every fan's torque and force (0: the fans push
nothing). The gains are applied when the config is read: the model and its table hold the
scaled values, and random phases are drawn whatever the gain (same seed, same phases).

:meth:`DisturbanceModel.table` is the model as the named arrays of a
:class:`DisturbanceTable`, which :func:`disturbance_at` evaluates inside the compiled
vehicle loop (:mod:`quadii.jit`); :meth:`DisturbanceModel.evaluate` is the same function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from quadii.configio import ConfigNode
from quadii.jit import jit
from quadii.model.dynamics import DRIVE
from quadii.records import vector
from quadii.types import ZERO3, Vec3


@dataclass(frozen=True, slots=True)
class Sinusoid:
    """One term ``amplitude * sin(omega * t + phase)`` on one axis (0 = x, 1 = y, 2 = z)."""

    axis: int
    amplitude: float
    omega_radps: float
    phase_rad: float


@dataclass(frozen=True, slots=True)
class SumOfSinusoids:
    """Bias plus sinusoids per axis (eq. 8): the unit is the caller's (N m or N)."""

    bias: Vec3 = ZERO3
    terms: tuple[Sinusoid, ...] = ()


@dataclass(frozen=True, slots=True)
class Fan:
    """A constant push switched on at ``t_on_s`` and off at ``t_off_s`` (s, scenario time)."""

    t_on_s: float
    t_off_s: float
    torque_nm: Vec3 = ZERO3
    force_n: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class DisturbanceModel:
    """Everything that pushes the vehicle from outside, evaluated at scenario time t (s)."""

    gust_torque: SumOfSinusoids = SumOfSinusoids()
    force: SumOfSinusoids = SumOfSinusoids()
    fans: tuple[Fan, ...] = ()

    @property
    def active(self) -> bool:
        """Anything to evaluate at all (else the world skips :func:`disturbance_at`)."""
        g, f = self.gust_torque, self.force
        return bool(self.fans or g.terms or any(g.bias) or f.terms or any(f.bias))

    def table(self) -> DisturbanceTable:
        """The model as the arrays :func:`disturbance_at` reads."""
        def rows(s: SumOfSinusoids) -> F64:
            out = np.zeros((len(s.terms), 4))
            for i, term in enumerate(s.terms):
                out[i] = (float(term.axis), term.amplitude, term.omega_radps, term.phase_rad)
            return out

        fans = np.zeros((len(self.fans), 8))
        for i, fan in enumerate(self.fans):
            fans[i] = (fan.t_on_s, fan.t_off_s, *fan.torque_nm, *fan.force_n)
        return DisturbanceTable(np.array(self.gust_torque.bias, dtype=float), rows(self.gust_torque),
                                np.array(self.force.bias, dtype=float), rows(self.force), fans)

    def evaluate(self, t: float) -> tuple[Vec3, Vec3]:
        """(torque in body FLU, N m; force in world ENU, N) at time t."""
        drive = DRIVE.new()
        disturbance_into(self.table(), float(t), drive.data)
        a, b = vector(drive, "torque"), vector(drive, "force")
        return (a[0], a[1], a[2]), (b[0], b[1], b[2])

    @property
    def fan_windows(self) -> list[tuple[float, float]]:
        """(on, off) times of every fan, s: for shading plots."""
        return [(f.t_on_s, f.t_off_s) for f in self.fans]


F64 = npt.NDArray[np.float64]


class DisturbanceTable(NamedTuple):
    """A :class:`DisturbanceModel` as named float64 arrays.

    ``*_terms`` rows: (axis, amplitude, omega rad/s, phase rad); ``fans`` rows: (t_on s,
    t_off s, torque N m (3), force N (3)).
    """

    torque_bias: F64
    torque_terms: F64
    force_bias: F64
    force_terms: F64
    fans: F64


@jit
def disturbance_at(d: DisturbanceTable, t: float, drive: Any) -> None:
    """The disturbances at time t (s) into ``drive.torque`` (body FLU, N m) and ``drive.force``
    (world ENU, N) of a DRIVE record (quadii.model.dynamics, as ``rec[0]``)."""
    tq, fo = d.torque_terms, d.force_terms
    for i in range(3):
        drive.torque[i] = d.torque_bias[i]
        drive.force[i] = d.force_bias[i]
    for j in range(tq.shape[0]):
        drive.torque[int(tq[j, 0])] += tq[j, 1] * math.sin(tq[j, 2] * t + tq[j, 3])
    for j in range(fo.shape[0]):
        drive.force[int(fo[j, 0])] += fo[j, 1] * math.sin(fo[j, 2] * t + fo[j, 3])
    fans = d.fans
    for j in range(fans.shape[0]):
        if fans[j, 0] <= t < fans[j, 1]:
            for i in range(3):
                drive.torque[i] = drive.torque[i] + fans[j, 2 + i]
                drive.force[i] = drive.force[i] + fans[j, 5 + i]


@jit
def disturbance_into(d: DisturbanceTable, t: float, drive: Any) -> None:
    """:func:`disturbance_at` on a record's ``data`` container (what Python callers pass)."""
    disturbance_at(d, t, drive[0])


def _sum_of_sinusoids(node: ConfigNode, unit: str, rng: np.random.Generator) -> SumOfSinusoids:
    """Bias and components of eq. (8), each multiplied by the mapping's ``gain`` (>= 0)."""
    bias = node.vector(f"bias_{unit}", 3, (0.0, 0.0, 0.0), unit=_UNIT_NAMES[unit])
    gain = node.number("gain", 1.0, minimum=0.0)
    random_phases = node.boolean("random_phases", False)
    terms = []
    for item in node.children("components"):
        axis = item.integer("axis", minimum=0, maximum=2)
        amplitude = item.number(f"amplitude_{unit}", unit=_UNIT_NAMES[unit], required=True)
        omega = item.number("omega_radps", minimum=0.0, unit="rad/s", required=True)
        if random_phases:
            item.raw("phase_rad", None)
            phase = float(rng.uniform(0.0, 2.0 * math.pi))
        else:
            phase = item.number("phase_rad", 0.0, unit="rad")
        item.finish()
        terms.append(Sinusoid(axis, amplitude * gain, omega, phase))
    node.finish()
    v = (bias[0] * gain, bias[1] * gain, bias[2] * gain)
    return SumOfSinusoids(v, tuple(terms))


_UNIT_NAMES = {"nm": "N m", "n": "N"}


def disturbance_from_config(node: ConfigNode, rng: np.random.Generator) -> DisturbanceModel:
    """Validate a scenario's ``disturbance:`` mapping (keys gust_torque, force, fans, fan_gain)."""
    gust = _sum_of_sinusoids(node.child("gust_torque", default_empty=True), "nm", rng)
    force = _sum_of_sinusoids(node.child("force", default_empty=True), "n", rng)
    fan_gain = node.number("fan_gain", 1.0, minimum=0.0)
    fans = []
    for fan in node.children("fans"):
        t_on = fan.number("t_on_s", minimum=0.0, unit="s", required=True)
        t_off = fan.number("t_off_s", minimum=0.0, unit="s", required=True)
        if t_off <= t_on:
            raise fan.error("t_off_s", t_off, f"a time after t_on_s = {t_on:g} s")
        torque = fan.vector("torque_nm", 3, (0.0, 0.0, 0.0), unit="N m")
        f = fan.vector("force_n", 3, (0.0, 0.0, 0.0), unit="N")
        fan.finish()
        fans.append(Fan(t_on, t_off, (torque[0] * fan_gain, torque[1] * fan_gain, torque[2] * fan_gain),
                        (f[0] * fan_gain, f[1] * fan_gain, f[2] * fan_gain)))
    node.finish()
    return DisturbanceModel(gust, force, tuple(fans))
