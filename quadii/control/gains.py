"""Controller parameters (section V of the paper by default) and their YAML loader.

The file format is ``configs/controllers/paper-section5.yaml``: three mappings,
``position`` (eqs. 17-19 / 47), ``setpoint`` (eq. 13 and limits) and ``attitude``
(eqs. 29-36 / 32). Gains are per axis (x, y, z) or (roll, pitch, yaw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from quadii.configio import ConfigNode
from quadii.control.predictor import PredictorConfig
from quadii.types import Vec3


@dataclass(frozen=True, slots=True)
class PositionGains:
    """Gains of the position laws (17)-(19) and (47); section V values by default.

    Attributes:
        k_P, k_I, k_D: PID gains per axis, 1/s^2, 1/s^3, 1/s.
        gamma_1: adaptation gain of the damping estimate theta_hat_1 (K/m).
        gamma_2: adaptation gain of the m/b estimate theta_hat_2 (gamma_23 = 100 in section V).
        sigma_1, sigma_2: sigma-modification (sigma_xi1 = 0.01, sigma_xi2 = 0).
        mb_estimator: "single" (Remark 4: theta_hat_23 + beta_23 for all axes) or "per_axis".
        theta_hat_1_initial: initial K/m estimate, 1/s.
        theta_hat_2_initial: initial m/b estimate, kg rad^2/(N s^2) (1.155e5 in section V).
        mb_bounds_ratio: the m/b estimate is kept within [lo, hi] x nominal m_N/b_N.
        damping_bounds_per_s: the K/m estimate is kept within [lo, hi], 1/s.
        integral_limit_m_s: |e_I| limit per axis, m s (anti-windup).
        delay_scaling: delay-aware gain scaling (see :func:`delay_scaled_gains`): an axis whose
            k_D times the loop's delay exceeds this has its PID gains time-scaled down; 0: off.
    """

    k_P: Vec3 = (4.0, 4.0, 50.0)
    k_I: Vec3 = (2.0, 2.0, 30.0)
    k_D: Vec3 = (4.0, 4.0, 20.0)
    gamma_1: Vec3 = (1.0, 1.0, 1.0)
    gamma_2: Vec3 = (100.0, 100.0, 100.0)
    sigma_1: Vec3 = (0.01, 0.01, 0.01)
    sigma_2: Vec3 = (0.0, 0.0, 0.0)
    mb_estimator: str = "single"
    theta_hat_1_initial: Vec3 = (0.0, 0.0, 0.0)
    theta_hat_2_initial: float = 1.155e5
    mb_bounds_ratio: tuple[float, float] = (0.5, 3.0)
    damping_bounds_per_s: tuple[float, float] = (0.0, 5.0)
    integral_limit_m_s: Vec3 = (1.0, 1.0, 0.5)
    delay_scaling: float = 4.0


def delay_scaled_gains(gains: PositionGains, delay_s: float) -> PositionGains:
    """The gains for a loop delay of ``delay_s`` (s): section V's up to a point, then slower.

    The residual of what the predictor cannot know (the uplink's jitter, the attitude and motor
    response beyond its lag model) grows with the horizon it predicts over; the phase it costs
    an axis grows with that axis's bandwidth, about k_D. Per axis, with
    ``kappa = min(1, delay_scaling / (k_D delay))``, the PID gains are time-scaled::

        k_D -> kappa k_D,   k_P -> kappa^2 k_P,   k_I -> kappa^3 k_I

    which keeps the closed-loop poles' damping and moves them by kappa (the same response,
    1/kappa times slower). kappa = 1, the paper's gains exactly, while k_D delay <= delay_scaling
    (with the default 4.0: the height loop, k_D = 20, up to 200 ms of round trip; x and y,
    k_D = 4, up to 1 s), and always at zero delay. The adaptation gains are not changed.
    The gains are chosen once per flight (take-off) from the round trip measured then: the
    law's tuning functions (19) depend on them, so they do not change in flight.
    """
    c = gains.delay_scaling
    if c <= 0.0 or not delay_s > 0.0:
        return gains
    kappa = [min(1.0, c / (gains.k_D[i] * delay_s)) for i in range(3)]
    if kappa == [1.0, 1.0, 1.0]:
        return gains
    return replace(gains,
                   k_D=(gains.k_D[0] * kappa[0], gains.k_D[1] * kappa[1], gains.k_D[2] * kappa[2]),
                   k_P=(gains.k_P[0] * kappa[0] ** 2, gains.k_P[1] * kappa[1] ** 2, gains.k_P[2] * kappa[2] ** 2),
                   k_I=(gains.k_I[0] * kappa[0] ** 3, gains.k_I[1] * kappa[1] ** 3, gains.k_I[2] * kappa[2] ** 3))


@dataclass(frozen=True, slots=True)
class SetpointLimits:
    """Limits applied when u becomes a collective and an attitude (eq. 13).

    Attributes:
        tilt_max_rad: largest angle between the desired body z axis and vertical.
        thrust_min, thrust_max: normalized collective thrust limits, 0..1.
        rate_feedforward_filter_s: time constant of the filtered derivative of Theta_d
            that gives Omega_d (erratum 8), s; 0 disables the feed-forward.
    """

    tilt_max_rad: float = math.radians(35.0)
    thrust_min: float = 0.05
    thrust_max: float = 0.95
    rate_feedforward_filter_s: float = 0.02


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    """Gains of the onboard laws (29)-(36) and (32); section V values by default.

    Attributes:
        Lambda: sliding-surface slope of eq. (29), 1/s.
        k_s: reaching gain of eq. (32), 1/s.
        l_Omega: disturbance-observer gain of eq. (35), 1/s.
        gamma_eta, sigma_eta: adaptive bounding law (34).
        epsilon: tanh boundary-layer width of eq. (34)/(36), rad/s.
        eta_max: bound on each eta_hat, rad/s^2 (keeps the bounding estimate finite).
        disturbance_max: bound on each D_hat, rad/s^2.
    """

    Lambda: Vec3 = (5.0, 5.0, 5.0)
    k_s: Vec3 = (80.0, 80.0, 80.0)
    l_Omega: Vec3 = (2.0, 2.0, 5.0)
    gamma_eta: Vec3 = (1.0, 1.0, 1.0)
    sigma_eta: Vec3 = (0.1, 0.1, 0.1)
    epsilon: float = 0.1
    eta_max: float = 200.0
    disturbance_max: float = 500.0


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Everything the controller file sets: which laws, and their parameters."""

    position_law: str = "ii"
    attitude_law: str = "do"
    position: PositionGains = PositionGains()
    setpoint: SetpointLimits = SetpointLimits()
    attitude: AttitudeGains = AttitudeGains()
    predictor: PredictorConfig = field(default_factory=PredictorConfig)


POSITION_LAWS = ("ii", "nominal")
ATTITUDE_LAWS = ("do", "nominal", "px4")


def _v3(values: tuple[float, ...]) -> Vec3:
    return (values[0], values[1], values[2])


def _gain(node: ConfigNode, key: str, default: Vec3, unit: str, positive: bool = True) -> Vec3:
    """A per-axis gain (a list of 3, or one number for all), > 0 or >= 0."""
    return _v3(node.vector(key, 3, default, minimum=0.0, exclusive_min=positive, unit=unit,
                           allow_scalar=True))


def position_gains_from_config(node: ConfigNode) -> PositionGains:
    d = PositionGains()
    mb_bounds = node.vector("mb_bounds_ratio", 2, d.mb_bounds_ratio, minimum=0.0, exclusive_min=True)
    if mb_bounds[0] >= mb_bounds[1]:
        raise node.error("mb_bounds_ratio", list(mb_bounds), "[lo, hi] with lo < hi")
    damp = node.vector("damping_bounds_per_s", 2, d.damping_bounds_per_s, unit="1/s")
    if damp[0] > damp[1]:
        raise node.error("damping_bounds_per_s", list(damp), "[lo, hi] with lo <= hi")
    gains = PositionGains(
        k_P=_gain(node, "k_p", d.k_P, "1/s^2"),
        k_I=_gain(node, "k_i", d.k_I, "1/s^3"),
        k_D=_gain(node, "k_d", d.k_D, "1/s"),
        gamma_1=_gain(node, "gamma_1", d.gamma_1, "", positive=False),
        gamma_2=_gain(node, "gamma_2", d.gamma_2, "", positive=False),
        sigma_1=_gain(node, "sigma_1", d.sigma_1, "", positive=False),
        sigma_2=_gain(node, "sigma_2", d.sigma_2, "", positive=False),
        mb_estimator=node.string("mb_estimator", d.mb_estimator, choices=("single", "per_axis")),
        theta_hat_1_initial=_v3(node.vector("theta_hat_1_initial", 3, d.theta_hat_1_initial,
                                            unit="1/s", allow_scalar=True)),
        theta_hat_2_initial=node.number("theta_hat_2_initial", d.theta_hat_2_initial,
                                        minimum=0.0, exclusive_min=True, unit="kg rad^2/(N s^2)"),
        mb_bounds_ratio=(mb_bounds[0], mb_bounds[1]),
        damping_bounds_per_s=(damp[0], damp[1]),
        integral_limit_m_s=_gain(node, "integral_limit_m_s", d.integral_limit_m_s, "m s"),
        delay_scaling=node.number("delay_scaling", d.delay_scaling, minimum=0.0, maximum=100.0),
    )
    return gains


def setpoint_limits_from_config(node: ConfigNode) -> SetpointLimits:
    d = SetpointLimits()
    tilt = node.number("tilt_max_deg", math.degrees(d.tilt_max_rad), minimum=1.0, maximum=80.0,
                       unit="deg")
    tmin = node.number("thrust_min", d.thrust_min, minimum=0.0, maximum=1.0)
    tmax = node.number("thrust_max", d.thrust_max, minimum=0.0, maximum=1.0)
    if tmin >= tmax:
        raise node.error("thrust_min", tmin, f"a value below thrust_max = {tmax:g}")
    limits = SetpointLimits(
        tilt_max_rad=math.radians(tilt), thrust_min=tmin, thrust_max=tmax,
        rate_feedforward_filter_s=node.number("rate_feedforward_filter_s",
                                              d.rate_feedforward_filter_s, minimum=0.0,
                                              maximum=1.0, unit="s"),
    )
    node.finish()
    return limits


def attitude_gains_from_config(node: ConfigNode) -> AttitudeGains:
    d = AttitudeGains()
    gains = AttitudeGains(
        Lambda=_gain(node, "lambda", d.Lambda, "1/s"),
        k_s=_gain(node, "k_s", d.k_s, "1/s"),
        l_Omega=_gain(node, "l_omega", d.l_Omega, "1/s"),
        gamma_eta=_gain(node, "gamma_eta", d.gamma_eta, ""),
        sigma_eta=_v3(node.vector("sigma_eta", 3, d.sigma_eta, minimum=0.0, allow_scalar=True)),
        epsilon=node.number("epsilon", d.epsilon, minimum=0.0, exclusive_min=True, unit="rad/s"),
        eta_max=node.number("eta_max", d.eta_max, minimum=0.0, exclusive_min=True, unit="rad/s^2"),
        disturbance_max=node.number("disturbance_max", d.disturbance_max, minimum=0.0,
                                    exclusive_min=True, unit="rad/s^2"),
    )
    return gains


def predictor_config_from_config(node: ConfigNode) -> PredictorConfig:
    """The ``predictor:`` mapping (the keys of :class:`~quadii.control.predictor.PredictorConfig`)."""
    d = PredictorConfig()
    max_h = node.number("max_horizon_s", d.max_horizon_s, minimum=0.0, maximum=1.0, unit="s")
    horizon: float | None = None
    raw = node.raw("horizon_s", "auto")
    if raw != "auto":
        horizon = node.number("horizon_s", minimum=0.0, maximum=max_h, unit="s")
    config = PredictorConfig(
        enabled=node.boolean("enabled", d.enabled),
        horizon_s=horizon,
        hold_s=node.number("hold_s", d.hold_s, minimum=0.0, maximum=0.1, unit="s"),
        lag_s=node.number("lag_s", d.lag_s, minimum=0.0, maximum=0.5, unit="s"),
        max_horizon_s=max_h,
        bias_filter_s=node.number("bias_filter_s", d.bias_filter_s, minimum=0.0, maximum=100.0, unit="s"),
        bias_window_s=node.number("bias_window_s", d.bias_window_s, minimum=0.02, maximum=1.0, unit="s"),
        bias_max_mps2=node.number("bias_max_mps2", d.bias_max_mps2, minimum=0.0, maximum=20.0, unit="m/s^2"),
    )
    node.finish()
    return config


def controller_config_from_config(node: ConfigNode) -> ControllerConfig:
    """Validate a controller file (keys ``position``, ``setpoint``, ``attitude``, ``predictor``)."""
    pos_node = node.child("position", default_empty=True)
    position_law = pos_node.string("law", "ii", choices=POSITION_LAWS)
    position = position_gains_from_config(pos_node)
    pos_node.finish()
    setpoint = setpoint_limits_from_config(node.child("setpoint", default_empty=True))
    att_node = node.child("attitude", default_empty=True)
    attitude_law = att_node.string("law", "do", choices=ATTITUDE_LAWS)
    attitude = attitude_gains_from_config(att_node)
    att_node.finish()
    predictor = predictor_config_from_config(node.child("predictor", default_empty=True))
    node.finish()
    return ControllerConfig(position_law, attitude_law, position, setpoint, attitude, predictor)


def load_controller_config(path: str | Path) -> ControllerConfig:
    return controller_config_from_config(ConfigNode.load(path))


def dump_controller_config(c: ControllerConfig) -> str:
    """The YAML text of a controller configuration in the file format that
    :func:`load_controller_config` reads (logged with every flight, so a replay can rebuild it).

    Floats are written with ``repr`` precision, so the round trip is exact.
    """
    import yaml

    p, s, a = c.position, c.setpoint, c.attitude
    data = {
        "position": {
            "law": c.position_law, "k_p": list(p.k_P), "k_i": list(p.k_I), "k_d": list(p.k_D),
            "gamma_1": list(p.gamma_1), "gamma_2": list(p.gamma_2), "sigma_1": list(p.sigma_1),
            "sigma_2": list(p.sigma_2), "mb_estimator": p.mb_estimator,
            "theta_hat_1_initial": list(p.theta_hat_1_initial), "theta_hat_2_initial": p.theta_hat_2_initial,
            "mb_bounds_ratio": list(p.mb_bounds_ratio), "damping_bounds_per_s": list(p.damping_bounds_per_s),
            "integral_limit_m_s": list(p.integral_limit_m_s), "delay_scaling": p.delay_scaling,
        },
        "setpoint": {
            "tilt_max_deg": math.degrees(s.tilt_max_rad), "thrust_min": s.thrust_min, "thrust_max": s.thrust_max,
            "rate_feedforward_filter_s": s.rate_feedforward_filter_s,
        },
        "attitude": {
            "law": c.attitude_law, "lambda": list(a.Lambda), "k_s": list(a.k_s), "l_omega": list(a.l_Omega),
            "gamma_eta": list(a.gamma_eta), "sigma_eta": list(a.sigma_eta), "epsilon": a.epsilon,
            "eta_max": a.eta_max, "disturbance_max": a.disturbance_max,
        },
        "predictor": {
            "enabled": c.predictor.enabled,
            "horizon_s": "auto" if c.predictor.horizon_s is None else c.predictor.horizon_s,
            "hold_s": c.predictor.hold_s, "lag_s": c.predictor.lag_s,
            "max_horizon_s": c.predictor.max_horizon_s, "bias_filter_s": c.predictor.bias_filter_s,
            "bias_window_s": c.predictor.bias_window_s, "bias_max_mps2": c.predictor.bias_max_mps2,
        },
    }
    return yaml.safe_dump(data, sort_keys=False)
