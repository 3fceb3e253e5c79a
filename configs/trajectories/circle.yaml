# Horizontal circle, radius 0.5 m about (0, 0), 1 m high, one lap in 10 s, nose along the path.
kind: circle
center_m: [0.0, 0.0]
radius_m: 0.5
period_s: 10.0            # or angular_rate_radps (signed, + = counter-clockwise)
height_m: 1.0
yaw_mode: tangent         # or fixed
yaw_rad: 0.0              # fixed yaw, or offset from the direction of travel
