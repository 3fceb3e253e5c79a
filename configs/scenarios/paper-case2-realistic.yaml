# Case 2 with the realistic vehicle and link of paper-case1-realistic: 30 % heavier,
# 15 % weaker thrust factor, 30 ms motor lag, 20 ms measurement delay, mm-level noise.
# Fan on at 33 s, off at 60 s. Compare --controller ii with --controller nominal.
name: paper-case2-realistic
vehicle: ../vehicles/paper-table1.yaml
controller: ../controllers/paper-section5.yaml
true_vehicle:
  mass_kg: {scale: 1.3}
  thrust_coefficient: {scale: 0.85}
  motor:
    time_constant_s: 0.03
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
sensing:
  position_noise_m: 0.002
  velocity_noise_mps: 0.01
  attitude_noise_rad: 0.002
  rate_noise_radps: 0.01
  delay_s: 0.02
  onboard_rate_noise_radps: 0.005
duration_s: 80.0
score_after_s: 10.0
seed: 2
