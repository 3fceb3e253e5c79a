"""The I&I law matches its theory (eqs. 15, 22/23 and Theorem 4), with DESIGN.md errata 3-4.

The plant here is the paper's position subsystem itself, eq. (11):
``xi_ddot = theta_2 u + phi_0 theta_1 - G`` with known true theta_1 = K/m and
theta_2 = b/m, driven by the controller's u. Along the simulated trajectory we
compute zeta of eq. (15) from the controller's internals and the true
parameters, and compare it with an independent integration of eq. (23) fed by
the same recorded r and phi_0.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from quadii.control.gains import PositionGains
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.model.params import VehicleParams
from quadii.trajectory import TwoSine
from quadii.types import ReferenceSample, VehicleState

DT = 1e-3


class _WavyPath:
    """Case 1's two sinusoids plus a vertical wave, so that v, a and jerk are non-zero in z too."""

    duration = float("inf")

    def __init__(self) -> None:
        self._xy = TwoSine()

    def sample(self, t: float) -> ReferenceSample:
        r = self._xy.sample(t)
        A, w = 0.3, 2.0
        s, c = np.sin(w * t), np.cos(w * t)
        z = (1.0 + A * s, A * w * c, -A * w * w * s, -A * w**3 * c)
        return ReferenceSample(
            t, (r.position[0], r.position[1], float(z[0])), (r.velocity[0], r.velocity[1], float(z[1])),
            (r.acceleration[0], r.acceleration[1], float(z[2])), (r.jerk[0], r.jerk[1], float(z[3])))
K_TRUE = (0.010, 0.012, 0.008)   # N s/m, non-zero so theta_1 is really estimated


def _run(nominal: VehicleParams, seconds: float, drop_jerk: bool = False) -> dict[str, np.ndarray]:
    gains = replace(PositionGains(), sigma_1=(0.0, 0.0, 0.0), sigma_2=(0.0, 0.0, 0.0),
                    mb_bounds_ratio=(0.01, 100.0), damping_bounds_per_s=(-100.0, 100.0),
                    integral_limit_m_s=(1e6, 1e6, 1e6))
    ctrl = IIAdaptivePositionController(nominal, gains)
    m, b, g = nominal.mass_kg, nominal.thrust_coefficient, nominal.gravity_mps2
    theta_1 = np.array(K_TRUE) / m
    theta_2 = b / m
    traj = _WavyPath()
    r0 = traj.sample(0.0)
    pos = np.array(r0.position) + np.array([0.05, -0.04, -0.3])   # start off the path
    vel = np.array(r0.velocity) + np.array([0.0, 0.0, 1.0])
    out: dict[str, list[object]] = {k: [] for k in ("zeta1", "zeta2", "r", "phi0")}
    for k in range(int(seconds / DT)):
        t = k * DT
        ref = traj.sample(t)
        if drop_jerk:
            ref = ReferenceSample(ref.t, ref.position, ref.velocity, ref.acceleration, (0.0, 0.0, 0.0))
        cmd = ctrl.update(t, VehicleState(t, tuple(pos), tuple(vel)), ref)   # type: ignore[arg-type]
        s = ctrl.internals()
        th1 = np.array(s["theta_hat_1"]) + np.array(s["beta_1"])
        out["zeta1"].append(th1 - theta_1)                                  # eq. (15)
        out["zeta2"].append(float(s["mb_estimate"]) - m / b)                # eq. (15), z axis
        out["r"].append(np.array(s["r"]))
        out["phi0"].append(-vel.copy())
        # plant (11), semi-implicit Euler with u held over the step
        acc = theta_2 * np.array(cmd.u) - theta_1 * vel - np.array([0.0, 0.0, g])
        vel = vel + DT * acc
        pos = pos + DT * vel
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def _integrate_eq23(nominal: VehicleParams, rec: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """zeta from eq. (22)/(23) with sigma = 0 under Remark 4 (one m/b estimate)."""
    gains = PositionGains()
    theta_2 = nominal.thrust_coefficient / nominal.mass_kg
    g1 = np.array(gains.gamma_1)
    g23 = gains.gamma_2[2]
    z1 = rec["zeta1"][0].copy()
    z2 = float(rec["zeta2"][0])
    z1s, z2s = [z1.copy()], [z2]
    for k in range(len(rec["r"]) - 1):
        # the step from k to k+1 uses the signals at k+1 (the controller's semi-implicit update)
        r, phi0 = rec["r"][k + 1], rec["phi0"][k + 1]
        ed_mismatch = theta_2 * r * z2 - phi0 * z1        # theta_2 r zeta_2 - phi_0 zeta_1, per axis
        dz1 = g1 * phi0 * ed_mismatch                       # eq. (22), first row
        dz2 = -g23 * r[2] * ed_mismatch[2]                  # eq. (22), second row (z axis)
        z1 = z1 + DT * dz1
        z2 = z2 + DT * dz2
        z1s.append(z1.copy())
        z2s.append(z2)
    return np.array(z1s), np.array(z2s)


def test_zeta_evolves_as_eq23(nominal: VehicleParams) -> None:
    rec = _run(nominal, 20.0)
    z1_pred, z2_pred = _integrate_eq23(nominal, rec)
    z2_0 = abs(rec["zeta2"][0])
    assert z2_0 > 1e4          # the estimate starts 14 % off (section V)
    err2 = np.max(np.abs(rec["zeta2"] - z2_pred))
    err1 = np.max(np.abs(rec["zeta1"] - z1_pred))
    assert err2 < 0.01 * z2_0, f"zeta_2 departs from eq. (23) by {err2:.1f} (|zeta_2(0)| = {z2_0:.0f})"
    assert err1 < 0.01 * np.max(np.abs(rec["zeta1"][0])), f"zeta_1 departs from eq. (23) by {err1:.4f}"


def test_without_the_jerk_term_zeta_departs_from_eq23(nominal: VehicleParams) -> None:
    """Erratum 3 matters: dropping the xi_dddot_d term breaks the off-manifold dynamics."""
    good = _run(nominal, 20.0)
    bad = _run(nominal, 20.0, drop_jerk=True)
    err_good = np.max(np.abs(good["zeta2"] - _integrate_eq23(nominal, good)[1]))
    err_bad = np.max(np.abs(bad["zeta2"] - _integrate_eq23(nominal, bad)[1]))
    assert err_bad > 5.0 * err_good


def test_mb_estimate_converges_to_truth_theorem4(nominal: VehicleParams) -> None:
    rec = _run(nominal, 60.0)
    mb_true = nominal.mass_over_thrust
    start, end = abs(rec["zeta2"][0]) / mb_true, abs(rec["zeta2"][-1]) / mb_true
    assert start > 0.13
    assert end < 0.01                            # within 1 % after 60 s
    # exponential decay (46): monotone after the first seconds
    tail = np.abs(rec["zeta2"][5000:])
    assert np.all(np.diff(tail) <= 1e-6 * mb_true)
