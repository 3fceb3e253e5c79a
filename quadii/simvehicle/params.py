"""The simulated vehicle's parameter table (MAVLink parameter protocol).

Names follow PX4 where PX4 has the parameter (COM_OF_LOSS_T, MPC_LAND_SPEED,
COM_DISARM_LAND, COM_DISARM_PRFLT); the onboard attitude gains of eqs. (29)-(36)
are ``QII_*``. All are REAL32 (MAV_PARAM_TYPE 9).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from quadii.control.gains import AttitudeGains

MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, allowed range, description with unit."""

    name: str
    default: float
    minimum: float
    maximum: float
    description: str


def _axis_specs(prefix: str, values: tuple[float, float, float], lo: float, hi: float,
                what: str) -> list[ParamSpec]:
    return [ParamSpec(f"{prefix}_{axis}", v, lo, hi, f"{what}, {name} axis")
            for axis, name, v in zip(("R", "P", "Y"), ("roll", "pitch", "yaw"), values, strict=True)]


def parameter_specs(gains: AttitudeGains, offboard_timeout_s: float) -> list[ParamSpec]:
    """The table, with the given attitude gains and offboard-loss timeout as defaults."""
    specs = [
        ParamSpec("COM_OF_LOSS_T", offboard_timeout_s, 0.05, 60.0,
                  "offboard setpoint loss timeout before the failsafe descent, s"),
        ParamSpec("MPC_LAND_SPEED", 0.4, 0.1, 2.0, "failsafe / land descent speed, m/s"),
        ParamSpec("COM_DISARM_LAND", 1.0, 0.0, 20.0, "disarm this long after touchdown, s"),
        ParamSpec("COM_DISARM_PRFLT", 10.0, 0.0, 60.0,
                  "disarm if armed on the ground without take-off this long, s (0 = never)"),
    ]
    specs += _axis_specs("QII_LAMBDA", gains.Lambda, 0.01, 100.0, "sliding-surface slope Lambda, 1/s")
    specs += _axis_specs("QII_KS", gains.k_s, 0.01, 1000.0, "reaching gain k_s, 1/s")
    specs += _axis_specs("QII_LOMEGA", gains.l_Omega, 0.01, 1000.0, "disturbance-observer gain l_Omega, 1/s")
    specs += _axis_specs("QII_GAMETA", gains.gamma_eta, 0.0001, 1000.0, "bounding-law gain gamma_eta")
    specs += _axis_specs("QII_SIGETA", gains.sigma_eta, 0.0, 100.0, "sigma-modification sigma_eta")
    specs.append(ParamSpec("QII_EPS", gains.epsilon, 1e-4, 10.0, "tanh boundary layer epsilon, rad/s"))
    return specs


def gains_from_params(values: dict[str, float], base: AttitudeGains) -> AttitudeGains:
    """AttitudeGains with the QII_* values applied."""
    def axes(prefix: str) -> tuple[float, float, float]:
        return (values[f"{prefix}_R"], values[f"{prefix}_P"], values[f"{prefix}_Y"])

    return replace(base, Lambda=axes("QII_LAMBDA"), k_s=axes("QII_KS"), l_Omega=axes("QII_LOMEGA"),
                   gamma_eta=axes("QII_GAMETA"), sigma_eta=axes("QII_SIGETA"), epsilon=values["QII_EPS"])
