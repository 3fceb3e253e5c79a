# Paper case 1 (path following): two sinusoids of distinct frequencies, 0.7 m, 1 m high, yaw 0.
# Fly it through StartFromState: at t = 0 it is 1 m up and already moving at (0.35, 0.21, 0) m/s.
kind: two_sine
amplitude_m: 0.7          # one number for both axes, or [A_x, A_y]
omega_x_radps: 0.5
omega_y_radps: 0.3
phase_x_rad: 0.0
phase_y_rad: 0.0
center_m: [0.0, 0.0]
height_m: 1.0
yaw_rad: 0.0
