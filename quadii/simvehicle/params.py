"""The simulated vehicle's parameter tables (MAVLink parameter protocol).

As PX4 (:func:`parameter_specs`), names follow PX4 where PX4 has the parameter
(COM_OF_LOSS_T, MPC_LAND_SPEED, COM_DISARM_LAND, COM_DISARM_PRFLT), all REAL32
(MAV_PARAM_TYPE 9). As ArduPilot (:func:`ardupilot_parameter_specs`), the Copter
parameters the simulated vehicle uses, with ArduPilot's names, units, defaults and
types (integers are sent as their value cast to a float, as ArduPilot does). Both
carry the onboard attitude gains of eqs. (29)-(36) as ``QII_*``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from link.modes import GUID_OPTIONS_THRUST_AS_THRUST as _THRUST_BIT
from quadii.control.gains import AttitudeGains

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
#: integer types (a value set is rounded to the nearest integer)
INTEGER_PARAM_TYPES = frozenset({MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32})

#: GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust is thrust, not a climb rate
GUID_OPTIONS_THRUST_AS_THRUST = _THRUST_BIT


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, allowed range, description with unit, MAV_PARAM_TYPE."""

    name: str
    default: float
    minimum: float
    maximum: float
    description: str
    param_type: int = MAV_PARAM_TYPE_REAL32

    def accepts(self, value: float) -> bool:
        """Whether ``value`` may be set (finite, in range; integers after rounding)."""
        return math.isfinite(value) and self.minimum <= self.stored(value) <= self.maximum

    def stored(self, value: float) -> float:
        """The value kept when ``value`` is set: rounded for integer types."""
        return float(round(value)) if self.param_type in INTEGER_PARAM_TYPES else float(value)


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
    return specs + _gain_specs(gains)


def _gain_specs(gains: AttitudeGains) -> list[ParamSpec]:
    specs: list[ParamSpec] = []
    specs += _axis_specs("QII_LAMBDA", gains.Lambda, 0.01, 100.0, "sliding-surface slope Lambda, 1/s")
    specs += _axis_specs("QII_KS", gains.k_s, 0.01, 1000.0, "reaching gain k_s, 1/s")
    specs += _axis_specs("QII_LOMEGA", gains.l_Omega, 0.01, 1000.0, "disturbance-observer gain l_Omega, 1/s")
    specs += _axis_specs("QII_GAMETA", gains.gamma_eta, 0.0001, 1000.0, "bounding-law gain gamma_eta")
    specs += _axis_specs("QII_SIGETA", gains.sigma_eta, 0.0, 100.0, "sigma-modification sigma_eta")
    specs.append(ParamSpec("QII_EPS", gains.epsilon, 1e-4, 10.0, "tanh boundary layer epsilon, rad/s"))
    return specs


def ardupilot_parameter_specs(gains: AttitudeGains) -> list[ParamSpec]:
    """ArduPilot Copter's parameters the simulated vehicle uses (ArduPilot's defaults), then the gains.

    GUID_OPTIONS bit 3 (8) makes SET_ATTITUDE_TARGET's thrust a thrust; clear, it is a climb
    rate scaled by WPNAV_SPEED_UP / WPNAV_SPEED_DN (GCS_MAVLink_Copter.cpp: ArduPilot scales by
    the waypoint navigator's default climb and descent speeds, not PILOT_SPEED_UP/DN).
    FS_GCS_ENABLE: ArduPilot ships 0 (off); the simulated vehicle defaults to 1 (RTL), which a
    vehicle without position or home flies as LAND, so that a lost ground is tested.
    """
    specs = [
        ParamSpec("GUID_OPTIONS", 0.0, 0.0, 2.0**31 - 1.0,
                  "guided options bitmask; bit 3 (8): SetAttitudeTarget interprets thrust as thrust",
                  MAV_PARAM_TYPE_INT32),
        ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 5.0,
                  "guided attitude-target timeout before levelling and holding altitude, s"),
        ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "climb speed at thrust 1 (climb-rate thrust), cm/s"),
        ParamSpec("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "descent speed at thrust 0 (climb-rate thrust), cm/s"),
        ParamSpec("LAND_SPEED", 50.0, 30.0, 200.0, "LAND mode descent speed, cm/s", MAV_PARAM_TYPE_INT16),
        ParamSpec("DISARM_DELAY", 10.0, 0.0, 127.0,
                  "disarm this long after landing with zero throttle, s (0 = never)", MAV_PARAM_TYPE_INT8),
        ParamSpec("FS_GCS_ENABLE", 1.0, 0.0, 7.0,
                  "GCS failsafe action (0 off; 1 RTL, 5 land: both land here)", MAV_PARAM_TYPE_INT8),
        ParamSpec("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "GCS failsafe timeout (no ground HEARTBEAT), s"),
        ParamSpec("PSC_POSZ_P", 1.0, 0.0, 10.0, "altitude loop P gain, 1/s"),
        ParamSpec("PSC_VELZ_P", 5.0, 0.0, 20.0, "vertical-speed loop P gain, 1/s"),
        ParamSpec("PSC_VELZ_I", 3.0, 0.0, 20.0, "vertical-speed loop I gain, 1/s^2"),
    ]
    return specs + _gain_specs(gains)


def gains_from_params(values: dict[str, float], base: AttitudeGains) -> AttitudeGains:
    """AttitudeGains with the QII_* values applied."""
    def axes(prefix: str) -> tuple[float, float, float]:
        return (values[f"{prefix}_R"], values[f"{prefix}_P"], values[f"{prefix}_Y"])

    return replace(base, Lambda=axes("QII_LAMBDA"), k_s=axes("QII_KS"), l_Omega=axes("QII_LOMEGA"),
                   gamma_eta=axes("QII_GAMETA"), sigma_eta=axes("QII_SIGETA"), epsilon=values["QII_EPS"])
