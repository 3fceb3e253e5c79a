# The robustness campaign of docs/sweeps.md ("The shipped campaign"): how much of the space of
# mass and thrust mismatch, gusts, the fan and measurement delay each law holds, and where it
# diverges. Case 2 of section V with the realistic vehicle and link (paper-case2-realistic):
# its mass and thrust overrides are replaced by the values varied here.
#
#   quadii sweep configs/sweeps/paper-robustness.yaml --out sweeps/paper-robustness
#
# 5 x 5 x 4 x 2 x 3 = 600 grid points x 2 laws x 10 seeds = 12,000 runs of 45 s at 1 kHz
# physics: 5.4e8 vehicle-steps (about 9 minutes at 1M vehicle-steps/s).
scenario: paper-case2-realistic
controllers: [ii, nominal]
seeds: 10                         # seeds 0..9: the sensing noise's draws
# The fan blows from 33 s to 60 s: 45 s flies 12 s of it; scoring starts at 10 s (the
# scenario's score_after_s), after the take-off ramp and the blend.
duration_s: 45.0
vary:
  # the first two keys are the axes of the maps (rms_xy_map.png, divergence_map.png)
  true_vehicle.mass_kg.scale: [0.8, 1.0, 1.3, 1.55, 1.8]            # true m / nominal m
  true_vehicle.thrust_coefficient.scale: [0.7, 0.8, 0.9, 1.0, 1.1]  # true b / nominal b
  disturbance.gust_torque.gain: [0.0, 1.0, 2.5, 5.0]                # x the eq. (8) gusts of the scenario
  disturbance.fan_gain: [0.0, 1.0]                                  # fan off / on (3e-4 N m roll and pitch)
  sensing.delay_s: [0.0, 0.025, 0.05]                               # measurement delay, s
