"""The state predictor (quadii/control/predictor.py): exact on the model it assumes, sane at its edges."""

from __future__ import annotations

import math

import pytest

from quadii.control.predictor import PredictorConfig, StatePredictor
from quadii.ground.latency import DelayEstimator
from quadii.types import Vec3, VehicleState

G = 9.81
MB = 1.348e5          # m/b, kg rad^2/(N s^2)


def _u_for(a: Vec3, mb: float = MB) -> Vec3:
    """The u that gives acceleration a under xi_ddot = u / (m/b) - g e3."""
    return (a[0] * mb, a[1] * mb, (a[2] + G) * mb)


def _exact(p0: Vec3, v0: Vec3, a: Vec3, t: float) -> tuple[Vec3, Vec3]:
    p = tuple(p0[i] + v0[i] * t + 0.5 * a[i] * t * t for i in range(3))
    v = tuple(v0[i] + a[i] * t for i in range(3))
    return (p[0], p[1], p[2]), (v[0], v[1], v[2])


@pytest.mark.parametrize("lag_s", [0.0, 0.03])
@pytest.mark.parametrize("bias_filter_s", [0.0, 0.5])
def test_constant_acceleration_history_is_predicted_exactly(lag_s: float, bias_filter_s: float) -> None:
    """A vehicle that really follows the model (constant a) is predicted without error, 100 ms ahead."""
    a: Vec3 = (0.7, -0.4, 0.3)
    p0: Vec3 = (0.1, 0.2, 1.0)
    v0: Vec3 = (0.05, -0.1, 0.0)
    pred = StatePredictor(G, PredictorConfig(lag_s=lag_s, bias_filter_s=bias_filter_s))
    u = _u_for(a)
    pred.record(-5.0, u)               # settled long before (the lag state is u itself)
    worst = 0.0
    for k in range(200):               # 2 s of samples at 100 Hz, each predicted 100 ms ahead
        t_s = 0.01 * k
        p, v = _exact(p0, v0, a, t_s)
        pred.record(t_s + 0.06, u)     # the setpoints sent meanwhile: the same u
        out = pred.predict(VehicleState(t_s, p, v), t_s + 0.1, MB)
        p_true, v_true = _exact(p0, v0, a, t_s + 0.1)
        assert out.t == pytest.approx(t_s + 0.1, abs=1e-12)
        worst = max(worst, *(abs(out.position[i] - p_true[i]) for i in range(3)),
                    *(abs(out.velocity[i] - v_true[i]) for i in range(3)))
    assert worst < 1e-9
    assert max(abs(b) for b in pred.bias) < 1e-9     # a right model learns no bias


def test_piecewise_setpoints_are_integrated_segment_by_segment() -> None:
    """Setpoints that change inside the horizon act from their own effect times."""
    pred = StatePredictor(G, PredictorConfig(lag_s=0.0, bias_filter_s=0.0))
    a1: Vec3 = (1.0, 0.0, 0.0)
    a2: Vec3 = (-2.0, 0.5, 1.0)
    pred.record(0.0, _u_for(a1))
    pred.record(0.04, _u_for(a2))
    out = pred.predict(VehicleState(0.0, (0.0, 0.0, 1.0), (0.2, 0.0, 0.0)), 0.1, MB)
    p1, v1 = _exact((0.0, 0.0, 1.0), (0.2, 0.0, 0.0), a1, 0.04)
    p2, v2 = _exact(p1, v1, a2, 0.06)
    assert out.position == pytest.approx(p2, abs=1e-12)
    assert out.velocity == pytest.approx(v2, abs=1e-12)


def test_current_mb_estimate_converts_the_whole_history() -> None:
    """The same u means less acceleration with a larger m/b estimate (xi_ddot = u / (m/b) - g)."""
    pred = StatePredictor(G, PredictorConfig(lag_s=0.0, bias_filter_s=0.0))
    pred.record(0.0, (0.0, 0.0, G * MB))          # hover with m/b = MB
    s = VehicleState(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    assert pred.predict(s, 0.1, MB).position[2] == pytest.approx(1.0, abs=1e-12)
    heavier = pred.predict(s, 0.1, 2.0 * MB)      # the same thrust holds only half the weight
    assert heavier.position[2] == pytest.approx(1.0 - 0.5 * (G / 2.0) * 0.01, abs=1e-12)


def test_model_bias_is_learned_and_removes_the_prediction_error() -> None:
    """The vehicle hovers but the model (m/b 20 % low) says it climbs: the bias estimate learns
    the difference and the prediction converges to the truth."""
    pred = StatePredictor(G, PredictorConfig(lag_s=0.0, bias_filter_s=0.5))
    mb_wrong = 0.8 * MB
    pred.record(-1.0, (0.0, 0.0, G * MB))
    first = None
    for k in range(600):
        t_s = 0.01 * k
        pred.record(t_s + 0.05, (0.0, 0.0, G * MB))   # what truly hovers
        out = pred.predict(VehicleState(t_s, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), t_s + 0.1, mb_wrong)
        if first is None:
            first = out.position[2] - 1.0
    assert first is not None and first > 0.01        # 0.5 * 2.45 m/s^2 * (0.1 s)^2 = 1.2 cm high
    assert abs(out.position[2] - 1.0) < 0.0005       # learned away
    assert pred.bias[2] == pytest.approx(-G * (MB / mb_wrong - 1.0), rel=0.02)


def test_edges_no_history_past_horizon_and_cap() -> None:
    cfg = PredictorConfig(lag_s=0.0, bias_filter_s=0.0, max_horizon_s=0.2)
    pred = StatePredictor(G, cfg)
    s = VehicleState(1.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    # nothing sent yet: at rest but for the measured velocity
    assert pred.predict(s, 1.1, MB).position == pytest.approx((0.1, 0.0, 0.0))
    # a target before the sample: the sample itself
    assert pred.predict(s, 0.9, MB) is s
    # a stale sample is not extrapolated beyond max_horizon_s
    assert pred.predict(s, 3.0, MB).t == pytest.approx(1.2)
    with pytest.raises(ValueError, match="m/b"):
        pred.predict(s, 1.1, 0.0)


def test_record_earlier_replaces_later_setpoints_and_reset_forgets() -> None:
    pred = StatePredictor(G, PredictorConfig(lag_s=0.0, bias_filter_s=0.0))
    pred.record(0.0, _u_for((1.0, 0.0, 0.0)))
    pred.record(0.05, _u_for((5.0, 0.0, 0.0)))
    pred.record(0.03, _u_for((1.0, 0.0, 0.0)))     # the one at 0.05 was never executed
    out = pred.predict(VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.1, MB)
    assert out.position[0] == pytest.approx(0.5 * 1.0 * 0.01)
    pred.reset()
    out = pred.predict(VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.1, MB)
    assert out.position == (0.0, 0.0, 0.0)


def test_auto_and_fixed_horizon() -> None:
    assert StatePredictor(G, PredictorConfig(hold_s=0.005)).horizon(0.03, 0.04) == pytest.approx(0.075)
    assert StatePredictor(G, PredictorConfig(horizon_s=0.05)).horizon(0.03, 0.04) == 0.05


def test_clock_offset_step_is_handled() -> None:
    """The vehicle's clock steps by +2 s mid-flight (timestamps and TIMESYNC both): the horizon
    from the delay estimator stays the true one (it never needs the offset) and the prediction
    with the setpoints recorded in the vehicle's time stays exact."""
    est = DelayEstimator()
    pred = StatePredictor(G, PredictorConfig(lag_s=0.0, bias_filter_s=0.5))
    a: Vec3 = (0.5, 0.0, -0.2)
    u = _u_for(a)
    pred.record(0.0, u)                              # the vehicle has been executing u all along
    down, up = 0.03, 0.04
    worst_h = worst_p = 0.0
    for k in range(400):
        now = 10.0 + 0.01 * k                        # ground clock
        offset = 100.0 if k < 200 else 102.0         # vehicle clock - ground clock
        if k % 25 == 0:
            est.on_timesync(up + down, offset + (up - down) / 2.0)   # what TIMESYNC measures
        t_true = now - down                          # when the sample was taken (ground clock)
        t_s = t_true + offset                        # its vehicle timestamp
        e = est.on_sample(t_s, now)
        if k < 5:
            continue
        worst_h = max(worst_h, abs(e.horizon_s - (down + up)))
        pred.record(t_s + e.horizon_s, u)
        p, v = _exact((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), a, t_true)
        out = pred.predict(VehicleState(t_s, p, v), t_s + e.horizon_s, MB)
        p_true, _ = _exact((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), a, t_true + e.horizon_s)
        worst_p = max(worst_p, math.dist(out.position, p_true))
    assert worst_h < 1e-9
    assert worst_p < 1e-9
    assert est.clock_jumps >= 1
