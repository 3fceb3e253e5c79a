"""Nobody but the signed ground flies the vehicle.

A signed lockstep flight over UDP on 127.0.0.1 (the vehicle on ``udpin``, as ``fly --sim``
runs it) is flown twice: alone, and while a second process (tests/intruder.py) floods the
vehicle's port with arm, forced disarm, DO_SET_MODE and SET_ATTITUDE_TARGET frames
(unsigned, wrongly signed, replayed) and the ground's port with fake telemetry. The
attacked flight must end the same way with a similar tracking error, the vehicle must go
through exactly the same arm/mode states, none of the intruder's frames may reach the
autopilot, and both sides must count and log the rejections. Also: the ground ignores
frames from a system id other than the vehicle it flies.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from link.messages import Heartbeat, LocalPosition, Received
from link.signing import (
    GROUND_UNSIGNED_OK,
    VEHICLE_UNSIGNED_OK,
    SignedPeerCheck,
    SigningConfig,
    enable_signing,
    rejection_counts,
)
from link.transport import Transport, UdpIn, open_transport
from quadii.flightlog import read_log
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome
from quadii.ground.flight_recorder import open_flight_recorder
from quadii.ground.runner import GroundRunner
from quadii.simvehicle.autopilot import SimAutopilot
from quadii.simvehicle.runner import SimVehicleRunner
from quadii.trajectory import named_trajectory

from .mavlink_harness import RecordingWorld, SimHandle, default_parts, fly, scenario, true_errors

KEY = bytes.fromhex("6b1f0c3e9a2d4f5871c6e0b3a94d2f7e15c8b0a6d3e9f2417c5b8a0e6d3f9c21")
#: telemetry_stale_s 1 s, not 0.3: this test is about who may fly, and its ground and vehicle
#: share one process, where a pause of a few hundred ms (a collector run, a load spike; seen once:
#: 0.33 s in a full-suite run) is not a link fault (the stale failsafe has its own tests)
CONFIG = GroundConfig(trajectory_duration_s=6.0, heartbeat_timeout_s=5.0, mode_timeout_s=2.0,
                      command_timeout_s=0.3, command_tries=2, telemetry_stale_s=1.0)
SCORE_AFTER_S = 2.0
INTRUDER = Path(__file__).with_name("intruder.py")


class WatchedAutopilot(SimAutopilot):
    """Records every change of (armed, mode) and whether a signed frame caused it."""

    def __init__(self, *args: object, **kw: object) -> None:
        super().__init__(*args, **kw)  # type: ignore[arg-type]
        self.states: list[tuple[bool, tuple[int, int]]] = [(self.armed, self.mode)]
        self.unsigned_changes = 0

    def _note(self) -> bool:
        state = (self.armed, self.mode)
        if state != self.states[-1]:
            self.states.append(state)
            return True
        return False

    def handle(self, rx: Received) -> list:  # type: ignore[type-arg]
        out = super().handle(rx)
        if self._note() and not (rx.signed and (rx.sysid, rx.compid) == (255, 190)):
            self.unsigned_changes += 1
        return out

    def step(self) -> list:  # type: ignore[type-arg]
        out = super().step()
        self._note()                 # the vehicle's own transitions (touchdown disarm, failsafe)
        return out


@contextmanager
def signed_vehicle(transport: UdpIn) -> Iterator[SimHandle]:
    """The lockstep vehicle in a thread, signing set up before it runs (as ``quadii sim`` does)."""
    world = RecordingWorld(scenario("paper-case1-realistic"))
    autopilot = WatchedAutopilot(world, wall_clock=time.monotonic)
    runner = SimVehicleRunner(transport, autopilot, lockstep=True)
    enable_signing(runner.codec, SigningConfig(KEY), VEHICLE_UNSIGNED_OK)
    autopilot.require_signed = True
    autopilot.link_rejections = lambda: rejection_counts(runner.codec.counters)
    transport.accept_peer = SignedPeerCheck(KEY)
    handle = SimHandle(world, autopilot, runner)
    stop = threading.Event()

    def body() -> None:
        try:
            runner.run(stop=stop)
        except BaseException as err:
            handle.error.append(err)

    th = threading.Thread(target=body, name="sim-vehicle", daemon=True)
    th.start()
    try:
        yield handle
    finally:
        stop.set()
        th.join(timeout=5)
        transport.close()


def _flight(tmp_path: Path, name: str, attacked: bool) -> tuple[Outcome, FlightDirector, SimHandle, GroundRunner,
                                                                 list[str], str]:
    """One signed lockstep flight (with the intruder if ``attacked``): the outcome, director,
    vehicle, ground runner, the ground's event lines and the intruder's report."""
    vehicle_t = open_transport("udpin:127.0.0.1:0")
    assert isinstance(vehicle_t, UdpIn)
    ground_t: Transport = open_transport(f"udpout:127.0.0.1:{vehicle_t.local_address[1]}")
    ground_port = ground_t.local_address[1]  # type: ignore[attr-defined]
    nominal, controller = default_parts()
    box: list[GroundRunner] = []

    def hook(runner: GroundRunner) -> None:
        enable_signing(runner.codec, SigningConfig(KEY), GROUND_UNSIGNED_OK)
        recorder = open_flight_recorder(str(tmp_path / f"{name}.mcap"), runner.director, nominal, controller,
                                        "udpout")
        recorder.link_counters = lambda: {f"signing_{k}": v for k, v in rejection_counts(runner.codec.counters).items()}
        runner.recorder = recorder
        box.append(runner)

    intruder = None
    with signed_vehicle(vehicle_t) as handle:
        if attacked:
            intruder = subprocess.Popen([sys.executable, str(INTRUDER), str(vehicle_t.local_address[1]),
                                         str(ground_port), KEY.hex(), "60"], stdout=subprocess.PIPE, text=True)
            assert intruder.stdout is not None and intruder.stdout.readline().strip() == "ready"
        try:
            outcome, director, events = fly(ground_t, config=CONFIG, trajectory=named_trajectory("paper-case1"),
                                       max_wall_s=30.0, runner_hook=hook)
        finally:
            box[0].recorder.close()  # type: ignore[union-attr]
            report = ""
            if intruder is not None:
                intruder.terminate()
                report = intruder.communicate(timeout=5)[0]
    assert not handle.error, handle.error
    return outcome, director, handle, box[0], [f"{e.kind}: {e.text}" for e in events], report


def _rms(director: FlightDirector, handle: SimHandle) -> np.ndarray:
    errors = true_errors(director, handle.world, SCORE_AFTER_S)  # type: ignore[arg-type]
    assert len(errors) > 300
    return np.sqrt(np.mean(np.array(errors) ** 2, axis=0))


@pytest.mark.integration
@pytest.mark.alone          # two flights compared within 30 %: the same machine for both
def test_nobody_else_flies_the_vehicle(tmp_path: Path) -> None:
    t0 = time.monotonic()
    base_outcome, base_director, base, _, base_events, _ = _flight(tmp_path, "alone", attacked=False)
    outcome, director, handle, ground, events, report = _flight(tmp_path, "attacked", attacked=True)
    wall = time.monotonic() - t0

    # the flight: same outcome, similar tracking, same vehicle states, no failsafe
    assert base_outcome is Outcome.COMPLETED, base_events
    assert outcome is Outcome.COMPLETED, events
    ap, base_ap = handle.autopilot, base.autopilot
    assert isinstance(ap, WatchedAutopilot) and isinstance(base_ap, WatchedAutopilot)
    assert ap.states == base_ap.states and len(ap.states) >= 4     # disarmed -> armed -> offboard -> ... -> disarmed
    assert ap.unsigned_changes == 0 and ap.counters.failsafes == 0 and director.record.failsafes == []
    rms, base_rms = _rms(director, handle), _rms(base_director, base)
    # lockstep makes the two flights nearly identical (measured: equal to 0.1 mm); the first
    # seconds of the path are scored, before the m/b estimate (44 % low at start) converges
    assert np.all(rms <= 1.3 * base_rms + 1e-3), (rms, base_rms)
    assert np.all(rms <= 0.05)
    # none of the intruder's frames got past the codec: the autopilot saw only the ground's
    # (its own validator would have taken the intruder's well-formed setpoints)
    assert ap.counters.setpoints_rejected_total == 0 and ap.counters.frames_ignored == 0
    assert ap.counters.commands == base_ap.counters.commands

    # the attack happened, and both sides counted and logged it
    sent = int(report.split()[-1])
    assert sent > 1000, report
    vehicle_counts = rejection_counts(handle.runner.codec.counters)
    assert all(v > 0 for v in vehicle_counts.values()), vehicle_counts
    assert ap.counters.link_rejected and sum(ap.counters.link_rejected.values()) > 0
    assert rejection_counts(base.runner.codec.counters) == {"unsigned": 0, "bad_signature": 0, "replayed": 0}
    ground_counts = rejection_counts(ground.codec.counters)
    assert ground_counts["unsigned"] > 0 and ground_counts["bad_signature"] > 0, ground_counts
    # system 42, correctly signed: dropped by the ground's codec before any decoding
    assert ground.codec.foreign_dropped.get(42, 0) > 0 and director.stats.foreign_frames == 0
    assert any(e.startswith("statustext: ") and "Sign rej" in e for e in events)   # the vehicle said so
    log = read_log(tmp_path / "attacked.mcap", topics=["/ground/link", "/vehicle/statustext"])
    link = list(log.payloads("/ground/link"))
    assert link and link[-1]["signing_unsigned"] > 0 and link[-1]["signing_bad_signature"] > 0
    assert any("Sign rej" in p["text"] for p in log.payloads("/vehicle/statustext"))
    assert wall < 40.0


def test_ground_ignores_frames_from_another_system() -> None:
    """Once the vehicle (system 1) is found, frames of system 2 change nothing on the ground,
    even a HEARTBEAT saying armed and a position far away."""
    nominal, controller = default_parts()
    d = FlightDirector(GroundConfig(), nominal, controller, named_trajectory("hover"))

    def frame(message: object, sysid: int) -> Received:
        return Received(message, sysid, 1, 0, 0, 2, True, 0, b"")  # type: ignore[arg-type]

    px4 = Heartbeat(type=2, autopilot=12, base_mode=1, custom_mode=3 << 16, system_status=3)
    d.on_frame(frame(px4, 1), 0.0)
    d.poll(0.01)
    assert d.vehicle == (1, 1)
    here = LocalPosition(t=1.0, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0))
    d.on_frame(frame(here, 1), 0.02)
    mode, armed, state = d.mode_name, d.armed, d.last_state
    armed_offboard = Heartbeat(type=2, autopilot=12, base_mode=1 | 128, custom_mode=6 << 16, system_status=4)
    far = LocalPosition(t=2.0, position=(50.0, 50.0, 10.0), velocity=(1.0, 0.0, 0.0))
    for m in (armed_offboard, far):
        assert d.on_frame(frame(m, 2), 0.03) == []
    assert d.stats.foreign_frames == 2
    assert (d.mode_name, d.armed, d.last_state) == (mode, armed, state) and armed is False
