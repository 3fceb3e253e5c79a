"""Every controller shares one interface; unit checks of eq. (13), (47) and the DO law."""

from __future__ import annotations

import inspect
import math
from typing import Any

import pytest

from quadii.control.base import AttitudeMeasurement, AttitudeReference, PositionCommand, TorqueCommand
from quadii.control.do_attitude import DOAttitudeController
from quadii.control.gains import AttitudeGains, PositionGains, SetpointLimits
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.control.nominal_position import NominalPositionController
from quadii.control.predictor import PredictorConfig
from quadii.control.px4_attitude import Px4AttitudeController
from quadii.control.setpoint import ThrustAttitudeMapper
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.rotation import body_z_axis, euler_from_quat, quat_from_euler
from quadii.types import ReferenceSample, VehicleState

POSITION = [IIAdaptivePositionController, NominalPositionController]
ATTITUDE = [DOAttitudeController, NominalAttitudeController, Px4AttitudeController]


def _make(cls: type, nominal: VehicleParams) -> Any:
    gains = PositionGains() if cls in POSITION else AttitudeGains()
    return cls(nominal, gains)


def _inputs(cls: type, k: int) -> tuple[Any, Any]:
    """A deterministic, slightly varying measurement/reference pair for step k."""
    if cls in POSITION:
        meas = VehicleState(0.01 * k, (0.01 * k, -0.02, 0.9 + 0.001 * k), (0.1, 0.0, -0.05))
        ref = ReferenceSample(0.01 * k, (0.0, 0.0, 1.0), (0.05, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.01))
        return meas, ref
    meas = AttitudeMeasurement((0.05, -0.02 + 0.001 * k, 0.3), (0.1, -0.2, 0.05), 10.0)
    ref = AttitudeReference((0.0, 0.0, 0.25), (0.0, 0.0, 0.0))
    return meas, ref


ALL = POSITION + ATTITUDE


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_same_interface(cls: type, nominal: VehicleParams) -> None:
    c = _make(cls, nominal)
    assert isinstance(c.name, str) and c.name
    sig = inspect.signature(c.update)
    params = list(sig.parameters)
    assert params[:3] == ["t", "measurement", "reference"]
    # the position laws take the adaptation switch as an optional 4th argument, nothing else
    assert params[3:] == (["adapt"] if cls in POSITION else [])
    if params[3:]:
        assert sig.parameters["adapt"].default is True
    assert callable(c.reset) and callable(c.internals)
    # constructor takes (nominal parameters, gains) and nothing else
    assert list(inspect.signature(cls.__init__).parameters)[1:] == ["nominal", "gains"]


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_deterministic_and_reset(cls: type, nominal: VehicleParams) -> None:
    def run(c: Any) -> list[Any]:
        return [c.update(0.01 * k, *_inputs(cls, k)) for k in range(50)]

    a, b = _make(cls, nominal), _make(cls, nominal)
    out_a = run(a)
    assert out_a == run(b)                     # same inputs, same outputs, bit for bit
    a.reset()
    assert run(a) == out_a                     # reset restores the initial state
    expected = PositionCommand if cls in POSITION else TorqueCommand
    assert all(isinstance(o, expected) for o in out_a)
    assert all(math.isfinite(v) for o in out_a for v in (o.u if cls in POSITION else o.tau_bar))
    assert a.internals()                       # names its signals after an update


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_time_backwards_and_nan_are_errors(cls: type, nominal: VehicleParams) -> None:
    c = _make(cls, nominal)
    c.update(1.0, *_inputs(cls, 0))
    with pytest.raises(ControlError, match="backwards"):
        c.update(0.5, *_inputs(cls, 1))
    with pytest.raises(ControlError, match="non-finite"):
        c.update(2.0, *_nan_inputs(cls))
    with pytest.raises(ControlError, match="finite time"):
        c.update(float("nan"), *_inputs(cls, 1))


def _nan_inputs(cls: type) -> tuple[Any, Any]:
    meas, ref = _inputs(cls, 0)
    if cls in POSITION:
        return VehicleState(meas.t, (math.nan, 0.0, 1.0), meas.velocity), ref
    return AttitudeMeasurement((0.0, math.inf, 0.0), meas.body_rates), ref


def test_nominal_position_is_eq47(nominal: VehicleParams) -> None:
    c = NominalPositionController(nominal, PositionGains())
    meas = VehicleState(0.0, (0.1, -0.2, 0.95), (0.01, 0.02, -0.03))
    ref = ReferenceSample(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.2, 0.0, 0.0))
    u = c.update(0.0, meas, ref).u
    g, mb = nominal.gravity_mps2, nominal.mass_over_thrust
    assert u[0] == pytest.approx(mb * (-4 * 0.1 - 4 * 0.01 + 0.2))
    assert u[2] == pytest.approx(mb * (-50 * -0.05 - 20 * -0.03 + g))


def test_hover_command_is_hover_thrust(nominal: VehicleParams) -> None:
    """On the reference, at rest, with the true m/b: u = (m/b) g e3 and thrust = hover."""
    gains = PositionGains(theta_hat_2_initial=nominal.mass_over_thrust)
    c = IIAdaptivePositionController(nominal, gains)
    cmd = c.update(0.0, VehicleState(0.0, (0, 0, 1), (0, 0, 0)), ReferenceSample(0.0, (0, 0, 1)))
    assert cmd.u == pytest.approx((0.0, 0.0, nominal.hover_collective))
    sp = ThrustAttitudeMapper(nominal, SetpointLimits()).update(0.0, cmd.u, 0.3)
    assert sp.thrust == pytest.approx(nominal.thrust_to_normalized(nominal.hover_collective))
    assert euler_from_quat(sp.attitude) == pytest.approx((0.0, 0.0, 0.3), abs=1e-12)


@pytest.mark.parametrize("phi,theta,psi", [(0.1, 0.2, 0.0), (-0.2, 0.15, 1.2), (0.05, -0.3, 1.5708),
                                           (0.25, 0.1, -2.9)])
def test_eq13_recovers_attitude_from_u(phi: float, theta: float, psi: float, nominal: VehicleParams) -> None:
    """u = f R(phi, theta, psi) e3 -> (phi_d, theta_d) = (phi, theta), including psi = 90 deg."""
    f = 1.2e6
    z = body_z_axis(quat_from_euler(phi, theta, psi))
    mapper = ThrustAttitudeMapper(nominal, SetpointLimits(tilt_max_rad=math.radians(60)))
    sp = mapper.update(0.0, (f * z[0], f * z[1], f * z[2]), psi)
    assert euler_from_quat(sp.attitude) == pytest.approx((phi, theta, psi), abs=1e-9)
    assert sp.collective == pytest.approx(f)


def test_tilt_and_thrust_limits(nominal: VehicleParams) -> None:
    limits = SetpointLimits(tilt_max_rad=math.radians(20), thrust_min=0.1, thrust_max=0.8)
    mapper = ThrustAttitudeMapper(nominal, limits)
    sp = mapper.update(0.0, (5e6, 0.0, 1e6), 0.0)       # wants 79 deg of tilt
    z = body_z_axis(sp.attitude)
    assert math.degrees(math.acos(z[2])) == pytest.approx(20.0, abs=1e-6)
    # height first: the vertical part is kept, the horizontal part shrinks
    assert sp.collective * z[2] == pytest.approx(1e6)
    assert mapper.tilt_limited and not mapper.thrust_limited
    sp = mapper.update(0.005, (0.0, 0.0, 5e6), 0.0)     # more than full throttle
    assert sp.thrust == pytest.approx(0.8) and mapper.thrust_limited
    sp = mapper.update(0.01, (0.0, 0.0, -3e6), 0.0)     # asks to push down: stays upright, min thrust
    assert body_z_axis(sp.attitude)[2] == pytest.approx(1.0)
    assert sp.thrust == pytest.approx(0.1)


def test_rate_feedforward_is_consistent_with_euler_rates(nominal: VehicleParams) -> None:
    """Omega_d = T(Theta_d)^-1 Theta_dot_d (erratum 8) for a steadily rolling setpoint."""
    mapper = ThrustAttitudeMapper(nominal, SetpointLimits(rate_feedforward_filter_s=0.01))
    f = 1.3e6
    sp = None
    for k in range(200):
        phi = 0.2 * k * 0.01               # rolling at 0.2 rad/s
        z = body_z_axis(quat_from_euler(phi, 0.0, 0.0))
        sp = mapper.update(0.01 * k, (f * z[0], f * z[1], f * z[2]), 0.0, 0.0)
    assert sp is not None
    assert sp.body_rates[0] == pytest.approx(0.2, rel=1e-3)


def _attitude_sim(cls: type, nominal: VehicleParams, disturbance: float) -> tuple[float, float]:
    """Single-axis roll plant Omega_dot = B tau_bar + D; returns (final roll error, D_hat)."""
    c = cls(nominal, AttitudeGains())
    B = nominal.input_matrix_B[0]
    phi, omega = 0.2, 0.0
    dt = 1e-3
    for k in range(5000):
        out = c.update(k * dt, AttitudeMeasurement((phi, 0.0, 0.0), (omega, 0.0, 0.0)),
                       AttitudeReference((0.0, 0.0, 0.0)))
        omega += dt * (B * out.tau_bar[0] + disturbance)
        phi += dt * omega
    d_hat = c.internals().get("D_hat", (math.nan,))
    return phi, float(d_hat[0])   # type: ignore[index]


def test_do_rejects_constant_disturbance_nominal_does_not(nominal: VehicleParams) -> None:
    D = 20.0   # rad/s^2: a constant torque disturbance
    phi_do, d_hat = _attitude_sim(DOAttitudeController, nominal, D)
    phi_nom, _ = _attitude_sim(NominalAttitudeController, nominal, D)
    assert abs(phi_nom) == pytest.approx(D / (80 * 5), rel=0.05)   # steady error D/(k_s Lambda)
    assert abs(phi_do) < 0.05 * abs(phi_nom)
    assert d_hat == pytest.approx(D, rel=0.05)


def test_every_controller_in_the_package_is_covered() -> None:
    import importlib
    import pkgutil

    import quadii.control as pkg
    found: set[type] = set()
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"quadii.control.{info.name}")
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            if obj.__module__ == mod.__name__ and callable(getattr(obj, "update", None)) \
                    and hasattr(obj, "internals") and not getattr(obj, "_is_protocol", False) \
                    and not inspect.isabstract(obj):
                found.add(obj)
    assert found == set(ALL)



def test_ii_estimates_are_projected_into_their_bounds(nominal: VehicleParams) -> None:
    """A violent transient (2 m off, 3 m/s) must not push m/b or K/m outside the configured bounds."""
    gains = PositionGains(mb_bounds_ratio=(0.8, 1.2), damping_bounds_per_s=(0.0, 0.5))
    c = IIAdaptivePositionController(nominal, gains)
    mb_n = nominal.mass_over_thrust
    seen = []
    for k in range(2000):
        t = 0.01 * k
        meas = VehicleState(t, (2.0 * math.sin(t), -2.0, -1.0 + 0.5 * math.cos(3 * t)),
                            (3.0 * math.cos(t), 0.0, -3.0 * math.sin(3 * t)))
        cmd = c.update(t, meas, ReferenceSample(t, (0.0, 0.0, 1.0)))
        s = c.internals()
        seen.append(cmd.mb_estimate)
        th1 = [a + b for a, b in zip(s["theta_hat_1"], s["beta_1"], strict=True)]  # type: ignore[arg-type]
        assert all(-1e-9 <= v <= 0.5 + 1e-9 for v in th1)
    assert min(seen) >= 0.8 * mb_n - 1e-6 and max(seen) <= 1.2 * mb_n + 1e-6
    assert max(seen) == pytest.approx(1.2 * mb_n) or min(seen) == pytest.approx(0.8 * mb_n)
    assert max(abs(v) for v in c.e_I) <= max(PositionGains().integral_limit_m_s) + 1e-12


def _self_landing(c: Any, adapt_from: float, seconds: float) -> tuple[list[float], str]:
    """An uplink cut at 1 m: the vehicle lands itself at 0.5 m/s while the reference holds 1 m.

    ``adapt`` is False from ``adapt_from`` s on. Returns the m/b estimates and the first
    projection message (what trips the ground's controller failsafe), '' if none.
    """
    seen, tripped = [], ""
    for k in range(round(100 * seconds)):
        t = 0.01 * k
        z = max(1.0 - 0.5 * max(t - 1.0, 0.0), 0.0)
        vz = -0.5 if 0.0 < z < 1.0 else 0.0
        cmd = c.update(t, VehicleState(t, (0.0, 0.0, z), (0.0, 0.0, vz)), ReferenceSample(t, (0.0, 0.0, 1.0)),
                       adapt=t < adapt_from)
        seen.append(cmd.mb_estimate)
        tripped = tripped or c.projection_active
    return seen, tripped


def test_ii_frozen_adaptation_holds_the_estimates_through_a_self_landing(nominal: VehicleParams) -> None:
    """Adapting on a vehicle that ignores the setpoints (it lands itself) winds m/b into its bound,
    the ground's controller failsafe; frozen, the estimates hold still."""
    _, tripped = _self_landing(IIAdaptivePositionController(nominal, PositionGains()), math.inf, 4.0)
    assert "m/b estimate" in tripped                              # the spurious failsafe of today
    c = IIAdaptivePositionController(nominal, PositionGains())
    seen, tripped = _self_landing(c, 1.0, 4.0)                    # frozen when the cut begins
    assert tripped == ""
    held = seen[99]
    assert all(v == pytest.approx(held, rel=1e-12) for v in seen[100:])
    # resuming is bumpless: the estimate moves by the integration step only (nothing for dt -> 0),
    # although beta_2 changed with the errors while frozen
    t = 3.99 + 1e-7
    cmd = c.update(t, VehicleState(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ReferenceSample(t, (0.0, 0.0, 1.0)))
    assert cmd.mb_estimate == pytest.approx(held, rel=1e-3)


def test_nominal_law_accepts_adapt(nominal: VehicleParams) -> None:
    c = NominalPositionController(nominal, PositionGains())
    ref = ReferenceSample(0.0, (0.0, 0.0, 1.0))
    a = c.update(0.0, VehicleState(0.0, (0.0, 0.0, 0.9), (0.0, 0.0, 0.0)), ref, adapt=False)
    c.reset()
    b = c.update(0.0, VehicleState(0.0, (0.0, 0.0, 0.9), (0.0, 0.0, 0.0)), ref)
    assert a == b


def test_controller_config_dump_round_trips_exactly() -> None:
    """The controller YAML logged with a flight rebuilds the same configuration (replay needs it)."""
    import yaml

    from quadii.configio import ConfigNode
    from quadii.control.gains import (
        ControllerConfig,
        controller_config_from_config,
        dump_controller_config,
        load_controller_config,
    )

    from .conftest import CONFIGS
    base = load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml")
    odd = ControllerConfig("nominal", "nominal", PositionGains(k_P=(0.1 + 0.2, 4.0, 1 / 3)), SetpointLimits(),
                           AttitudeGains(epsilon=0.07),
                           PredictorConfig(enabled=False, horizon_s=0.1 + 0.02, hold_s=0.005, lag_s=1 / 30))
    for c in (base, odd):
        again = controller_config_from_config(ConfigNode(yaml.safe_load(dump_controller_config(c)), "dump"))
        assert again == c
