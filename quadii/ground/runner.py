"""The ground's I/O loop: transport <-> codec <-> :class:`FlightDirector`, plus the operator.

The loop answers every telemetry frame as soon as it is decoded (the setpoint
leaves in the same iteration), polls the director for timeouts and periodic
messages every few milliseconds, hands every raw frame and every event to the
recorder (the flight log) and the status display, and turns the operator's
interrupts into an abort (first: it says a second press kills the motors), nothing (a second
press within 0.5 s of the first: :mod:`quadii.ground.interrupts`) or the kill switch (a later one).

Once the vehicle is known (the director has identified it, or ``vehicle_system_id`` names
it), the codec decodes only its system's frames: those of every other system (our own
echoes included) are dropped by the codec before any decoding, and only counted (the
``foreign_dropped`` counters of ``/ground/link``); the one HEARTBEAT per second per other
system the codec lets through (for the director's "another vehicle" warning) is not
logged either.

A transport that dies (a serial adapter unplugged, a pty closed: the transport raises
:class:`~quadii.errors.LinkError`) is reported to the director at once
(:meth:`FlightDirector.link_lost`: level, slow descent, then land), reopened for up to
``reopen_for_s`` wall seconds while the director's timers keep running, and either
handed back (:meth:`FlightDirector.link_restored`; the flight lands) or given up
(:meth:`FlightDirector.link_gone`: the flight ends with LINK_LOST, exit code 3).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Protocol

from link.codec import MavlinkCodec
from link.messages import Message, Received
from link.transport import Transport
from quadii.errors import LinkError
from quadii.ground.flight import FlightDirector, FlightEvent, Outcome
from quadii.ground.interrupts import ANNOUNCE_IGNORED, ANNOUNCE_LANDING, InterruptPolicy, Press
from quadii.ground.phases import ARMED_PHASES

log = logging.getLogger(__name__)

#: Longest wait for incoming bytes per iteration, s (the director is polled at least this often).
POLL_S = 0.005
#: Pause between two attempts to reopen a dead link, wall s.
REOPEN_RETRY_S = 0.2


class Recorder(Protocol):
    """Where the runner reports what happens (the flight log; tests use a list)."""

    def frame_in(self, rx: Received, wall_s: float) -> None: ...

    def frame_out(self, frame: bytes, message: Message, wall_s: float) -> None: ...

    def after_frame(self, director: FlightDirector, rx: Received, wall_s: float) -> None: ...

    def event(self, event: FlightEvent) -> None: ...


class GroundRunner:
    """Runs one flight over one transport.

    Args:
        transport: the link to the vehicle.
        director: the flight.
        recorder: optional flight log.
        on_event: called with every event (the console).
        on_tick: called every iteration with the director (the live status display).
        clock: monotonic wall clock, s.
        reopen: called to reopen the transport after it died (raises LinkError while it cannot);
            None: a dead link ends the run.
        reopen_for_s: how long to keep trying to reopen, wall s (default: the director's
            ``config.reopen_for_s``; 0: do not try).
        sleep: how the reopen loop waits between attempts, s (injectable for tests).
    """

    def __init__(self, transport: Transport, director: FlightDirector, *, recorder: Recorder | None = None,
                 on_event: Callable[[FlightEvent], None] | None = None,
                 on_tick: Callable[[FlightDirector], None] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 reopen: Callable[[], Transport] | None = None, reopen_for_s: float | None = None,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.transport = transport
        self.director = director
        cfg = director.config
        self.codec = MavlinkCodec(cfg.system_id, cfg.component_id)
        self.recorder = recorder
        self.on_event = on_event
        self.on_tick = on_tick
        self.clock = clock
        self.reopen = reopen
        self.reopen_for_s = cfg.reopen_for_s if reopen_for_s is None else reopen_for_s
        if not (self.reopen_for_s >= 0.0 and math.isfinite(self.reopen_for_s)):
            raise ValueError(f"reopen_for_s = {self.reopen_for_s!r}: expected a finite number >= 0 (s)")
        self.sleep = sleep
        self.interrupts = 0
        self._handled_interrupts = 0
        #: when each interrupt came (wall s, ``clock``), in order
        self._pressed_at: list[float] = []
        #: how interrupts are read (replaceable: a lockstep test's vehicle time outruns the wall clock)
        self.interrupt_policy = InterruptPolicy()
        #: why the link died (the last time), for the summary; None if it never did
        self.link_error: str | None = None
        #: reopen attempts made, and how many succeeded
        self.reopen_attempts = 0
        self.reopens = 0
        self._counters_attached_to: object | None = None

    def interrupt(self) -> None:
        """The operator pressed Ctrl-C (or SIGTERM came): abort first, kill on a later one
        (not one within 0.5 s of the first). Safe in a signal handler: it only notes the time."""
        self._pressed_at.append(self.clock())
        self.interrupts += 1

    def _send(self, messages: list[Message]) -> None:
        for m in messages:
            frame = self.codec.encode(m)
            self.transport.send(frame)
            if self.recorder is not None:
                self.recorder.frame_out(frame, m, self.clock())

    def _events(self) -> None:
        for ev in self.director.take_events():
            if self.recorder is not None:
                self.recorder.event(ev)
            if self.on_event is not None:
                self.on_event(ev)

    def _operator(self, now: float) -> None:
        while self._handled_interrupts < self.interrupts:
            at = self._pressed_at[self._handled_interrupts] if self._handled_interrupts < len(self._pressed_at) \
                else now
            self._handled_interrupts += 1
            press = self.interrupt_policy.press(at)
            d = self.director
            if press is Press.ABORT:
                d.abort(now, "operator interrupt (Ctrl-C / SIGTERM)")
                if not d.finished and d.phase in ARMED_PHASES:
                    self._announce(now, ANNOUNCE_LANDING)
            elif press is Press.IGNORED:
                if not d.finished:
                    self._announce(now, ANNOUNCE_IGNORED)
            else:
                d.kill(now)

    def _announce(self, now: float, text: str) -> None:
        """An operator message into the flight's event stream (after the director's own events)."""
        self._events()
        ev = FlightEvent(now, self.director.vehicle_time, "operator", text)
        if self.recorder is not None:
            self.recorder.event(ev)
        if self.on_event is not None:
            self.on_event(ev)

    def link_counters(self) -> dict[str, int]:
        """Frames of other systems dropped by the codec: in total, and per system id
        (``foreign_dropped_sys<id>``), for the log's ``/ground/link``."""
        per_system = self.codec.foreign_dropped
        counts = {"foreign_dropped": sum(per_system.values())}
        counts.update({f"foreign_dropped_sys{sysid}": n for sysid, n in sorted(per_system.items())})
        return counts

    def _vehicle_system(self) -> int | None:
        """The vehicle's system id once it is known, else None."""
        d = self.director
        return d.vehicle[0] if d.vehicle is not None else (d.config.vehicle_system_id or None)

    def _filter_systems(self) -> None:
        """Decode only the vehicle's system once it is known (see the module docstring)."""
        wanted = self._vehicle_system()
        if wanted != self.codec.accepted_system:
            self.codec.accept_only_system(wanted)

    def _attach_counters(self) -> None:
        # the recorder may be set after construction (a runner hook): attach at each run
        rec = self.recorder
        add = getattr(rec, "add_link_counters", None)
        if add is not None and self._counters_attached_to is not rec:
            add(self.link_counters)
            self._counters_attached_to = rec

    def _record_in(self, rx: Received, wall: float) -> None:
        """The frame into the log, unless it is another system's (the codec let it through
        for the director's warning only, or decoded it in the datagram that made the vehicle
        known, before the filter was set)."""
        only = self._vehicle_system()
        if self.recorder is not None and (only is None or rx.sysid == only):
            self.recorder.frame_in(rx, wall)

    def run(self, max_wall_s: float | None = None) -> Outcome:
        """Fly until the director finishes (or ``max_wall_s`` passes: then abort, land, finish)."""
        d = self.director
        start = self.clock()
        deadline_hit = False
        self._attach_counters()
        while not d.finished:
            self._filter_systems()
            now = self.clock()
            if max_wall_s is not None and now - start > max_wall_s and not deadline_hit:
                deadline_hit = True
                d.abort(now, f"run time limit of {max_wall_s:g} s")
            self._operator(now)
            try:
                self._send(d.poll(now))
                data = self.transport.recv(timeout=POLL_S)
            except LinkError as err:
                if not self._recover(err):
                    break
                continue
            if data:
                for rx in self.codec.feed(data, self.clock()):
                    wall = self.clock()
                    self._record_in(rx, wall)
                    out = d.on_frame(rx, wall)
                    try:
                        self._send(out)
                    except LinkError as err:
                        if not self._recover(err):
                            break
                    if self.recorder is not None:
                        self.recorder.after_frame(d, rx, wall)
            self._events()
            if self.on_tick is not None:
                self.on_tick(d)
        self._events()
        if d.outcome is None:
            return Outcome.FAILED
        return d.outcome

    def _recover(self, err: LinkError) -> bool:
        """The link died: tell the director, try to reopen it for a while. False if it stays dead."""
        self.link_error = str(err)
        log.info("link error: %s", err)      # the director's link event tells the user
        d = self.director
        t0 = self.clock()
        trying = self.reopen is not None and self.reopen_for_s > 0.0
        d.link_lost(t0, str(err), self.reopen_for_s if trying else 0.0)
        self._events()
        # release the dead transport now (a reopened device must not find it still open)
        try:
            self.transport.close()
        except Exception:  # closing a dead link must not hide why it died
            log.debug("closing the dead transport failed", exc_info=True)
        if d.finished or not trying or self.reopen is None:
            if not d.finished:
                why = "this link cannot be reopened" if self.reopen is None else "reopening is off: reopen_for_s = 0"
                d.link_gone(self.clock(), f"{err} ({why})")
                self._events()
            return False
        last = ""
        while not d.finished:
            now = self.clock()
            if now - t0 >= self.reopen_for_s:
                break
            self._operator(now)
            self.reopen_attempts += 1
            try:
                transport = self.reopen()
            except LinkError as again:
                last = str(again)
            else:
                self.transport = transport
                self.reopens += 1
                after = self.clock() - t0
                log.info("link reopened after %.1f s", after)
                d.link_restored(self.clock(), after, transport.description)
                self._events()
                return True
            # keep the director's timers running meanwhile (stale telemetry, vehicle lost); what
            # it would send has nowhere to go
            d.poll(self.clock())
            self._events()
            remaining = self.reopen_for_s - (self.clock() - t0)
            if remaining > 0.0:
                self.sleep(min(REOPEN_RETRY_S, remaining))
        d.link_gone(self.clock(), f"{err}; could not reopen it within {self.reopen_for_s:g} s"
                    + (f" (last try: {last})" if last else ""))
        self._events()
        return False
