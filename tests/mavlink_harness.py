"""Test harness: the simulated vehicle in a thread behind a real transport, and a ground flight."""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

from link.transport import Transport
from quadii.control.gains import ControllerConfig, load_controller_config
from quadii.errors import LinkError
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, FlightEvent, Outcome
from quadii.ground.runner import GroundRunner
from quadii.model.params import VehicleParams, load_vehicle
from quadii.sim.scenario import Scenario, load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.simvehicle.runner import SimVehicleRunner
from quadii.trajectory import Trajectory, named_trajectory

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


class FdTransport(Transport):
    """A transport over a raw file descriptor (the master side of a pseudo-terminal)."""

    def __init__(self, fd: int) -> None:
        super().__init__(f"fd:{fd}")
        self._fd = fd
        self.hung_up = False

    def fileno(self) -> int | None:
        return self._fd

    def _send(self, data: bytes) -> bool:
        if self.hung_up:
            return False
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        return True

    def _recv(self, timeout: float) -> bytes:
        ready, _, _ = select.select([self._fd], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self._fd, 65536)
        except OSError as err:
            if err.errno == errno.EIO:      # the slave side was closed: the ground hung up
                self.hung_up = True
                time.sleep(min(timeout, 0.01))
                return b""
            raise LinkError(f"fd {self._fd}: {err}") from err

    def _close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self._fd)


class RecordingWorld(SimulatedWorld):
    """A world that remembers its true position at every step (for true-error scoring)."""

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        self.true_positions: dict[int, tuple[float, float, float]] = {}

    def advance(self, n: int) -> None:
        # step() is advance(1); the vehicle advances whole stretches between telemetry frames
        end = self.steps + n
        while self.steps < end:
            super().advance(min(end - self.steps, 10 - self.steps % 10))
            if self.steps % 10 == 0:
                self.true_positions[self.steps] = self.state.position


@dataclass
class SimHandle:
    world: RecordingWorld
    autopilot: SimAutopilot
    runner: SimVehicleRunner
    error: list[BaseException] = field(default_factory=list)


@contextlib.contextmanager
def sim_thread(transport: Transport, scenario: Scenario, *, lockstep: bool = True,
               config: SimVehicleConfig | None = None) -> Iterator[SimHandle]:
    """The loopback vehicle in a background thread, stopped (and its transport closed) on exit."""
    world = RecordingWorld(scenario)
    autopilot = SimAutopilot(world, config)
    runner = SimVehicleRunner(transport, autopilot, lockstep=lockstep)
    handle = SimHandle(world, autopilot, runner)
    stop = threading.Event()

    def body() -> None:
        try:
            runner.run(stop=stop)
        except BaseException as err:   # surfaced to the test
            handle.error.append(err)

    th = threading.Thread(target=body, name="sim-vehicle", daemon=True)
    th.start()
    try:
        yield handle
    finally:
        stop.set()
        th.join(timeout=5)
        transport.close()


def default_parts() -> tuple[VehicleParams, ControllerConfig]:
    return (load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml"),
            load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml"))


def fly(transport: Transport, *, trajectory: Trajectory | None = None, config: GroundConfig | None = None,
        baud: int | None = None, max_wall_s: float = 120.0, position_law: str | None = None,
        runner_hook: object = None) -> tuple[Outcome, FlightDirector, list[FlightEvent]]:
    """Fly with the real ground stack over ``transport``; returns the outcome, director, events."""
    nominal, controller = default_parts()
    if position_law:
        controller = replace(controller, position_law=position_law)
    director = FlightDirector(config or GroundConfig(), nominal, controller,
                              trajectory or named_trajectory("paper-case1"), baud=baud)
    director.record.keep_samples = True          # true_errors() compares each reference with the truth
    events: list[FlightEvent] = []
    runner = GroundRunner(transport, director, on_event=events.append)
    if callable(runner_hook):
        runner_hook(runner)
    try:
        outcome = runner.run(max_wall_s=max_wall_s)
    finally:
        transport.close()
    return outcome, director, events


def true_errors(director: FlightDirector, world: RecordingWorld, score_after_s: float) -> list[tuple[float, ...]]:
    """True position minus reference over the scored part of the trajectory phase, m."""
    t0 = director.record.trajectory_t0
    assert t0 is not None
    out = []
    for t, ref in director.record.references:
        if t - t0 < score_after_s:
            continue
        step = round(t / world.dt)
        p = world.true_positions.get(step)
        if p is not None:
            out.append(tuple(p[i] - ref[i] for i in range(3)))
    return out


def scenario(name: str, **kw: object) -> Scenario:
    return load_scenario(CONFIGS / "scenarios" / f"{name}.yaml", **kw)  # type: ignore[arg-type]
