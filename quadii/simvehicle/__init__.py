"""The loopback MAVLink vehicle: :class:`SimAutopilot` (protocol + firmware, no I/O) and its runner."""
