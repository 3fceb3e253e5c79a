"""What the vehicle says: the protocol side of a flight, apart from what the flight does with it.

:class:`VehicleLink` owns the MAVLink machinery of one flight: our HEARTBEAT and the vehicle's
(which flight controller is flown, which others are heard), commands with their ACKs, mode and
arming changes confirmed by HEARTBEAT, TIMESYNC (the round trip and the vehicle's clock), the
vehicle's STATUSTEXT, battery and landed state. It turns frames into plain facts the director
reads; it decides nothing about the flight. Sans-I/O: ``now`` is the ground's wall clock, s.
"""

from __future__ import annotations

from dataclasses import dataclass

from link.commands import CommandSender, CommandStatus, set_message_interval
from link.heartbeat import HeartbeatSupervisor, gcs_heartbeat, is_vehicle_heartbeat
from link.messages import (
    AttitudeQuaternion,
    ExtendedSysState,
    LandedState,
    LocalPosition,
    Message,
    Received,
    StatusText,
    SysStatus,
)
from link.modes import ModeChanger, VehicleProfile, detect_profile
from link.params import ParamClient, ParamResult
from link.statustext import StatusTextAssembler
from link.timesync import TimeSync
from quadii.ground import preflight
from quadii.ground.config import GroundConfig
from quadii.ground.latency import DelayEstimator
from quadii.ground.telemetry_gate import VehicleClock
from quadii.types import Quat

#: an EXTENDED_SYS_STATE older than this (wall s) does not say the vehicle is on the ground
LANDED_STATE_FRESH_S = 1.0


@dataclass(frozen=True, slots=True)
class LinkNews:
    """What one frame brought, for the director.

    Attributes:
        position: a position sample of the flown vehicle (not yet judged), or None.
        nonfinite: the frame carried a non-finite value.
        notes: (kind, text) events to show: "warning", "info" or "statustext".
    """

    position: LocalPosition | None
    nonfinite: bool
    notes: tuple[tuple[str, str], ...]


class VehicleLink:
    """The protocol state of one flight (see the module docstring)."""

    def __init__(self, config: GroundConfig, profile: VehicleProfile | None) -> None:
        self.config = config
        own = config.system_id
        self.profile = profile
        # vehicle_system_id 0: the first flight controller heard becomes the vehicle
        self.heartbeats = HeartbeatSupervisor(gcs_heartbeat(), own_sysid=own,
                                              peer_sysid=config.vehicle_system_id or None)
        self.commands = CommandSender(own_system=own, own_component=config.component_id,
                                      timeout=config.command_timeout_s, tries=config.command_tries)
        self.modes: ModeChanger | None = None
        #: the parameter protocol with the vehicle (from its HEARTBEAT on)
        self.params: ParamClient | None = None
        self.timesync = TimeSync(own_sysid=own, period=config.timesync_period_s)
        self.clock = VehicleClock()
        #: each sample's age and the uplink delay (docs/latency.md), fed with every TIMESYNC exchange
        self.delays = DelayEstimator()
        self._statustext = StatusTextAssembler()
        #: the flight controller flown (system, component), None until its HEARTBEAT
        self.vehicle: tuple[int, int] | None = None
        #: flight controllers heard other than the one flown: system id -> when first heard, wall s
        self.other_vehicles: dict[int, float] = {}
        self.foreign_frames = 0
        self.last_attitude: Quat | None = None
        self.battery_v: float | None = None
        self.landed_state: int | None = None
        self._landed_state_wall: float | None = None
        #: wall s of the flight controller's latest frame of any kind
        self.last_frame_wall: float | None = None

    # ------------------------------------------------------------------ facts
    @property
    def armed(self) -> bool | None:
        hb = self.modes.last_heartbeat if self.modes is not None else None
        return None if hb is None else hb.armed

    @property
    def mode_name(self) -> str | None:
        return self.modes.current_mode() if self.modes is not None else None

    def left_offboard(self) -> bool:
        """The latest HEARTBEAT shows a mode other than the profile's offboard mode."""
        hb = self.modes.last_heartbeat if self.modes is not None else None
        return hb is not None and self.profile is not None and not self.profile.is_offboard(hb)

    def on_ground(self, now: float) -> bool:
        """A fresh EXTENDED_SYS_STATE says ON_GROUND."""
        fresh = self._landed_state_wall is not None and now - self._landed_state_wall <= LANDED_STATE_FRESH_S
        return fresh and self.landed_state == int(LandedState.ON_GROUND)

    @property
    def rtt_s(self) -> float | None:
        """Round-trip time of the link from TIMESYNC (minimum-RTT filter), s."""
        rtt = self.timesync.rtt_ns
        return None if rtt is None else rtt / 1e9

    @property
    def recent_rtt_s(self) -> float | None:
        """The link's round trip now (median of the latest 3 TIMESYNC exchanges), s; None before any."""
        rtt = self.timesync.recent_rtt_ns(3)
        return None if rtt is None else rtt / 1e9

    # ------------------------------------------------------------------ input
    def on_frame(self, rx: Received, now: float) -> tuple[list[Message], LinkNews]:
        """One decoded frame: the answers to send and what it brought."""
        notes: list[tuple[str, str]] = []
        if rx.sysid not in self.other_vehicles and is_vehicle_heartbeat(rx):
            note = self._note_other_vehicle(rx, now)
            if note:
                notes.append(("warning", note))
        if self.vehicle is not None and rx.sysid != self.vehicle[0]:
            self.foreign_frames += 1      # another system on the link: never flown by it
            return [], LinkNews(None, False, tuple(notes))
        self.heartbeats.on_message(rx, now)
        if self.heartbeats.peer == (rx.sysid, rx.compid):
            # any frame of the flight controller flown proves it is alive (not a companion
            # computer's on the same system: the autopilot could be dead while it talks on)
            self.last_frame_wall = now
        self.commands.on_message(rx, now)
        if self.modes is not None:
            self.modes.on_message(rx, now)
        if self.params is not None:
            self.params.on_message(rx, now)
        out: list[Message] = list(self.timesync.on_message(rx, now))
        for sample in self.timesync.samples():
            self.clock.add(sample)
            self.delays.on_timesync(sample.rtt_ns / 1e9, sample.offset_ns / 1e9)
        m = rx.message
        # positions count only once the vehicle is known: before, another system's could be judged
        # against the vehicle's own and make the stream look untrusted
        position = m if isinstance(m, LocalPosition) and self.vehicle is not None else None
        if isinstance(m, AttitudeQuaternion):
            if not rx.nonfinite:
                self.last_attitude = m.attitude
        elif isinstance(m, SysStatus):
            self.battery_v = m.battery_voltage
        elif isinstance(m, ExtendedSysState):
            self.landed_state = m.landed_state
            self._landed_state_wall = now
        elif isinstance(m, StatusText):
            notes += [("statustext", f"vehicle: {ev.line}") for ev in self._statustext.on_message(rx)]
        return out, LinkNews(position, rx.nonfinite, tuple(notes))

    def _note_other_vehicle(self, rx: Received, now: float) -> str:
        """Remember a flight controller's HEARTBEAT from a system other than the one flown (or to be)."""
        if rx.sysid == self.config.system_id:
            return ""
        if self.vehicle is not None:
            ours: int | None = self.vehicle[0]
        elif self.config.vehicle_system_id:
            ours = self.config.vehicle_system_id
        else:
            peer = self.heartbeats.peer
            ours = peer[0] if peer is not None else None     # None: this one becomes the vehicle
        if ours is None or rx.sysid == ours:
            return ""
        self.other_vehicles[rx.sysid] = now
        return f"another vehicle (system {rx.sysid}) on the link: its frames are ignored"

    def param_results(self) -> list[ParamResult]:
        """Parameter reads and sets that ended since the last call."""
        return self.params.results() if self.params is not None else []

    # ------------------------------------------------------------------ time
    def poll(self, now: float) -> tuple[list[Message], list[tuple[str, str]]]:
        """Periodic messages and timeouts: what to send and (kind, text) events."""
        out: list[Message] = [*self.heartbeats.poll(now), *self.commands.poll(now)]
        if self.modes is not None:
            out += self.modes.poll(now)
        if self.params is not None:
            out += self.params.poll(now)
        if self.vehicle is not None:
            out += self.timesync.poll(now)
        # "found" is not repeated here: the director says it once, with the system and the profile
        notes = [("warning", f"vehicle {ev.kind.value}") for ev in self.heartbeats.events() if ev.kind.value != "found"]
        notes += [("warning", f"command {r.command}: {r.status.value}") for r in self.commands.results()
                  if r.status not in (CommandStatus.ACCEPTED, CommandStatus.IN_PROGRESS)]
        return out, notes

    def identify(self, peer: tuple[int, int], now: float) -> str:
        """Take ``peer`` as the vehicle and ask for its telemetry rates; '' or why it cannot be flown."""
        self.vehicle = peer
        hb = self.heartbeats.peer_heartbeat
        if self.profile is None:
            self.profile = detect_profile(hb) if hb is not None else None
            if self.profile is None:
                return (f"vehicle {peer[0]}: unknown autopilot {hb.autopilot if hb else '?'}; "
                        "pass --profile px4|ardupilot|quadii")
        cfg = self.config
        self.modes = ModeChanger(self.profile, peer[0], peer[1], own_system=cfg.system_id,
                                 own_component=cfg.component_id, timeout=cfg.mode_timeout_s,
                                 ack_timeout=cfg.command_timeout_s, tries=cfg.command_tries)
        if hb is not None:
            self.modes.on_message(Received(hb, peer[0], peer[1], 0, 0, 2, False, None, b""), now)
        self.params = ParamClient(target_system=peer[0], target_component=peer[1], timeout=cfg.command_timeout_s,
                                  tries=cfg.command_tries)
        for msg_id, hz in ((preflight.MSG_LOCAL_POSITION_NED, cfg.telemetry_hz),
                           (preflight.MSG_ATTITUDE_QUATERNION, cfg.telemetry_hz),
                           (preflight.MSG_EXTENDED_SYS_STATE, 5.0), (preflight.MSG_SYS_STATUS, 2.0)):
            self.commands.submit(set_message_interval(peer[0], peer[1], msg_id, hz))
        return ""
