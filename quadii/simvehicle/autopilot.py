"""The simulated vehicle's autopilot: a PX4-like MAVLink endpoint around :class:`SimulatedWorld`.

Sans-I/O: :meth:`SimAutopilot.handle` takes one decoded frame and returns the
replies; :meth:`SimAutopilot.tick` advances one physics step and returns the
telemetry due at that step. Time is the simulated time of the world (the
vehicle's ``time_boot_ms``); the runner decides how it relates to the wall clock.

Behaviour, as PX4 does it unless said otherwise:

* HEARTBEAT at 1 Hz from component 1, autopilot PX4 (12), type quadrotor; base_mode
  has CUSTOM_MODE_ENABLED and SAFETY_ARMED when armed; custom_mode = main << 16 | sub << 24.
* COMMAND_LONG always gets a COMMAND_ACK (NaN in unused parameters is fine):
  ARM_DISARM (refuses to disarm in the air unless param2 = 21196), DO_SET_MODE
  (OFFBOARD only while setpoints stream at >= 2 Hz; a request without
  CUSTOM_MODE_ENABLED is ACKed ACCEPTED and ignored, as PX4 does), NAV_LAND,
  SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES;
  anything else is UNSUPPORTED.
* SET_ATTITUDE_TARGET is applied only when well formed: finite unit quaternion,
  finite rates, thrust in 0..1, addressed to this system, attitude not ignored.
  Anything else is counted by reason and never reaches the attitude loop.
* Offboard loss: in OFFBOARD, no valid setpoint for COM_OF_LOSS_T (0.5 s) ->
  failsafe: AUTO.LAND (shown in HEARTBEAT), level attitude, controlled descent at
  MPC_LAND_SPEED, disarm COM_DISARM_LAND after touchdown. Any mode other than
  OFFBOARD in the air also descends: the micro vehicle has no onboard position loop.
* Telemetry at configurable rates (SET_MESSAGE_INTERVAL): LOCAL_POSITION_NED and
  ATTITUDE_QUATERNION 100 Hz (one sensor sample, one timestamp), ATTITUDE 10 Hz,
  ATTITUDE_TARGET 50 Hz, DEBUG_VECT "DOBS"/"ETA" (D_hat, eta_hat) 50 Hz,
  SYS_STATUS 2 Hz, EXTENDED_SYS_STATE 5 Hz, HOME_POSITION 0.5 Hz, HEARTBEAT 1 Hz.
* Parameter protocol over :mod:`quadii.simvehicle.params`; TIMESYNC answered.
* MAVLink signing (:mod:`link.signing`): the runner's codec rejects unsigned, badly signed
  and replayed frames before they get here; with ``require_signed`` set the autopilot
  also drops any unsigned frame but HEARTBEAT and RADIO_STATUS itself (counted in
  ``frames_ignored``), so a codec set up wrongly cannot let one through. The codec's
  rejection counts (``link_rejections``) are reported every 2 s of vehicle time while
  they grow: a STATUSTEXT warning to the ground and the log.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from link.heartbeat import HeartbeatSupervisor, is_gcs_heartbeat
from link.messages import (
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    AttitudeTargetMask,
    AutopilotVersion,
    CommandAck,
    CommandLong,
    DisturbanceEstimate,
    ExtendedSysState,
    Heartbeat,
    HomePosition,
    LandedState,
    LocalPosition,
    MavCmd,
    MavModeFlag,
    MavResult,
    MavSeverity,
    MavState,
    Message,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Received,
    SetAttitudeTarget,
    StatusText,
    SysStatus,
)
from link.modes import PX4_MODES, px4_custom_mode
from link.timesync import TimeSync
from quadii import __version__
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.params import MAV_PARAM_TYPE_REAL32, ParamSpec, gains_from_params, parameter_specs
from quadii.types import AttitudeThrustSetpoint

log = logging.getLogger(__name__)

# MAVLink message ids of the telemetry the vehicle streams
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE_TARGET = 83
MSG_AUTOPILOT_VERSION = 148
MSG_DEBUG_VECT = 250
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245

#: time_boot_ms carries ms: a setpoint stamped within this of a position frame's time answers it, s
ANSWER_STAMP_TOLERANCE_S = 0.0015
_ANSWER_STAMP_TOLERANCE_MS = int(ANSWER_STAMP_TOLERANCE_S * 1000.0)     # the same, on whole ms
#: position frames remembered for learning how the ground stamps its setpoints (5 s at 100 Hz)
ANSWER_HISTORY_FRAMES = 500
#: setpoints in a row stamped with the time of a frame we sent before we trust the stamps (a
#: ground on its own clock matches one by chance, ten in a row only if it copies ours)
ANSWER_STAMP_MATCHES = 10

DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_LOCAL_POSITION_NED: 100.0,
    MSG_ATTITUDE_QUATERNION: 100.0,
    MSG_ATTITUDE: 10.0,
    MSG_ATTITUDE_TARGET: 50.0,
    MSG_DEBUG_VECT: 50.0,
    MSG_SYS_STATUS: 2.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_HOME_POSITION: 0.5,
}

#: Streams no answer to LOCAL_POSITION_NED depends on: the echo of the ground's own command
#: (ATTITUDE_TARGET), the onboard loop's internals (DEBUG_VECT) and HOME_POSITION. In lockstep
#: they leave in a second datagram right after the position frame, so the vehicle encodes them
#: and the ground decodes them while the other side computes (off the lockstep's critical path).
DEFERRABLE_STREAMS = frozenset({MSG_ATTITUDE_TARGET, MSG_DEBUG_VECT, MSG_HOME_POSITION})
#: Streams sampled from the telemetry sensor (one sample per step serves all of them).
SENSOR_STREAMS = frozenset({MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION, MSG_ATTITUDE})


def _send_rank(msg_id: int) -> int:
    """Where a stream goes in a step's telemetry: LOCAL_POSITION_NED after the other streams the
    ground's answer may use (the attitude of the same sample must be there when it answers), the
    deferrable ones after it."""
    return 2 if msg_id in DEFERRABLE_STREAMS else (1 if msg_id == MSG_LOCAL_POSITION_NED else 0)


FORCE_DISARM_MAGIC = 21196.0
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT = 2
MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET = 128
MAV_PROTOCOL_CAPABILITY_MAVLINK2 = 8192
#: Sensors reported in SYS_STATUS: 3D gyro, accel, mag, absolute pressure, optical flow, and
#: MAV_SYS_STATUS_PREARM_CHECK (pre-arm checks pass, as PX4 reports it: MAVSDK's
#: ``health.is_armable`` and QGC's "Ready To Fly" read it).
SENSOR_BITS = 1 | 2 | 4 | 8 | 64 | 0x10000000
#: The home of PX4 SITL (Zurich), for tools that want a global position.
HOME_LAT_LON_ALT = (47.397742, 8.545594, 488.0)

#: Rejected frames are reported at most this often, vehicle s.
REJECTIONS_REPORT_S = 2.0
#: Message ids accepted unsigned with signing on (HEARTBEAT, RADIO_STATUS; link.signing).
UNSIGNED_OK = frozenset({MSG_HEARTBEAT, 109})

OFFBOARD = PX4_MODES["OFFBOARD"]
LAND = PX4_MODES["AUTO.LAND"]
POSCTL = PX4_MODES["POSCTL"]


@dataclass(frozen=True, slots=True)
class SimVehicleConfig:
    """How the simulated vehicle identifies itself and behaves.

    Attributes:
        system_id, component_id: its MAVLink address (1, 1 like PX4).
        offboard_timeout_s: COM_OF_LOSS_T default, s.
        rates_hz: telemetry rates by MAVLink message id, Hz (0 = off).
        battery_capacity_mah: for the battery model (SYS_STATUS).
    """

    system_id: int = 1
    component_id: int = 1
    offboard_timeout_s: float = 0.5
    rates_hz: dict[int, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    battery_capacity_mah: float = 250.0
    #: misbehaviours, for testing the ground's refusals: commands never acknowledged
    #: (nor executed), a mode change ACKed but never made, streams never sent.
    ignore_commands: frozenset[int] = frozenset()
    fake_mode_change: bool = False
    disabled_streams: frozenset[int] = frozenset()


@dataclass
class SimCounters:
    """What the vehicle saw, for tests and for the operator."""

    setpoints_accepted: int = 0
    setpoints_rejected: dict[str, int] = field(default_factory=dict)
    commands: int = 0
    commands_unsupported: int = 0
    frames_ignored: int = 0
    failsafes: int = 0
    #: frames the link rejected by reason (unsigned, bad_signature, replayed), as last reported
    link_rejected: dict[str, int] = field(default_factory=dict)

    def reject(self, reason: str) -> None:
        self.setpoints_rejected[reason] = self.setpoints_rejected.get(reason, 0) + 1

    @property
    def setpoints_rejected_total(self) -> int:
        return sum(self.setpoints_rejected.values())


class SimAutopilot:
    """A PX4-like autopilot around a simulated world (see the module docstring)."""

    def __init__(self, world: SimulatedWorld, config: SimVehicleConfig | None = None,
                 wall_clock: Callable[[], float] | None = None) -> None:
        """``wall_clock`` (s) times the supervision of the ground's heartbeat, which the ground sends
        by its wall clock; without it (tests, pure use) simulated time is used for everything."""
        self.world = world
        self._wall = wall_clock
        self.config = config or SimVehicleConfig()
        self.counters = SimCounters()
        self.armed = world.motors_enabled
        self.mode: tuple[int, int] = POSCTL
        self.failsafe = False
        self._specs: dict[str, ParamSpec] = {
            s.name: s for s in parameter_specs(world.onboard.gains, self.config.offboard_timeout_s)}
        self.params: dict[str, float] = {name: s.default for name, s in self._specs.items()}
        self._hb = HeartbeatSupervisor(self._heartbeat(), accept=is_gcs_heartbeat,
                                       own_sysid=self.config.system_id)
        self._timesync = TimeSync(own_sysid=self.config.system_id, send_requests=False)
        self._hb_due: float | None = None
        self._every: dict[int, int] = {}
        self._every_gcd = 1
        #: (message id, period in steps) of the streams in sending order (see _send_rank)
        self._streams: list[tuple[int, int]] = []
        #: the step whose sensor telemetry telemetry_ahead() has produced already
        self._sent_ahead: int | None = None
        for msg_id, hz in self.config.rates_hz.items():
            self._set_rate(msg_id, hz)
        self._pending: deque[Message] = deque()
        self._setpoint_times: deque[float] = deque(maxlen=8)
        self.last_setpoint_t: float | None = None
        self._stream_start: float | None = None
        self.awaiting_answer = False
        #: the time of the position frame awaiting its answer, s (lockstep)
        self._awaited_t = -math.inf
        #: the ground stamps its setpoints with our telemetry's time (learned): match answers by time
        self._answers_stamped = False
        #: until then: the sent position frames' times (ms, newest last) and the matches in a row
        self._sent_frame_ms: deque[int] = deque()
        self._sent_frame_ms_set: set[int] = set()
        self._stamp_matches = 0
        self._ground_since: float | None = 0.0 if world.state.on_ground else None
        self._armed_at: float = 0.0
        self._took_off = not world.state.on_ground
        self._descent_thrust = 0.0
        self._descent_integral = 0.0
        self._descent_yaw = 0.0
        self._descending = False      # the descent loop has been seeded (see _start_descent)
        self._used_mah = 0.0
        #: with signing: drop unsigned frames other than HEARTBEAT / RADIO_STATUS here too
        self.require_signed = False
        #: the link's rejection counts by reason (set by the runner's owner), or None
        self.link_rejections: Callable[[], Mapping[str, int]] | None = None
        self._rejections_due = 0.0

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        return self.world.t

    @property
    def in_offboard(self) -> bool:
        return self.mode == OFFBOARD

    @property
    def landed(self) -> bool:
        return self._ground_since is not None

    @property
    def landed_state(self) -> int:
        if self.landed:
            return int(LandedState.ON_GROUND)
        if not self.in_offboard and self.armed:
            return int(LandedState.LANDING)
        return int(LandedState.IN_AIR)

    def setpoints_streaming(self, now: float) -> bool:
        """Valid setpoints at >= 2 Hz for more than a second (PX4's condition for OFFBOARD)."""
        start = self._stream_start
        last = self.last_setpoint_t
        return start is not None and last is not None and now - last <= 0.5 and now - start > 1.0

    def _heartbeat(self) -> Heartbeat:
        base = int(MavModeFlag.CUSTOM_MODE_ENABLED) | 16          # custom mode, stabilize
        if self.armed:
            base |= int(MavModeFlag.SAFETY_ARMED)
        if self.in_offboard:
            base |= 8                                             # guided
        status = MavState.CRITICAL if self.failsafe else (MavState.ACTIVE if self.armed else MavState.STANDBY)
        return Heartbeat(type=MAV_TYPE_QUADROTOR, autopilot=MAV_AUTOPILOT_PX4, base_mode=base,
                         custom_mode=px4_custom_mode(*self.mode), system_status=int(status))

    def _set_rate(self, msg_id: int, hz: float) -> None:
        physics_hz = 1.0 / self.world.dt
        if hz <= 0.0:
            self._every.pop(msg_id, None)
        else:
            self._every[msg_id] = max(1, round(physics_hz / min(hz, physics_hz)))
        # no stream is due between multiples of the periods' gcd: skip those steps cheaply
        self._every_gcd = math.gcd(*self._every.values()) if self._every else 1
        self._streams = sorted(self._every.items(), key=lambda item: _send_rank(item[0]))

    def _status(self, severity: MavSeverity, text: str) -> None:
        log.info("sim vehicle: %s", text)
        self._pending.append(StatusText(severity=int(severity), text=text[:50]))

    # ------------------------------------------------------------------ frames in
    def handle(self, rx: Received) -> list[Message]:
        """React to one frame from the ground; returns the replies to send now."""
        now = self.t
        if self.require_signed and not rx.signed and rx.msg_id not in UNSIGNED_OK:
            self.counters.frames_ignored += 1
            return []
        self._hb.on_message(rx, self._wall() if self._wall else now)
        out: list[Message] = list(self._timesync.on_message(rx, now))
        m = rx.message
        if isinstance(m, SetAttitudeTarget):
            self._on_setpoint(m)        # checks its own target (a wrong one is counted as rejected)
        elif isinstance(m, (CommandLong, ParamRequestList, ParamRequestRead, ParamSet)):
            if m.target_system not in (0, self.config.system_id):
                self.counters.frames_ignored += 1
            elif isinstance(m, CommandLong):
                out += self._on_command(m, rx)
            elif isinstance(m, ParamRequestList):
                out += [self._param_value(name) for name in self.params]
            elif isinstance(m, ParamRequestRead):
                name = m.param_id if m.param_index < 0 else self._param_name(m.param_index)
                if name in self.params:
                    out.append(self._param_value(name))
            else:
                out += self._on_param_set(m)
        out += self._drain_pending()
        return out

    def _on_setpoint(self, m: SetAttitudeTarget) -> None:
        reason = self._setpoint_problem(m)
        if reason:
            self.counters.reject(reason)
            log.debug("setpoint rejected: %s", reason)
            return
        self.counters.setpoints_accepted += 1
        now = self.t
        if self.last_setpoint_t is None or now - self.last_setpoint_t > 0.5:
            self._stream_start = now          # a new stream (>= 2 Hz means gaps of at most 0.5 s)
        self._setpoint_times.append(now)
        self.last_setpoint_t = now
        if self._answers(m.t):      # (called for every setpoint: it learns the ground's stamps)
            self.awaiting_answer = False
        if self.in_offboard and self.armed and not self.failsafe:
            self._apply(m)

    def _await_answer_to(self, t: float) -> None:
        """A position frame stamped ``t`` (s) is sent: lockstep waits for the setpoint answering it."""
        self.awaiting_answer = True
        self._awaited_t = t
        if not self._answers_stamped:
            ms = round(t * 1000.0)
            self._sent_frame_ms.append(ms)
            self._sent_frame_ms_set.add(ms)
            if len(self._sent_frame_ms) > ANSWER_HISTORY_FRAMES:
                self._sent_frame_ms_set.discard(self._sent_frame_ms.popleft())

    def _answers(self, t: float) -> bool:
        """Whether a setpoint stamped ``t`` (s) answers the awaited position frame.

        quadii's ground stamps each setpoint with the time of the sample it answers; a setpoint
        stamped earlier is a duplicate or a late answer to an older frame (a backlog the ground
        works through after it stalled, or an answer after a lockstep timeout), and taking it
        as the answer would leave the vehicle one frame behind the ground for the rest of the
        flight (each one more). Once ``ANSWER_STAMP_MATCHES`` setpoints in a row carried the
        time of a frame sent in the last ``ANSWER_HISTORY_FRAMES``, only a setpoint stamped at
        or after the awaited frame answers it. A ground that stamps with its own clock
        (MAVSDK, QGroundControl) is never learned, and any setpoint answers it.
        """
        tol = ANSWER_STAMP_TOLERANCE_S
        if not self._answers_stamped:
            ms = round(t * 1000.0)
            sent = self._sent_frame_ms_set
            if any(ms + d in sent for d in range(-_ANSWER_STAMP_TOLERANCE_MS, _ANSWER_STAMP_TOLERANCE_MS + 1)):
                self._stamp_matches += 1
                if self._stamp_matches >= ANSWER_STAMP_MATCHES:
                    self._answers_stamped = True
                    self._sent_frame_ms.clear()
                    self._sent_frame_ms_set.clear()
            else:
                self._stamp_matches = 0
            if not self._answers_stamped:
                return True
        return t >= self._awaited_t - tol

    def _setpoint_problem(self, m: SetAttitudeTarget) -> str:
        """Why a SET_ATTITUDE_TARGET must not be applied ('' if it may)."""
        if m.target_system != self.config.system_id:
            return "wrong_target_system"
        q = m.attitude
        if not all(math.isfinite(v) for v in q):
            return "non_finite_quaternion"
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > 1e-3:
            return "non_unit_quaternion"
        if m.type_mask & AttitudeTargetMask.ATTITUDE_IGNORE:
            return "attitude_ignored"
        if not all(math.isfinite(v) for v in m.body_rates):
            return "non_finite_rates"
        thrust_used = not m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE
        if thrust_used and (not math.isfinite(m.thrust) or not 0.0 <= m.thrust <= 1.0):
            return "thrust_out_of_range"
        return ""

    def _apply(self, m: SetAttitudeTarget) -> None:
        onboard = self.world.onboard
        rates = tuple(0.0 if m.type_mask & bit else r for bit, r in zip(
            (AttitudeTargetMask.BODY_ROLL_RATE_IGNORE, AttitudeTargetMask.BODY_PITCH_RATE_IGNORE,
             AttitudeTargetMask.BODY_YAW_RATE_IGNORE), m.body_rates, strict=True))
        thrust = m.thrust
        if m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE:
            thrust = onboard.setpoint.thrust if onboard.setpoint else 0.0
        nominal = self.world.scenario.nominal
        onboard.set_setpoint(AttitudeThrustSetpoint(
            t=self.t, attitude=m.attitude, body_rates=(rates[0], rates[1], rates[2]), thrust=thrust,
            collective=nominal.normalized_to_collective(thrust)))
        if thrust > 0.0 and self._ground_since is not None and not self.world.state.on_ground:
            self._ground_since = None

    def _ack(self, cmd: CommandLong, rx: Received, result: MavResult) -> CommandAck:
        return CommandAck(command=cmd.command, result=int(result), target_system=rx.sysid,
                          target_component=rx.compid)

    def _on_command(self, cmd: CommandLong, rx: Received) -> list[Message]:
        self.counters.commands += 1
        c = cmd.command
        if c in self.config.ignore_commands:
            return []
        if c == MavCmd.COMPONENT_ARM_DISARM:
            return [self._ack(cmd, rx, self._arm_disarm(cmd))]
        if c == MavCmd.DO_SET_MODE:
            return [self._ack(cmd, rx, self._set_mode(cmd))]
        if c == 21:   # MAV_CMD_NAV_LAND
            if not self.armed:
                return [self._ack(cmd, rx, MavResult.DENIED)]
            self._enter_descent("land command")
            return [self._ack(cmd, rx, MavResult.ACCEPTED)]
        if c == 511:  # MAV_CMD_SET_MESSAGE_INTERVAL
            msg_id = int(cmd.param1) if math.isfinite(cmd.param1) else -1
            if msg_id not in (*DEFAULT_RATES_HZ, MSG_HEARTBEAT):
                return [self._ack(cmd, rx, MavResult.UNSUPPORTED)]
            interval_us = cmd.param2
            if not math.isfinite(interval_us):
                return [self._ack(cmd, rx, MavResult.DENIED)]     # MAVSDK-style NaN: not an interval
            if interval_us == 0:
                hz = DEFAULT_RATES_HZ.get(msg_id, 1.0)
            elif interval_us < 0:
                hz = 0.0
            else:
                hz = 1e6 / interval_us
            self._set_rate(msg_id, hz)
            return [self._ack(cmd, rx, MavResult.ACCEPTED)]
        if c in (512, 520):  # REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES
            msg_id = MSG_AUTOPILOT_VERSION if c == 520 else (
                int(cmd.param1) if math.isfinite(cmd.param1) else -1)
            reply = self._one_message(msg_id)
            if reply is None:
                return [self._ack(cmd, rx, MavResult.UNSUPPORTED)]
            return [self._ack(cmd, rx, MavResult.ACCEPTED), reply]
        self.counters.commands_unsupported += 1
        return [self._ack(cmd, rx, MavResult.UNSUPPORTED)]

    def _arm_disarm(self, cmd: CommandLong) -> MavResult:
        force = cmd.param2 == FORCE_DISARM_MAGIC
        if cmd.param1 == 1.0:
            if self.armed:
                return MavResult.ACCEPTED
            if not self.landed and not force:
                return MavResult.DENIED
            self.armed = True
            self.world.motors_enabled = True
            self.failsafe = False
            self._armed_at = self.t
            self._took_off = False
            self._status(MavSeverity.INFO, "Armed by external command")
            return MavResult.ACCEPTED
        if cmd.param1 == 0.0:
            if not self.armed:
                return MavResult.ACCEPTED
            if not self.landed and not force:
                self._status(MavSeverity.CRITICAL, "Disarming denied: not landed")
                return MavResult.DENIED
            self._disarm("Disarmed by external command" + (" (forced)" if force else ""))
            return MavResult.ACCEPTED
        return MavResult.DENIED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._descending = False
        self.world.motors_enabled = False
        self.world.onboard.reset()
        self.failsafe = False
        if self.mode == LAND:
            self.mode = POSCTL
        self._status(MavSeverity.INFO, why)

    def _set_mode(self, cmd: CommandLong) -> MavResult:
        if self.config.fake_mode_change:
            return MavResult.ACCEPTED
        if not math.isfinite(cmd.param1) or not int(cmd.param1) & MavModeFlag.CUSTOM_MODE_ENABLED:
            return MavResult.ACCEPTED          # PX4: ACK without effect (confirm from HEARTBEAT)
        main = int(cmd.param2) if math.isfinite(cmd.param2) else -1
        sub = int(cmd.param3) if math.isfinite(cmd.param3) else 0
        wanted = (main, sub if main == 4 else 0)
        if wanted not in PX4_MODES.values():
            return MavResult.DENIED
        if wanted == OFFBOARD:
            if not self.setpoints_streaming(self.t):
                self._status(MavSeverity.CRITICAL, "Switching to Offboard rejected: no setpoints")
                return MavResult.TEMPORARILY_REJECTED
            self.failsafe = False
            self._descending = False
        self.mode = wanted
        if wanted == LAND and self.armed and not self.landed:
            self._enter_descent("land mode")
        return MavResult.ACCEPTED

    def _on_param_set(self, m: ParamSet) -> list[Message]:
        spec = self._specs.get(m.param_id)
        if spec is None:
            return []
        if math.isfinite(m.value) and spec.minimum <= m.value <= spec.maximum:
            self.params[m.param_id] = float(m.value)
            self._apply_params()
        else:
            self._status(MavSeverity.WARNING, f"{m.param_id}: {m.value} out of range")
        return [self._param_value(m.param_id)]

    def _apply_params(self) -> None:
        onboard = self.world.onboard
        onboard.set_gains(gains_from_params(self.params, onboard.gains))

    def _param_name(self, index: int) -> str:
        names = list(self.params)
        return names[index] if 0 <= index < len(names) else ""

    def _param_value(self, name: str) -> ParamValue:
        names = list(self.params)
        return ParamValue(param_id=name, value=self.params[name], param_type=MAV_PARAM_TYPE_REAL32,
                          param_count=len(names), param_index=names.index(name))

    # ------------------------------------------------------------------ time
    def telemetry_now(self) -> list[Message]:
        """The telemetry due at the current step (call once per step, before :meth:`step`)."""
        first, deferrable = self._telemetry(self.world.steps)
        return first + deferrable if deferrable else first

    def telemetry_parts(self) -> tuple[list[Message], list[Message]]:
        """:meth:`telemetry_now` in two parts: what the ground's answer may depend on (ending with
        LOCAL_POSITION_NED when it is due), then the :data:`DEFERRABLE_STREAMS` (may be sent later)."""
        return self._telemetry(self.world.steps)

    def telemetry_ahead(self, n: int) -> list[Message] | None:
        """The telemetry of step ``steps + n``, produced now, when it can be known now; else None.

        Possible when every stream due then is sampled from the telemetry sensor (LOCAL_POSITION_NED,
        ATTITUDE_QUATERNION, ATTITUDE) or deferrable, no HEARTBEAT is due then, and the sensor's
        delay is at least ``n + 1`` steps: the sample it will report then is recorded already (the
        sensor reports the newest state at or before ``t - delay_s``), so sampling it now gives the
        same message. The deferrable streams of that step are not included: :meth:`telemetry_now`
        at that step gives them (and no sensor message again). Call only with ``n <= quiet_steps()``
        and the steps in between run by :meth:`advance`, nothing handled meanwhile.
        """
        world = self.world
        k = world.steps + n
        dt = world.dt
        hb_due = self._hb_due
        if n < 1 or k % self._every_gcd or hb_due is None or k * dt >= hb_due:
            return None
        if world.sensor.params.delay_s < (n + 1) * dt:
            return None
        supervise_every = self._every.get(MSG_LOCAL_POSITION_NED, 10)
        if world.steps + (-world.steps % supervise_every) < k:
            return None          # the monitors run in between: what they raise must go out first
        disabled = self.config.disabled_streams
        due = [msg_id for msg_id, every in self._streams if k % every == 0 and msg_id not in disabled]
        if not due or not all(msg_id in SENSOR_STREAMS or msg_id in DEFERRABLE_STREAMS for msg_id in due):
            return None
        if SENSOR_STREAMS.isdisjoint(due):
            return None
        meas = world.sensor.sample(k * dt)          # what world.telemetry() gives at step k
        self._sent_ahead = k
        out: list[Message] = []
        if meas is None:
            return out
        for msg_id in due:
            if msg_id == MSG_LOCAL_POSITION_NED:
                out.append(LocalPosition(t=meas.t, position=meas.position, velocity=meas.velocity))
                self._await_answer_to(meas.t)
            elif msg_id == MSG_ATTITUDE_QUATERNION:
                out.append(AttitudeQuaternion(t=meas.t, attitude=meas.attitude, body_rates=meas.body_rates))
            elif msg_id == MSG_ATTITUDE:
                phi, theta, psi = euler_from_quat(meas.attitude)
                out.append(Attitude(t=meas.t, roll=phi, pitch=theta, yaw=psi, body_rates=meas.body_rates))
        return out

    def quiet_steps(self, after: int = 0) -> int:
        """How many steps from the current one (``after`` steps on) have no telemetry due (0: some is due then).

        :meth:`advance` may run that many steps without :meth:`telemetry_now` missing anything
        (``after`` > 0: once the steps before them ran, with their telemetry taken).
        """
        k = self.world.steps + after
        n = -k % self._every_gcd                     # steps to the next multiple of the periods' gcd
        hb_due = self._hb_due
        if hb_due is None:
            return 0
        if n:
            dt = self.world.dt
            # the first step whose time (steps * dt, as SimulatedWorld.t) reaches the heartbeat
            i = max(k, math.ceil(hb_due / dt) - 1)
            while i * dt < hb_due:
                i += 1
            n = min(n, i - k)
        return n

    def step(self) -> list[Message]:
        """The vehicle's own monitors, then one physics step; returns status texts raised."""
        return self.advance(1)

    def advance(self, n: int) -> list[Message]:
        """:meth:`step` ``n`` times, without the telemetry between them; returns the status texts raised.

        Only for steps :meth:`telemetry_now` has nothing for (``n <= quiet_steps()``, or after
        :meth:`telemetry_now` for the first of them).
        """
        if n < 0:
            raise ValueError(f"advance({n}): expected a number of steps >= 0")
        world = self.world
        every = self._every.get(MSG_LOCAL_POSITION_NED, 10)
        dt = world.dt
        end = world.steps + n
        while world.steps < end:
            if world.steps % every == 0:
                self._supervise()
            # up to the next supervision nothing outside the world acts on it: step it in one go
            run = min(end - world.steps, every - world.steps % every)
            world.advance(run)
            self._battery(dt, run)      # the setpoint and the arm state are constant meanwhile
        return self._drain_pending()

    def tick(self) -> list[Message]:
        """:meth:`telemetry_now` then :meth:`step`."""
        return self.telemetry_now() + self.step()

    def _drain_pending(self) -> list[Message]:
        if not self._pending:
            return []
        out = list(self._pending)
        self._pending.clear()
        return out

    def _supervise(self) -> None:
        """Offboard-loss failsafe, descent, touchdown and auto-disarm (at the telemetry rate)."""
        now, state = self.t, self.world.state
        if self.link_rejections is not None and now >= self._rejections_due:
            self._rejections_due = now + REJECTIONS_REPORT_S
            self._report_link_rejections()
        on_ground = state.on_ground or (state.position[2] < 0.01 and abs(state.velocity[2]) < 0.05)
        if on_ground and self._ground_since is None:
            self._ground_since = now
        elif not on_ground and state.position[2] > 0.05:
            self._ground_since = None
            self._took_off = True
        if self.armed and self.in_offboard and not self.failsafe:
            last = self.last_setpoint_t
            timeout = self.params["COM_OF_LOSS_T"]
            if last is None or now - last > timeout:
                self.counters.failsafes += 1
                self.failsafe = True
                self.mode = LAND
                self._status(MavSeverity.CRITICAL, "Failsafe: offboard setpoints lost, landing")
                self._enter_descent("failsafe")
        if self.armed and not self.in_offboard:
            if self.landed:
                since = self._ground_since if self._ground_since is not None else now
                if self._took_off and now - since >= self.params["COM_DISARM_LAND"]:
                    self._disarm("Landing detected, disarmed")
                elif not self._took_off and self.params["COM_DISARM_PRFLT"] > 0.0 and \
                        now - self._armed_at >= self.params["COM_DISARM_PRFLT"]:
                    self._disarm("Disarmed: no take-off")
                else:
                    self.world.onboard.setpoint = None      # on the ground: motors idle
                self._descending = False
            else:
                if not self._descending:
                    # e.g. MAVSDK's offboard.stop() switches to HOLD (AUTO.LOITER) in the air
                    self._start_descent(f"{self.mode_name()} in the air")
                self._descend()

    def _report_link_rejections(self) -> None:
        """Tell the ground (STATUSTEXT) and the log when the link has rejected more frames."""
        assert self.link_rejections is not None
        counts = dict(self.link_rejections())
        if sum(counts.values()) > sum(self.counters.link_rejected.values()):
            first = not self.counters.link_rejected
            self.counters.link_rejected = counts
            log.log(logging.WARNING if first else logging.INFO, "sim vehicle: frames rejected by signing: %s", counts)
            self._status(MavSeverity.WARNING, "Sign rej: unsigned {} bad {} replay {}".format(
                counts.get("unsigned", 0), counts.get("bad_signature", 0), counts.get("replayed", 0)))

    def _enter_descent(self, why: str) -> None:
        if self.mode != LAND:
            self.mode = LAND
        self._start_descent(why)

    def _start_descent(self, why: str) -> None:
        """Seed the descent loop from the current thrust and heading (any mode but OFFBOARD)."""
        self._descending = True
        sp = self.world.onboard.setpoint
        self._descent_thrust = sp.thrust if sp else self.world.scenario.nominal.thrust_to_normalized(
            self.world.scenario.nominal.hover_collective)
        self._descent_integral = 0.0
        self._descent_yaw = euler_from_quat(self.world.state.attitude)[2]
        log.info("sim vehicle: descending (%s)", why)

    def _descend(self) -> None:
        """Level attitude, thrust from a PI loop on the vertical speed (onboard estimate)."""
        vz = self.world.state.velocity[2]
        err = -self.params["MPC_LAND_SPEED"] - vz
        dt = self._every.get(MSG_LOCAL_POSITION_NED, 10) * self.world.dt
        self._descent_integral += 0.3 * err * dt
        thrust = min(max(self._descent_thrust + 0.25 * err + self._descent_integral, 0.05), 0.95)
        nominal = self.world.scenario.nominal
        self.world.onboard.set_setpoint(AttitudeThrustSetpoint(
            t=self.t, attitude=quat_from_euler(0.0, 0.0, self._descent_yaw), body_rates=(0.0, 0.0, 0.0),
            thrust=thrust, collective=nominal.normalized_to_collective(thrust)))

    def _battery(self, dt: float, steps: int = 1) -> None:
        """Battery drain over ``steps`` steps of ``dt`` s: about 4 A at full throttle (a 1S micro
        quad), 0.1 A idle. One addition per step, so a stretch sums exactly as step by step."""
        sp = self.world.onboard.setpoint
        amps = 0.1 + (4.0 * sp.thrust if (sp and self.armed) else 0.0)
        drain = amps * dt / 3.6
        used = self._used_mah
        for _ in range(steps):
            used += drain
        self._used_mah = used

    def _telemetry(self, k: int) -> tuple[list[Message], list[Message]]:
        """(messages the ground's answer may depend on, deferrable ones) due at step ``k``."""
        out: list[Message] = []
        now = self.t
        if self._hb_due is None or now >= self._hb_due:
            # our HEARTBEAT at 1 Hz of vehicle time, with the current arm state and mode
            self._hb_due = now + self._hb.period - 1e-9
            out.append(self._heartbeat())
            # the ground's heartbeat is supervised on the clock it is sent by (the wall clock in
            # lockstep, where vehicle time runs faster); what poll would send is ours, sent above
            self._hb.poll(self._wall() if self._wall else now)
        if k % self._every_gcd:
            return out, []
        disabled = self.config.disabled_streams
        due = [msg_id for msg_id, n in self._streams if k % n == 0 and msg_id not in disabled]
        later: list[Message] = []
        if not due:
            return out, later
        if self._sent_ahead == k:
            due = [msg_id for msg_id in due if msg_id not in SENSOR_STREAMS]   # sent already (telemetry_ahead)
        self._sent_ahead = None
        meas = None
        if not SENSOR_STREAMS.isdisjoint(due):
            meas = self.world.telemetry()
        for msg_id in due:
            if msg_id in SENSOR_STREAMS:
                if meas is None:
                    continue
                if msg_id == MSG_LOCAL_POSITION_NED:
                    out.append(LocalPosition(t=meas.t, position=meas.position, velocity=meas.velocity))
                    self._await_answer_to(meas.t)
                elif msg_id == MSG_ATTITUDE_QUATERNION:
                    out.append(AttitudeQuaternion(t=meas.t, attitude=meas.attitude, body_rates=meas.body_rates))
                else:
                    phi, theta, psi = euler_from_quat(meas.attitude)
                    out.append(Attitude(t=meas.t, roll=phi, pitch=theta, yaw=psi, body_rates=meas.body_rates))
                continue
            dst = later if msg_id in DEFERRABLE_STREAMS else out
            msg = self._one_message(msg_id)
            if msg is not None:
                dst.append(msg)
            if msg_id == MSG_DEBUG_VECT:
                internals = self.world.onboard.controller.internals()
                eta = internals.get("eta_hat")
                if isinstance(eta, tuple):
                    dst.append(AdaptiveBoundEstimate(t=now, eta_hat=(eta[0], eta[1], eta[2])))
        return out, later

    def _one_message(self, msg_id: int) -> Message | None:
        """One instance of a message (for streams and REQUEST_MESSAGE); None if unknown."""
        now = self.t
        world = self.world
        if msg_id == MSG_HEARTBEAT:
            return self._heartbeat()
        if msg_id == MSG_AUTOPILOT_VERSION:
            major, minor, patch = (int(x) for x in __version__.split(".")[:3])
            return AutopilotVersion(
                capabilities=MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
                flight_sw_version=(major << 24) | (minor << 16) | (patch << 8) | 255,
                flight_custom_version=b"quadii\x00\x00", uid=0x5155414449490001)
        if msg_id == MSG_HOME_POSITION:
            lat, lon, alt = HOME_LAT_LON_ALT
            return HomePosition(latitude=lat, longitude=lon, altitude=alt,
                                position=world.scenario.initial.position, t=now)
        if msg_id == MSG_SYS_STATUS:
            remaining = max(0.0, 1.0 - self._used_mah / self.config.battery_capacity_mah)
            volts = 3.5 + 0.7 * remaining
            sp = world.onboard.setpoint
            amps = 0.1 + (4.0 * sp.thrust if (sp and self.armed) else 0.0)
            return SysStatus(sensors_present=SENSOR_BITS, sensors_enabled=SENSOR_BITS,
                             sensors_health=SENSOR_BITS, load=0.2, battery_voltage=volts,
                             battery_current=amps, battery_remaining=round(100 * remaining))
        if msg_id == MSG_EXTENDED_SYS_STATE:
            return ExtendedSysState(landed_state=self.landed_state)
        if msg_id == MSG_ATTITUDE_TARGET:
            ref = world.onboard.setpoint
            if ref is None:
                return None
            theta_d = world.onboard.attitude_reference(now)
            q = quat_from_euler(*theta_d.euler) if theta_d else ref.attitude
            return AttitudeTarget(t=now, attitude=q, body_rates=ref.body_rates, thrust=ref.thrust, type_mask=0)
        if msg_id == MSG_DEBUG_VECT:
            d_hat = world.onboard.controller.internals().get("D_hat")
            if isinstance(d_hat, tuple):
                return DisturbanceEstimate(t=now, d_hat=(d_hat[0], d_hat[1], d_hat[2]))
            return None
        if msg_id in (MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION, MSG_ATTITUDE):
            meas = world.telemetry()
            if meas is None:
                return None
            if msg_id == MSG_LOCAL_POSITION_NED:
                return LocalPosition(t=meas.t, position=meas.position, velocity=meas.velocity)
            if msg_id == MSG_ATTITUDE_QUATERNION:
                return AttitudeQuaternion(t=meas.t, attitude=meas.attitude, body_rates=meas.body_rates)
            phi, theta, psi = euler_from_quat(meas.attitude)
            return Attitude(t=meas.t, roll=phi, pitch=theta, yaw=psi, body_rates=meas.body_rates)
        return None

    def mode_name(self) -> str:
        main, sub = self.mode
        for name, parts in PX4_MODES.items():
            if parts == (main, sub):
                return name
        return f"{main}.{sub}"

