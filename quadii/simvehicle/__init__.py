"""The loopback MAVLink vehicle: :class:`~quadii.simvehicle.autopilot.SimAutopilot` (protocol +
firmware, no I/O, as PX4 or as ArduPilot Copter: :mod:`~quadii.simvehicle.personality`) and its
runner (:mod:`~quadii.simvehicle.runner`, the I/O and the clock)."""

#: ``quadii sim`` prints a line starting with this on stdout once its MAVLink endpoint is open
#: (``quadii fly --sim`` waits for it before it starts waiting for the vehicle's HEARTBEAT)
READY_BANNER = "quadii sim: vehicle "
#: In real time the vehicle reads the link every this many physics steps (4 at 1 kHz: 250 Hz); here, not
#: in the runner, so that ``quadii``'s argument parser names the default without importing the vehicle
REALTIME_CHUNK_STEPS = 4
