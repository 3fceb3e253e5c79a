# Nominal micro quadrotor of the paper, Table 1 (SI units).
# Used as the *nominal* parameters the controllers are told, and, unless a
# scenario overrides them, as the simulated world's true parameters.
name: paper-table1
configuration: x             # X frame, heading between rotors 1 (front-right) and 4 (front-left)
mass_kg: 0.0337              # m
arm_length_m: 0.05           # l, rotor to centre of mass
gravity_mps2: 9.8            # g
inertia_kgm2: [1.5e-5, 1.5e-5, 2.7e-5]   # J_x, J_y, J_z
rotor_inertia_kgm2: 1.0e-7   # J_r
thrust_coefficient: 2.5e-7   # b, N s^2/rad^2
drag_coefficient: 5.0e-10    # c_d, N m s^2/rad^2
translational_damping_nspm: [0.0, 0.0, 0.0]   # K_xi (not measured in the paper)
rotational_damping_nmsprad: [0.0, 0.0, 0.0]   # K_Theta (not measured in the paper)
motor:
  time_constant_s: 0.0       # ideal motors; the realistic scenarios set about 0.03 s
  omega_min_radps: 0.0
  omega_max_radps: 833.33    # rated 50000 rad/min (section V): hover is about 0.48 normalized thrust
