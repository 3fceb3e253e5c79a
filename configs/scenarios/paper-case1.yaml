# Paper case 1 (section V-A): path following of two sinusoids of different
# frequencies, amplitude 0.7 m, height 1 m, yaw 0. Ideal sensing, true = nominal
# parameters, m/b estimate starting at 1.155e5 (14 % low). The vehicle starts on
# the ground and the trajectory starts from its state (smooth 3 s blend).
name: paper-case1
vehicle: ../vehicles/paper-table1.yaml        # nominal parameters (what the controllers are told)
controller: ../controllers/paper-section5.yaml
trajectory:
  kind: two_sine
  amplitude_m: 0.7
  omega_x_radps: 0.5
  omega_y_radps: 0.3
  height_m: 1.0
start_from_state: true
blend_s: 3.0
initial_state:
  position_m: [0.0, 0.0, 0.0]                 # on the ground
duration_s: 60.0
score_after_s: 10.0
seed: 1
