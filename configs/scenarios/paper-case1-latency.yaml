# Case 1 of paper-case1-realistic over a slow link: 50 ms each way with +-10 ms of jitter
# (a round trip of about 100 ms, plus the vehicle's 20 ms sensing delay). The ground's state
# predictor (the controller file's predictor: settings) rolls each sample forward to when its
# setpoint acts onboard; docs/latency.md has the margins.
name: paper-case1-latency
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
  delay_s: 0.07              # the downlink: 20 ms of sensing + 50 ms of link
  onboard_rate_noise_radps: 0.005
latency:
  uplink_s: 0.05             # setpoints reach the onboard loop this late
  jitter_s: 0.01             # +-10 ms (uniform) on every sample and every setpoint
duration_s: 60.0
score_after_s: 10.0
seed: 1
