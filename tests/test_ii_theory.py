"""The I&I law matches its theory (eqs. 15, 22/23 and Theorem 4), with errata 3-4 (docs/paper-as-implemented.md).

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
import pytest

from quadii.control import ii_position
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


def _run(nominal: VehicleParams, seconds: float, drop_jerk: bool = False, dt: float = DT) -> dict[str, np.ndarray]:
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
    for k in range(round(seconds / dt)):
        t = k * dt
        ref = traj.sample(t)
        if drop_jerk:
            ref = ReferenceSample(ref.t, ref.position, ref.velocity, ref.acceleration, (0.0, 0.0, 0.0))
        cmd = ctrl.update(t, VehicleState(t, tuple(pos), tuple(vel)), ref)
        s = ctrl.internals()
        th1 = np.array(s["theta_hat_1"]) + np.array(s["beta_1"])
        out["zeta1"].append(th1 - theta_1)                                  # eq. (15)
        out["zeta2"].append(cmd.mb_estimate - m / b)                        # eq. (15), z axis
        out["r"].append(np.array(s["r"]))
        out["phi0"].append(-vel.copy())
        # plant (11), semi-implicit Euler with u held over the step
        acc = theta_2 * np.array(cmd.u) - theta_1 * vel - np.array([0.0, 0.0, g])
        vel = vel + dt * acc
        pos = pos + dt * vel
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def _integrate_eq23(nominal: VehicleParams, rec: dict[str, np.ndarray],
                    dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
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
        z1 = z1 + dt * dz1
        z2 = z2 + dt * dz2
        z1s.append(z1.copy())
        z2s.append(z2)
    return np.array(z1s), np.array(z2s)


# The check of eq. (23) runs at a 0.1 ms step for 2 s (the departure peaks about 0.85 s in, in the
# initial transient). What remains is the first-order error of the discrete-time update: 1.3e-5 of
# |zeta_2(0)| at 0.1 ms (ten times that at 1 ms). The bound is 3e-5, so that dropping the
# dbeta_2/dv * a term of the update (1.7e-4) or a quartic coefficient of 1/7 or 1/9 in beta_2 instead
# of eq. (19)'s 1/8 (about 7e-5 to 1e-4) fails it.
FINE_DT = 1e-4
ZETA2_BOUND = 3e-5        # of |zeta_2(0)|
ZETA1_BOUND = 1e-3        # of max |zeta_1(0)|; 4.5e-4 at FINE_DT


def _departure(nominal: VehicleParams) -> tuple[float, float, float]:
    """(max |zeta_2 - eq. 23| / |zeta_2(0)|, the same for zeta_1, |zeta_2(0)|) over 2 s at FINE_DT."""
    rec = _run(nominal, 2.0, dt=FINE_DT)
    z1_pred, z2_pred = _integrate_eq23(nominal, rec, dt=FINE_DT)
    z2_0 = abs(rec["zeta2"][0])
    err2 = float(np.max(np.abs(rec["zeta2"] - z2_pred))) / z2_0
    err1 = float(np.max(np.abs(rec["zeta1"] - z1_pred) / np.max(np.abs(rec["zeta1"][0]))))
    return err2, err1, z2_0


def test_zeta_evolves_as_eq23(nominal: VehicleParams) -> None:
    err2, err1, z2_0 = _departure(nominal)
    assert z2_0 > 1e4          # the estimate starts 14 % off (section V)
    assert err2 < ZETA2_BOUND, f"zeta_2 departs from eq. (23) by {err2:.2e} of |zeta_2(0)|"
    assert err1 < ZETA1_BOUND, f"zeta_1 departs from eq. (23) by {err1:.2e} of |zeta_1(0)|"


@pytest.mark.parametrize("coefficient", [1.0 / 7.0, 1.0 / 9.0, 0.0], ids=["1/7", "1/9", "0"])
def test_a_wrong_quartic_coefficient_in_beta_2_breaks_eq23(nominal: VehicleParams, coefficient: float,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The bound above is tight enough to see beta_2's e_D^4 term (eq. 19: gamma_1 e_D^4 / 8) changed."""
    right = ii_position._beta_2

    def wrong(k_P: float, k_I: float, k_D: float, gamma_1: float, gamma_2: float, G: float,
              e_I: float, e_P: float, e_D: float, v: float, a: float, theta_hat_1: float) -> float:
        return (right(k_P, k_I, k_D, gamma_1, gamma_2, G, e_I, e_P, e_D, v, a, theta_hat_1)
                + gamma_2 * gamma_1 * (coefficient - 1.0 / 8.0) * e_D**4)

    monkeypatch.setattr(ii_position, "_beta_2", wrong)
    err2, _, _ = _departure(nominal)
    assert err2 > 2.0 * ZETA2_BOUND, f"a quartic coefficient {coefficient:.4f} departs only {err2:.2e}"


def test_without_the_jerk_term_zeta_departs_from_eq23(nominal: VehicleParams) -> None:
    """Erratum 3 matters: dropping the xi_dddot_d term breaks the off-manifold dynamics."""
    good = _run(nominal, 5.0)       # the departure peaks in the first second
    bad = _run(nominal, 5.0, drop_jerk=True)
    err_good = np.max(np.abs(good["zeta2"] - _integrate_eq23(nominal, good)[1]))
    err_bad = np.max(np.abs(bad["zeta2"] - _integrate_eq23(nominal, bad)[1]))
    assert err_bad > 5.0 * err_good


@pytest.mark.integration
def test_mb_estimate_converges_to_truth_theorem4(nominal: VehicleParams) -> None:
    rec = _run(nominal, 60.0)
    mb_true = nominal.mass_over_thrust
    start, end = abs(rec["zeta2"][0]) / mb_true, abs(rec["zeta2"][-1]) / mb_true
    assert start > 0.13
    assert end < 0.01                            # within 1 % after 60 s
    # exponential decay (46): monotone after the first seconds
    tail = np.abs(rec["zeta2"][5000:])
    assert np.all(np.diff(tail) <= 1e-6 * mb_true)
