# Controller gains of section V of the paper (the defaults of quadii).
position:
  law: ii                    # ii: I&I adaptive (eqs. 17-19); nominal: eq. (47)
  k_p: [4, 4, 50]            # K_P, 1/s^2
  k_i: [2, 2, 30]            # K_I, 1/s^3
  k_d: [4, 4, 20]            # K_D, 1/s
  gamma_1: [1, 1, 1]         # adaptation gain of theta_hat_1 (K/m)
  gamma_2: [100, 100, 100]   # gamma_2; only gamma_23 is used with mb_estimator: single
  sigma_1: [0.01, 0.01, 0.01]  # sigma_xi1
  sigma_2: [0, 0, 0]         # sigma_xi2 (0: the m/b estimate converges, Theorem 4)
  mb_estimator: single       # Remark 4: theta_hat_23 + beta_23 for all axes; per_axis: three estimates
  theta_hat_1_initial: [0, 0, 0]       # 1/s
  theta_hat_2_initial: 1.155e5         # m/b, about 14 % below the nominal 1.348e5
  mb_bounds_ratio: [0.5, 3.0]          # m/b estimate kept within these multiples of m_N/b_N
  damping_bounds_per_s: [0.0, 5.0]     # K/m estimate kept within [lo, hi], 1/s
  integral_limit_m_s: [1.0, 1.0, 0.5]  # |e_I| anti-windup limit, m s
  delay_scaling: 4.0         # an axis with k_D x round trip above this is time-scaled slower (0: off; docs/latency.md)
setpoint:
  tilt_max_deg: 35           # largest commanded tilt
  thrust_min: 0.05           # normalized collective limits (f_bar / (4 omega_max^2))
  thrust_max: 0.95
  rate_feedforward_filter_s: 0.02   # Omega_d from the filtered derivative of Theta_d (erratum 8)
attitude:
  law: do                    # do: DO-based robust adaptive (eqs. 29-36); nominal: eq. (32)
  lambda: [5, 5, 5]          # Lambda, 1/s
  k_s: [80, 80, 80]          # k_s, 1/s
  l_omega: [2, 2, 5]         # l_Omega, 1/s
  gamma_eta: [1, 1, 1]
  sigma_eta: [0.1, 0.1, 0.1]
  epsilon: 0.1
  eta_max: 200.0             # bound on eta_hat, rad/s^2
  disturbance_max: 500.0     # bound on D_hat, rad/s^2
predictor:                   # the ground's state predictor (docs/latency.md)
  enabled: true              # roll each sample forward to when its setpoint acts onboard
  horizon_s: auto            # auto: sample age + uplink (TIMESYNC) + hold_s; or a fixed horizon, s
  hold_s: 0.0                # added to the automatic horizon for the onboard hold, s
  lag_s: 0.03                # first-order lag of the executed thrust vector (attitude + motors), s
  max_horizon_s: 0.35        # never predict further than this, s
  bias_filter_s: 0.5         # time constant of the model-error (acceleration bias) estimate, s; 0: off
  bias_window_s: 0.5         # baseline of the measured-vs-modelled velocity change, s
  bias_max_mps2: 10.0        # bound on the bias estimate per axis, m/s^2 (m/b off by up to 100 %)
