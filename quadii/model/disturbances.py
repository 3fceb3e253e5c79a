"""External disturbances: the gust model of eq. (8), a switched fan, and Remark 3's force.

* Torque gusts (eq. 8), body FLU, N m: ``d_i(t) = d_i0 + sum_k a_ik sin(w_ik t + q_ik)``.
* A switched "fan" (case 2 of section V): a constant body torque (N m) and/or a
  constant world force (N) between ``t_on_s`` and ``t_off_s``.
* A world-frame force disturbance (Remark 3: horizontal wind pushes the vehicle
  away from its position), N, bias plus sinusoids like eq. (8).

Phases can be drawn at random (``random_phases: true``) from the injected,
seeded generator, so a scenario is reproducible from its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadii.configio import ConfigNode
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

    def value(self, t: float) -> Vec3:
        out = [self.bias[0], self.bias[1], self.bias[2]]
        for term in self.terms:
            out[term.axis] += term.amplitude * math.sin(term.omega_radps * t + term.phase_rad)
        return (out[0], out[1], out[2])


@dataclass(frozen=True, slots=True)
class Fan:
    """A constant push switched on at ``t_on_s`` and off at ``t_off_s`` (s, scenario time)."""

    t_on_s: float
    t_off_s: float
    torque_nm: Vec3 = ZERO3
    force_n: Vec3 = ZERO3

    def active(self, t: float) -> bool:
        return self.t_on_s <= t < self.t_off_s


@dataclass(frozen=True, slots=True)
class DisturbanceModel:
    """Everything that pushes the vehicle from outside, evaluated at scenario time t (s)."""

    gust_torque: SumOfSinusoids = SumOfSinusoids()
    force: SumOfSinusoids = SumOfSinusoids()
    fans: tuple[Fan, ...] = ()

    def evaluate(self, t: float) -> tuple[Vec3, Vec3]:
        """(torque in body FLU, N m; force in world ENU, N) at time t."""
        tq = self.gust_torque.value(t) if self.gust_torque.terms or any(self.gust_torque.bias) else ZERO3
        fo = self.force.value(t) if self.force.terms or any(self.force.bias) else ZERO3
        for fan in self.fans:
            if fan.active(t):
                tq = (tq[0] + fan.torque_nm[0], tq[1] + fan.torque_nm[1], tq[2] + fan.torque_nm[2])
                fo = (fo[0] + fan.force_n[0], fo[1] + fan.force_n[1], fo[2] + fan.force_n[2])
        return tq, fo

    @property
    def fan_windows(self) -> list[tuple[float, float]]:
        """(on, off) times of every fan, s: for shading plots."""
        return [(f.t_on_s, f.t_off_s) for f in self.fans]


def _sum_of_sinusoids(node: ConfigNode, unit: str, rng: np.random.Generator) -> SumOfSinusoids:
    bias = node.vector(f"bias_{unit}", 3, (0.0, 0.0, 0.0), unit=_UNIT_NAMES[unit])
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
        terms.append(Sinusoid(axis, amplitude, omega, phase))
    node.finish()
    v = (bias[0], bias[1], bias[2])
    return SumOfSinusoids(v, tuple(terms))


_UNIT_NAMES = {"nm": "N m", "n": "N"}


def disturbance_from_config(node: ConfigNode, rng: np.random.Generator) -> DisturbanceModel:
    """Validate a scenario's ``disturbance:`` mapping (keys gust_torque, force, fans)."""
    gust = _sum_of_sinusoids(node.child("gust_torque", default_empty=True), "nm", rng)
    force = _sum_of_sinusoids(node.child("force", default_empty=True), "n", rng)
    fans = []
    for fan in node.children("fans"):
        t_on = fan.number("t_on_s", minimum=0.0, unit="s", required=True)
        t_off = fan.number("t_off_s", minimum=0.0, unit="s", required=True)
        if t_off <= t_on:
            raise fan.error("t_off_s", t_off, f"a time after t_on_s = {t_on:g} s")
        torque = fan.vector("torque_nm", 3, (0.0, 0.0, 0.0), unit="N m")
        f = fan.vector("force_n", 3, (0.0, 0.0, 0.0), unit="N")
        fan.finish()
        fans.append(Fan(t_on, t_off, (torque[0], torque[1], torque[2]), (f[0], f[1], f[2])))
    node.finish()
    return DisturbanceModel(gust, force, tuple(fans))
