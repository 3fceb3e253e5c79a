"""`quadii fly`'s refusals and failsafes against the loopback vehicle (real UDP, lockstep).

Every refusal ends in a clear message and its exit code, never in arming after a
failed check; every failsafe is an event, and the flight ends landed and disarmed.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import replace
from typing import Any

import pytest

from link.codec import whole_v2_frames
from link.transport import SerialTransport, Transport, open_transport
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome
from quadii.ground.interrupts import InterruptPolicy
from quadii.ground.runner import GroundRunner
from quadii.sim.scenario import load_scenario_mapping, scenario_from_mapping
from quadii.simvehicle.autopilot import SimVehicleConfig
from quadii.trajectory import Hover, named_trajectory

from .conftest import CONFIGS
from .mavlink_harness import FdTransport, default_parts, fly, scenario, sim_thread

FAST = GroundConfig(trajectory_duration_s=8.0, heartbeat_timeout_s=5.0, mode_timeout_s=2.0,
                    command_timeout_s=0.3, command_tries=2)


class CuttableTransport(Transport):
    """Wraps a transport; while ``cut`` is set nothing goes through in either direction."""

    def __init__(self, inner: Transport) -> None:
        super().__init__(f"cuttable({inner.description})")
        self.inner = inner
        self.cut = threading.Event()

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def _send(self, data: bytes) -> bool:
        if self.cut.is_set():
            return False
        self.inner.send(data)
        return True

    def _recv(self, timeout: float) -> bytes:
        data = self.inner.recv(timeout)
        return b"" if self.cut.is_set() else data

    def _close(self) -> None:
        self.inner.close()


def _switch_in_flight(world: Any, switch: threading.Event, *, at_t: float,
                      for_s: float | None) -> threading.Thread:
    """A started thread that sets ``switch`` once the vehicle's clock reaches ``at_t``
    (simulated s) and clears it ``for_s`` wall s later (None: leaves it set)."""
    def run() -> None:
        while world.t < at_t:
            time.sleep(0.001)
        switch.set()
        if for_s is not None:
            time.sleep(for_s)
            switch.clear()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def _udp_pair() -> tuple[Transport, Transport]:
    vehicle = open_transport("udpin:127.0.0.1:0")
    port = vehicle.local_address[1]  # type: ignore[attr-defined]
    return vehicle, open_transport(f"udpout:127.0.0.1:{port}")


def _run(sim_config: SimVehicleConfig | None = None, ground: GroundConfig = FAST, name: str = "paper-case1",
         **kw: object) -> tuple[Outcome, FlightDirector, object, list[str]]:
    vehicle, ground_t = _udp_pair()
    with sim_thread(vehicle, scenario(name), config=sim_config) as handle:
        outcome, director, events = fly(ground_t, config=ground, **kw)  # type: ignore[arg-type]
    assert not handle.error, handle.error
    return outcome, director, handle, [f"{e.kind}: {e.text}" for e in events]


@pytest.mark.integration
def test_vehicle_that_never_acks_arming_is_not_flown() -> None:
    outcome, _director, handle, events = _run(SimVehicleConfig(ignore_commands=frozenset({400})))
    assert outcome is Outcome.REFUSED and int(outcome) == 6
    assert any("arming failed" in e for e in events), events
    assert not handle.autopilot.armed                       # type: ignore[attr-defined]


@pytest.mark.integration
def test_mode_change_acked_but_never_shown_is_refused_and_disarmed() -> None:
    outcome, _director, handle, events = _run(SimVehicleConfig(fake_mode_change=True))
    assert outcome is Outcome.REFUSED
    assert any("offboard mode failed" in e for e in events), events
    time.sleep(0.2)
    assert handle.autopilot.mode != (6, 0)                  # type: ignore[attr-defined]
    assert handle.autopilot.world.state.position[2] == 0.0  # type: ignore[attr-defined]


@pytest.mark.integration
def test_no_position_telemetry_fails_preflight_without_arming() -> None:
    outcome, _director, handle, events = _run(SimVehicleConfig(disabled_streams=frozenset({32})))
    assert outcome is Outcome.PREFLIGHT_FAILED and int(outcome) == 5
    assert any("preflight failed" in e and "position telemetry" in e for e in events), events
    assert handle.autopilot.counters.commands_unsupported == 0   # type: ignore[attr-defined]
    assert not handle.autopilot.armed                             # type: ignore[attr-defined]
    assert handle.autopilot.counters.commands <= 4               # type: ignore[attr-defined]  (rate requests only)


@pytest.mark.integration
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_link_budget_that_does_not_fit_fails_preflight() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    ground = SerialTransport(path, 9600)
    os.close(slave)
    with sim_thread(FdTransport(master), scenario("paper-case1")) as handle:
        outcome, _, events = fly(ground, config=FAST, baud=9600)
    assert outcome is Outcome.PREFLIGHT_FAILED
    text = "\n".join(e.text for e in events)
    assert "preflight failed" in text and "9600" in text, text
    assert not handle.autopilot.armed


@pytest.mark.integration
def test_link_cut_mid_flight_both_failsafes_fire() -> None:
    vehicle, ground_t = _udp_pair()
    cuttable = CuttableTransport(vehicle)
    with sim_thread(cuttable, scenario("paper-case1")) as handle:
        # well into the trajectory, for longer than both sides' timeouts
        th = _switch_in_flight(handle.world, cuttable.cut, at_t=12.0, for_s=4.0)
        outcome, director, events = fly(ground_t, config=replace(FAST, trajectory_duration_s=20.0))
        th.join(10)
    texts = [f"{e.kind}: {e.text}" for e in events]
    # ground: the stale-telemetry failsafe, with level descending setpoints sent meanwhile
    assert any(e.kind == "failsafe" and "telemetry_stale" in e.text for e in events), texts
    assert director.stats.stale_descent_setpoints > 50      # >= 1 s of level descent commands at 50 Hz
    # vehicle: its own offboard-loss failsafe, then it landed and disarmed itself
    assert handle.autopilot.counters.failsafes == 1
    assert not handle.autopilot.armed and handle.autopilot.landed
    assert outcome is Outcome.FAILSAFE_LANDED and int(outcome) == 7, texts
    assert director.summary()["disarmed"] is True


def _interrupt_at(vehicle_t: float, times: int = 1):  # type: ignore[no-untyped-def]
    def hook(runner: GroundRunner) -> None:
        fired = [0]
        original = runner.on_tick
        # lockstep: 0.5 s of vehicle time may be less wall time than the runner's guard against a
        # hasty double press (tested on an injected clock in test_runner_interrupts.py)
        runner.interrupt_policy = InterruptPolicy(guard_s=0.0)

        def tick(d: FlightDirector) -> None:
            if original:
                original(d)
            t = d.vehicle_time
            if t is None or fired[0] >= times:
                return
            # the first in the trajectory phase, a second one 0.5 s later (landing by then)
            due = vehicle_t + 0.5 * fired[0]
            if t >= due and (fired[0] > 0 or d.phase.value == "trajectory"):
                fired[0] += 1
                runner.interrupt()
        runner.on_tick = tick
    return hook


@pytest.mark.integration
def test_operator_abort_lands_and_disarms() -> None:
    outcome, director, handle, events = _run(runner_hook=_interrupt_at(9.0),
                                             ground=replace(FAST, trajectory_duration_s=30.0))
    assert outcome is Outcome.ABORTED_LANDED and int(outcome) == 8
    assert any("abort" in e for e in events)
    s = director.summary()
    assert s["landed"] and s["disarmed"]
    assert not handle.autopilot.armed and handle.autopilot.landed      # type: ignore[attr-defined]


@pytest.mark.integration
def test_second_interrupt_disarms_in_the_air() -> None:
    outcome, _director, handle, events = _run(runner_hook=_interrupt_at(9.0, times=2),
                                             ground=replace(FAST, trajectory_duration_s=30.0))
    assert outcome is Outcome.KILLED and int(outcome) == 9
    assert not handle.autopilot.armed                                  # type: ignore[attr-defined]
    assert any("kill" in e for e in events)


@pytest.mark.integration
def test_trajectory_outside_the_geofence_is_refused_before_arming() -> None:
    outcome, _director, handle, events = _run(trajectory=Hover((5.0, 0.0, 1.0)))
    assert outcome is Outcome.PREFLIGHT_FAILED
    assert any("leaves the geofence" in e for e in events), events
    assert not handle.autopilot.armed                                  # type: ignore[attr-defined]


@pytest.mark.integration
def test_geofence_breach_lands() -> None:
    far = Hover((5.0, 0.0, 1.0))          # outside the default 3 m box (preflight plan check off)
    outcome, _director, handle, events = _run(trajectory=far, ground=replace(FAST, takeoff_speed_mps=1.0,
                                                                             check_plan_in_fence=False))
    assert any("geofence" in e for e in events), events
    assert outcome is Outcome.FAILSAFE_LANDED
    assert not handle.autopilot.armed                                  # type: ignore[attr-defined]


@pytest.mark.integration
def test_a_vehicle_too_heavy_to_lift_off_is_landed_and_disarmed() -> None:
    """Twice the nominal mass with 15 % weaker thrust (m/b 2.35x nominal): the thrust limit cannot
    lift it. It sits on the ground through the take-off; the no-lift-off failsafe ends the flight
    (exit 7) instead of a trajectory flown on the ground and reported completed."""
    path = CONFIGS / "scenarios" / "paper-case1-realistic.yaml"
    data = load_scenario_mapping(path)
    data["true_vehicle"] = {**data["true_vehicle"], "mass_kg": {"scale": 2.0}}
    vehicle, ground_t = _udp_pair()
    with sim_thread(vehicle, scenario_from_mapping(data, path)) as handle:
        outcome, director, events = fly(ground_t, config=FAST)
    texts = [f"{e.kind}: {e.text}" for e in events]
    assert not handle.error, handle.error
    assert outcome is Outcome.FAILSAFE_LANDED, texts
    assert [k for k, _, _ in director.record.failsafes] == ["no_liftoff"], texts
    assert handle.world.state.position[2] < 0.05                       # it never left the ground
    assert not handle.autopilot.armed                                  # type: ignore[attr-defined]


@pytest.mark.integration
def test_estimate_out_of_bounds_switches_to_nominal() -> None:
    nominal, controller = default_parts()
    # the realistic vehicle's m/b is 1.53x nominal: a 0.9-1.1x bound must trip
    narrow = replace(controller.position, mb_bounds_ratio=(0.8, 1.1))
    vehicle, ground_t = _udp_pair()
    with sim_thread(vehicle, scenario("paper-case1-realistic")):
        director = FlightDirector(FAST, nominal, replace(controller, position=narrow),
                                  named_trajectory("paper-case1"))
        seen: list[str] = []
        outcome = GroundRunner(ground_t, director, on_event=lambda e: seen.append(e.text)).run(max_wall_s=60)
        ground_t.close()
    texts = seen
    assert any("switch to the nominal controller" in t for t in texts), texts
    assert director.law == "nominal"
    assert outcome is Outcome.FAILSAFE_LANDED


def test_sim_refuses_offboard_before_a_second_of_setpoints() -> None:
    """PX4's rule (docs/safety.md): OFFBOARD needs setpoints at >= 2 Hz for more than 1 s first."""
    from link.messages import CommandLong, MavResult, Received, SetAttitudeTarget
    from quadii.sim.world import SimulatedWorld
    from quadii.simvehicle.autopilot import SimAutopilot

    ap = SimAutopilot(SimulatedWorld(scenario("paper-case1")))

    def rx(m: object) -> Received:
        return Received(m, 255, 190, 0, 0, 2, False, None, b"")  # type: ignore[arg-type]

    def offboard() -> int:
        acks = ap.handle(rx(CommandLong(1, 1, 176, 0, 1.0, 6.0)))
        return int(acks[0].result)   # type: ignore[attr-defined]

    sp = SetAttitudeTarget(0.0, 1, 1, (1.0, 0.0, 0.0, 0.0), thrust=0.0)
    for _ in range(60):              # 0.6 s of setpoints at 100 Hz
        ap.handle(rx(sp))
        for _ in range(10):
            ap.tick()
    assert offboard() == MavResult.TEMPORARILY_REJECTED
    for _ in range(60):              # 1.2 s in all
        ap.handle(rx(sp))
        for _ in range(10):
            ap.tick()
    assert offboard() == MavResult.ACCEPTED


class FrameEater(Transport):
    """Wraps the vehicle's transport; while ``eat`` is set, its frames of message id ``msg_id``
    are cut out of what it sends, and every other frame goes through unchanged."""

    def __init__(self, inner: Transport, msg_id: int = 0) -> None:
        super().__init__(f"eater-{msg_id}({inner.description})")
        self.inner = inner
        self.msg_id = msg_id
        self.eat = threading.Event()
        self.eaten = 0

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def _send(self, data: bytes) -> bool:
        if self.eat.is_set():
            data = self._without(data)
            if not data:
                return True
        self.inner.send(data)
        return True

    def _without(self, data: bytes) -> bytes:
        frames = list(whole_v2_frames(data))
        assert sum(map(len, frames)) == len(data), "the simulated vehicle sends whole MAVLink 2 frames"
        kept = [f for f in frames if int.from_bytes(f[7:10], "little") != self.msg_id]
        self.eaten += len(frames) - len(kept)
        return b"".join(kept)

    def _recv(self, timeout: float) -> bytes:
        return self.inner.recv(timeout)

    def _close(self) -> None:
        self.inner.close()


@pytest.mark.integration
def test_lost_heartbeats_alone_do_not_lose_the_vehicle() -> None:
    """vehicle_lost_s counts silence of *any* frame: on a lossy radio many heartbeats in a row
    can go while positions keep coming (CI saw ten in a row at 50 % loss), and the vehicle
    is plainly there. Here its heartbeats are cut for twice vehicle_lost_s in the trajectory."""
    vehicle, ground_t = _udp_pair()
    eater = FrameEater(vehicle, msg_id=0)      # HEARTBEAT
    with sim_thread(eater, scenario("paper-case1")) as handle:
        # in the trajectory, for 2 wall s: over vehicle_lost_s, under the 3 s heartbeat timeout
        th = _switch_in_flight(handle.world, eater.eat, at_t=9.0, for_s=2.0)
        outcome, _director, events = fly(ground_t, config=replace(FAST, trajectory_duration_s=60.0,
                                                                 vehicle_lost_s=1.0))
        th.join(10)
    texts = [f"{e.kind}: {e.text}" for e in events]
    assert eater.eaten >= 1, "no heartbeat was cut: the test did not test anything"
    assert outcome is Outcome.COMPLETED, texts
    assert not any("vehicle lost" in t for t in texts), texts
    assert not handle.autopilot.armed and handle.autopilot.landed


@pytest.mark.integration
def test_silence_of_every_frame_loses_the_vehicle() -> None:
    """The other side of it: nothing at all from the vehicle for vehicle_lost_s in flight ends
    the ground's part (exit 3), after the stale-telemetry failsafe (that the vehicle then lands
    itself is test_link_cut_mid_flight_both_failsafes_fire's)."""
    vehicle, ground_t = _udp_pair()
    cuttable = CuttableTransport(vehicle)
    with sim_thread(cuttable, scenario("paper-case1")) as handle:
        th = _switch_in_flight(handle.world, cuttable.cut, at_t=9.0, for_s=None)
        outcome, _director, events = fly(ground_t, config=replace(FAST, trajectory_duration_s=60.0,
                                                                 vehicle_lost_s=1.0))
        th.join(10)
    texts = [f"{e.kind}: {e.text}" for e in events]
    assert outcome is Outcome.LINK_LOST and int(outcome) == 3, texts
    assert any("vehicle lost: nothing heard for" in t for t in texts), texts
    assert any(e.kind == "failsafe" and "telemetry_stale" in e.text for e in events), texts
