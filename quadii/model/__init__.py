"""The micro-quadrotor model: parameters, mixer, rigid-body dynamics, disturbances, sensing."""
