"""The loopback MAVLink vehicle: :class:`~quadii.simvehicle.autopilot.SimAutopilot` (protocol +
firmware, no I/O, as PX4 or as ArduPilot Copter: :mod:`~quadii.simvehicle.personality`) and its
runner (:mod:`~quadii.simvehicle.runner`, the I/O and the clock)."""

#: ``quadii sim`` prints a line starting with this on stdout once its MAVLink endpoint is open
#: (``quadii fly --sim`` waits for it before it starts waiting for the vehicle's HEARTBEAT)
READY_BANNER = "quadii sim: vehicle "
