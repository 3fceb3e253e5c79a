"""The loopback MAVLink vehicle: :class:`SimAutopilot` (protocol + firmware, no I/O) and its runner."""

#: ``quadii sim`` prints a line starting with this on stdout once its MAVLink endpoint is open
#: (``quadii fly --sim`` waits for it before it starts waiting for the vehicle's HEARTBEAT)
READY_BANNER = "quadii sim: vehicle "
