# Inline waypoints, no times: timed from the speed limit, minimum-jerk spline through them.
kind: waypoints
points:
  - [0.0, 0.0, 1.0]
  - {position_m: [1.0, 0.0, 1.2], yaw_rad: 1.5708}
  - {position_m: [1.0, 1.0, 1.0]}
  - [0.0, 1.0, 0.8]
  - {position_m: [0.0, 0.0, 1.0], yaw_rad: 0.0}
max_speed_mps: 0.4
max_yaw_rate_radps: 0.8
stop_at_waypoints: false
yaw_rad: 0.0
