"""``quadii sim --live``: the simulated vehicle's true state on a Foxglove WebSocket server.

A thread samples the world (its true state, not the noisy telemetry) at ``rate_hz`` of wall
time and publishes what a flight log's vehicle topics hold for Foxglove's 3D panel and plots:
``/vehicle/local_position``, ``/vehicle/attitude``, ``/vehicle/pose``, ``/vehicle/tf`` and
``/vehicle/path`` (schemas of :mod:`quadii.flightlog.topics`). It only reads the world; a
snapshot taken while a physics step runs may mix two neighbouring steps, which a display cannot
tell apart.
"""

from __future__ import annotations

import threading
import time

from quadii.flightlog import payloads as pl
from quadii.flightlog.trail import Trail
from quadii.ground.live import LiveServer
from quadii.sim.world import SimulatedWorld

DEFAULT_RATE_HZ = 30.0


class SimLivePublisher:
    """Publishes ``world``'s state to ``server`` from a daemon thread until :meth:`stop`."""

    def __init__(self, world: SimulatedWorld, server: LiveServer, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz = {rate_hz!r}: expected a rate > 0, Hz")
        self.world = world
        self.server = server
        self.period_s = 1.0 / rate_hz
        self._trail = Trail()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="quadii-sim-live", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def publish_once(self) -> None:
        """One sample of the world on every topic (the path when it is due)."""
        world = self.world
        s, t, stamp = world.state, world.t, time.time_ns()
        publish = self.server.publish
        publish("/vehicle/local_position", pl.local_position(t, s.position, s.velocity))
        publish("/vehicle/attitude", pl.attitude(t, s.attitude, s.body_rates))
        publish("/vehicle/pose", pl.pose_in_frame(stamp, s.position, s.attitude))
        publish("/vehicle/tf", pl.frame_transform(stamp, s.position, s.attitude))
        if self._trail.add(t, s.position, s.attitude):
            publish("/vehicle/path", pl.poses_in_frame(stamp, self._trail.poses()))

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.publish_once()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self.server.close()
