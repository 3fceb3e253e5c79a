# Figure eight x = A_x sin(theta), y = A_y sin(2 theta): 0.8 m x 0.4 m half-extents, 12 s per lap.
kind: figure_eight
amplitude_m: [0.8, 0.4]
period_s: 12.0
center_m: [0.0, 0.0]
height_m: 1.0
yaw_mode: fixed
yaw_rad: 0.0
