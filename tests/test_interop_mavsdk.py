"""MAVSDK-Python (the gRPC wrapper that ships ``mavsdk_server``) flies ``quadii sim``.

The package is ``mavsdk-grpc`` (import name ``mavsdk_grpc``): the gRPC wrapper that was
published as ``mavsdk`` up to 3.x. PyPI's ``mavsdk>=4`` is a different, native binding.
The wheel ships a statically linked ``mavsdk_server`` (``mavsdk_grpc/bin/``), so nothing
is downloaded at run time.

The flight is the stock MAVSDK-Python offboard example's: connect, wait until
``health.is_global_position_ok and health.is_home_position_ok`` (the sim publishes
GLOBAL_POSITION_INT, GPS_RAW_INT and SYS_STATUS's GPS bit from its home), read one local and
global position, the GPS fix, the home and an attitude sample, arm, stream
``offboard.set_attitude`` (level, current heading, thrust above hover), ``offboard.start()``,
climb, back to hover thrust, ``offboard.stop()`` (MAVSDK switches to HOLD), ``action.land()``,
touchdown, disarm (or the sim's own disarm 1 s after touchdown). The sim runs in real time
(MAVSDK paces its setpoints on the wall clock, 20 Hz) as a child process on the loopback.
"""

from __future__ import annotations

import asyncio
import math
import socket
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any, TypeVar

import pytest

from link.messages import CommandAck, CommandLong, MavCmd, MavResult, Message, Received, SetAttitudeTarget
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot
from quadii.simvehicle.reports import HOME_LAT_LON_ALT

from .conftest import SCENARIOS
from .interop_helpers import LOOPBACK, OutputWatcher, child, free_port, require_module, sim_argv, sim_env, sim_summary

T = TypeVar("T")

SCENARIO = SCENARIOS / "paper-case1.yaml"          # the sim's default scenario
CLIMB_THRUST = 0.6                                 # normalized; hover is about 0.476 (README)
FLIGHT_TIMEOUT_S = 60.0


# --------------------------------------------------------------------------- the MAVSDK flight
async def first(stream: AsyncIterator[T], what: str, timeout: float,
                accept: Callable[[T], bool] = lambda _: True) -> T:
    """The first value of a MAVSDK subscription that ``accept`` takes, within ``timeout`` s."""
    last: list[T] = []

    async def scan() -> T:
        async for value in stream:
            last[:] = [value]
            if accept(value):
                return value
        raise AssertionError(f"{what}: the subscription ended")

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        seen = str(last[0]) if last else "none"      # MAVSDK's types have __str__, not __repr__
        raise AssertionError(f"{what}: not within {timeout:g} s (last value: {seen})") from None
    finally:
        aclose = getattr(stream, "aclose", None)
        if aclose is not None:
            await aclose()


def hover_thrust() -> float:
    """The nominal hover thrust of the sim's vehicle, normalized (0.476 with Table 1)."""
    nominal = load_scenario(SCENARIO).nominal
    return float(nominal.thrust_to_normalized(nominal.hover_collective))


async def fly(drone: Any, mavsdk: Any, log: list[str]) -> None:
    """The flight of the module docstring; ``log`` collects what happened (for a failure message)."""
    from mavsdk_grpc.offboard import Attitude
    from mavsdk_grpc.telemetry import FixType, FlightMode

    hover = hover_thrust()
    assert 0.4 < hover < CLIMB_THRUST
    t0 = time.monotonic()

    def note(text: str) -> None:
        log.append(f"{time.monotonic() - t0:6.2f} s  {text}")

    tel = drone.telemetry
    await first(drone.core.connection_state(), "connection", 15.0, lambda s: bool(s.is_connected))
    note("connected")

    pv = await first(tel.position_velocity_ned(), "position_velocity_ned", 5.0)
    note(f"position {pv.position}")
    p, v = pv.position, pv.velocity
    assert all(math.isfinite(x) for x in (p.north_m, p.east_m, p.down_m, v.north_m_s, v.east_m_s, v.down_m_s))
    assert abs(p.north_m) < 0.05 and abs(p.east_m) < 0.05 and abs(p.down_m) < 0.05, "on the ground at the origin"
    assert abs(v.down_m_s) < 0.05

    euler = await first(tel.attitude_euler(), "attitude_euler", 5.0)
    quat = await first(tel.attitude_quaternion(), "attitude_quaternion", 5.0)
    note(f"attitude {euler} / {quat}")
    assert abs(euler.roll_deg) < 2.0 and abs(euler.pitch_deg) < 2.0, "level on the ground"
    assert -180.0 <= euler.yaw_deg <= 360.0
    norm = math.sqrt(quat.w ** 2 + quat.x ** 2 + quat.y ** 2 + quat.z ** 2)
    assert abs(norm - 1.0) < 1e-3
    # the quaternion (FRD -> NED) and the Euler angles are the same attitude
    yaw_q = math.degrees(math.atan2(2.0 * (quat.w * quat.z + quat.x * quat.y),
                                    1.0 - 2.0 * (quat.y ** 2 + quat.z ** 2)))
    assert abs(math.remainder(yaw_q - euler.yaw_deg, 360.0)) < 1.0
    yaw = euler.yaw_deg

    mode, armed, in_air = await asyncio.gather(first(tel.flight_mode(), "flight_mode", 5.0),
                                               first(tel.armed(), "armed", 5.0),
                                               first(tel.in_air(), "in_air", 5.0))
    assert (mode, armed, in_air) == (FlightMode.POSCTL, False, False)
    # the stock offboard example's wait: a global position (SYS_STATUS's GPS bit) and a home
    health = await first(tel.health(), "global and home position ok", 10.0,
                         lambda h: bool(h.is_global_position_ok and h.is_home_position_ok))
    note(f"health {health}")
    assert health.is_armable and health.is_local_position_ok
    # GLOBAL_POSITION_INT (what QGroundControl's map needs) at the sim's home, on the ground
    where = await first(tel.position(), "position (GLOBAL_POSITION_INT)", 5.0)
    note(f"global position {where}")
    lat, lon, alt = HOME_LAT_LON_ALT
    assert abs(where.latitude_deg - lat) < 1e-6 and abs(where.longitude_deg - lon) < 1e-6
    assert abs(where.absolute_altitude_m - alt) < 0.05 and abs(where.relative_altitude_m) < 0.05
    gps = await first(tel.gps_info(), "gps_info (GPS_RAW_INT)", 5.0)
    assert gps.fix_type == FixType.FIX_3D and gps.num_satellites >= 8, str(gps)
    home = await first(tel.home(), "home (HOME_POSITION)", 5.0)
    assert abs(home.latitude_deg - lat) < 1e-6 and abs(home.longitude_deg - lon) < 1e-6

    await drone.action.arm()
    await first(tel.armed(), "armed after arm()", 5.0, lambda a: a is True)
    note("armed")

    # the setpoint must stream before the switch (PX4 and the sim want >= 2 Hz for more than 1 s)
    await drone.offboard.set_attitude(Attitude(0.0, 0.0, yaw, CLIMB_THRUST))
    await asyncio.sleep(1.3)
    await drone.offboard.start()
    note("offboard started")
    airborne = asyncio.ensure_future(first(tel.in_air(), "in_air in flight", 5.0, lambda a: a is True))
    await first(tel.flight_mode(), "OFFBOARD in HEARTBEAT", 5.0, lambda m: m == FlightMode.OFFBOARD)

    climbed = await first(tel.position_velocity_ned(), "climb to 0.3 m", 5.0,
                          lambda s: s.position.down_m < -0.3)
    await drone.offboard.set_attitude(Attitude(0.0, 0.0, yaw, hover))   # stop accelerating
    note(f"climbed: {climbed.position}, {climbed.velocity}")
    assert climbed.velocity.down_m_s < 0.0, "going up"
    assert abs(climbed.position.north_m) < 0.2 and abs(climbed.position.east_m) < 0.2, "a vertical climb"
    euler = await first(tel.attitude_euler(), "attitude in the climb", 2.0)
    assert abs(euler.roll_deg) < 5.0 and abs(euler.pitch_deg) < 5.0
    assert abs(math.remainder(euler.yaw_deg - yaw, 360.0)) < 5.0, "heading held"
    await airborne
    # at hover thrust the climb goes on at about the same speed
    await asyncio.sleep(0.5)
    cruise = await first(tel.position_velocity_ned(), "position at hover thrust", 2.0)
    note(f"at hover thrust: {cruise.position}, {cruise.velocity}")
    assert cruise.position.down_m < climbed.position.down_m - 0.3
    assert abs(cruise.velocity.down_m_s - climbed.velocity.down_m_s) < 0.4, "no acceleration at hover thrust"

    await drone.offboard.stop()                      # MAVSDK: stop the stream, switch to HOLD
    note("offboard stopped")
    landing = asyncio.ensure_future(
        first(tel.flight_mode(), "LAND in HEARTBEAT", 5.0, lambda m: m == FlightMode.LAND))
    await drone.action.land()
    note("land")
    await first(tel.in_air(), "touchdown", 20.0, lambda a: a is False)
    note("on the ground")
    await landing
    try:
        await drone.action.disarm()
        note("disarmed by MAVSDK")
    except mavsdk.action.ActionError as err:          # the sim may have disarmed itself already
        note(f"disarm(): {err}")
    await first(tel.armed(), "disarmed", 5.0, lambda a: a is False)
    note("disarmed")


async def run_flight(grpc_port: int, mavsdk: Any, log: list[str]) -> None:
    drone = mavsdk.System(mavsdk_server_address=LOOPBACK, port=grpc_port)
    await asyncio.wait_for(drone.connect(), 15.0)
    await fly(drone, mavsdk, log)


def mavsdk_server_binary(mavsdk: Any) -> Path:
    binary = Path(mavsdk.__file__).parent / "bin" / "mavsdk_server"
    if not binary.is_file():
        pytest.skip(f"{binary} is missing: the mavsdk-grpc wheel ships no mavsdk_server for this platform")
    return binary


@pytest.mark.integration
def test_mavsdk_flies_the_sim_in_offboard_attitude(tmp_path: Path) -> None:
    mavsdk = require_module("mavsdk_grpc", "MAVSDK-Python (gRPC) is a test dependency")
    server = mavsdk_server_binary(mavsdk)
    udp_port = free_port(socket.SOCK_DGRAM)
    log: list[str] = []
    server_out: OutputWatcher | None = None
    sim_out: OutputWatcher | None = None
    try:
        # mavsdk_server listens for the vehicle; its gRPC server (port 0: a free one) starts
        # only once the vehicle is discovered, and says where.
        with child([str(server), "-p", "0", f"udpin://{LOOPBACK}:{udp_port}"], "mavsdk_server",
                   cwd=tmp_path, interrupt=False) as (_, server_out), \
             child(sim_argv(f"udpout:{LOOPBACK}:{udp_port}", speed=1.0), "quadii sim",
                   env=sim_env()) as (sim, sim_out):
            m = server_out.wait_for(r"Server set to listen on [\d.]+:(\d+)", 20.0)
            grpc_port = int(m.group(1))
            asyncio.run(asyncio.wait_for(run_flight(grpc_port, mavsdk, log), FLIGHT_TIMEOUT_S))
            assert sim.poll() is None, "the sim kept running"
    except Exception as err:
        details = "\n".join(log)
        if server_out is not None:
            details += "\n--- mavsdk_server:\n" + server_out.text[-3000:]
        if sim_out is not None:
            details += "\n--- quadii sim:\n" + sim_out.text[-3000:]
        raise AssertionError(f"{err}\n--- flight:\n{details}") from err
    assert sim_out is not None
    accepted, rejected, failsafes = sim_summary(sim_out)
    # MAVSDK's SET_ATTITUDE_TARGET (mask 7, 20 Hz) is well formed for the sim, every time
    assert accepted > 20, sim_out.text
    assert rejected == 0, sim_out.text
    assert failsafes == 0, sim_out.text


# --------------------------------------------------------------------------- without MAVSDK
def _rx(message: Message, msg_id: int) -> Received:
    return Received(message=message, sysid=245, compid=190, seq=0, msg_id=msg_id, mavlink_version=2,
                    signed=False, link_id=None, raw=b"")


def _command(ap: SimAutopilot, command: int, *params: float) -> int:
    """COMMAND_LONG to the sim (unused parameters 0); returns the result of its one COMMAND_ACK."""
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    out = ap.handle(_rx(CommandLong(target_system=1, target_component=1, command=command, param1=p[0],
                                    param2=p[1], param3=p[2], param4=p[3], param5=p[4], param6=p[5],
                                    param7=p[6]), 76))
    acks = [m for m in out if isinstance(m, CommandAck) and m.command == command]
    assert len(acks) == 1, out
    return acks[0].result


def test_sim_descends_gently_when_mavsdk_offboard_stop_switches_to_hold() -> None:
    """``offboard.stop()`` is DO_SET_MODE AUTO.LOITER (HOLD) in the air: the sim descends at
    MPC_LAND_SPEED from the current thrust and heading (it used to fall at 2 m/s and turn to
    yaw 0: its descent loop was seeded only on the way into AUTO.LAND)."""
    world = SimulatedWorld(load_scenario(SCENARIO))
    ap = SimAutopilot(world)
    q = quat_from_euler(0.0, 0.0, 0.5 * math.pi)        # turn north in the climb (ENU yaw)
    per_setpoint = round(0.05 / world.dt)             # MAVSDK's 20 Hz

    def yaw() -> float:
        return euler_from_quat(world.state.attitude)[2]

    def run(seconds: float, until: Callable[[], bool] = lambda: False) -> None:
        for _ in range(round(seconds / world.dt)):
            if world.steps % per_setpoint == 0:
                ap.handle(_rx(SetAttitudeTarget(t=world.t, target_system=1, target_component=1, attitude=q,
                                                thrust=CLIMB_THRUST, type_mask=7), 82))
            ap.tick()
            if until():
                return

    def turned_and_climbed() -> bool:
        return world.state.position[2] > 1.0 and yaw() > math.radians(60.0) and \
            abs(world.state.body_rates[2]) < 0.2

    assert _command(ap, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
    run(1.2)                      # PX4 wants setpoints for more than 1 s before OFFBOARD
    assert _command(ap, MavCmd.DO_SET_MODE, 1.0, 6.0) == MavResult.ACCEPTED
    run(5.0, until=turned_and_climbed)
    assert turned_and_climbed()
    assert _command(ap, MavCmd.DO_SET_MODE, 1.0, 4.0, 3.0) == MavResult.ACCEPTED    # HOLD, no more setpoints
    assert ap.mode_name() == "AUTO.LOITER"
    yaw_hold = yaw()

    fastest_down = worst_yaw = 0.0
    for _ in range(round(15.0 / world.dt)):
        ap.tick()
        fastest_down = max(fastest_down, -world.state.velocity[2])
        worst_yaw = max(worst_yaw, abs(math.remainder(yaw() - yaw_hold, math.tau)))
        if not ap.armed:
            break
    assert not ap.armed, "touched down and disarmed itself"
    assert ap.counters.failsafes == 0
    land_speed = ap.params["MPC_LAND_SPEED"]
    assert fastest_down < 2.0 * land_speed, f"descent at {fastest_down:.2f} m/s (MPC_LAND_SPEED {land_speed})"
    assert worst_yaw < math.radians(5.0), f"heading moved {math.degrees(worst_yaw):.1f} deg"
