# Case 1 with a realistic vehicle and link: the true vehicle is 30 % heavier and
# its thrust factor 15 % weaker than nominal (true m/b = 1.53 x nominal), 30 ms
# motor lag, 20 ms measurement delay, mm-level position noise.
name: paper-case1-realistic
vehicle: ../vehicles/paper-table1.yaml
controller: ../controllers/paper-section5.yaml
true_vehicle:
  mass_kg: {scale: 1.3}
  thrust_coefficient: {scale: 0.85}
  motor:
    time_constant_s: 0.03
trajectory:
  kind: two_sine
  amplitude_m: 0.7
  omega_x_radps: 0.5
  omega_y_radps: 0.3
  height_m: 1.0
start_from_state: true
blend_s: 3.0
initial_state:
  position_m: [0.0, 0.0, 0.0]
sensing:
  position_noise_m: 0.002
  velocity_noise_mps: 0.01
  attitude_noise_rad: 0.002
  rate_noise_radps: 0.01
  delay_s: 0.02
  onboard_rate_noise_radps: 0.005
duration_s: 60.0
score_after_s: 10.0
seed: 1
