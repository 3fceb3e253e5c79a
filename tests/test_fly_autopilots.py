"""The ground against the autopilots people fly (#14): ArduPilot Copter and PX4's own attitude loop.

In process over encoded MAVLink 2 (tests/test_fuzz_vehicle.py's harness, one clock) for the
protocol cases; ``quadii fly --sim`` as a child process for the command line.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from link.messages import CommandLong, Message, Received, SetMode
from quadii.control.gains import load_controller_config
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome, Phase
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.trajectory import named_trajectory

from .test_fuzz_vehicle import CONFIGS, InProcessFlight

ARDU_ALT_HOLD = 2


class CutFlight(InProcessFlight):
    """The in-process flight with a link that can be cut for good (``cut``)."""

    cut = False

    def from_ground(self, messages: list[Message]) -> None:
        if not self.cut:
            super().from_ground(messages)

    def from_vehicle(self, messages: list[Message]) -> None:
        if not self.cut:
            super().from_vehicle(messages)


def _ardupilot_flight(config: GroundConfig) -> CutFlight:
    director = FlightDirector(config, load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml"),
                              load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml"),
                              named_trajectory("paper-case1"))
    ap = SimAutopilot(SimulatedWorld(load_scenario(CONFIGS / "scenarios" / "paper-case1.yaml")),
                      SimVehicleConfig(autopilot="ardupilot"))
    return CutFlight(director, ap)


def _texts(d: FlightDirector) -> list[str]:
    return [f"{e.kind}: {e.text}" for e in d.events]


def test_ardupilot_reading_thrust_as_a_climb_rate_is_refused_when_quadii_may_not_set_it() -> None:
    f = _ardupilot_flight(GroundConfig(trajectory_duration_s=10.0))      # allow_set_guid_options off
    for _ in range(8000):
        if f.director.finished:
            break
        f.step()
    d, texts = f.director, _texts(f.director)
    assert d.outcome is Outcome.PREFLIGHT_FAILED, texts
    assert any("reads thrust as a climb rate" in t and "GUID_OPTIONS" in t for t in texts), texts
    assert not f.autopilot.armed and f.autopilot.params["GUID_OPTIONS"] == 0.0


def test_ardupilot_gets_thrust_as_thrust_when_allowed_and_confirmed() -> None:
    f = _ardupilot_flight(GroundConfig(trajectory_duration_s=10.0, allow_set_guid_options=True))
    f.fly_until(Phase.TAKEOFF, max_steps=20_000)
    assert f.autopilot.params["GUID_OPTIONS"] == 8.0
    assert any("GUID_OPTIONS set to 8 (confirmed)" in t for t in _texts(f.director))


@pytest.mark.integration
def test_ardupilot_offboard_loss_the_vehicle_lands_itself_and_the_ground_says_so() -> None:
    """The link is cut in the trajectory: ArduPilot keeps the last target for GUID_TIMEOUT (3 s: it
    may come down on it, as here), then levels and holds, its GCS failsafe lands and disarms it;
    the ground descends blind, then ends LINK_LOST within vehicle_lost_s, in one line."""
    f = _ardupilot_flight(GroundConfig(trajectory_duration_s=30.0, allow_set_guid_options=True))
    f.fly_until(Phase.TRAJECTORY, max_steps=40_000)
    for _ in range(2000):
        f.step()
    f.cut = True
    cut_at = f.wall
    for _ in range(25_000):
        f.step()
        if f.director.finished and not f.autopilot.armed:
            break
    d, ap, texts = f.director, f.autopilot, _texts(f.director)
    assert d.outcome is Outcome.LINK_LOST, texts
    assert any("vehicle lost: nothing heard" in t and "may still be ARMED" in t for t in texts), texts
    assert d.record.phases[-1][1] - cut_at <= d.config.vehicle_lost_s + 1.0
    assert not ap.armed and ap.landed


@pytest.mark.integration
def test_ardupilot_mode_taken_by_the_pilot_is_never_taken_back() -> None:
    """The pilot switches to ALT_HOLD in the trajectory: the ground's mode failsafe lands its own
    plan, never asks for GUIDED_NOGPS again, and, the vehicle refusing a disarm in the air, ends
    LEFT_ARMED (exit 10) with one line telling the operator."""
    config = GroundConfig(trajectory_duration_s=30.0, allow_set_guid_options=True, land_timeout_s=4.0,
                          disarm_timeout_s=6.0)
    f = _ardupilot_flight(config)
    f.fly_until(Phase.TRAJECTORY, max_steps=40_000)
    for _ in range(1000):
        f.step()
    f.from_vehicle(f.autopilot.handle(Received(SetMode(target_system=1, base_mode=1, custom_mode=ARDU_ALT_HOLD),
                                               250, 190, 0, 11, 2, False, None, b"")))
    sent_before = len(f.ground_sent)
    for _ in range(30_000):
        f.step()
        if f.director.finished:
            break
    d, texts = f.director, _texts(f.director)
    assert any(t.startswith("failsafe: mode") for t in texts), texts
    mode_requests = [m for m in f.ground_sent[sent_before:] if isinstance(m, CommandLong) and m.command == 176]
    assert mode_requests == [], mode_requests
    assert f.autopilot.mode[0] == ARDU_ALT_HOLD
    assert d.outcome is Outcome.LEFT_ARMED and int(d.outcome) == 10, texts[-5:]
    assert any("still ARMED" in t for t in texts if t.startswith("error")), texts[-5:]


def _fly_cli(*extra: str) -> tuple[int, dict[str, object], str]:
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json", "--no-log",
                          *extra], capture_output=True, text=True, timeout=300)
    return out.returncode, (json.loads(out.stdout) if out.stdout.strip() else {}), out.stderr


@pytest.mark.integration
def test_fly_sim_ardupilot_completes_case_1_within_1_cm() -> None:
    code, s, err = _fly_cli("--sim-autopilot", "ardupilot")
    assert code == 0, err[-2000:]
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms[0], rms[1]) <= 0.01, rms
    assert "GUID_OPTIONS set to 8 (confirmed)" in err


@pytest.mark.integration
def test_fly_sim_with_px4s_attitude_loop_completes_case_1_within_2_cm() -> None:
    code, s, err = _fly_cli("--sim-attitude-law", "px4")
    assert code == 0, err[-2000:]
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms[0], rms[1]) <= 0.02, rms
