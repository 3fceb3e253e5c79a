# Ground settings of `quadii fly` (every key optional; these are the defaults).
system_id: 255                 # the ground's MAVLink address (as QGroundControl)
component_id: 190
vehicle_system_id: 0           # the vehicle to fly; 0: the first one heard (no arming if another is on the link)
heartbeat_timeout_s: 10.0      # wait for the vehicle's first HEARTBEAT (wall clock)
command_timeout_s: 1.0         # per COMMAND_LONG try
command_tries: 3
mode_timeout_s: 5.0            # a mode or arming change must show in HEARTBEAT within this
telemetry_hz: 100.0            # LOCAL_POSITION_NED and ATTITUDE_QUATERNION rate asked of the vehicle
min_rate_fraction: 0.8         # preflight: telemetry must arrive at >= 80 % of that rate
preflight_window_s: 1.0        # how long the rates are measured before arming
stream_before_offboard_s: 1.2  # setpoints streamed (vehicle time) before OFFBOARD; PX4 wants > 1 s
battery_min_v: 3.6             # refuse to arm below this battery voltage (1S LiPo)
require_battery: true          # refuse to arm when the vehicle reports no battery
takeoff_speed_mps: 0.5         # mean climb speed to the trajectory's start
land_speed_mps: 0.3
touchdown_height_m: 0.03       # touchdown: below this height and slower than touchdown_speed_mps
touchdown_speed_mps: 0.1       # for touchdown_hold_s, or the vehicle reports ON_GROUND
touchdown_hold_s: 0.5
land_timeout_s: 30.0           # vehicle time
trajectory_duration_s: 30.0    # how long to fly an endless trajectory (sinusoids, circle), vehicle time
telemetry_stale_s: 0.3         # no position this long (wall) -> level, slowly descending attitude
vehicle_lost_s: 10.0           # nothing heard this long in flight -> give up (exit 3); the vehicle lands itself
stale_descent_thrust_ratio: 0.9   # ... at this fraction of the estimated hover thrust
geofence_min_m: [-3.0, -3.0, -0.5]   # world ENU box; leaving it -> land
geofence_max_m: [3.0, 3.0, 3.0]
on_estimator_fault: nominal    # nominal: switch to eq. (47); land: land with it
link_budget_margin: 0.8        # the configured rates may use at most 80 % of a serial link
max_rtt_s: 0.35                # link round trip (TIMESYNC) above this: no arming; in flight: land (0: off; docs/latency.md)
timesync_period_s: 0.25        # a TIMESYNC request every 0.25 s (wall clock)
check_plan_in_fence: true      # preflight refuses a trajectory that leaves the geofence
geofence_samples: 3            # consecutive samples outside the box before the geofence fires
max_position_jump_m: 0.5       # a sample this far from the prediction is rejected as a glitch ...
glitch_accept_after: 5         # ... unless it stays: accepted after 5 rejections in a row
reopen_for_s: 5.0              # the link device failed (serial unplugged): try to reopen it this long (wall
                               # clock; 0 = never); back within it -> the flight lands, else exit 3
disarm_warn_after: 3           # disarm refused this many times after touchdown -> tell the operator (RC / kill switch)
disarm_timeout_s: 60.0         # still armed this long after the first disarm request -> stop asking (exit 10)
log_min_free_mb: 100.0         # refuse to start with less free space than this where the log goes (0 = no check)
vehicle_clock_tolerance_s: 0.5 # a position sample this far (plus the round trip) from the TIMESYNC vehicle clock is rejected
max_velocity_inconsistency_m: 0.15  # position change vs integrated velocity over ~0.5 s before a sample is rejected
max_rejected_fraction: 0.3     # of the latest 100 position samples rejected -> the stream is untrusted (blind descent)
blind_descent_max_s: 15.0      # a blind (no position) descent is taken as landed and disarmed after at most this, s
