"""Plain pymavlink (its generated ardupilotmega codec, a UDP socket) against ``quadii sim --autopilot ardupilot``.

What an ArduPilot ground script sees: HEARTBEAT autopilot ARDUPILOTMEGA with Copter modes
(pymavlink's own COPTER_MODE names), GUIDED_NOGPS after DO_SET_MODE(1, 20), arming with
"Arming motors"; SET_ATTITUDE_TARGET thrust 0.5 keeps the vehicle on the ground, 0.75 climbs
at a bounded rate (about (0.75 - 0.5) * 2 * WPNAV_SPEED_UP = 1.25 m/s) while GUID_OPTIONS
bit 3 is clear, and once PARAM_SET has set the bit (confirmed by the PARAM_VALUE echo) 0.75
is thrust: the vehicle accelerates past any climb-rate bound.

Real time on the loopback, with generous bounds (a busy machine delays frames, not physics).
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from .interop_helpers import LOOPBACK, OutputWatcher, child, free_port, sim_argv, sim_env

pytestmark = pytest.mark.integration

ardupilotmega: Any = pytest.importorskip("pymavlink.dialects.v20.ardupilotmega")


class PymavlinkGround:
    """A ground station in ~40 lines of plain pymavlink: one socket, a receive thread."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, port))
        self.sock.settimeout(0.2)
        self.mav = ardupilotmega.MAVLink(None, srcSystem=255, srcComponent=190)
        self.tx = ardupilotmega.MAVLink(None, srcSystem=255, srcComponent=190)
        self.peer: tuple[str, int] | None = None
        self.messages: list[Any] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            self.peer = addr
            msgs = self.mav.parse_buffer(data) or []
            with self._lock:
                self.messages += [m for m in msgs if m.get_srcSystem() == 1]

    def send(self, msg: Any) -> None:
        assert self.peer is not None, "no frame from the vehicle yet"
        self.sock.sendto(msg.pack(self.tx), self.peer)
        self.tx.seq = (self.tx.seq + 1) % 256

    def wait(self, what: str, test: Callable[[Any], bool], timeout: float, after: int = 0) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                for m in self.messages[after:]:
                    if test(m):
                        return m
            time.sleep(0.02)
        raise AssertionError(f"no {what} within {timeout:g} s")

    def mark(self) -> int:
        with self._lock:
            return len(self.messages)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def _stream(ground: PymavlinkGround, thrust: float, seconds: float, sample: Callable[[], None] | None = None) -> float:
    """SET_ATTITUDE_TARGET (level, mask 7) at 50 Hz and our HEARTBEAT at 1 Hz for ``seconds``;
    returns when (monotonic s) the last HEARTBEAT went out."""
    end = time.monotonic() + seconds
    next_hb = 0.0
    last_hb = 0.0
    while (now := time.monotonic()) < end:
        if now >= next_hb:
            ground.send(ardupilotmega.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            next_hb = now + 1.0
            last_hb = now
        ground.send(ardupilotmega.MAVLink_set_attitude_target_message(
            0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust))
        if sample is not None:
            sample()
        time.sleep(0.02)
    return last_hb


def _climb_rates(ground: PymavlinkGround, after: int) -> list[tuple[float, float]]:
    """(vehicle time s, climb rate m/s up) of the LOCAL_POSITION_NED frames since ``after``."""
    with ground._lock:
        return [(m.time_boot_ms / 1000.0, -m.vz) for m in ground.messages[after:]
                if m.get_type() == "LOCAL_POSITION_NED"]


def test_plain_pymavlink_flies_the_ardupilot_sim() -> None:
    port = free_port(socket.SOCK_DGRAM)
    ground = PymavlinkGround(port)
    sim_out: OutputWatcher | None = None
    try:
        argv = sim_argv(f"udpout:{LOOPBACK}:{port}", extra=["--autopilot", "ardupilot"])
        with child(argv, "quadii sim", env=sim_env()) as (sim, sim_out):
            hb = ground.wait("HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT", 20.0)
            assert hb.autopilot == ardupilotmega.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == 2
            assert ardupilotmega.enums["COPTER_MODE"][hb.custom_mode].name == "COPTER_MODE_STABILIZE"
            assert hb.base_mode & ardupilotmega.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

            mark = ground.mark()
            ground.send(ardupilotmega.MAVLink_command_long_message(1, 1, 176, 0, 1, 20, 0, 0, 0, 0, 0))
            ack = ground.wait("COMMAND_ACK", lambda m: m.get_type() == "COMMAND_ACK" and m.command == 176, 5.0, mark)
            assert ack.result == ardupilotmega.MAV_RESULT_ACCEPTED
            hb = ground.wait("GUIDED_NOGPS", lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 20, 5.0, mark)
            assert ardupilotmega.enums["COPTER_MODE"][hb.custom_mode].name == "COPTER_MODE_GUIDED_NOGPS"

            mark = ground.mark()
            ground.send(ardupilotmega.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            ack = ground.wait("arm ACK", lambda m: m.get_type() == "COMMAND_ACK" and m.command == 400, 5.0, mark)
            assert ack.result == ardupilotmega.MAV_RESULT_ACCEPTED
            ground.wait("Arming motors", lambda m: m.get_type() == "STATUSTEXT" and m.text == "Arming motors",
                        5.0, mark)
            ground.wait("armed HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT"
                        and m.base_mode & ardupilotmega.MAV_MODE_FLAG_SAFETY_ARMED, 5.0, mark)

            # thrust 0.5 = hold altitude: on the ground it stays there
            mark = ground.mark()
            _stream(ground, 0.5, 3.0)
            with ground._lock:
                heights = [-m.z for m in ground.messages[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
            assert len(heights) > 100 and max(heights) < 0.01

            # thrust 0.75, GUID_OPTIONS bit 3 clear: a climb rate of about 1.25 m/s, not 0.75 of full thrust
            mark = ground.mark()
            _stream(ground, 0.75, 3.0)
            rates = _climb_rates(ground, mark)
            t0 = rates[0][0]
            steady = [v for t, v in rates if t - t0 > 1.0]
            assert len(steady) > 50, rates[-5:]
            assert min(steady) > 1.0 and max(steady) < 1.6, (min(steady), max(steady))

            # GUID_OPTIONS bit 3 by PARAM_SET, confirmed by the PARAM_VALUE echo
            mark = ground.mark()
            ground.send(ardupilotmega.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0,
                                                                ardupilotmega.MAV_PARAM_TYPE_INT32))
            echo = ground.wait("PARAM_VALUE", lambda m: m.get_type() == "PARAM_VALUE"
                               and m.param_id == "GUID_OPTIONS", 5.0, mark)
            assert echo.param_value == 8.0

            # now 0.75 is thrust: about 5.6 m/s^2 up, past any climb-rate bound (WPNAV_SPEED_UP 2.5 m/s)
            mark = ground.mark()
            _stream(ground, 0.75, 1.5)
            rates = _climb_rates(ground, mark)
            assert max(v for _, v in rates) > 3.0, rates[-5:]
            assert sim.poll() is None
    except Exception as err:
        raise AssertionError(f"{err}\n--- quadii sim:\n{sim_out.text[-3000:] if sim_out else ''}") from err
    finally:
        ground.close()


def test_a_ground_gone_silent_gets_the_hold_then_the_gcs_failsafe_landing() -> None:
    """The ground arms, climbs, then stops sending anything: GUID_TIMEOUT (3 s) levels and holds,
    then FS_GCS_TIMEOUT (5 s of no ground HEARTBEAT, on the sim's wall clock) lands and disarms."""
    port = free_port(socket.SOCK_DGRAM)
    ground = PymavlinkGround(port)
    sim_out: OutputWatcher | None = None
    try:
        argv = sim_argv(f"udpout:{LOOPBACK}:{port}", extra=["--autopilot", "ardupilot"])
        with child(argv, "quadii sim", env=sim_env()) as (sim, sim_out):
            ground.wait("HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT", 20.0)
            ground.send(ardupilotmega.MAVLink_command_long_message(1, 1, 176, 0, 1, 20, 0, 0, 0, 0, 0))
            ground.send(ardupilotmega.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            _stream(ground, 0.75, 1.5)                  # climb about 1.5 m
            last_hb = _stream(ground, 0.5, 1.0)         # and hold
            mark = ground.mark()
            land = ground.wait("LAND", lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 9, 15.0, mark)
            assert land.system_status == ardupilotmega.MAV_STATE_CRITICAL
            took = time.monotonic() - last_hb
            assert 4.9 < took < 8.0, took                # FS_GCS_TIMEOUT 5 s after our last HEARTBEAT
            with ground._lock:
                before_land = [m for m in ground.messages[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
            held = [-m.z for m in before_land if m.time_boot_ms / 1000.0 > before_land[0].time_boot_ms / 1000.0 + 3.5]
            assert held and max(held) - min(held) < 0.2 and min(held) > 0.8     # levelled and held up there
            ground.wait("GCS Failsafe", lambda m: m.get_type() == "STATUSTEXT" and m.text == "GCS Failsafe",
                        1.0, mark)
            ground.wait("disarmed", lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 9
                        and not m.base_mode & ardupilotmega.MAV_MODE_FLAG_SAFETY_ARMED, 15.0, mark)
            assert sim.poll() is None
    except Exception as err:
        raise AssertionError(f"{err}\n--- quadii sim:\n{sim_out.text[-3000:] if sim_out else ''}") from err
    finally:
        ground.close()
