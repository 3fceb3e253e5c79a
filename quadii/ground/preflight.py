"""The checks before arming: telemetry, vehicles on the link, battery, the plan, the link itself.

Each check returns one line saying what is wrong ('' or nothing when it is fine); the director
refuses to arm on any of them (exit code 5). No I/O; times are the ground's wall clock, s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from link.budget import LinkBudget, link_budget
from link.catalogue import MsgId
from quadii.ground.config import GroundConfig
from quadii.trajectory import Trajectory
from quadii.types import Vec3

MSG_HEARTBEAT = int(MsgId.HEARTBEAT)
MSG_SYS_STATUS = int(MsgId.SYS_STATUS)
MSG_ATTITUDE_QUATERNION = int(MsgId.ATTITUDE_QUATERNION)
MSG_LOCAL_POSITION_NED = int(MsgId.LOCAL_POSITION_NED)
MSG_SET_ATTITUDE_TARGET = int(MsgId.SET_ATTITUDE_TARGET)
MSG_TIMESYNC = int(MsgId.TIMESYNC)
MSG_EXTENDED_SYS_STATE = int(MsgId.EXTENDED_SYS_STATE)


def fmt_vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def outside_fence(p: Vec3, config: GroundConfig) -> bool:
    """The point is outside the geofence box (world ENU, m)."""
    lo, hi = config.geofence_min_m, config.geofence_max_m
    return any(not lo[i] <= p[i] <= hi[i] for i in range(3))


def telemetry_rate_problem(arrivals: Sequence[float], now: float, config: GroundConfig) -> str:
    """Position samples (their wall arrival times) arrive at too low a rate."""
    window = [t for t in arrivals if now - t <= config.preflight_window_s]
    rate = len(window) / config.preflight_window_s
    if rate < config.min_rate_fraction * config.telemetry_hz:
        return (f"position telemetry at {rate:.0f} Hz, expected {config.telemetry_hz:.0f} Hz "
                f"(at least {config.min_rate_fraction:.0%})")
    return ""


def battery_problem(battery_v: float | None, config: GroundConfig) -> str:
    if config.require_battery and battery_v is None:
        return "the vehicle reports no battery state (SYS_STATUS)"
    if battery_v is not None and battery_v < config.battery_min_v:
        return f"battery {battery_v:.2f} V below {config.battery_min_v:.2f} V"
    return ""


def plan_fence_problem(trajectory: Trajectory, config: GroundConfig, flight_duration_s: float | None) -> str:
    """Where the trajectory leaves the geofence (sampled at 10 Hz), '' if it stays inside."""
    if not config.check_plan_in_fence:
        return ""
    duration = flight_duration_s or (trajectory.duration if math.isfinite(trajectory.duration)
                                     else config.trajectory_duration_s)
    n = max(1, int(duration * 10))
    for k in range(n + 1):
        t = duration * k / n
        p = trajectory.sample(t).position
        if outside_fence(p, config):
            return (f"the trajectory leaves the geofence at t = {t:.1f} s, position {fmt_vec(p)} m "
                    f"(box {list(config.geofence_min_m)} .. {list(config.geofence_max_m)} m)")
    return ""


def rtt_problem(recent_rtt_s: float | None, config: GroundConfig) -> str:
    """What is wrong when the link's recent round trip is above ``max_rtt_s``, '' when not (or unknown)."""
    limit = config.max_rtt_s
    if limit > 0.0 and recent_rtt_s is not None and recent_rtt_s > limit:
        return f"link round trip {1000 * recent_rtt_s:.0f} ms (TIMESYNC) above max_rtt_s {1000 * limit:.0f} ms"
    return ""


def serial_link_budget(baud: int | None, config: GroundConfig, signed: bool) -> LinkBudget | None:
    """The serial link budget at the configured rates (None on network links)."""
    if baud is None:
        return None
    hz = config.telemetry_hz
    sync_hz = 1.0 / config.timesync_period_s        # our requests up, the answers down
    uplink = [(MSG_SET_ATTITUDE_TARGET, hz), (MSG_HEARTBEAT, 1.0), (MSG_TIMESYNC, sync_hz)]
    downlink = [(MSG_LOCAL_POSITION_NED, hz), (MSG_ATTITUDE_QUATERNION, hz), (MSG_HEARTBEAT, 1.0),
                (MSG_EXTENDED_SYS_STATE, 5.0), (MSG_SYS_STATUS, 2.0), (MSG_TIMESYNC, sync_hz)]
    return link_budget(baud, uplink, downlink, signed=signed, margin=config.link_budget_margin)


@dataclass(frozen=True, slots=True)
class PreflightFacts:
    """What the preflight judges (wall times in s).

    Attributes:
        now: the check's time. arrivals: wall times of the position samples received.
        vehicle: the flight controller flown (system, component), None if none yet.
        other_vehicles: system ids of other flight controllers heard.
        has_position: a valid position sample was accepted.
        untrusted: why the position stream is not trusted ('' when it is).
        thrust: why the vehicle may not read thrust as thrust ('' when it does: see thrust_check).
        battery_v: the battery voltage (V), None if never reported.
        recent_rtt_s: the link's recent round trip (s), None before TIMESYNC answered.
        baud: the serial baud rate (None on network links). signed: frames are signed.
    """

    now: float
    arrivals: Sequence[float]
    vehicle: tuple[int, int] | None
    other_vehicles: Sequence[int]
    has_position: bool
    untrusted: str
    thrust: str
    battery_v: float | None
    recent_rtt_s: float | None
    baud: int | None
    signed: bool


def problems(facts: PreflightFacts, trajectory: Trajectory, flight_duration_s: float | None,
             config: GroundConfig) -> list[str]:
    """Every reason not to arm, one line each (empty: arm)."""
    out = [telemetry_rate_problem(facts.arrivals, facts.now, config)]
    if facts.other_vehicles and not config.vehicle_system_id and facts.vehicle is not None:
        others = ", ".join(str(i) for i in facts.other_vehicles)
        out.append(f"more than one vehicle on the link (systems {facts.vehicle[0]} and {others}): set "
                   "vehicle_system_id in the ground config (or --vehicle-sysid) to say which to fly")
    if not facts.has_position:
        out.append("no valid position estimate (LOCAL_POSITION_NED) from the vehicle")
    out += [facts.untrusted, facts.thrust, battery_problem(facts.battery_v, config),
            plan_fence_problem(trajectory, config, flight_duration_s)]
    budget = serial_link_budget(facts.baud, config, facts.signed)
    if budget is not None and not budget.fits:
        out.append(budget.message)
    slow = rtt_problem(facts.recent_rtt_s, config)
    if slow:
        out.append(f"{slow}: the position loop does not fly with that delay")
    return [p for p in out if p]
