"""A scripted PX4-like vehicle for director tests: not quadii's simulator, a third party's behaviour.

It sits on the ground (or holds a scripted position), answers what a PX4 answers (HEARTBEAT with
autopilot 12, ACKs, TIMESYNC, telemetry streams) and can be told to misbehave the way a real
vehicle may: ``never_offboard`` ACKs DO_SET_MODE(OFFBOARD) as ACCEPTED and never shows it (PX4
does this with a wrongly encoded mode). It records every command it receives.

Sans-I/O: :meth:`ScriptedPx4.tick` (vehicle time s) returns the frames due, :meth:`handle`
answers one received message. :func:`fly_scripted` runs it against a director on a fake clock
(no sockets); :class:`UdpScriptedVehicle` serves it on a real UDP socket.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from link.codec import MavlinkCodec
from link.messages import (
    AttitudeQuaternion,
    CommandAck,
    CommandLong,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    Message,
    Received,
    SysStatus,
    Timesync,
)
from quadii.ground.flight import FlightDirector

SYSID, COMPID = 1, 1
CMD_ARM_DISARM = 400
CMD_DO_SET_MODE = 176
PX4_OFFBOARD = 6 << 16
PX4_POSCTL = 3 << 16


@dataclass
class ScriptedPx4:
    """The vehicle's state and behaviour switches (see the module docstring)."""

    never_offboard: bool = False
    #: answers a disarm with DENIED and stays armed (a vehicle that thinks it is flying)
    refuse_disarm: bool = False
    armed: bool = False
    custom_mode: int = PX4_POSCTL
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)    # world ENU, m
    telemetry_hz: float = 100.0
    on_ground: bool = True
    #: (vehicle time s, command id, param1) of every COMMAND_LONG received
    commands: list[tuple[float, int, float]] = field(default_factory=list)
    #: streams that are switched off: LocalPosition, Heartbeat, ...
    silent: set[type] = field(default_factory=set)
    t: float = 0.0
    _next: dict[str, float] = field(default_factory=dict)

    def _due(self, name: str, period: float) -> bool:
        if self.t + 1e-9 >= self._next.get(name, 0.0):
            self._next[name] = self.t + period
            return True
        return False

    def tick(self, t: float) -> list[Message]:
        """The frames due at vehicle time ``t`` (s)."""
        self.t = t
        out: list[Message] = []
        if self._due("hb", 1.0):
            base = 1 | (128 if self.armed else 0)
            out.append(Heartbeat(type=2, autopilot=12, base_mode=base, custom_mode=self.custom_mode,
                                 system_status=4 if self.armed else 3))
        if self._due("pos", 1.0 / self.telemetry_hz):
            out.append(LocalPosition(t=t, position=self.position, velocity=(0.0, 0.0, 0.0)))
            out.append(AttitudeQuaternion(t=t, attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0)))
        if self._due("sys", 0.5):
            out.append(SysStatus(battery_voltage=4.0))
        if self._due("ess", 0.2):
            out.append(ExtendedSysState(landed_state=1 if self.on_ground else 2))
        return [m for m in out if type(m) not in self.silent]

    def handle(self, m: Message) -> list[Message]:
        """Answers to one message from the ground."""
        if isinstance(m, Timesync) and m.tc1 == 0:
            return [Timesync(tc1=round(self.t * 1e9), ts1=m.ts1)]
        if not isinstance(m, CommandLong):
            return []
        self.commands.append((self.t, m.command, m.param1))
        if m.command == CMD_ARM_DISARM:
            if m.param1 == 0.0 and self.refuse_disarm:
                return [CommandAck(command=m.command, result=4, target_system=255, target_component=190)]
            self.armed = m.param1 == 1.0
        elif m.command == CMD_DO_SET_MODE and not self.never_offboard and int(m.param2) == 6:
            self.custom_mode = PX4_OFFBOARD
        return [CommandAck(command=m.command, result=0, target_system=255, target_component=190)]

    @property
    def disarm_requests(self) -> int:
        return sum(1 for _, cmd, p1 in self.commands if cmd == CMD_ARM_DISARM and p1 == 0.0)


def _rx(m: Message, sysid: int = SYSID, compid: int = COMPID) -> Received:
    return Received(m, sysid, compid, 0, 0, 2, False, None, b"")


def fly_scripted(director: FlightDirector, vehicle: ScriptedPx4, *, max_s: float = 120.0, dt: float = 0.005,
                 delay_steps: int = 1, before_tick: Callable[[float], list[Message] | None] | None = None) -> float:
    """Run ``director`` against ``vehicle`` on one fake clock (wall = vehicle time) until it finishes.

    Each direction delays a message by ``delay_steps`` steps of ``dt`` s. ``before_tick(t)`` may
    change the vehicle's script and return extra frames "from the vehicle" (a spoofer's). Returns
    the fake time it took, s.
    """
    up: list[list[Message]] = [[] for _ in range(delay_steps)]
    down: list[list[Message]] = [[] for _ in range(delay_steps)]
    t = 0.0
    while not director.finished and t < max_s:
        extra = before_tick(t) if before_tick is not None else None
        down.append(vehicle.tick(t) + (extra or []))
        answers: list[Message] = []
        for m in up.pop(0):
            answers += vehicle.handle(m)
        down[-1] += answers
        sent: list[Message] = []
        for m in down.pop(0):
            sent += director.on_frame(_rx(m), t)
        sent += director.poll(t)
        up.append(sent)
        t += dt
    return t


class UdpScriptedVehicle:
    """The scripted vehicle on a real UDP socket (127.0.0.1), paced in real time by a thread."""

    def __init__(self, vehicle: ScriptedPx4) -> None:
        self.vehicle = vehicle
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.002)
        self.port = self.sock.getsockname()[1]
        self._codec = MavlinkCodec(SYSID, COMPID)
        self._peer: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> UdpScriptedVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()

    def _send(self, messages: list[Message]) -> None:
        if self._peer is not None and messages:
            self.sock.sendto(self._codec.encode_all(messages), self._peer)

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                data = b""
            else:
                self._peer = addr
            answers: list[Message] = []
            for rx in self._codec.feed(data) if data else []:
                answers += self.vehicle.handle(rx.message)
            self._send(answers + self.vehicle.tick(time.monotonic() - t0))
