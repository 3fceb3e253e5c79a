"""A flood of other systems' frames does not starve the flight, nor reach the log (#12.5).

A lockstep flight over UDP on 127.0.0.1 (unsigned, as ``fly --sim`` without a key) while
a second process (tests/intruder.py flood) sends the ground 20,000 frames/s of unsigned
STATUSTEXT and flight-controller HEARTBEATs from systems 42..45 and echoes of the
ground's own system 255. The intruder starts once the vehicle takes off (the ground has
identified it long before: with more than one vehicle on the link at preflight the ground
refuses to fly without ``vehicle_system_id``, see test_which_vehicle).
The flight must complete; the log must hold no frame, no status text and no HEARTBEAT of
another system, only the counts of what the codec dropped; the director still warns once
per system that another vehicle is on the link.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from link.transport import Transport, open_transport
from quadii.flightlog import read_log
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Outcome, Phase
from quadii.ground.flight_recorder import open_flight_recorder
from quadii.ground.runner import GroundRunner
from quadii.trajectory import named_trajectory

from .mavlink_harness import default_parts, fly, scenario, sim_thread

pytestmark = pytest.mark.integration

INTRUDER = Path(__file__).with_name("intruder.py")
FOREIGN = (42, 43, 44, 45)
#: telemetry_stale_s as in test_nobody_else_flies: ground and vehicle share this process
CONFIG = GroundConfig(trajectory_duration_s=6.0, telemetry_stale_s=1.0)


def test_a_flood_from_other_systems_neither_starves_the_flight_nor_reaches_the_log(tmp_path: Path) -> None:
    vehicle_t = open_transport("udpin:127.0.0.1:0")
    ground_t: Transport = open_transport(f"udpout:127.0.0.1:{vehicle_t.local_address[1]}")  # type: ignore[attr-defined]
    ground_port = ground_t.local_address[1]  # type: ignore[attr-defined]
    nominal, controller = default_parts()
    log_path = tmp_path / "flood.mcap"
    box: list[GroundRunner] = []
    intruder: list[subprocess.Popen[str]] = []

    def start_intruder(d: FlightDirector) -> None:
        if d.phase is Phase.TAKEOFF and not intruder:
            assert d.vehicle is not None
            p = subprocess.Popen([sys.executable, str(INTRUDER), "flood", str(ground_port), "60"],
                                 stdout=subprocess.PIPE, text=True)
            intruder.append(p)
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"

    def hook(runner: GroundRunner) -> None:
        runner.recorder = open_flight_recorder(str(log_path), runner.director, nominal, controller, "udpout")
        runner.on_tick = start_intruder
        box.append(runner)

    with sim_thread(vehicle_t, scenario("paper-case1-realistic")) as handle:
        try:
            outcome, director, events = fly(ground_t, config=CONFIG, trajectory=named_trajectory("paper-case1"),
                                            max_wall_s=60.0, runner_hook=hook)
        finally:
            box[0].recorder.close()  # type: ignore[union-attr]
            report = ""
            if intruder:
                intruder[0].terminate()
                report = intruder[0].communicate(timeout=5)[0]
    assert not handle.error, handle.error
    runner = box[0]

    # the flood happened, at the rate asked for, and the codec dropped it undecoded
    sent = int(report.split()[-1])
    assert sent > 20_000, report
    # the flight was not starved
    assert outcome is Outcome.COMPLETED, [e.text for e in events]
    assert director.record.failsafes == []
    # the user was told once per system
    warned = [e.text for e in events if "another vehicle" in e.text]
    assert sorted(warned) == sorted(f"another vehicle (system {s}) on the link: its frames are ignored"
                                    for s in FOREIGN), warned

    log = read_log(log_path, topics=["/mavlink/rx", "/vehicle/statustext", "/vehicle/heartbeat", "/ground/link"])
    rx_systems = {p["sysid"] for p in log.payloads("/mavlink/rx")}
    assert rx_systems == {1}, rx_systems
    assert all(p["sysid"] == 1 for p in log.payloads("/vehicle/statustext"))
    assert {p["sysid"] for p in log.payloads("/vehicle/heartbeat")} == {1}
    dropped = runner.codec.foreign_dropped
    assert set(FOREIGN) <= set(dropped) and sum(dropped.values()) > 0.5 * sent, (dropped, sent)
    link = list(log.payloads("/ground/link"))
    assert link[-1]["foreign_dropped"] > 0.3 * sent
    assert all(link[-1][f"foreign_dropped_sys{s}"] > 0 for s in (*FOREIGN, 255))
