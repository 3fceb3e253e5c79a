# Paper case 2 (section V-B): go to (1, 1, 1) with 5 s ramps, yaw 0, and an
# electric fan switched on at 33 s and off at 60 s. Compare:
#   quadii simulate configs/scenarios/paper-case2.yaml --controller ii
#   quadii simulate configs/scenarios/paper-case2.yaml --controller nominal
name: paper-case2
vehicle: ../vehicles/paper-table1.yaml
controller: ../controllers/paper-section5.yaml
trajectory:
  kind: goto
  start_m: [0.0, 0.0, 0.0]
  target_m: [1.0, 1.0, 1.0]
  ramp_s: 5.0
start_from_state: true
blend_s: 1.0
initial_state:
  position_m: [0.0, 0.0, 0.0]
disturbance:
  gust_torque:                  # eq. (8), body FLU, N m
    bias_nm: [0.0, 0.0, 0.0]
    components:
      - {axis: 0, amplitude_nm: 2.0e-5, omega_radps: 1.3, phase_rad: 0.0}
      - {axis: 1, amplitude_nm: 2.0e-5, omega_radps: 2.1, phase_rad: 1.0}
      - {axis: 2, amplitude_nm: 1.0e-6, omega_radps: 0.7, phase_rad: 2.0}
  fans:
    - t_on_s: 33.0
      t_off_s: 60.0
      torque_nm: [3.0e-4, -3.0e-4, 0.0]   # the fan's air stream tilts the vehicle
      force_n: [0.0, 0.0, 0.0]
duration_s: 80.0
score_after_s: 10.0
seed: 2
