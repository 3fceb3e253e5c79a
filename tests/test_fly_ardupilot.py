"""The ground's FlightDirector (profile ardupilot) flies case 1 against the simulated ArduPilot.

In process, over encoded MAVLink 2 (the harness of tests/test_fuzz_vehicle.py), with the
vehicle's GUID_OPTIONS bit 3 set beforehand, as the director will set it after reading it:
then SET_ATTITUDE_TARGET's thrust is thrust and the position law's collective flies. Mode
changes (GUIDED_NOGPS), arming, the trajectory, the landing and the disarm all go through
the ArduPilot personality.
"""

from __future__ import annotations

import math

import pytest

from link.transport import open_transport
from quadii.control.gains import load_controller_config
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome, Phase
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.trajectory import named_trajectory

from .mavlink_harness import fly, scenario, sim_thread, true_errors
from .test_fuzz_vehicle import CONFIGS, InProcessFlight

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("scenario", ["paper-case1", "paper-case1-realistic"])
def test_the_director_flies_case_1_on_the_ardupilot_sim(scenario: str) -> None:
    director = FlightDirector(GroundConfig(trajectory_duration_s=15.0),
                              load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml"),
                              load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml"),
                              named_trajectory("paper-case1"), profile="ardupilot")
    ap = SimAutopilot(SimulatedWorld(load_scenario(CONFIGS / "scenarios" / f"{scenario}.yaml")),
                      SimVehicleConfig(autopilot="ardupilot"))
    ap.params["GUID_OPTIONS"] = 8.0          # what the director sets once it has read GUID_OPTIONS
    InProcessFlight(director, ap).fly_until(Phase.DONE, max_steps=40_000)
    s = director.summary()
    assert s["outcome"] == "completed" and s["exit_code"] == 0 and s["failsafes"] == []
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms[0], rms[1]) <= 0.01, rms
    assert not ap.armed and ap.landed and ap.counters.failsafes == 0
    assert ap.counters.setpoints_rejected_total == 0


def test_lockstep_flight_over_udp_against_the_ardupilot_personality() -> None:
    """The runner's lockstep (answers matched to position frames) with the ArduPilot vehicle: the
    ground detects ArduPilot from the HEARTBEAT and flies case 1 realistic to the end."""
    vehicle_side = open_transport("udpin:127.0.0.1:0")
    port = vehicle_side.local_address[1]  # type: ignore[attr-defined]
    with sim_thread(vehicle_side, scenario("paper-case1-realistic"),
                    config=SimVehicleConfig(autopilot="ardupilot")) as handle:
        handle.autopilot.params["GUID_OPTIONS"] = 8.0      # before the ground connects: no target yet
        # this harness gives the vehicle no wall clock: lockstep's vehicle time runs faster than the
        # ground's 1 Hz (wall-clock) HEARTBEAT, which would look lost (quadii sim passes its wall clock)
        handle.autopilot.params["FS_GCS_ENABLE"] = 0.0
        outcome, director, events = fly(open_transport(f"udpout:127.0.0.1:{port}"),
                                        config=GroundConfig(trajectory_duration_s=20.0, telemetry_stale_s=1.0))
    assert not handle.error, handle.error
    assert outcome is Outcome.COMPLETED, (director.summary()["failsafes"], [e.text for e in events])
    assert director.profile is not None and director.profile.name == "ardupilot"
    assert not handle.autopilot.armed and handle.autopilot.landed and handle.autopilot.counters.failsafes == 0
    assert handle.runner.stats.lockstep_timeouts <= 1
    errors = true_errors(director, handle.world, 10.0)
    rms = [math.sqrt(sum(e[i] ** 2 for e in errors) / len(errors)) for i in range(3)]
    assert len(errors) > 500 and max(rms[0], rms[1]) <= 0.01, rms
