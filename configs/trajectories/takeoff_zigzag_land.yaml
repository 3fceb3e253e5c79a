# Take off, fly a zigzag from a YAML waypoint file, land; each piece blended from the previous end.
kind: sequence
blend_s: 1.0
pieces:
  - {kind: goto, start_m: [0.0, 0.0, 0.0], target_m: [0.0, 0.0, 1.0], ramp_s: 4.0}
  - {kind: waypoints, file: paths/zigzag.yaml, max_speed_mps: 0.5}
  - {kind: goto, start_m: [1.5, 0.0, 1.0], target_m: [1.5, 0.0, 0.05], ramp_s: 5.0}
