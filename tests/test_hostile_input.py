"""Hostile and broken input must end safe (#12): a vehicle is never left armed, blinded or flown out.

Real UDP on 127.0.0.1 throughout; an intruder *process* (tests/spoofer.py) where the case is
about the link. Each test bounds the ground's run and checks where the true vehicle went.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from link.transport import open_transport
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome
from quadii.ground.runner import GroundRunner
from quadii.trajectory import Hover, named_trajectory

from .mavlink_harness import default_parts, fly, scenario, sim_thread
from .scripted_vehicle import ScriptedPx4, UdpScriptedVehicle
from .test_fly_safety import FAST, FrameEater, _switch_in_flight, _udp_pair

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]


def _inside_fence(p: tuple[float, float, float], config: GroundConfig, slack: float = 0.0) -> bool:
    lo, hi = config.geofence_min_m, config.geofence_max_m
    return all(lo[i] - slack <= p[i] <= hi[i] + slack for i in range(3))


class _PathWatch:
    """Samples the true vehicle's position in a thread: the largest excursion from a point."""

    def __init__(self, world: object) -> None:
        self.world = world
        self.samples: list[tuple[float, float, float]] = []
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.samples.append(self.world.state.position)  # type: ignore[attr-defined]
            time.sleep(0.01)

    def stop(self) -> list[tuple[float, float, float]]:
        self._stop.set()
        self._th.join(2.0)
        return self.samples


def test_px4_like_vehicle_that_never_shows_offboard_is_left_disarmed() -> None:
    """#12.1 over real UDP: the vehicle sees the disarm and ends disarmed; exit 6 after it."""
    vehicle = ScriptedPx4(never_offboard=True)
    with UdpScriptedVehicle(vehicle) as udp:
        ground = open_transport(f"udpout:127.0.0.1:{udp.port}")
        nominal, controller = default_parts()
        director = FlightDirector(FAST, nominal, controller, Hover((0.0, 0.0, 1.0)))
        events: list[str] = []
        outcome = GroundRunner(ground, director, on_event=lambda e: events.append(e.text)).run(max_wall_s=60)
        ground.close()
    assert outcome is Outcome.REFUSED and int(outcome) == 6, events
    assert vehicle.disarm_requests >= 1, vehicle.commands
    assert not vehicle.armed
    assert any("offboard mode failed" in e for e in events), events


def _spoofer(port: int, mode: str, start_s: float, offset_s: float,
             at: tuple[float, float, float]) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "spoofer.py"), str(port), mode, f"{start_s}",
                             f"{offset_s}", *(f"{v}" for v in at)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _spoofed_flight(mode: str, trajectory_s: float = 10.0) -> tuple[
        Outcome, FlightDirector, list[str], list[tuple[float, float, float]], object]:
    """A real-time case-1 flight of ``trajectory_s`` s; the spoofer starts 1 s into its trajectory phase."""
    vehicle, ground_t = _udp_pair()
    port = ground_t.local_address[1]  # type: ignore[attr-defined]
    config = replace(FAST, trajectory_duration_s=trajectory_s)
    nominal, controller = default_parts()
    director = FlightDirector(config, nominal, controller, named_trajectory("paper-case1"))
    events: list[str] = []
    with sim_thread(vehicle, scenario("paper-case1"), lockstep=False) as handle:
        runner = GroundRunner(ground_t, director, on_event=lambda e: events.append(f"{e.kind}: {e.text}"))
        result: list[Outcome] = []
        th = threading.Thread(target=lambda: result.append(runner.run(max_wall_s=90)), daemon=True)
        th.start()
        while director.phase.value != "trajectory" and th.is_alive():
            time.sleep(0.02)
        watch = _PathWatch(handle.world)
        offset = handle.world.t - time.monotonic()
        spoof = _spoofer(port, mode, 1.0, offset, handle.world.state.position)
        th.join(120)
        path = watch.stop()
        spoof.terminate()
        spoof.wait(5)
        armed = handle.autopilot.armed
        ground_t.close()
    assert result, "the ground never ended"
    return result[0], director, events, path, armed


def test_one_sample_stamped_in_the_future_does_not_blind_the_ground() -> None:
    """#12.2: time_boot_ms = 4e9 from the vehicle's system id is rejected; the flight goes on.

    A trajectory phase of 5 s leaves 3-4 s after the sample (an accepted one would make every
    later sample look old: the stale-telemetry failsafe 0.3 s on)."""
    outcome, director, events, path, armed = _spoofed_flight("future", trajectory_s=5.0)
    assert director.rejections["vehicle clock"] >= 1, (director.rejections, events[-10:])
    assert outcome is Outcome.COMPLETED, events[-10:]
    assert not armed
    assert all(_inside_fence(p, director.config) for p in path)


@pytest.mark.parametrize("mode", ["drift", "drift-consistent"])
def test_a_drifting_spoofed_stream_is_caught_before_it_pushes_the_vehicle_out(mode: str) -> None:
    """#12.2: a stream drifting 1 m/s; the ground stops trusting it, lands blind and disarms."""
    t0 = time.monotonic()
    outcome, director, events, path, armed = _spoofed_flight(mode)
    assert time.monotonic() - t0 < 90.0
    assert outcome is Outcome.FAILSAFE_LANDED, events[-12:]
    assert not armed
    assert not director.telemetry_trusted or director.stats.telemetry_glitches > 0, director.rejections
    # the true vehicle: inside the fence, and never pushed far from where the attack began (the
    # old ground followed the spoofed stream 3 m out of the box; what remains here is the blind
    # descent's drift at the speed the vehicle had, up to ~0.35 m/s on case 1, for its ~5 s)
    start = path[0]
    worst = max(math.hypot(p[0] - start[0], p[1] - start[1]) for p in path)
    assert all(_inside_fence(p, director.config) for p in path)
    assert worst < 2.5, (worst, director.rejections, events[-12:])


def test_a_blind_descent_ends_disarmed() -> None:
    """#12.3: positions stop in flight while HEARTBEATs go on: bounded blind descent, disarm, end."""
    vehicle, ground_t = _udp_pair()
    eater = FrameEater(vehicle, msg_id=32)     # LOCAL_POSITION_NED
    with sim_thread(eater, scenario("paper-case1"), lockstep=False) as handle:
        th = _switch_in_flight(handle.world, eater.eat, at_t=9.0, for_s=None)
        watch = _PathWatch(handle.world)
        t0 = time.monotonic()
        outcome, director, events = fly(ground_t, config=replace(FAST, trajectory_duration_s=30.0), max_wall_s=120)
        wall = time.monotonic() - t0
        path = watch.stop()
        th.join(5)
        armed = handle.autopilot.armed
    texts = [f"{e.kind}: {e.text}" for e in events]
    assert eater.eaten > 0
    assert outcome is Outcome.FAILSAFE_LANDED, texts[-10:]
    assert not armed, texts[-10:]
    assert any("blind_descent" in t for t in texts), texts[-10:]
    assert wall < 60.0
    assert all(_inside_fence(p, director.config) for p in path)


def test_absurd_gains_never_crash_the_ground_and_end_disarmed() -> None:
    """#12.4: k_p = 1e308 past the start-up check: no exception escapes, the vehicle lands and disarms."""
    nominal, controller = default_parts()
    huge = replace(controller, position=replace(controller.position, k_P=(1e308, 1e308, 1e308)))
    vehicle, ground_t = _udp_pair()
    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        director = FlightDirector(FAST, nominal, huge, named_trajectory("paper-case1"))
        events: list[str] = []
        outcome = GroundRunner(ground_t, director, on_event=lambda e: events.append(e.text)).run(max_wall_s=90)
        ground_t.close()
        armed = handle.autopilot.armed
        top = handle.world.state.position
    assert outcome in (Outcome.FAILSAFE_LANDED,), events[-10:]
    assert not armed
    assert _inside_fence(top, director.config)


def test_a_geofence_landing_holds_where_it_was_measured() -> None:
    """#12.4: after a geofence breach the landing brakes back to the point where the breach was
    measured and lands there; it does not drift further out (the old landing followed the
    measured position, so the integral kept pushing it out: it landed 1.6 m past the fence here)."""
    far = Hover((6.0, 0.0, 1.0))          # outside the 3 m box (preflight plan check off): a fast climb out
    vehicle, ground_t = _udp_pair()
    config = replace(FAST, takeoff_speed_mps=2.0, check_plan_in_fence=False)
    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        watch = _PathWatch(handle.world)
        outcome, _director, events = fly(ground_t, trajectory=far, config=config)
        path = watch.stop()
        final = handle.world.state.position
        armed = handle.autopilot.armed
    texts = [e.text for e in events]
    assert outcome is Outcome.FAILSAFE_LANDED and any("geofence" in t for t in texts), texts
    hi = config.geofence_max_m[0]
    assert max(p[0] for p in path) < hi + 2.0               # braking from the climb's top speed
    assert final[0] < hi + 0.3, final                        # landed back where it was measured out
    assert not armed
