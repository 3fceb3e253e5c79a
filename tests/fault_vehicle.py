"""The simulated vehicle of ``quadii sim``, as a process that reports what it did (for the degradation matrix).

Run as ``python -m tests.fault_vehicle --connect udpin:127.0.0.1:PORT [--lockstep | --speed X]
[--fault KEY=VALUE ...] [--direction both|up|down] [--scenario FILE] [--duration S]``.

It builds exactly the objects ``quadii sim`` builds (``load_scenario``, ``SimulatedWorld``,
``SimAutopilot``, ``open_transport``, ``FaultyTransport`` seeded by ``fault_rngs`` on the
simulated clock with epoch 0, ``SimVehicleRunner``) and runs the same loop; what it adds is
observation only:

* every INFO message of the vehicle's autopilot (its failsafe, descent, disarm) with the
  **simulated** time it was raised at (read from the autopilot in the same thread), which the
  ground cannot see while the link is cut;
* ``--direction``: the faults on both directions (``both``, what ``quadii sim --fault`` does),
  only ground -> vehicle (``up``: the vehicle's receive side) or only vehicle -> ground (``down``);
* at exit (SIGINT/SIGTERM, ``--duration`` or the parent gone) one JSON line on stdout: the
  events, final armed/mode/landed state, the autopilot's, runner's, codec's and faults' counters.

An exception in the loop is not caught: it ends the process with a traceback and exit code 1,
which is what the degradation tests look for.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from types import FrameType

from link.faults import NO_FAULTS, fault_rngs
from link.transport import FaultyTransport, Transport, open_transport
from quadii.fault_config import parse_fault_overrides
from quadii.sim.scenario import CONFIG_DIR, load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.simvehicle.runner import SimVehicleRunner

DEFAULT_SCENARIO = CONFIG_DIR / "scenarios" / "paper-case1-realistic.yaml"


class _EventLog(logging.Handler):
    """Keeps the autopilot's INFO messages with the simulated time (s) they were raised at."""

    def __init__(self, autopilot: SimAutopilot) -> None:
        super().__init__(logging.INFO)
        self.autopilot = autopilot
        self.events: list[tuple[float, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.events.append((round(self.autopilot.t, 4), record.getMessage()))


class FaultsAfterArm(Transport):
    """A clean link until ``delay_s`` simulated seconds after the vehicle first armed, then the faults.

    The :class:`FaultyTransport` is made at the onset with its epoch there, so ``cut_at_s``
    counts from the onset. Nothing is held before it, so switching over loses nothing.
    """

    def __init__(self, inner: Transport, make_faulty: Callable[[float], FaultyTransport],
                 autopilot: SimAutopilot, delay_s: float) -> None:
        super().__init__(f"{inner.description} (faults {delay_s:g} s after arming)")
        self.inner = inner
        self.faulty: FaultyTransport | None = None
        self._make = make_faulty
        self._autopilot = autopilot
        self._delay_s = delay_s
        self.onset_s: float | None = None
        self._armed_at: float | None = None

    def _active(self) -> Transport:
        if self.faulty is not None:
            return self.faulty
        t = self._autopilot.t
        if self._armed_at is None and self._autopilot.armed:
            self._armed_at = t
        if self._armed_at is not None and t >= self._armed_at + self._delay_s:
            self.onset_s = t
            self.faulty = self._make(t)
            return self.faulty
        return self.inner

    def fileno(self) -> int | None:
        return None         # the wrapped one may hold packets: poll

    def _send(self, data: bytes) -> bool:
        self._active().send(data)
        return True

    def _recv(self, timeout: float) -> bytes:
        return self._active().recv(timeout)

    def _close(self) -> None:
        self.inner.close()


def _fault_stats(transport: Transport | None) -> dict[str, dict[str, int]] | None:
    if isinstance(transport, FaultsAfterArm):
        transport = transport.faulty
    return transport.fault_stats.as_dict() if isinstance(transport, FaultyTransport) else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="fault_vehicle", description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", action="store_true")
    pace.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--fault", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--fault-up", action="append", default=[], metavar="KEY=VALUE",
                   help="faults of the ground -> vehicle direction only, over --fault (asymmetric links)")
    p.add_argument("--direction", choices=["both", "up", "down"], default="both",
                   help="both; up = ground -> vehicle only; down = vehicle -> ground only")
    p.add_argument("--fault-after-arm", type=float, metavar="S",
                   help="the faults apply from S simulated s after the vehicle first armed (cut_at_s counts "
                        "from there); default: from the start")
    p.add_argument("--offboard-timeout", type=float, default=0.5)
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4", help="the vehicle's personality")
    p.add_argument("--duration", type=float, help="stop after this many simulated s (a safety cap)")
    args = p.parse_args(argv)

    scenario = load_scenario(args.scenario)
    faults = parse_fault_overrides(args.fault, scenario.link_faults)
    world = SimulatedWorld(scenario)
    autopilot = SimAutopilot(world, SimVehicleConfig(offboard_timeout_s=args.offboard_timeout,
                                                     autopilot=args.autopilot), wall_clock=time.monotonic)
    events = _EventLog(autopilot)
    ap_log = logging.getLogger("quadii.simvehicle.autopilot")
    ap_log.setLevel(logging.INFO)
    ap_log.addHandler(events)
    transport: Transport = open_transport(args.connect)
    if not faults.is_clean or args.fault_up:
        tx_rng, rx_rng = fault_rngs(scenario.seed)
        tx = faults if args.direction in ("both", "down") else NO_FAULTS
        rx = faults if args.direction in ("both", "up") else NO_FAULTS
        rx = parse_fault_overrides(args.fault_up, rx) if args.fault_up else rx
        inner = transport

        def make_faulty(epoch: float) -> FaultyTransport:
            return FaultyTransport(inner, tx, tx_rng, clock=lambda: autopilot.t, rx_faults=rx, rx_rng=rx_rng,
                                   epoch=epoch)

        transport = make_faulty(0.0) if args.fault_after_arm is None else FaultsAfterArm(
            inner, make_faulty, autopilot, args.fault_after_arm)
    runner = SimVehicleRunner(transport, autopilot, lockstep=args.lockstep, speed=args.speed)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    parent = os.getppid()

    def watch_parent() -> None:
        while not stop.wait(0.5):
            if os.getppid() != parent:
                stop.set()

    threading.Thread(target=watch_parent, daemon=True).start()
    gc.collect()
    gc.freeze()
    print("READY", flush=True)       # the socket is bound: the ground may start
    wall0 = time.monotonic()
    try:
        runner.run(duration_s=args.duration, stop=stop)
    finally:
        transport.close()
    c = autopilot.counters
    report = {
        "t_end_s": world.t, "wall_s": time.monotonic() - wall0,
        "armed": autopilot.armed, "mode": autopilot.mode_name(), "landed": autopilot.landed,
        "failsafe": autopilot.failsafe, "failsafes": c.failsafes,
        "setpoints_accepted": c.setpoints_accepted, "setpoints_rejected": dict(c.setpoints_rejected),
        "events": events.events,
        "runner": vars(runner.stats),
        "crc_errors": runner.codec.counters.crc_errors,
        "faults": faults.describe(), "direction": args.direction,
        "fault_stats": _fault_stats(transport),
        "fault_onset_s": transport.onset_s if isinstance(transport, FaultsAfterArm) else (
            0.0 if isinstance(transport, FaultyTransport) else None),
    }
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
