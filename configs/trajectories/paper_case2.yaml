# Paper case 2 (set point with wind): from zero initial conditions to (1, 1, 1) m over 5 s.
kind: goto
start_m: [0.0, 0.0, 0.0]
target_m: [1.0, 1.0, 1.0]
ramp_s: 5.0
shape: smooth             # minimum-jerk; "linear" is the paper's literal ramp (violates Assumption 2)
yaw_rad: 0.0
