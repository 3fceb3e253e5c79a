"""Settings of a flight (``configs/ground.yaml``): timeouts, limits, failsafes, rates.

Every time here is in seconds. Wall-clock timeouts (protocol steps) and
vehicle-time durations (take-off, trajectory, landing) are named as such.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quadii.configio import ConfigNode


@dataclass(frozen=True, slots=True)
class GroundConfig:
    """How ``quadii fly`` flies.

    Attributes:
        system_id, component_id: the ground's MAVLink address (255/190, as QGC).
        vehicle_system_id: the MAVLink system id of the vehicle to fly; 0: the first flight
            controller heard, and the preflight refuses to arm when another one is on the link
            (which of them would it be flying?).
        heartbeat_timeout_s: wait for the vehicle's first HEARTBEAT, wall s.
        command_timeout_s, command_tries: per COMMAND_LONG try, wall s, and tries.
        mode_timeout_s: a mode/arming change must show in HEARTBEAT within this, wall s.
        telemetry_hz: LOCAL_POSITION_NED / ATTITUDE_QUATERNION rate asked of the vehicle, Hz.
        min_rate_fraction: preflight: telemetry must arrive at >= this fraction of telemetry_hz.
        preflight_window_s: how long telemetry rates are measured before arming, wall s.
        stream_before_offboard_s: setpoints streamed before asking for OFFBOARD (PX4 needs > 1 s).
        battery_min_v: refuse to arm below this battery voltage, V (0 = no check).
        require_battery: refuse to arm when the vehicle reports no battery state.
        takeoff_speed_mps: mean climb speed from the ground to the trajectory start, m/s.
        land_speed_mps: descent speed when landing, m/s.
        touchdown_height_m, touchdown_speed_mps, touchdown_hold_s: touchdown = below this
            height and slower than this for this long (vehicle time), or the vehicle says ON_GROUND.
        land_timeout_s: landing must finish within this, vehicle s.
        trajectory_duration_s: how long to fly an endless trajectory, vehicle s.
        telemetry_stale_s: no position sample for this long (wall) -> stale-telemetry failsafe.
        vehicle_lost_s: no frame at all from the vehicle for this long (wall) in flight -> give up
            (exit code 3): the vehicle's own offboard-loss failsafe has to land it.
        stale_descent_thrust_ratio: during stale telemetry: level attitude and this fraction
            of the last hover thrust (a slow descent).
        geofence_min_m, geofence_max_m: the box the vehicle must stay in, world ENU, m.
        on_estimator_fault: "nominal" (switch to eq. 47) or "land" when the I&I estimate leaves
            its bounds or a non-finite value appears.
        link_budget_margin: the configured rates must use at most this fraction of the link.
        max_rtt_s: the link's round trip (TIMESYNC, median of the latest 3) must stay below this,
            wall s: above it before arming the preflight refuses, in flight the vehicle lands
            (``latency`` failsafe). The state predictor and the delay-aware gains hold case 1 up
            to about 100 ms each way plus the sensor's 20 ms (docs/latency.md); 0: no check.
        timesync_period_s: a TIMESYNC request every this long, wall s.
        check_plan_in_fence: preflight refuses a trajectory that leaves the geofence.
        geofence_samples: consecutive position samples outside the box before the geofence fires.
        max_position_jump_m: a sample this far from where the previous one predicts is a glitch
            (rejected); after glitch_accept_after glitches in a row the new position is accepted.
        reopen_for_s: after the link device fails (serial adapter unplugged, pty closed), try to
            reopen it for this long, wall s (0: do not try; the flight ends with exit code 3).
            Meanwhile level, slowly descending setpoints are prepared; if the link comes back the
            flight lands (it never resumes the trajectory).
        disarm_warn_after: refused disarm requests after touchdown before the operator is told to
            disarm by RC or the kill switch (requests are repeated after 1, 2, 4, 8, 8, ... s).
        disarm_timeout_s: still armed this long after the first disarm request, wall s -> stop
            asking and end (exit code 10, the vehicle left armed); zero thrust is streamed until then.
        log_min_free_mb: refuse to start when the flight log's file system has less free space
            than this, MB (10^6 bytes; 0: no check).
        vehicle_clock_tolerance_s: a position sample stamped further than this (vehicle s, plus the
            round trip) from the vehicle clock predicted by TIMESYNC is rejected.
        max_velocity_inconsistency_m: over ~0.5 s the position must move as the reported velocity
            integrates to, within this, m (else the sample is rejected).
        max_rejected_fraction: more than this fraction of the latest 100 position samples rejected
            (clock, order, glitch, consistency) -> the stream is untrusted: blind level descent.
        blind_descent_max_s: a blind (no position) descent is taken as landed and disarmed after at
            most this long, wall s (sooner from a low height, or when the vehicle reports ON_GROUND).
        allow_set_guid_options: an ArduPilot vehicle that reads thrust as a climb rate (GUID_OPTIONS
            bit 3 clear) gets the bit set before arming; off: such a vehicle is refused (``quadii fly
            --sim`` turns it on for its simulated vehicle).
    """

    system_id: int = 255
    component_id: int = 190
    vehicle_system_id: int = 0
    heartbeat_timeout_s: float = 10.0
    command_timeout_s: float = 1.0
    command_tries: int = 3
    mode_timeout_s: float = 5.0
    telemetry_hz: float = 100.0
    min_rate_fraction: float = 0.8
    preflight_window_s: float = 1.0
    stream_before_offboard_s: float = 1.2
    battery_min_v: float = 3.6
    require_battery: bool = True
    takeoff_speed_mps: float = 0.5
    land_speed_mps: float = 0.3
    touchdown_height_m: float = 0.03
    touchdown_speed_mps: float = 0.1
    touchdown_hold_s: float = 0.5
    land_timeout_s: float = 30.0
    trajectory_duration_s: float = 30.0
    telemetry_stale_s: float = 0.3
    vehicle_lost_s: float = 10.0
    stale_descent_thrust_ratio: float = 0.9
    geofence_min_m: tuple[float, float, float] = (-3.0, -3.0, -0.5)
    geofence_max_m: tuple[float, float, float] = (3.0, 3.0, 3.0)
    on_estimator_fault: str = "nominal"
    check_plan_in_fence: bool = True
    geofence_samples: int = 3
    max_position_jump_m: float = 0.5
    glitch_accept_after: int = 5
    link_budget_margin: float = 0.8
    max_rtt_s: float = 0.35
    timesync_period_s: float = 0.25
    reopen_for_s: float = 5.0
    disarm_warn_after: int = 3
    disarm_timeout_s: float = 60.0
    log_min_free_mb: float = 100.0
    vehicle_clock_tolerance_s: float = 0.5
    max_velocity_inconsistency_m: float = 0.15
    max_rejected_fraction: float = 0.3
    blind_descent_max_s: float = 15.0
    allow_set_guid_options: bool = False


def ground_config_from_node(node: ConfigNode) -> GroundConfig:
    d = GroundConfig()
    fence_min = node.vector("geofence_min_m", 3, d.geofence_min_m, unit="m")
    fence_max = node.vector("geofence_max_m", 3, d.geofence_max_m, unit="m")
    if any(lo >= hi for lo, hi in zip(fence_min, fence_max, strict=True)):
        raise node.error("geofence_max_m", list(fence_max), f"each bound above geofence_min_m = {list(fence_min)}")
    cfg = GroundConfig(
        system_id=node.integer("system_id", d.system_id, minimum=1, maximum=255),
        component_id=node.integer("component_id", d.component_id, minimum=1, maximum=255),
        vehicle_system_id=node.integer("vehicle_system_id", d.vehicle_system_id, minimum=0, maximum=255),
        heartbeat_timeout_s=node.number("heartbeat_timeout_s", d.heartbeat_timeout_s, minimum=0.1, unit="s"),
        command_timeout_s=node.number("command_timeout_s", d.command_timeout_s, minimum=0.01, unit="s"),
        command_tries=node.integer("command_tries", d.command_tries, minimum=1, maximum=20),
        mode_timeout_s=node.number("mode_timeout_s", d.mode_timeout_s, minimum=0.1, unit="s"),
        telemetry_hz=node.number("telemetry_hz", d.telemetry_hz, minimum=1.0, maximum=1000.0, unit="Hz"),
        min_rate_fraction=node.number("min_rate_fraction", d.min_rate_fraction, minimum=0.0, maximum=1.0),
        preflight_window_s=node.number("preflight_window_s", d.preflight_window_s, minimum=0.1, unit="s"),
        stream_before_offboard_s=node.number("stream_before_offboard_s", d.stream_before_offboard_s,
                                             minimum=0.0, unit="s"),
        battery_min_v=node.number("battery_min_v", d.battery_min_v, minimum=0.0, unit="V"),
        require_battery=node.boolean("require_battery", d.require_battery),
        takeoff_speed_mps=node.number("takeoff_speed_mps", d.takeoff_speed_mps, minimum=0.05, maximum=5.0,
                                      unit="m/s"),
        land_speed_mps=node.number("land_speed_mps", d.land_speed_mps, minimum=0.05, maximum=2.0, unit="m/s"),
        touchdown_height_m=node.number("touchdown_height_m", d.touchdown_height_m, minimum=0.0, unit="m"),
        touchdown_speed_mps=node.number("touchdown_speed_mps", d.touchdown_speed_mps, minimum=0.0, unit="m/s"),
        touchdown_hold_s=node.number("touchdown_hold_s", d.touchdown_hold_s, minimum=0.0, unit="s"),
        land_timeout_s=node.number("land_timeout_s", d.land_timeout_s, minimum=1.0, unit="s"),
        trajectory_duration_s=node.number("trajectory_duration_s", d.trajectory_duration_s, minimum=0.1,
                                          unit="s"),
        telemetry_stale_s=node.number("telemetry_stale_s", d.telemetry_stale_s, minimum=0.01, unit="s"),
        vehicle_lost_s=node.number("vehicle_lost_s", d.vehicle_lost_s, minimum=0.5, unit="s"),
        stale_descent_thrust_ratio=node.number("stale_descent_thrust_ratio", d.stale_descent_thrust_ratio,
                                               minimum=0.0, maximum=1.0),
        geofence_min_m=(fence_min[0], fence_min[1], fence_min[2]),
        geofence_max_m=(fence_max[0], fence_max[1], fence_max[2]),
        on_estimator_fault=node.string("on_estimator_fault", d.on_estimator_fault, choices=("nominal", "land")),
        check_plan_in_fence=node.boolean("check_plan_in_fence", d.check_plan_in_fence),
        geofence_samples=node.integer("geofence_samples", d.geofence_samples, minimum=1, maximum=100),
        max_position_jump_m=node.number("max_position_jump_m", d.max_position_jump_m, minimum=0.01, unit="m"),
        glitch_accept_after=node.integer("glitch_accept_after", d.glitch_accept_after, minimum=0, maximum=1000),
        link_budget_margin=node.number("link_budget_margin", d.link_budget_margin, minimum=0.1, maximum=1.0),
        max_rtt_s=node.number("max_rtt_s", d.max_rtt_s, minimum=0.0, maximum=10.0, unit="s"),
        timesync_period_s=node.number("timesync_period_s", d.timesync_period_s, minimum=0.05, maximum=10.0,
                                      unit="s"),
        reopen_for_s=node.number("reopen_for_s", d.reopen_for_s, minimum=0.0, maximum=600.0, unit="s"),
        disarm_warn_after=node.integer("disarm_warn_after", d.disarm_warn_after, minimum=1, maximum=100),
        disarm_timeout_s=node.number("disarm_timeout_s", d.disarm_timeout_s, minimum=1.0, maximum=3600.0,
                                     unit="s"),
        log_min_free_mb=node.number("log_min_free_mb", d.log_min_free_mb, minimum=0.0, unit="MB"),
        vehicle_clock_tolerance_s=node.number("vehicle_clock_tolerance_s", d.vehicle_clock_tolerance_s,
                                              minimum=0.01, maximum=60.0, unit="s"),
        max_velocity_inconsistency_m=node.number("max_velocity_inconsistency_m", d.max_velocity_inconsistency_m,
                                                 minimum=0.01, maximum=100.0, unit="m"),
        max_rejected_fraction=node.number("max_rejected_fraction", d.max_rejected_fraction, minimum=0.01,
                                          maximum=1.0),
        blind_descent_max_s=node.number("blind_descent_max_s", d.blind_descent_max_s, minimum=1.0, maximum=120.0,
                                        unit="s"),
        allow_set_guid_options=node.boolean("allow_set_guid_options", d.allow_set_guid_options),
    )
    if cfg.vehicle_system_id == cfg.system_id:
        raise node.error("vehicle_system_id", cfg.vehicle_system_id,
                         f"the vehicle's system id, not the ground's own (system_id = {cfg.system_id})")
    node.finish()
    return cfg


def load_ground_config(path: str | Path) -> GroundConfig:
    return ground_config_from_node(ConfigNode.load(path))
