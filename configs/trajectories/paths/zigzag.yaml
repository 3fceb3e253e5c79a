# Waypoint file: a list of [x, y, z] (m) or mappings {position_m, yaw_rad, t_s}.
points:
  - [0.0, 0.0, 1.0]
  - [0.5, 0.5, 1.0]
  - [1.0, -0.5, 1.0]
  - {position_m: [1.5, 0.0, 1.0], yaw_rad: 0.0}
