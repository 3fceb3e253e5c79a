"""Ground station and a minimal PX4-like vehicle talking through the link layer only.

No sockets, no threads, simulated time: this is the shape the loopback simulator and
``quadii fly`` runners take (ground sysid 255 / compid 190, vehicle 1 / 1).
"""

from __future__ import annotations

import math

from link.codec import MavlinkCodec
from link.heartbeat import HeartbeatSupervisor, PeerEventKind, is_gcs_heartbeat
from link.messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    LocalPosition,
    MavAutopilot,
    MavCmd,
    MavModeFlag,
    MavResult,
    MavState,
    MavType,
    Message,
    SetAttitudeTarget,
    StatusText,
)
from link.modes import ChangeStatus, ModeChanger, QuadiiProfile, px4_custom_mode
from link.setpoints import SetpointStreamer
from link.statustext import StatusTextAssembler
from link.timesync import TimeSync
from quadii.rotation import quat_from_euler
from quadii.types import AttitudeThrustSetpoint

BOOT_OFFSET = 1000.0  # the vehicle's clock reads ground time + 1000 s


class FakeVehicle:
    """Just enough PX4 behaviour: OFFBOARD only after >1 s of setpoints, then arm."""

    def __init__(self) -> None:
        self.codec = MavlinkCodec(1, 1)
        self.custom_mode = px4_custom_mode(3)  # POSCTL
        self.armed = False
        self.hb = HeartbeatSupervisor(self._heartbeat(), accept=is_gcs_heartbeat)
        self.timesync = TimeSync(own_sysid=1, send_requests=False)
        self.first_setpoint: float | None = None
        self.last_setpoint: SetAttitudeTarget | None = None
        self.next_telemetry = 0.0

    def _heartbeat(self) -> Heartbeat:
        base = MavModeFlag.CUSTOM_MODE_ENABLED | (MavModeFlag.SAFETY_ARMED if self.armed else 0)
        return Heartbeat(
            type=int(MavType.QUADROTOR),
            autopilot=int(MavAutopilot.PX4),
            base_mode=int(base),
            custom_mode=self.custom_mode,
            system_status=int(MavState.ACTIVE if self.armed else MavState.STANDBY),
        )

    def step(self, data: bytes, now: float) -> bytes:
        clock = now + BOOT_OFFSET
        out: list[Message] = []
        for rx in self.codec.feed(data):
            self.hb.on_message(rx, now)
            out += self.timesync.on_message(rx, clock)
            m = rx.message
            if isinstance(m, SetAttitudeTarget):
                self.first_setpoint = self.first_setpoint or now
                self.last_setpoint = m
            elif isinstance(m, CommandLong):
                out += self._command(m, rx.sysid, rx.compid, now)
        self.hb.own = self._heartbeat()
        out += self.hb.poll(now)
        if now >= self.next_telemetry:
            self.next_telemetry += 0.02
            out.append(LocalPosition(t=clock, position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)))
        return self.codec.encode_all(out)

    def _command(self, c: CommandLong, sysid: int, compid: int, now: float) -> list[Message]:
        result = MavResult.UNSUPPORTED
        text: list[Message] = []
        if c.command == MavCmd.DO_SET_MODE:
            streaming = self.first_setpoint is not None and now - self.first_setpoint > 1.0
            if int(c.param2) == 6 and not streaming:
                result = MavResult.TEMPORARILY_REJECTED
                text.append(StatusText(4, "Switching to Offboard rejected: no setpoints"))
            else:
                self.custom_mode = px4_custom_mode(int(c.param2), int(c.param3))
                result = MavResult.ACCEPTED
        elif c.command == MavCmd.COMPONENT_ARM_DISARM:
            self.armed = c.param1 == 1.0
            result = MavResult.ACCEPTED
        ack = CommandAck(
            command=c.command, result=result, target_system=sysid, target_component=compid
        )
        return [ack, *text]


def test_ground_finds_vehicle_goes_offboard_and_arms() -> None:
    vehicle = FakeVehicle()
    codec = MavlinkCodec(255, 190)
    hb = HeartbeatSupervisor(own_sysid=255)
    streamer = SetpointStreamer(50.0)
    modes = ModeChanger(QuadiiProfile(), 1, 1, own_system=255, own_component=190)
    timesync = TimeSync(own_sysid=255)
    texts = StatusTextAssembler()
    q = quat_from_euler(0.0, 0.0, math.pi / 2)  # nose north, in ENU
    results = []
    log: list[str] = []
    early_try_done = False
    downlink = b""
    t_vehicle = None
    for k in range(0, 8000):
        now = k * 0.001
        out: list[Message] = []
        for rx in codec.feed(downlink):
            hb.on_message(rx, now)
            modes.on_message(rx, now)
            out += timesync.on_message(rx, now)
            log += [e.line for e in texts.on_message(rx)]
            if isinstance(rx.message, LocalPosition):
                t_vehicle = rx.message.t
        out += hb.poll(now)
        out += timesync.poll(now)
        if hb.connected and streamer.poll(now):
            sp = AttitudeThrustSetpoint(
                t=t_vehicle or 0.0,
                attitude=q,
                body_rates=(0.0, 0.0, 0.1),
                thrust=0.48,
                collective=0.0,
            )
            out.append(SetAttitudeTarget.from_setpoint(sp, 1, 1))
        if hb.connected and not early_try_done and not modes.busy:
            modes.request_offboard(now)  # too early: PX4 refuses
            early_try_done = True
        elif early_try_done and not modes.busy and streamer.ready_for_offboard(now):
            if modes.current_mode() != "OFFBOARD":
                modes.request_offboard(now)
            elif not modes.last_heartbeat or not modes.last_heartbeat.armed:
                modes.request_arm(now)
        out += modes.poll(now)
        results += modes.results()
        uplink = codec.encode_all(out)
        downlink = vehicle.step(uplink, now)
    assert [e.kind for e in hb.events()] == [PeerEventKind.FOUND]
    assert [(r.what, r.status) for r in results] == [
        ("mode OFFBOARD", ChangeStatus.REJECTED),
        ("mode OFFBOARD", ChangeStatus.CONFIRMED),
        ("arm", ChangeStatus.CONFIRMED),
    ]
    assert any("Offboard rejected" in line for line in log)
    assert vehicle.armed and vehicle.hb.peer == (255, 190)
    sp_rx = vehicle.last_setpoint
    assert sp_rx is not None and abs(sp_rx.thrust - 0.48) < 1e-6  # float32 on the wire
    assert abs(abs(sum(a * b for a, b in zip(sp_rx.attitude, q, strict=True))) - 1.0) < 1e-6
    assert timesync.offset_ns is not None
    assert abs(timesync.offset_ns - BOOT_OFFSET * 1e9) < 2e6  # within the 1 ms step
    assert codec.counters.frames_dropped == 0 and vehicle.codec.counters.frames_dropped == 0
    assert codec.counters.crc_errors == 0
