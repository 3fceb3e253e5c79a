"""Which vehicle the ground flies when more than one flight controller is on the link.

A shared radio network or a UDP port several simulators talk to can carry the HEARTBEATs of
two vehicles. With ``vehicle_system_id`` 0 (the default) the ground takes the first flight
controller it hears, and refuses to arm when it hears another: it could not say which one
it would fly. With ``vehicle_system_id`` N (``--vehicle-sysid N``) it waits for system N,
flies only it and ignores the others (told once as a warning). The loopback vehicle (system 1)
runs in a thread over real UDP on 127.0.0.1; the second vehicle's HEARTBEATs (real MAVLink 2
bytes from its own codec) are mixed into what the ground's transport receives.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.messages import Heartbeat
from link.transport import Transport, open_transport
from quadii.errors import ConfigError
from quadii.ground.config import GroundConfig, load_ground_config
from quadii.ground.flight import FlightDirector, Outcome
from quadii.trajectory import named_trajectory

from .mavlink_harness import fly, scenario, sim_thread

ROOT = Path(__file__).resolve().parents[1]
FAST = GroundConfig(trajectory_duration_s=1.0, heartbeat_timeout_s=5.0, mode_timeout_s=2.0,
                    command_timeout_s=0.3, command_tries=2)
#: a PX4 quadrotor's HEARTBEAT, disarmed, in POSCTL
PX4_HEARTBEAT = Heartbeat(type=2, autopilot=12, base_mode=1, custom_mode=3 << 16, system_status=3)


class SecondVehicleOnTheLink(Transport):
    """The ground's transport, plus a HEARTBEAT of system ``sysid`` every ``period_s`` (from the first read on)."""

    def __init__(self, inner: Transport, sysid: int, period_s: float = 0.25) -> None:
        super().__init__(f"{inner.description} + vehicle {sysid}")
        self.inner = inner
        self.codec = MavlinkCodec(sysid, 1)
        self.period_s = period_s
        self.next_at = 0.0
        self.sent = 0

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def _send(self, data: bytes) -> bool:
        self.inner.send(data)
        return True

    def _recv(self, timeout: float) -> bytes:
        now = time.monotonic()
        if now >= self.next_at:
            self.next_at = now + self.period_s
            self.sent += 1
            return self.codec.encode(PX4_HEARTBEAT)
        return self.inner.recv(timeout=min(timeout, max(0.0, self.next_at - now)))

    def _close(self) -> None:
        self.inner.close()


def _fly_with_second_vehicle(config: GroundConfig, other: int = 2) -> tuple[Outcome, FlightDirector, object,
                                                                           list[str]]:
    vehicle = open_transport("udpin:127.0.0.1:0")
    port = vehicle.local_address[1]  # type: ignore[attr-defined]
    ground = SecondVehicleOnTheLink(open_transport(f"udpout:127.0.0.1:{port}"), other)
    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        outcome, director, events = fly(ground, config=config, trajectory=named_trajectory("hover"))
    assert not handle.error, handle.error
    assert ground.sent >= 2
    return outcome, director, handle, [f"{e.kind}: {e.text}" for e in events]


@pytest.mark.integration
def test_a_second_vehicle_on_the_link_is_refused_before_arming() -> None:
    outcome, director, handle, events = _fly_with_second_vehicle(FAST)
    assert outcome is Outcome.PREFLIGHT_FAILED and int(outcome) == 5
    refusal = [e for e in events if "preflight failed" in e]
    assert refusal and "more than one vehicle" in refusal[0] and "vehicle_system_id" in refusal[0], events
    assert director.vehicle is not None and str(director.vehicle[0]) in refusal[0]
    assert sorted({director.vehicle[0], *director.other_vehicles}) == [1, 2]
    assert not handle.autopilot.armed                                   # type: ignore[attr-defined]
    assert director.summary()["other_vehicles"] in ([1], [2])


@pytest.mark.integration
def test_with_its_system_id_the_ground_flies_that_vehicle_and_ignores_the_other() -> None:
    outcome, director, handle, events = _fly_with_second_vehicle(replace(FAST, vehicle_system_id=1))
    assert outcome is Outcome.COMPLETED, events
    assert director.vehicle == (1, 1)
    assert director.other_vehicles.keys() == {2}
    assert director.stats.foreign_frames > 0                           # its heartbeats, ignored
    warned = [e for e in events if "another vehicle (system 2)" in e]
    assert len(warned) == 1 and warned[0].startswith("warning"), events
    assert director.summary()["other_vehicles"] == [2] and director.summary()["vehicle_system_id"] == 1
    assert not handle.autopilot.armed and handle.autopilot.world.state.position[2] == 0.0  # type: ignore[attr-defined]


@pytest.mark.integration
def test_a_configured_vehicle_that_is_not_there_is_a_clear_error() -> None:
    # 3 s: both simulated vehicles' 1 Hz HEARTBEATs heard before the wait ends, even when the
    # in-thread vehicle starts late on a busy machine (1 s once heard only the other one)
    outcome, director, handle, events = _fly_with_second_vehicle(
        replace(FAST, vehicle_system_id=7, heartbeat_timeout_s=3.0))
    assert outcome is Outcome.NO_VEHICLE and int(outcome) == 4
    text = "\n".join(events)
    assert "no HEARTBEAT from vehicle system 7" in text and "heard: 1, 2" in text, text
    assert director.vehicle is None
    assert not handle.autopilot.armed                                   # type: ignore[attr-defined]


@pytest.mark.parametrize(("line", "why"), [
    ("vehicle_system_id: 255", "not the ground's own"),
    ("vehicle_system_id: 256", "vehicle_system_id"),
    ("vehicle_system_id: -1", "vehicle_system_id"),
    ("vehicle_system_id: one", "vehicle_system_id"),
])
def test_a_bad_vehicle_system_id_in_the_config_names_the_key(tmp_path: Path, line: str, why: str) -> None:
    path = tmp_path / "ground.yaml"
    path.write_text(line + "\n")
    with pytest.raises(ConfigError, match=why):
        load_ground_config(path)


@pytest.mark.integration
def test_a_bad_vehicle_sysid_on_the_command_line_is_one_line_and_exit_2(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--connect", "udpout:127.0.0.1:9",
                          "--vehicle-sysid", "255", "--no-log"], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res
    assert "--vehicle-sysid 255" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_the_shipped_ground_config_flies_the_first_vehicle_heard() -> None:
    assert load_ground_config(ROOT / "configs" / "ground.yaml").vehicle_system_id == 0
    assert GroundConfig().vehicle_system_id == 0


@pytest.mark.integration
def test_fly_sim_with_a_vehicle_sysid_starts_the_simulated_vehicle_with_it() -> None:
    res = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--duration", "1",
                          "--vehicle-sysid", "42", "--no-log", "--json"], cwd=ROOT, capture_output=True, text=True,
                         timeout=180)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "completed" and summary["other_vehicles"] == []
    assert summary["vehicle_system_id"] == 42
    assert summary["telemetry_samples"] > 100
