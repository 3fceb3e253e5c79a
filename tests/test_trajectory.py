"""Tests of quadii.trajectory: exact derivatives (Assumption 2), blends, waypoints, config."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadii.configio import ConfigNode
from quadii.errors import ConfigError
from quadii.rotation import quat_from_euler, wrap_pi
from quadii.trajectory import (
    KINDS,
    NAMED_TRAJECTORIES,
    Circle,
    Concat,
    FigureEight,
    GoTo,
    Hover,
    StartFromState,
    Trajectory,
    TwoSine,
    Waypoint,
    WaypointError,
    Waypoints,
    load_trajectory,
    load_waypoints,
    named_trajectory,
    trajectory_from_config,
)
from quadii.trajectory.polynomial import (
    eval_quintic,
    min_jerk_knot_derivatives,
    min_jerk_step,
    quintic_coefficients,
    septic_step,
)
from quadii.trajectory.waypoints import MIN_SEGMENT_S
from quadii.types import ReferenceSample, VehicleState

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "trajectories"

# -- helpers --------------------------------------------------------------------------------

H = 1e-4  # finite-difference step, s


def _close(fd: float, exact: float, scale: float, what: str, t: float) -> None:
    tol = 1e-5 * (1.0 + scale)
    assert abs(fd - exact) <= tol, f"{what} at t={t}: finite difference {fd!r} vs exact {exact!r}"


def check_derivatives(traj: Trajectory, t: float, h: float = H) -> None:
    """Central differences of each order against the next one, and of yaw and yaw rate."""
    lo, mid, hi = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
    chain = [("velocity", "position"), ("acceleration", "velocity"), ("jerk", "acceleration")]
    for upper, lower in chain:
        a, b, d = getattr(lo, lower), getattr(hi, lower), getattr(mid, upper)
        for i in range(3):
            fd = (b[i] - a[i]) / (2.0 * h)
            _close(fd, d[i], max(abs(fd), abs(d[i]), abs(getattr(mid, lower)[i])),
                   f"{upper}[{i}]", t)
    fd_rate = wrap_pi(hi.yaw - lo.yaw) / (2.0 * h)
    _close(fd_rate, mid.yaw_rate, abs(mid.yaw_rate), "yaw_rate", t)
    fd_acc = (hi.yaw_rate - lo.yaw_rate) / (2.0 * h)
    _close(fd_acc, mid.yaw_accel, abs(mid.yaw_accel), "yaw_accel", t)


def sample_times(traj: Trajectory, breakpoints: list[float], n: int = 160,
                 horizon: float = 40.0) -> list[float]:
    """Times in (0, min(duration, horizon)) away from the breakpoints (where derivatives jump)."""
    end = min(traj.duration, horizon)
    times = [end * (k + 0.5) / n for k in range(n)]
    return [t for t in times if all(abs(t - b) > 5 * H for b in [0.0, end, *breakpoints])]


def assert_all_floats(s: ReferenceSample) -> None:
    values = [s.t, *s.position, *s.velocity, *s.acceleration, *s.jerk, s.yaw, s.yaw_rate,
              s.yaw_accel]
    assert all(type(v) is float for v in values), values
    assert all(math.isfinite(v) for v in values), values


SQUARE = [Waypoint((0.0, 0.0, 1.0), 0.0), Waypoint((1.0, 0.0, 1.2), 1.5),
          Waypoint((1.0, 1.0, 1.0)), Waypoint((0.0, 1.0, 0.8), 3.0),
          Waypoint((0.0, 0.0, 1.0), -2.5)]
TIMED = [Waypoint((0.0, 0.0, 0.0), 0.0, 0.0), Waypoint((0.3, 0.1, 0.5), None, 1.5),
         Waypoint((1.0, -0.2, 1.0), 0.7, 3.0), Waypoint((1.2, 0.5, 1.0), None, 7.0),
         Waypoint((1.2, 0.5, 1.0), None, 9.0)]


def _cases() -> dict[str, tuple[Callable[[], Trajectory], Callable[[Trajectory], list[float]]]]:
    """name -> (factory, breakpoints of the built trajectory)."""
    def none(tr: Trajectory) -> list[float]:
        return []

    def waypoint_knots(tr: Trajectory) -> list[float]:
        return list(tr.times) if isinstance(tr, Waypoints) else []

    return {
        "hover": (lambda: Hover((0.3, -0.2, 1.0), 0.4), none),
        "goto-smooth": (lambda: GoTo((0, 0, 0), (1, 1, 1), 5.0), lambda tr: [5.0]),
        "goto-smooth-yaw": (lambda: GoTo((1, -2, 0.5), (-1, 0.5, 2), 2.0, yaw=3.0),
                            lambda tr: [2.0]),
        "goto-linear": (lambda: GoTo((0, 0, 0), (1, 1, 1), 5.0, shape="linear"),
                        lambda tr: [5.0]),
        "two-sine-paper": (TwoSine, none),
        "two-sine-custom": (lambda: TwoSine(0.5, 0.9, 1.3, -0.7, 0.4, 2.0, (1.0, -1.0), 1.5, 1.0),
                            none),
        "circle-fixed": (lambda: Circle(radius=0.5, period=10.0, yaw=0.3), none),
        "circle-tangent-ccw": (lambda: Circle((0.2, 0.1), 0.8, angular_rate=1.1, height=1.2,
                                              phase=0.5, yaw_mode="tangent"), none),
        "circle-tangent-cw": (lambda: Circle(radius=0.4, angular_rate=-2.0, yaw_mode="tangent",
                                             yaw=math.pi / 2), none),
        "figure8-fixed": (lambda: FigureEight(period=12.0), none),
        "figure8-tangent": (lambda: FigureEight(1.0, 0.5, angular_rate=0.7, yaw_mode="tangent"),
                            none),
        "figure8-tangent-reverse": (lambda: FigureEight(0.6, 0.9, angular_rate=-1.2, phase=1.0,
                                                        yaw_mode="tangent", yaw=-0.5), none),
        "waypoints-spline": (lambda: Waypoints(SQUARE, max_speed=0.6), waypoint_knots),
        "waypoints-stop": (lambda: Waypoints(SQUARE, stop_at_waypoints=True), waypoint_knots),
        "waypoints-timed": (lambda: Waypoints(TIMED), waypoint_knots),
        "start-from-state-sine": (
            lambda: StartFromState(TwoSine(), (0.2, -0.1, 0.0), (0.0, 0.05, -0.1), 2.5, 3.0),
            lambda tr: [3.0]),
        "start-from-state-circle-acc": (
            lambda: StartFromState(Circle(radius=0.5, period=8.0, yaw_mode="tangent"),
                                   (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), -3.0, 2.0,
                                   acceleration0=(0.0, 0.0, 0.0)),
            lambda tr: [2.0]),
        "start-from-state-goto-short": (
            lambda: StartFromState(GoTo((0, 0, 1), (1, 0, 1), 1.0), (0.5, 0.5, 0.2), blend_s=4.0),
            lambda tr: [1.0, 4.0]),
        "concat-blended": (
            lambda: Concat([GoTo((0, 0, 0), (0, 0, 1), 3.0), Waypoints(SQUARE),
                            GoTo((0, 0, 1), (0, 0, 0.1), 4.0)], blend_s=1.0),
            lambda tr: _concat_breaks(tr)),
        "concat-endless-last": (
            lambda: Concat([GoTo((0, 0, 0), (0, 0, 1), 3.0), Circle(radius=0.5, period=9.0)],
                           blend_s=2.0),
            lambda tr: _concat_breaks(tr)),
    }


def _concat_breaks(tr: Trajectory) -> list[float]:
    assert isinstance(tr, Concat)
    out: list[float] = []
    for start, piece in zip(tr.starts, tr.pieces, strict=True):
        out.append(start)
        if isinstance(piece, StartFromState):
            out.append(start + piece.blend_s)
            piece = piece.inner
        if isinstance(piece, Waypoints):
            out += [start + k for k in piece.times]
        if isinstance(piece, GoTo):
            out.append(start + piece.duration)
    return out


CASES = _cases()


# -- derivatives ----------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_derivatives_match_finite_differences(name: str) -> None:
    factory, breaks = CASES[name]
    traj = factory()
    assert isinstance(traj, Trajectory)
    times = sample_times(traj, breaks(traj))
    assert len(times) > 100
    for t in times:
        check_derivatives(traj, t)


@pytest.mark.parametrize("name", list(CASES))
def test_samples_are_plain_floats_and_pure(name: str) -> None:
    traj = CASES[name][0]()
    times = [0.0, 0.37, 2.9, 11.1, 5.5, 0.37, 1e3]
    first = [traj.sample(t) for t in times]
    for s, t in zip(first, times, strict=True):
        assert s.t == t
        assert_all_floats(s)
        assert -math.pi <= s.yaw < math.pi
    assert [traj.sample(t) for t in reversed(times)] == list(reversed(first))


@pytest.mark.parametrize("name", list(CASES))
def test_negative_time_holds_sample_zero(name: str) -> None:
    traj = CASES[name][0]()
    s0 = traj.sample(0.0)
    for t in (-1e-9, -0.5, -100.0, -math.inf):
        s = traj.sample(t)
        assert s.t == t
        assert (s.position, s.velocity, s.acceleration, s.jerk, s.yaw, s.yaw_rate, s.yaw_accel) == (
            s0.position, s0.velocity, s0.acceleration, s0.jerk, s0.yaw, s0.yaw_rate, s0.yaw_accel)


@pytest.mark.parametrize("name", [n for n in CASES if math.isfinite(CASES[n][0]().duration)])
def test_end_point_held_after_duration(name: str) -> None:
    traj = CASES[name][0]()
    end_left = traj.sample(traj.duration * (1.0 - 1e-9))
    for t in (traj.duration, traj.duration + 1e-6, traj.duration + 10.0, math.inf):
        s = traj.sample(t)
        assert s.t == t
        assert s.velocity == s.acceleration == s.jerk == (0.0, 0.0, 0.0)
        assert s.yaw_rate == s.yaw_accel == 0.0
        assert s.position == traj.sample(traj.duration + 1.0).position
        assert math.dist(s.position, end_left.position) < 1e-6
        assert abs(wrap_pi(s.yaw - end_left.yaw)) < 1e-6
        # smooth kinds come to rest: no velocity step at the end
        if not (isinstance(traj, GoTo) and traj.shape == "linear"):
            assert math.hypot(*end_left.velocity) < 1e-6


def test_time_must_be_a_number() -> None:
    with pytest.raises(ValueError, match="t = nan"):
        Hover((0, 0, 1)).sample(math.nan)
    with pytest.raises(ValueError):
        TwoSine().sample(math.inf)


def test_shapes_and_endpoints() -> None:
    assert min_jerk_step(0.0) == (0.0, 0.0, 0.0, 60.0)
    assert min_jerk_step(1.0)[:3] == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    assert septic_step(0.0) == (0.0, 0.0, 0.0, 0.0)
    assert septic_step(1.0) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)
    # septic derivatives vs finite differences
    for s in (0.1, 0.33, 0.5, 0.8):
        lo, hi, mid = septic_step(s - 1e-5), septic_step(s + 1e-5), septic_step(s)
        for k in range(3):
            assert (hi[k] - lo[k]) / 2e-5 == pytest.approx(mid[k + 1], rel=1e-6, abs=1e-6)


def test_quintic_meets_boundary_conditions() -> None:
    c = quintic_coefficients(1.0, 2.0, -1.0, 3.0, -0.5, 0.7, 1.7)
    assert eval_quintic(c, 0.0)[:3] == (1.0, 2.0, -1.0)
    assert eval_quintic(c, 1.7)[:3] == pytest.approx((3.0, -0.5, 0.7), abs=1e-12)


# -- paper cases and specific kinds ---------------------------------------------------------

def test_paper_case1_defaults() -> None:
    tr = named_trajectory("paper-case1")
    s = tr.sample(math.pi)  # 0.5 t = pi/2: x at its crest
    assert s.position[0] == pytest.approx(0.7)
    assert s.position[1] == pytest.approx(0.7 * math.sin(0.3 * math.pi))
    assert s.position[2] == 1.0 and s.yaw == 0.0
    assert tr.duration == math.inf
    assert tr.sample(0.0).velocity == pytest.approx((0.35, 0.21, 0.0))


def test_paper_case2_smooth_goto() -> None:
    tr = named_trajectory("paper-case2")
    assert tr.duration == 5.0
    assert tr.sample(0.0).position == (0.0, 0.0, 0.0)
    assert tr.sample(2.5).position == pytest.approx((0.5, 0.5, 0.5))
    assert tr.sample(5.0).position == (1.0, 1.0, 1.0)
    assert tr.sample(2.5).velocity == pytest.approx((1.875 / 5,) * 3)


def test_linear_goto_is_the_literal_ramp() -> None:
    tr = GoTo((0, 0, 0), (1, 1, 1), 5.0, shape="linear")
    s = tr.sample(1.0)
    assert s.position == pytest.approx((0.2, 0.2, 0.2))
    assert s.velocity == pytest.approx((0.2, 0.2, 0.2))
    assert s.acceleration == s.jerk == (0.0, 0.0, 0.0)


def test_circle_geometry_and_tangent_yaw() -> None:
    tr = Circle((1.0, 2.0), 0.5, period=10.0, height=1.5, yaw_mode="tangent")
    for t in (0.0, 1.3, 7.7):
        s = tr.sample(t)
        assert math.dist(s.position[:2], (1.0, 2.0)) == pytest.approx(0.5)
        assert math.hypot(*s.velocity) == pytest.approx(0.5 * 2 * math.pi / 10)
        assert abs(wrap_pi(s.yaw - math.atan2(s.velocity[1], s.velocity[0]))) < 1e-12
    cw = Circle(radius=0.5, angular_rate=-1.0, yaw_mode="tangent")
    s = cw.sample(0.4)
    assert abs(wrap_pi(s.yaw - math.atan2(s.velocity[1], s.velocity[0]))) < 1e-12
    assert s.yaw_rate == -1.0


def test_figure_eight_shape_and_tangent_yaw() -> None:
    tr = FigureEight(0.8, 0.4, period=12.0, yaw_mode="tangent", center=(0.5, -0.5))
    xs = [tr.sample(0.05 * k).position for k in range(241)]
    assert max(p[0] for p in xs) == pytest.approx(1.3, abs=1e-3)
    assert min(p[1] for p in xs) == pytest.approx(-0.9, abs=1e-3)
    assert tr.sample(12.0).position == pytest.approx(tr.sample(0.0).position)
    s = tr.sample(3.3)
    assert abs(wrap_pi(s.yaw - math.atan2(s.velocity[1], s.velocity[0]))) < 1e-12


def test_invalid_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        Circle(radius=1.0, angular_rate=1.0, period=2.0)
    with pytest.raises(ValueError, match="radius"):
        Circle(radius=0.0, period=2.0)
    with pytest.raises(ValueError, match="ramp_s"):
        GoTo((0, 0, 0), (1, 1, 1), math.nan)
    with pytest.raises(ValueError, match="shape"):
        GoTo((0, 0, 0), (1, 1, 1), 1.0, shape="cubic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="position"):
        Hover((0.0, 1.0))
    with pytest.raises(ValueError, match="blend_s"):
        StartFromState(Hover((0, 0, 1)), (0, 0, 0), blend_s=0.0)
    with pytest.raises(ValueError, match="endless"):
        Concat([TwoSine(), Hover((0, 0, 1))])


# -- waypoints ------------------------------------------------------------------------------

def _boundary_jumps(tr: Waypoints) -> list[tuple[float, ...]]:
    """|left - right| of position, velocity, acceleration, jerk and yaw rate at each interior knot.

    The left limit is the previous segment's polynomial at its end (exact, no time offset);
    the public ``sample`` just left of the knot must agree with it.
    """
    out = []
    times = tr.times
    coeffs = tr._coeffs
    for k in range(1, len(times) - 1):
        h = times[k] - times[k - 1]
        left = [eval_quintic(c, h) for c in coeffs[k - 1]]
        right = [eval_quintic(c, 0.0) for c in coeffs[k]]
        jumps = [max(abs(left[axis][order] - right[axis][order]) for axis in range(3))
                 for order in range(4)]
        jumps.append(abs(left[3][1] - right[3][1]))
        out.append(tuple(jumps))
        before = tr.sample(times[k] - 1e-9)
        extrapolated = tuple(before.position[a] + 1e-9 * before.velocity[a] for a in range(3))
        assert math.dist(extrapolated, tuple(left[a][0] for a in range(3))) < 1e-9
        assert math.dist(tr.sample(times[k]).position, tuple(right[a][0] for a in range(3))) < 1e-12
    return out


@pytest.mark.parametrize("stop", [False, True])
@pytest.mark.parametrize("points", [SQUARE, TIMED], ids=["derived-times", "given-times"])
def test_waypoints_continuous_at_boundaries(points: list[Waypoint], stop: bool) -> None:
    tr = Waypoints(points, stop_at_waypoints=stop)
    jumps = _boundary_jumps(tr)
    assert jumps
    for pos, vel, acc, jerk, yaw_rate in jumps:
        assert pos < 1e-7 and vel < 1e-6 and acc < 1e-6 and yaw_rate < 1e-6
        if not stop:
            assert jerk < 1e-5  # the minimum-jerk spline is C4
    for wp in tr.points:
        assert wp.t is not None
        s = tr.sample(wp.t)
        assert s.position == pytest.approx(wp.position, abs=1e-9)
        if stop:
            assert s.velocity == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_waypoint_yaw_resolution_and_wrap() -> None:
    tr = Waypoints([Waypoint((0, 0, 1), 3.0), Waypoint((1, 0, 1)), Waypoint((2, 0, 1), -3.0)])
    assert [p.yaw for p in tr.points] == pytest.approx([3.0, 3.0, -3.0])
    # 3.0 -> -3.0 turns the short way through pi (0.28 rad), not back through 0
    yaws = [tr.sample(tr.duration * k / 50).yaw for k in range(51)]
    assert all(abs(y) > 2.9 for y in yaws)
    assert Waypoints([Waypoint((0, 0, 1)), Waypoint((1, 0, 1))], yaw=0.5).sample(1.0).yaw == 0.5


@pytest.mark.parametrize("stop", [False, True])
def test_derived_times_respect_speed_and_yaw_rate_limits(stop: bool) -> None:
    tr = Waypoints(SQUARE, max_speed=0.4, max_yaw_rate=0.8, stop_at_waypoints=stop)
    samples = [tr.sample(tr.duration * k / 4000) for k in range(4001)]
    speed = max(math.hypot(*s.velocity) for s in samples)
    rate = max(abs(s.yaw_rate) for s in samples)
    assert speed <= 0.4 * (1 + 1e-6) and rate <= 0.8 * (1 + 1e-6)
    assert max(speed / 0.4, rate / 0.8) == pytest.approx(1.0, rel=1e-3)


def test_tiny_hops_get_a_minimum_segment_time() -> None:
    tr = Waypoints([Waypoint((0, 0, 1)), Waypoint((0, 0, 1.0005))])
    assert tr.duration == pytest.approx(MIN_SEGMENT_S)
    spline = Waypoints([Waypoint((0, 0, 1)), Waypoint((2, 0, 1)), Waypoint((2, 0, 1.0000021))])
    spans = [b - a for a, b in zip(spline.times, spline.times[1:], strict=False)]
    assert min(spans) >= MIN_SEGMENT_S * (1 - 1e-9)


def test_waypoint_errors_name_the_waypoint() -> None:
    with pytest.raises(WaypointError, match="at least 2"):
        Waypoints([Waypoint((0, 0, 1))])
    with pytest.raises(WaypointError, match="waypoint 2: t") as err:
        Waypoints([Waypoint((0, 0, 1), t=0.0), Waypoint((1, 0, 1), t=2.0),
                   Waypoint((2, 0, 1), t=2.0)])
    assert err.value.index == 2
    with pytest.raises(WaypointError, match="waypoint 1: t"):
        Waypoints([Waypoint((0, 0, 1), t=0.0), Waypoint((1, 0, 1))])
    with pytest.raises(WaypointError, match="waypoint 0: t"):
        Waypoints([Waypoint((0, 0, 1), t=1.0), Waypoint((1, 0, 1), t=2.0)])
    with pytest.raises(WaypointError, match="waypoint 1: position"):
        Waypoints([Waypoint((0, 0, 1)), Waypoint((0, 0, 1))])


def test_min_jerk_spline_is_c4_on_many_uneven_knots() -> None:
    n = 400
    times = [0.0]
    for k in range(n):
        times.append(times[-1] + 0.05 + 3.0 * ((k * 7919) % 13) / 13)
    values = [[math.sin(0.7 * k) + 0.01 * k for k in range(n + 1)]]
    knots = min_jerk_knot_derivatives(times, values)[0]
    segs = [quintic_coefficients(values[0][k], *knots[k], values[0][k + 1], *knots[k + 1],
                                 times[k + 1] - times[k]) for k in range(n)]
    for k in range(n - 1):
        h = times[k + 1] - times[k]
        c = segs[k]
        jerk_end = 6 * c[3] + 24 * c[4] * h + 60 * c[5] * h * h
        snap_end = 24 * c[4] + 120 * c[5] * h
        assert jerk_end == pytest.approx(6 * segs[k + 1][3], abs=1e-7)
        assert snap_end == pytest.approx(24 * segs[k + 1][4], abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 3),
                          st.floats(0.2, 5.0), st.one_of(st.none(), st.floats(-4, 4))),
                min_size=2, max_size=8))
def test_random_timed_waypoints_are_smooth(rows: list[tuple[float, ...]]) -> None:
    t = 0.0
    points = []
    for i, (x, y, z, dt, yaw) in enumerate(rows):
        if i:
            t += dt
        points.append(Waypoint((x, y, z), yaw, t))
    tr = Waypoints(points)
    for pos, vel, acc, jerk, yaw_rate in _boundary_jumps(tr):
        assert pos < 1e-6 and vel < 1e-5 and acc < 1e-5 and jerk < 1e-4 and yaw_rate < 1e-5
    for wp, p in zip(tr.points, points, strict=True):
        assert tr.sample(wp.t or 0.0).position == pytest.approx(p.position, abs=1e-8)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 3),
                          st.one_of(st.none(), st.floats(-4, 4))),
                min_size=2, max_size=7), st.booleans())
def test_random_untimed_waypoints_respect_limits(rows: list[tuple[float, ...]],
                                                 stop: bool) -> None:
    points = [Waypoint((x, y, z), yaw) for x, y, z, yaw in rows]
    try:
        tr = Waypoints(points, max_speed=0.7, max_yaw_rate=0.9, stop_at_waypoints=stop)
    except WaypointError as err:  # consecutive duplicates without times
        assert "different from the previous" in str(err)
        return
    for pos, vel, acc, _jerk, yaw_rate in _boundary_jumps(tr):
        assert pos < 1e-6 and vel < 1e-6 and acc < 1e-6 and yaw_rate < 1e-6
    samples = [tr.sample(tr.duration * k / 2000) for k in range(2001)]
    assert max(math.hypot(*s.velocity) for s in samples) <= 0.7 * (1 + 1e-6)
    assert max(abs(s.yaw_rate) for s in samples) <= 0.9 * (1 + 1e-6)


# -- StartFromState -------------------------------------------------------------------------

def test_start_from_state_exact_at_zero_and_inner_after_blend() -> None:
    inner = TwoSine()
    p0, v0 = (0.123, -0.456, 0.01), (0.05, -0.02, 0.3)
    tr = StartFromState(inner, p0, v0, yaw0=2.0, blend_s=3.0)
    s = tr.sample(0.0)
    assert s.position == p0 and s.velocity == v0 and s.yaw == 2.0
    assert tr.sample(-1.0).position == p0
    for t in (3.0, 3.0 + 1e-12, 4.2, 17.0, 1000.0):
        assert tr.sample(t) == inner.sample(t)
    assert tr.duration == math.inf


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(0, 2)),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
       st.floats(-10, 10), st.floats(0.5, 6.0), st.floats(0.01, 0.99))
def test_start_from_state_property(p0: tuple[float, float, float],
                                   v0: tuple[float, float, float], yaw0: float, blend: float,
                                   frac: float) -> None:
    inner = Circle(radius=0.5, period=10.0, yaw_mode="tangent")
    tr = StartFromState(inner, p0, v0, yaw0, blend)
    s = tr.sample(0.0)
    assert s.position == p0 and s.velocity == v0 and s.yaw == wrap_pi(yaw0)
    assert tr.sample(blend) == inner.sample(blend)
    check_derivatives(tr, frac * blend, h=1e-5 * blend)


def test_start_from_state_with_acceleration_and_from_vehicle_state() -> None:
    tr = StartFromState(TwoSine(), (0, 0, 0), acceleration0=(0.0, 0.0, 0.0), blend_s=2.0)
    assert tr.sample(0.0).acceleration == (0.0, 0.0, 0.0)
    state = VehicleState(1.0, (0.1, 0.2, 0.0), (0.0, 0.0, 0.0),
                         attitude=quat_from_euler(0.0, 0.0, 1.0))
    tr2 = StartFromState.from_state(named_trajectory("hover"), state, blend_s=2.0)
    s = tr2.sample(0.0)
    assert s.position == (0.1, 0.2, 0.0) and s.velocity == (0.0, 0.0, 0.0)
    assert s.yaw == pytest.approx(1.0)
    assert tr2.sample(2.0).position == (0.0, 0.0, 1.0) and tr2.sample(2.0).yaw == 0.0


def test_start_from_state_blend_shorter_and_longer_than_inner() -> None:
    inner = GoTo((0, 0, 1), (1, 0, 1), 1.0)
    tr = StartFromState(inner, (0.5, 0.5, 0.2), blend_s=4.0)
    assert tr.duration == 4.0
    assert tr.sample(4.0).position == (1.0, 0.0, 1.0)
    assert tr.sample(3.9999).velocity == pytest.approx((0, 0, 0), abs=1e-9)
    tr2 = StartFromState(GoTo((0, 0, 1), (1, 0, 1), 5.0), (0, 0, 0), blend_s=1.0)
    assert tr2.duration == 5.0


# -- Concat ---------------------------------------------------------------------------------

def test_concat_blended_is_continuous() -> None:
    tr = CASES["concat-blended"][0]()
    assert isinstance(tr, Concat)
    for start in tr.starts[1:]:
        left, right = tr.sample(start - 1e-9), tr.sample(start)
        assert math.dist(left.position, right.position) < 1e-7
        assert math.dist(left.velocity, right.velocity) < 1e-6
        assert math.dist(left.acceleration, right.acceleration) < 1e-6
    assert tr.duration == pytest.approx(sum(p.duration for p in tr.pieces))
    assert tr.sample(tr.duration + 1).position == pytest.approx((0.0, 0.0, 0.1))


def test_concat_unblended_plays_pieces_on_their_own_clock() -> None:
    a, b = GoTo((0, 0, 0), (0, 0, 1), 2.0), GoTo((0, 0, 1), (1, 0, 1), 3.0)
    tr = Concat([a, b])
    assert tr.duration == 5.0
    assert tr.sample(3.5).position == b.sample(1.5).position
    assert tr.sample(1.0).position == a.sample(1.0).position


# -- configuration --------------------------------------------------------------------------

def build(data: dict[str, object], base_dir: Path = CONFIG_DIR) -> Trajectory:
    return trajectory_from_config(ConfigNode(data, "test.yaml"), base_dir)


def test_config_kinds_build_the_right_trajectories() -> None:
    assert build({"kind": "hover", "position_m": [0, 0, 1]}).sample(3.0).position == (0, 0, 1)
    g = build({"kind": "goto", "start_m": [0, 0, 0], "target_m": [1, 1, 1], "ramp_s": 5,
               "shape": "linear"})
    assert isinstance(g, GoTo) and g.shape == "linear"
    s = build({"kind": "two_sine", "amplitude_m": [0.5, 0.2], "omega_x_radps": 1.0})
    assert s.sample(math.pi / 2).position == pytest.approx((0.5, 0.2 * math.sin(0.3 * math.pi / 2),
                                                            1.0))
    c = build({"kind": "circle", "angular_rate_radps": -0.5, "radius_m": 1.0})
    assert isinstance(c, Circle) and c.angular_rate == -0.5
    f = build({"kind": "figure_eight", "amplitude_m": 0.5, "period_s": 6.0})
    assert f.sample(1.5).position[0] == pytest.approx(0.5)
    w = build({"kind": "waypoints", "points": [[0, 0, 1], {"position_m": [1, 0, 1]}],
               "max_speed_mps": 0.25, "stop_at_waypoints": True})
    assert isinstance(w, Waypoints) and w.duration == pytest.approx(1.875 * 1.0 / 0.25)
    q = build({"kind": "sequence", "blend_s": 1.0, "pieces": [
        {"kind": "goto", "start_m": [0, 0, 0], "target_m": [0, 0, 1], "ramp_s": 2},
        {"kind": "two_sine"}]})
    assert isinstance(q, Concat) and q.duration == math.inf


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_example_configs_load(path: Path) -> None:
    tr = load_trajectory(path)
    assert_all_floats(tr.sample(0.0))
    assert_all_floats(tr.sample(1.234))


def test_example_waypoint_files_load() -> None:
    square = load_waypoints(CONFIG_DIR / "paths" / "square.csv")
    assert len(square) == 6 and square[1].yaw is None and square[2].t == 8.0
    assert len(load_waypoints(CONFIG_DIR / "paths" / "zigzag.yaml")) == 4


def test_all_kinds_documented() -> None:
    import quadii.trajectory as pkg

    assert pkg.__doc__ is not None
    for kind in KINDS:
        assert f"kind: {kind}" in pkg.__doc__


def _config_error(data: dict[str, object], base_dir: Path = CONFIG_DIR) -> str:
    with pytest.raises(ConfigError) as err:
        build(data, base_dir)
    return str(err.value)


def test_unknown_kind_lists_the_kinds() -> None:
    msg = _config_error({"kind": "spiral"})
    assert "test.yaml" in msg and "kind" in msg and "'spiral'" in msg
    for kind in KINDS:
        assert kind in msg
    assert "missing key kind" in _config_error({"radius_m": 1.0})


@pytest.mark.parametrize(("data", "key"), [
    ({"kind": "goto", "start_m": [0, 0, 0], "ramp_s": 5}, "target_m"),
    ({"kind": "goto", "start_m": [0, 0, 0], "target_m": [1, 1, 1]}, "ramp_s"),
    ({"kind": "hover"}, "position_m"),
    ({"kind": "waypoints"}, "points"),
    ({"kind": "sequence"}, "pieces"),
])
def test_missing_key_is_named(data: dict[str, object], key: str) -> None:
    msg = _config_error(data)
    assert "missing key" in msg and key in msg


@pytest.mark.parametrize(("data", "key"), [
    ({"kind": "hover", "position_m": "up"}, "position_m"),
    ({"kind": "hover", "position_m": [0, 0]}, "position_m"),
    ({"kind": "goto", "start_m": [0, 0, 0], "target_m": [1, 1, 1], "ramp_s": "5 s"}, "ramp_s"),
    ({"kind": "goto", "start_m": [0, 0, 0], "target_m": [1, 1, 1], "ramp_s": -1}, "ramp_s"),
    ({"kind": "goto", "start_m": [0, 0, 0], "target_m": [1, 1, 1], "ramp_s": 1,
      "shape": "cubic"}, "shape"),
    ({"kind": "two_sine", "amplitude_m": [1, 2, 3]}, "amplitude_m"),
    ({"kind": "two_sine", "omega_x_radps": True}, "omega_x_radps"),
    ({"kind": "circle", "radius_m": 0}, "radius_m"),
    ({"kind": "circle", "angular_rate_radps": 0}, "angular_rate_radps"),
    ({"kind": "circle", "angular_rate_radps": 1, "period_s": 3}, "period_s"),
    ({"kind": "circle", "yaw_mode": "spin"}, "yaw_mode"),
    ({"kind": "figure_eight", "amplitude_m": [0.5, 0.0]}, "amplitude_m"),
    ({"kind": "waypoints", "points": "a,b"}, "points"),
    ({"kind": "waypoints", "points": [[0, 0, 1], [1, 0]]}, "points[1]"),
    ({"kind": "waypoints", "points": [[0, 0, 1], {"position_m": [1, 0, "z"]}]},
     "points[1].position_m"),
    ({"kind": "waypoints", "points": [{"position_m": [0, 0, 1], "t_s": 0},
                                      {"position_m": [1, 0, 1], "t_s": 0}]}, "points[1].t_s"),
    ({"kind": "waypoints", "points": [{"position_m": [0, 0, 1], "t_s": 0},
                                      {"position_m": [1, 0, 1]}]}, "points[1].t_s"),
    ({"kind": "waypoints", "points": [[0, 0, 1], [0, 0, 1]]}, "points[1].position_m"),
    ({"kind": "waypoints", "points": [[0, 0, 1]]}, "points"),
    ({"kind": "waypoints", "points": [{"position_m": [0, 0, 1], "t_s": 0},
                                      {"position_m": [1, 0, 1], "t_s": 2}],
      "max_speed_mps": 1.0}, "max_speed_mps"),
    ({"kind": "waypoints", "points": [[0, 0, 1], [1, 0, 1]], "file": "x.csv"}, "points"),
    ({"kind": "waypoints", "file": "paths/nonexistent.csv"}, "nonexistent.csv"),
    ({"kind": "waypoints", "file": "paths/square.txt"}, "square.txt"),
    ({"kind": "sequence", "pieces": [{"kind": "two_sine"}, {"kind": "hover",
                                                            "position_m": [0, 0, 1]}]},
     "pieces[0]"),
    ({"kind": "sequence", "pieces": [{"kind": "goto", "start_m": [0, 0, 0],
                                      "target_m": [0, 0, 1], "ramp_s": "x"}]},
     "pieces[0].ramp_s"),
    ({"kind": "sequence", "blend_s": 0, "pieces": [{"kind": "two_sine"}]}, "blend_s"),
])
def test_bad_values_are_named(data: dict[str, object], key: str) -> None:
    msg = _config_error(data)
    assert key in msg, msg
    assert "expected" in msg or "not found" in msg, msg


@pytest.mark.parametrize(("data", "key"), [
    ({"kind": "two_sine", "amplitude_mm": 0.7}, "amplitude_mm"),
    ({"kind": "hover", "position_m": [0, 0, 1], "yaw": 0.0}, "yaw"),
    ({"kind": "waypoints", "points": [{"position_m": [0, 0, 1], "yaw": 1}, [1, 0, 1]]},
     "points[0].yaw"),
    ({"kind": "sequence", "pieces": [{"kind": "two_sine", "height": 1}]}, "pieces[0].height"),
])
def test_unknown_key_is_an_error(data: dict[str, object], key: str) -> None:
    msg = _config_error(data)
    assert f"unknown key {key}" in msg, msg


def _csv_error(tmp_path: Path, text: str, suffix: str = ".csv") -> str:
    path = tmp_path / f"path{suffix}"
    path.write_text(text, encoding="utf-8")
    msg = _config_error({"kind": "waypoints", "file": path.name}, tmp_path)
    assert path.name in msg, msg
    return msg


@pytest.mark.parametrize(("text", "parts"), [
    ("x,y,z\n0,0,1\n1,zero,1\n", ["row 3", "column y", "'zero'", "number"]),
    ("x,y\n0,0\n1,0\n", ["row 1", "missing column z"]),
    ("x,y,z,speed\n0,0,1,1\n", ["row 1", "'speed'"]),
    ("x,y,z,x\n0,0,1,1\n", ["row 1", "'x'", "once"]),
    ("x,y,z\n0,0,1\n1,0\n", ["row 3", "expected 3 values"]),
    ("x,y,z,t\n0,0,1,0\n1,0,1,\n", ["row 3", "column t", "time"]),
    ("# c\nx,y,z,t\n0,0,1,0\n\n1,0,1,2\n2,0,1,1.5\n", ["row 6", "column t", "1.5", "> 2"]),
    ("x_m,y_m,z_m,t_s\n0,0,1,1\n1,0,1,2\n", ["row 2", "column t_s", "0 for the first"]),
    ("x,y,z\n0,0,1\n0,0,1\n", ["row 3", "column x,y,z", "different"]),
    ("x,y,z\n0,0,1\n", ["points", "at least 2"]),
    ("# only a comment\n", ["empty", "header"]),
    ("x,y,z,yaw\n0,0,1,nan\n1,0,1,0\n", ["row 2", "column yaw", "finite number (rad)"]),
])
def test_bad_csv_names_file_row_and_column(tmp_path: Path, text: str, parts: list[str]) -> None:
    msg = _csv_error(tmp_path, text)
    for part in parts:
        assert part in msg, msg


def test_good_csv_with_aliases_comments_and_any_column_order(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("# test\n t_s , yaw_rad, z_m, y_m, x_m\n0, , 1, 0, 0\n\n2, 1.0, 1, 0, 1\n",
                    encoding="utf-8")
    points = load_waypoints(path)
    assert points == [Waypoint((0.0, 0.0, 1.0), None, 0.0), Waypoint((1.0, 0.0, 1.0), 1.0, 2.0)]
    tr = build({"kind": "waypoints", "file": str(path)})
    assert tr.duration == 2.0


def test_bad_yaml_waypoint_file(tmp_path: Path) -> None:
    assert "points[1]" in _csv_error(tmp_path, "points:\n  - [0, 0, 1]\n  - [1, 0]\n", ".yaml")
    assert "unknown key extra" in _csv_error(tmp_path, "points: [[0,0,1],[1,0,1]]\nextra: 1\n",
                                             ".yml")
    assert "not valid YAML" in _csv_error(tmp_path, "points: [[0,0,1]\n", ".yaml")


def test_named_trajectories() -> None:
    assert set(NAMED_TRAJECTORIES) == {"paper-case1", "paper-case2", "hover", "circle", "figure8"}
    for name in NAMED_TRAJECTORIES:
        assert_all_floats(named_trajectory(name).sample(1.0))
    circle = named_trajectory("circle")
    assert isinstance(circle, Circle) and circle.angular_rate == pytest.approx(2 * math.pi / 10)
    with pytest.raises(ConfigError) as err:
        named_trajectory("case3")
    for name in ("'case3'", *NAMED_TRAJECTORIES):
        assert name in str(err.value)


# -- speed ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["two-sine-paper", "figure8-tangent", "waypoints-spline",
                                  "start-from-state-sine", "concat-blended"])
def test_sample_is_fast(name: str) -> None:
    traj = CASES[name][0]()
    n = 2000
    start = time.perf_counter()
    for k in range(n):
        traj.sample(0.01 * k)
    per_sample = (time.perf_counter() - start) / n
    assert per_sample < 200e-6, f"{per_sample * 1e6:.1f} us per sample"
