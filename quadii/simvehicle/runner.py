"""Runs a :class:`SimAutopilot` behind a transport: the I/O half of ``quadii sim``.

Two clocks:

* **real time** (default): simulated time follows the wall clock times ``speed``;
* **lockstep**: after each position telemetry frame the vehicle waits for the
  ground's answer (a SET_ATTITUDE_TARGET) before simulating on, so a flight runs
  as fast as the two sides can exchange messages and does not depend on the
  machine's load. Lockstep engages when the ground answers; when an answer does
  not come within ``lockstep_timeout_s`` (wall) the vehicle falls back to real
  time until the ground answers again, so a dead ground still trips the
  vehicle's own offboard-loss failsafe in (simulated) time.

In real time the vehicle reads the link every :data:`REALTIME_CHUNK_STEPS` physics steps
(4 ms, 250 Hz) and runs the steps in between in one call, stopping before any step with
telemetry due: a setpoint is applied at most 4 ms after it arrived, telemetry leaves at its
own step. Reading it every step costs markedly more CPU (``benchmarks/bench_sim_realtime.py``;
the figures are in docs/benchmarks.md), which several simulated vehicles on one machine (the
test suite's fault matrix) could not afford.

The answer to the telemetry of step k is applied before step k is integrated,
exactly as the in-process closed loop does, so a lockstep MAVLink flight and a
``quadii simulate`` run see the same timing.

Lockstep is a strict relay: the ground computes while the vehicle waits and the other
way round, so what is on that path decides the speed. Per telemetry frame the vehicle
sends two datagrams: first what the ground's answer may depend on (ending with
LOCAL_POSITION_NED), then the deferrable streams (ATTITUDE_TARGET, DEBUG_VECT, ...,
see :data:`~quadii.simvehicle.autopilot.DEFERRABLE_STREAMS`), encoded while the ground
computes its answer and decoded by the ground while the vehicle integrates. The steps
between two telemetry frames run in one call (:meth:`SimAutopilot.advance`).

Pipeline (``pipeline=True``, the default): the telemetry sensor reports the state of
``delay_s`` ago, so when that delay covers a telemetry period (20 ms in the realistic
scenarios, 10 ms between frames) the position frame of step k+10 is known once step k has
started. The vehicle then sends it right after applying the answer to step k and
simulates steps k..k+9 while the ground computes the answer to k+10: the two halves of
the relay overlap instead of adding up. What the ground receives (every message, its
content, its order) and when each answer is applied (before the step it answers) are the
same as without it; frames that depend on the current state (HEARTBEAT, SYS_STATUS,
EXTENDED_SYS_STATE, status texts raised meanwhile) are never sent ahead: a step with any
of them due waits and sends as usual (:meth:`SimAutopilot.telemetry_ahead`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from link.codec import MavlinkCodec
from link.messages import Message, StatusText
from link.modes import PX4_MODES
from link.transport import Transport
from quadii.errors import LinkError
from quadii.simvehicle import REALTIME_CHUNK_STEPS
from quadii.simvehicle.autopilot import SimAutopilot

log = logging.getLogger(__name__)

#: PX4 (main, sub) mode -> its name, for the console
_MODE_NAMES = {mode: name for name, mode in PX4_MODES.items()}

#: Fall this far behind real time (s) and the runner stops trying to catch up: its clock slips
#: (the lost time is counted in ``RunnerStats.behind_s``). Below it, the steps due meanwhile run at
#: once, as a real vehicle's physics would have gone on: a pause of the process (a busy machine's
#: scheduler) shows the ground late telemetry, not a vehicle clock that moved, which TIMESYNC
#: shows only two exchanges later and the sample ages look longer by until then (docs/latency.md).
#: A limit keeps a machine that cannot run the vehicle in real time at all from spiralling.
MAX_LAG_S = 0.25


@dataclass
class RunnerStats:
    """Loop counters: frames in and out, lockstep waits and timeouts, time lost when behind, frames sent ahead."""

    frames_in: int = 0
    frames_out: int = 0
    lockstep_waits: int = 0
    lockstep_timeouts: int = 0
    behind_s: float = 0.0
    #: telemetry frames sent before the steps up to them were simulated (``pipeline``)
    frames_ahead: int = 0


class SimVehicleRunner:
    """The vehicle's I/O loop.

    Args:
        transport: where the ground is.
        autopilot: the vehicle.
        lockstep: wait for the ground's answer after each telemetry frame.
        speed: simulated seconds per wall second in real-time mode.
        lockstep_timeout_s: longest wait for an answer, wall s.
        clock: wall clock, s (injectable for tests).
        pipeline: in lockstep, send a telemetry frame before simulating the steps up to it when
            its content is known already (see the module docstring).
        realtime_chunk_steps: in real time (``lockstep=False``), read the link every this many
            physics steps (1: every step); telemetry still leaves at its own step.
        console: if given, hears the vehicle's console events as PX4 SITL prints them: every
            STATUSTEXT it sends, and changes of armed state, mode and failsafe (one line each,
            with the simulated time).
    """

    def __init__(self, transport: Transport, autopilot: SimAutopilot, *, lockstep: bool = False,
                 speed: float = 1.0, lockstep_timeout_s: float = 0.1,
                 clock: Callable[[], float] = time.monotonic, pipeline: bool = True,
                 realtime_chunk_steps: int = REALTIME_CHUNK_STEPS,
                 console: Callable[[str], None] | None = None) -> None:
        if not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"speed = {speed!r}: expected a finite factor > 0")
        if realtime_chunk_steps < 1:
            raise ValueError(f"realtime_chunk_steps = {realtime_chunk_steps!r}: expected a number of steps >= 1")
        self.transport = transport
        self.autopilot = autopilot
        cfg = autopilot.config
        self.codec = MavlinkCodec(cfg.system_id, cfg.component_id)
        self.lockstep = lockstep
        self.speed = speed
        self.lockstep_timeout_s = lockstep_timeout_s
        self.pipeline = pipeline
        self.realtime_chunk_steps = realtime_chunk_steps
        self.clock = clock
        self.stats = RunnerStats()
        self._rate = speed / autopilot.world.dt      # physics steps per wall second
        self._out: list[Message] = []
        self._locked = False                          # lockstep engaged (the ground answers)
        self._wall0 = 0.0                             # real-time pacing: wall s at step _steps0
        self._steps0 = 0
        self.console = console
        self._console_state = self._state()

    def _state(self) -> tuple[bool, tuple[int, int], bool]:
        ap = self.autopilot
        return ap.armed, ap.mode, ap.failsafe

    def _console_events(self) -> None:
        """Tell ``console`` what the vehicle says (STATUSTEXT) and what changed (arming, mode, failsafe)."""
        assert self.console is not None
        t = self.autopilot.t
        for m in self._out:
            if isinstance(m, StatusText):
                self.console(f"[{t:8.2f} s] {m.severity_name}: {m.text}")
        state = self._state()
        if state != self._console_state:
            (armed0, mode0, fs0), (armed, mode, fs) = self._console_state, state
            if armed != armed0:
                self.console(f"[{t:8.2f} s] {'armed' if armed else 'disarmed'}")
            if mode != mode0:
                self.console(f"[{t:8.2f} s] mode {_MODE_NAMES.get(mode0, mode0)} -> {_MODE_NAMES.get(mode, mode)}")
            if fs != fs0:
                self.console(f"[{t:8.2f} s] failsafe {'on' if fs else 'cleared'}")
            self._console_state = state

    def _flush(self) -> None:
        if self.console is not None:
            self._console_events()
        if self._out:
            data = self.codec.encode_all(self._out)
            self.stats.frames_out += len(self._out)
            self._out.clear()
            self.transport.send(data)

    def _receive(self, timeout: float) -> None:
        """Handle whatever arrives within ``timeout`` s (returns at the first datagram/chunk)."""
        data = self.transport.recv(timeout=timeout)
        if not data:
            return
        ap = self.autopilot
        for rx in self.codec.feed(data):
            self.stats.frames_in += 1
            waiting = ap.awaiting_answer
            self._out += ap.handle(rx)
            if waiting and not ap.awaiting_answer and self.lockstep:
                self._locked = True

    def _send_ahead(self, n: int) -> None:
        """Send the telemetry of the step ``n`` steps on now if it is known already (the sensor delay)."""
        ahead = self.autopilot.telemetry_ahead(n)
        if ahead:
            self.stats.frames_ahead += len(ahead)
            self._out += ahead
            self._flush()

    def _await_answer(self) -> None:
        ap = self.autopilot
        self.stats.lockstep_waits += 1
        deadline = self.clock() + self.lockstep_timeout_s
        while ap.awaiting_answer:
            remaining = deadline - self.clock()
            if remaining <= 0.0:
                self.stats.lockstep_timeouts += 1
                self._locked = False            # real time until the ground answers again
                return
            self._receive(remaining)
            self._flush()

    def _restart_pacing(self) -> None:
        """Real-time pacing counts from now and the current step."""
        self._wall0, self._steps0 = self.clock(), self.autopilot.world.steps

    def _due(self) -> float:
        """The wall time of the current step; after falling too far behind, now (no catching up)."""
        due = self._wall0 + (self.autopilot.world.steps - self._steps0) / self._rate
        now = self.clock()
        if now - due > MAX_LAG_S:
            self.stats.behind_s += now - due
            self._restart_pacing()                  # cannot keep up: do not spiral
            return self._wall0
        return due

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Simulate until ``duration_s`` simulated seconds have passed or ``stop`` is set."""
        ap = self.autopilot
        world = ap.world
        end = None if duration_s is None else world.steps + round(duration_s / world.dt)
        self._restart_pacing()
        try:
            while (stop is None or not stop.is_set()) and (end is None or world.steps < end):
                first, deferrable = ap.telemetry_parts()
                if not self.lockstep:
                    due = self._due()
                    self._flush()
                    self._receive(0.0)
                    while (now := self.clock()) < due:       # what arrives meanwhile: answered at once
                        self._receive(due - now)
                        self._flush()
                    self._out += first                       # this step's telemetry leaves at its time
                    self._out += deferrable
                    self._flush()
                    # this step and the rest of its chunk in one call, up to the next step with telemetry due
                    n = 1 + min(ap.quiet_steps(after=1), self.realtime_chunk_steps - 1)
                    if end is not None:
                        n = min(n, end - world.steps)
                    self._out += ap.advance(n)
                    continue
                self._out += first
                if self._locked and ap.awaiting_answer:
                    self._flush()                   # the frame the ground answers, alone
                    self._out += deferrable
                    self._flush()                   # the rest while the ground computes
                    self._await_answer()
                    self._restart_pacing()
                elif self._locked:
                    self._out += deferrable         # lockstep: no pacing between telemetry frames
                else:
                    # lockstep not engaged yet (or the ground stopped answering): real time, step by step
                    self._out += deferrable
                    due = self._due()
                    self._flush()
                    self._receive(0.0)
                    while (now := self.clock()) < due and not (self._locked and ap.awaiting_answer):
                        self._receive(due - now)
                    self._flush()
                    if self._locked and ap.awaiting_answer:
                        continue        # lockstep just engaged: wait for this step's answer first
                self._out += ap.step()
                if self._locked:
                    # up to the next step with telemetry due nothing is sent or paced: one call
                    quiet = ap.quiet_steps()
                    if end is not None:
                        quiet = min(quiet, end - world.steps)
                    if quiet > 0:
                        if self.pipeline and (end is None or world.steps + quiet < end):
                            self._send_ahead(quiet)
                        self._out += ap.advance(quiet)
        except LinkError:
            # the caller says so in one line (quadii sim); the traceback only with -v
            log.debug("sim vehicle: link failed", exc_info=True)
            raise
        finally:
            with contextlib.suppress(LinkError):
                self._flush()
