"""The ground stack flies the loopback vehicle over real MAVLink bytes, in lockstep.

UDP on 127.0.0.1 and a real pseudo-terminal pair for serial; the tracking error
matches the in-process closed loop of the same scenario within 20 %.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from link.transport import SerialTransport, open_transport
from quadii.ground.config import GroundConfig
from quadii.ground.flight import Outcome, Phase
from quadii.sim.closed_loop import ClosedLoopSim

from .mavlink_harness import FdTransport, fly, scenario, sim_thread, true_errors

pytestmark = pytest.mark.integration

TRAJECTORY_S = 40.0
SCORE_AFTER_S = 10.0
#: the ground and the vehicle share this process (the vehicle in a thread): a pause of a few
#: hundred ms from the machine's load is not a link fault here (seen once: the 0.3 s stale-telemetry
#: failsafe in a lockstep pty flight with a dozen other processes on the 2 cpus); this test is about
#: the tracking error, the stale failsafe has its own tests (test_fly_safety, the degradation matrix)
CONFIG = GroundConfig(trajectory_duration_s=TRAJECTORY_S, telemetry_stale_s=1.0)


def _rms(errors: list[tuple[float, ...]]) -> np.ndarray:
    return np.sqrt(np.mean(np.array(errors) ** 2, axis=0))


@pytest.fixture(scope="module")
def in_process_rms() -> np.ndarray:
    """In-process closed loop, realistic case 1, scored over the same window length."""
    r = ClosedLoopSim(scenario("paper-case1-realistic", duration_s=TRAJECTORY_S)).run()
    return np.array(r.rms_error_m)


def _check_flight(outcome: Outcome, director, handle, in_process_rms: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    assert not handle.error, handle.error
    assert outcome is Outcome.COMPLETED, [e.text for e in director.events]
    phases = [p for p, _, _ in director.record.phases]
    for phase in ("connect", "preflight", "stream", "arm", "offboard", "takeoff", "trajectory", "land",
                  "disarm", "done"):
        assert phase in phases
    assert director.phase is Phase.DONE
    assert not handle.autopilot.armed and handle.autopilot.landed
    assert handle.autopilot.counters.setpoints_rejected_total == 0
    assert handle.runner.stats.lockstep_timeouts <= 1      # the one after the ground hung up
    rms = _rms(true_errors(director, handle.world, SCORE_AFTER_S))
    # the same tracking as in-process, within 20 % per axis (true position minus reference)
    assert np.all(rms <= 1.2 * in_process_rms + 1e-4), (rms, in_process_rms)
    assert np.all(rms <= 0.01)


def test_lockstep_flight_over_udp(in_process_rms: np.ndarray) -> None:
    vehicle_side = open_transport("udpin:127.0.0.1:0")
    port = vehicle_side.local_address[1]  # type: ignore[attr-defined]
    with sim_thread(vehicle_side, scenario("paper-case1-realistic")) as handle:
        outcome, director, _ = fly(open_transport(f"udpout:127.0.0.1:{port}"),
                                   config=CONFIG)
    _check_flight(outcome, director, handle, in_process_rms)
    assert math.isfinite(float(director.summary()["mb_estimate"]))  # type: ignore[arg-type]
    # nothing kept per sample after the preflight's rate window (the soak benchmark found the
    # arrival times kept for the whole flight: +5 MB per 30 min of lockstep flight)
    cfg = director.config
    assert 0 < len(director._rate_window) <= 1.5 * cfg.telemetry_hz * cfg.preflight_window_s


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
@pytest.mark.alone          # its tracking is compared with the in-process loop's within 20 % per axis
def test_lockstep_flight_over_a_pseudo_terminal(in_process_rms: np.ndarray) -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    ground = SerialTransport(path, 921600)      # the real serial code path on the pty's slave side
    os.close(slave)
    with sim_thread(FdTransport(master), scenario("paper-case1-realistic")) as handle:
        outcome, director, _ = fly(ground, config=CONFIG,
                                   baud=921600)
    _check_flight(outcome, director, handle, in_process_rms)
