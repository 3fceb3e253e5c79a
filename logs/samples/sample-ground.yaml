# Ground settings of the sample flight logs/samples/paper-case1-sim.mcap (see README.md here):
# configs/ground.yaml with a lower telemetry rate and shorter checks, take-off and landing, so that
# a complete flight (connect .. disarm) fits in a few hundred kB. Every other key is the default.
telemetry_hz: 40.0             # LOCAL_POSITION_NED / ATTITUDE_QUATERNION, so 40 control steps per second
preflight_window_s: 0.5        # telemetry rates measured for 0.5 s before arming (default 1.0)
stream_before_offboard_s: 0.5  # setpoints streamed for 0.5 s before asking for OFFBOARD (default 1.2; the
                               # simulated vehicle accepts OFFBOARD after 1 s of setpoints, arming included)
land_speed_mps: 1.0            # landing descent speed (default 0.3)
touchdown_hold_s: 0.2          # below the touchdown height and speed for this long (default 0.5)
