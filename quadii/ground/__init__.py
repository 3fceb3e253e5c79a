"""The ground station: telemetry assembly, the flight director (sans-I/O) and its runner."""
