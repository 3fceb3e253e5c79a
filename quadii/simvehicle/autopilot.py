"""The simulated vehicle's autopilot: a PX4-like or ArduPilot-like MAVLink endpoint around a world.

Sans-I/O: :meth:`SimAutopilot.handle` takes one decoded frame and returns the
replies; :meth:`SimAutopilot.tick` advances one physics step and returns the
telemetry due at that step. Time is the simulated time of the world (the
vehicle's ``time_boot_ms``); the runner decides how it relates to the wall clock.

The parts, one job each:

* :mod:`~quadii.simvehicle.personality`: PX4 or ArduPilot Copter: ids, mode numbers and names,
  mode-request decoding, arming checks, parameter table, STATUSTEXT wording;
* :mod:`~quadii.simvehicle.flightmodes`: mode kinds and the automatic transitions (a table);
* :mod:`~quadii.simvehicle.setpoints`: SET_ATTITUDE_TARGET validity, stream liveness, lockstep answers;
* :mod:`~quadii.simvehicle.failsafes`: offboard loss and (ArduPilot) GCS loss, in priority order;
* :mod:`~quadii.simvehicle.vertical`: the onboard vertical loops (PX4 descent, ArduPilot altitude);
* :mod:`~quadii.simvehicle.telemetry` / :mod:`~quadii.simvehicle.reports`: when and what it sends.

Behaviour common to both personalities:

* HEARTBEAT at 1 Hz from component 1, type quadrotor; base_mode has CUSTOM_MODE_ENABLED
  and SAFETY_ARMED when armed.
* COMMAND_LONG always gets a COMMAND_ACK (NaN in unused parameters is fine): ARM_DISARM
  (refuses to disarm in the air unless param2 = 21196), DO_SET_MODE, NAV_LAND,
  SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES; anything else is
  UNSUPPORTED.
* SET_ATTITUDE_TARGET is applied only when well formed (:func:`setpoint_problem`), addressed
  to this system, in an offboard-kind mode and armed. Anything else is counted by reason and
  never reaches the attitude loop.
* Telemetry at configurable rates (SET_MESSAGE_INTERVAL): LOCAL_POSITION_NED and
  ATTITUDE_QUATERNION 100 Hz (one sensor sample, one timestamp), ATTITUDE 10 Hz,
  ATTITUDE_TARGET 50 Hz, DEBUG_VECT "DOBS"/"ETA" (D_hat, eta_hat) 50 Hz,
  SYS_STATUS 2 Hz, EXTENDED_SYS_STATE 5 Hz, HOME_POSITION 0.5 Hz, HEARTBEAT 1 Hz.
* Parameter protocol (PARAM_REQUEST_LIST / READ, PARAM_SET -> PARAM_VALUE echo); TIMESYNC answered.
* MAVLink signing (:mod:`link.signing`): the runner's codec rejects unsigned, badly signed
  and replayed frames before they get here; with ``require_signed`` set the autopilot
  also drops any unsigned frame but HEARTBEAT and RADIO_STATUS itself (counted in
  ``frames_ignored``). The codec's rejection counts (``link_rejections``) are reported every
  2 s of vehicle time while they grow: a STATUSTEXT warning to the ground and the log.

As PX4 (``autopilot="px4"``, the default): autopilot 12, custom_mode = main << 16 | sub << 24,
starts in POSCTL; OFFBOARD only while setpoints stream at >= 2 Hz; a DO_SET_MODE without
CUSTOM_MODE_ENABLED is ACKed ACCEPTED and ignored. Offboard loss: no valid setpoint for
COM_OF_LOSS_T (0.5 s) -> AUTO.LAND, level, descent at MPC_LAND_SPEED, disarm COM_DISARM_LAND
after touchdown. Any other mode in the air descends too: the micro vehicle has no onboard
position loop. SET_MODE is not handled (PX4 ground stations use DO_SET_MODE).

As ArduPilot Copter (``autopilot="ardupilot"``): autopilot 3, custom_mode = Copter mode
number, starts in STABILIZE; DO_SET_MODE(1, mode) and SET_MODE change it (SET_MODE is ACKed
with command 11, as ArduPilot does); "Arming motors" / "Disarming motors"; no arming in LAND.
In GUIDED / GUIDED_NOGPS the thrust of SET_ATTITUDE_TARGET is a climb rate (0.5 = hold,
1 = WPNAV_SPEED_UP, 0 = WPNAV_SPEED_DN) flown by the onboard altitude loop, unless GUID_OPTIONS
bit 3 (8) is set: then it is thrust. On the ground a climb rate <= 0 keeps the motors idle.
A rejected target (e.g. a non-unit quaternion) stops: level and hold altitude. No valid target
for GUID_TIMEOUT (3 s): level and hold altitude until the next one. No ground HEARTBEAT for
FS_GCS_TIMEOUT (5 s, FS_GCS_ENABLE != 0) in the air: LAND (LAND_SPEED, disarm on touchdown).
ALT_HOLD levels and holds altitude; STABILIZE in the air (no pilot) descends level.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Mapping

from link.heartbeat import HeartbeatSupervisor, is_gcs_heartbeat
from link.messages import (
    CommandAck,
    CommandLong,
    ExtendedSysState,
    Heartbeat,
    LandedState,
    MavCmd,
    MavResult,
    MavSeverity,
    MavState,
    Message,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    Received,
    SetAttitudeTarget,
    SetMode,
    StatusText,
)
from link.modes import PX4_MODES
from link.timesync import TimeSync
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle import gnss, reports
from quadii.simvehicle.config import SimCounters, SimVehicleConfig
from quadii.simvehicle.failsafes import FailsafeInputs, GcsLoss, Trip, failsafes_for
from quadii.simvehicle.flightmodes import Event, FailsafeKind, FlightState, Kind, ModeId, next_kind
from quadii.simvehicle.flying import CopterFlight, Px4Flight
from quadii.simvehicle.params import gains_from_params
from quadii.simvehicle.paramserver import ParamServer
from quadii.simvehicle.personality import MAV_TYPE_QUADROTOR, Decision, personality_by_name
from quadii.simvehicle.setpoints import (
    ANSWER_STAMP_MATCHES,
    AnswerMatcher,
    SetpointStream,
    setpoint_problem,
)
from quadii.simvehicle.telemetry import (
    DEFAULT_RATES_HZ,
    DEFERRABLE_STREAMS,
    GNSS_STREAMS,
    MSG_ATTITUDE_TARGET,
    MSG_AUTOPILOT_VERSION,
    MSG_DEBUG_VECT,
    MSG_EXTENDED_SYS_STATE,
    MSG_GLOBAL_POSITION_INT,
    MSG_HEARTBEAT,
    MSG_HOME_POSITION,
    MSG_LOCAL_POSITION_NED,
    MSG_SYS_STATUS,
    SENSOR_STREAMS,
    StreamSchedule,
)
from quadii.types import AttitudeThrustSetpoint, Quat, Vec3

log = logging.getLogger(__name__)

__all__ = [
    "ANSWER_STAMP_MATCHES", "DEFERRABLE_STREAMS", "FORCE_DISARM_MAGIC", "LAND", "MSG_ATTITUDE_TARGET",
    "OFFBOARD", "POSCTL", "SimAutopilot", "SimCounters", "SimVehicleConfig",
]

FORCE_DISARM_MAGIC = 21196.0
#: Rejected frames are reported at most this often, vehicle s.
REJECTIONS_REPORT_S = 2.0
#: Message ids accepted unsigned with signing on (HEARTBEAT, RADIO_STATUS; link.signing).
UNSIGNED_OK = frozenset({MSG_HEARTBEAT, 109})
#: the command id ArduPilot's COMMAND_ACK for a SET_MODE message carries (the message id)
SET_MODE_ACK_COMMAND = 11

OFFBOARD = PX4_MODES["OFFBOARD"]
LAND = PX4_MODES["AUTO.LAND"]
POSCTL = PX4_MODES["POSCTL"]


class SimAutopilot:
    """A PX4-like or ArduPilot-like autopilot around a simulated world (see the module docstring)."""

    def __init__(self, world: SimulatedWorld, config: SimVehicleConfig | None = None,
                 wall_clock: Callable[[], float] | None = None) -> None:
        """``wall_clock`` (s) times the supervision of the ground's heartbeat, which the ground sends
        by its wall clock; without it (tests, pure use) simulated time is used for everything."""
        self.world = world
        self._wall = wall_clock
        self.config = config or SimVehicleConfig()
        self.personality = personality_by_name(self.config.autopilot)
        self.counters = SimCounters()
        self.state = FlightState(armed=world.motors_enabled, mode=self.personality.initial_mode,
                                 ground_since=0.0 if world.state.on_ground else None,
                                 took_off=not world.state.on_ground)
        self._params = ParamServer(self.personality.param_specs(world.onboard.gains, self.config.offboard_timeout_s))
        #: the parameter values by name (the table the parameter protocol serves)
        self.params: dict[str, float] = self._params.values
        self._failsafes = failsafes_for(self.personality.name)
        self._hb = HeartbeatSupervisor(self._heartbeat(), accept=is_gcs_heartbeat,
                                       own_sysid=self.config.system_id)
        self._timesync = TimeSync(own_sysid=self.config.system_id, send_requests=False)
        # a vehicle without GNSS has no global position to stream (quadii.simvehicle.gnss)
        rates = {i: hz for i, hz in self.config.rates_hz.items() if world.scenario.gnss or i not in GNSS_STREAMS}
        self._schedule = StreamSchedule(world.dt, rates)
        self._pending: deque[Message] = deque()
        self._stream = SetpointStream()
        self._answers = AnswerMatcher()
        self._flight: Px4Flight | CopterFlight = CopterFlight(self) if self.personality.ardupilot else Px4Flight(self)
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
    def armed(self) -> bool:
        return self.state.armed

    @property
    def mode(self) -> ModeId:
        return self.state.mode

    @property
    def failsafe(self) -> bool:
        """A failsafe holds (PX4: until disarmed or back in OFFBOARD)."""
        return bool(self.state.tripped)

    @property
    def kind(self) -> Kind:
        return self.personality.kind(self.state.mode)

    @property
    def in_offboard(self) -> bool:
        """In the mode the ground flies (PX4 OFFBOARD, ArduPilot GUIDED / GUIDED_NOGPS)."""
        return self.kind is Kind.OFFBOARD

    @property
    def landed(self) -> bool:
        return self.state.ground_since is not None

    @property
    def last_setpoint_t(self) -> float | None:
        return self._stream.last_t

    @property
    def awaiting_answer(self) -> bool:
        """A position frame was sent and lockstep waits for the setpoint answering it."""
        return self._answers.awaiting

    @property
    def landed_state(self) -> int:
        if self.landed:
            return int(LandedState.ON_GROUND)
        kind = self.kind
        if self.armed and (kind is Kind.LAND if self.personality.ardupilot else kind is not Kind.OFFBOARD):
            return int(LandedState.LANDING)
        return int(LandedState.IN_AIR)

    def setpoints_streaming(self, now: float) -> bool:
        """Valid setpoints at >= 2 Hz for more than a second (PX4's condition for OFFBOARD)."""
        return self._stream.streaming(now)

    def mode_name(self) -> str:
        return self.personality.mode_name(self.state.mode)

    def _heartbeat(self) -> Heartbeat:
        p, s = self.personality, self.state
        # ArduPilot's GUID_TIMEOUT hold is no failsafe to it (any_failsafe_triggered): still ACTIVE
        critical = s.tripped - {FailsafeKind.OFFBOARD_LOSS} if p.ardupilot else s.tripped
        status = MavState.CRITICAL if critical else (MavState.ACTIVE if s.armed else MavState.STANDBY)
        return Heartbeat(type=MAV_TYPE_QUADROTOR, autopilot=p.autopilot, base_mode=p.base_mode(s.mode, s.armed),
                         custom_mode=p.custom_mode(s.mode), system_status=int(status))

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
        elif isinstance(m, (CommandLong, ParamRequestList, ParamRequestRead, ParamSet, SetMode)):
            if m.target_system not in (0, self.config.system_id):
                self.counters.frames_ignored += 1
            elif isinstance(m, CommandLong):
                out += self._on_command(m, rx)
            elif isinstance(m, SetMode):
                out += self._on_set_mode(m)
            elif isinstance(m, (ParamRequestList, ParamRequestRead)):
                out += self._params.on_request(m)
            else:
                out += self._on_param_set(m)
        out += self._drain_pending()
        return out

    def _on_setpoint(self, m: SetAttitudeTarget) -> None:
        ardupilot = self.personality.ardupilot
        reason = setpoint_problem(m, self.config.system_id, ardupilot=ardupilot)
        if reason:
            self.counters.reject(reason)
            log.debug("setpoint rejected: %s", reason)
            if ardupilot and reason != "wrong_target_system" and self.in_offboard and self.armed:
                self._flight.hold("rejected target")      # ArduPilot's handler stops: mode_guided.init
            return
        self.counters.setpoints_accepted += 1
        self._stream.note(self.t)
        self._answers.received(m.t)
        if self.in_offboard and self.armed:
            if ardupilot:
                self.state.tripped.discard(FailsafeKind.OFFBOARD_LOSS)      # a new target ends the hold
            self._flight.target(m)

    def fly(self, attitude: Quat, rates: Vec3, thrust: float) -> None:
        """Hand one attitude + thrust setpoint to the onboard loop."""
        self.world.onboard.set_setpoint(AttitudeThrustSetpoint(
            t=self.t, attitude=attitude, body_rates=rates, thrust=thrust,
            collective=self.world.scenario.nominal.normalized_to_collective(thrust)))
        if thrust > 0.0 and self.state.ground_since is not None and not self.world.state.on_ground:
            self.state.ground_since = None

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
            return [self._ack(cmd, rx, self._set_mode(cmd.param1, cmd.param2, cmd.param3))]
        if c == 21:   # MAV_CMD_NAV_LAND
            if not self.armed:
                return [self._ack(cmd, rx, MavResult.DENIED)]
            self._transition(Event.LAND_COMMAND, "land command")
            return [self._ack(cmd, rx, MavResult.ACCEPTED)]
        if c == MavCmd.SET_MESSAGE_INTERVAL:
            return [self._ack(cmd, rx, self._message_interval(cmd))]
        if c in (MavCmd.REQUEST_MESSAGE, MavCmd.REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = MSG_AUTOPILOT_VERSION if c == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES else (
                int(cmd.param1) if math.isfinite(cmd.param1) else -1)
            reply = self._one_message(msg_id)
            if reply is None:
                return [self._ack(cmd, rx, MavResult.UNSUPPORTED)]
            return [self._ack(cmd, rx, MavResult.ACCEPTED), reply]
        self.counters.commands_unsupported += 1
        return [self._ack(cmd, rx, MavResult.UNSUPPORTED)]

    def _message_interval(self, cmd: CommandLong) -> MavResult:
        msg_id = int(cmd.param1) if math.isfinite(cmd.param1) else -1
        if msg_id not in (*DEFAULT_RATES_HZ, MSG_HEARTBEAT):
            return MavResult.UNSUPPORTED
        interval_us = cmd.param2
        if not math.isfinite(interval_us):
            return MavResult.DENIED     # MAVSDK-style NaN: not an interval
        if interval_us == 0:
            hz = DEFAULT_RATES_HZ.get(msg_id, 1.0)
        elif interval_us < 0:
            hz = 0.0
        else:
            hz = 1e6 / interval_us
        self._schedule.set_rate(msg_id, hz)
        return MavResult.ACCEPTED

    def _decided(self, d: Decision) -> MavResult:
        if d.text:
            self._status(d.severity, d.text)
        return d.result

    def _arm_disarm(self, cmd: CommandLong) -> MavResult:
        force = cmd.param2 == FORCE_DISARM_MAGIC
        s, p = self.state, self.personality
        if cmd.param1 == 1.0:
            if s.armed:
                return MavResult.ACCEPTED
            d = p.arm_check(s.mode, self.landed, force)
            if d.result != MavResult.ACCEPTED:
                return self._decided(d)
            s.armed = True
            self.world.motors_enabled = True
            s.tripped.clear()
            s.armed_at = s.offboard_since = self.t
            s.took_off = False
            s.hold = False
            s.target = None
            s.climb_rate = 0.0
            self._status(MavSeverity.INFO, p.armed_text())
            return MavResult.ACCEPTED
        if cmd.param1 == 0.0:
            if not s.armed:
                return MavResult.ACCEPTED
            d = p.disarm_check(self.landed, force)
            if d.result != MavResult.ACCEPTED:
                return self._decided(d)
            self._disarm("Disarmed by external command" + (" (forced)" if force else ""))
            return MavResult.ACCEPTED
        return MavResult.DENIED

    def _disarm(self, why: str) -> None:
        s = self.state
        s.armed = False
        s.descending = False
        self.world.motors_enabled = False
        self.world.onboard.reset()
        s.tripped.clear()
        after = next_kind(self.personality.transitions, self.kind, Event.DISARMED)
        if after is not None:
            s.mode = self.personality.mode_for(after)
        self._status(MavSeverity.INFO, self.personality.disarmed_text(why))

    def _on_set_mode(self, m: SetMode) -> list[Message]:
        """SET_MODE: ArduPilot changes mode and ACKs with command 11; PX4's simulator ignores it."""
        if not self.personality.ardupilot:
            self.counters.frames_ignored += 1
            return []
        result = self._set_mode(float(m.base_mode), float(m.custom_mode), 0.0)
        return [CommandAck(command=SET_MODE_ACK_COMMAND, result=int(result), target_system=0, target_component=0)]

    def _set_mode(self, base_mode: float, custom_mode: float, sub_mode: float) -> MavResult:
        if self.config.fake_mode_change:
            return MavResult.ACCEPTED
        d = self.personality.mode_request(base_mode, custom_mode, sub_mode)
        if d.mode is None:
            return self._decided(d)
        kind = self.personality.kind(d.mode)
        s = self.state
        if kind is Kind.OFFBOARD:
            if not self.personality.ardupilot and not self.setpoints_streaming(self.t):
                self._status(MavSeverity.CRITICAL, "Switching to Offboard rejected: no setpoints")
                return MavResult.TEMPORARILY_REJECTED
            s.tripped.discard(FailsafeKind.OFFBOARD_LOSS)
            s.offboard_since = self.t
            s.descending = False
            if self.personality.ardupilot:
                s.target, s.hold = None, True     # level and hold until the first target
            else:
                s.tripped.clear()
        s.mode = d.mode
        if kind is not Kind.OFFBOARD and self.armed and not self.landed:
            self._flight.start_descent(f"{self.mode_name()} mode")
        return MavResult.ACCEPTED

    def _transition(self, event: Event, why: str) -> bool:
        """Apply the personality's automatic transition for ``event``; False if it changes nothing."""
        after = next_kind(self.personality.transitions, self.kind, event)
        if after is None:
            return False
        self.state.mode = self.personality.mode_for(after)
        if after is not Kind.OFFBOARD and self.armed and not self.landed:
            self._flight.start_descent(why)
        return True

    def _on_param_set(self, m: ParamSet) -> list[Message]:
        echo, warning = self._params.on_set(m)
        if warning:
            self._status(MavSeverity.WARNING, warning)
        elif echo:
            onboard = self.world.onboard
            onboard.set_gains(gains_from_params(self.params, onboard.gains))
            if isinstance(self._flight, CopterFlight):
                self._flight.params_changed()
        return list(echo)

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
        world, sched = self.world, self._schedule
        k = world.steps + n
        dt = world.dt
        hb_due = sched.hb_due
        if n < 1 or k % sched.gcd or hb_due is None or k * dt >= hb_due:
            return None
        if world.sensor.params.delay_s < (n + 1) * dt:
            return None
        supervise_every = sched.period(MSG_LOCAL_POSITION_NED, 10)
        if world.steps + (-world.steps % supervise_every) < k:
            return None          # the monitors run in between: what they raise must go out first
        due = sched.due(k, self.config.disabled_streams)
        if not due or not all(msg_id in SENSOR_STREAMS or msg_id in DEFERRABLE_STREAMS for msg_id in due):
            return None
        if SENSOR_STREAMS.isdisjoint(due):
            return None
        meas = world.sensor.sample(k * dt)          # what world.telemetry() gives at step k
        sched.sent_ahead = k
        out: list[Message] = []
        if meas is None:
            return out
        for msg_id in due:
            if msg_id in SENSOR_STREAMS:
                out.append(reports.sensor_message(msg_id, meas))
                if msg_id == MSG_LOCAL_POSITION_NED:
                    self._answers.sent(meas.t)
        return out

    def quiet_steps(self, after: int = 0) -> int:
        """How many steps from the current one (``after`` steps on) have no telemetry due (0: some is due then).

        :meth:`advance` may run that many steps without :meth:`telemetry_now` missing anything
        (``after`` > 0: once the steps before them ran, with their telemetry taken).
        """
        return self._schedule.quiet_steps(self.world.steps + after)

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
        every = self._schedule.period(MSG_LOCAL_POSITION_NED, 10)
        dt = world.dt
        end = world.steps + n
        while world.steps < end:
            if world.steps % every == 0:
                self._supervise(every * dt)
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

    # ------------------------------------------------------------------ the vehicle's own loops
    def _supervise(self, period: float) -> None:
        """Failsafes, the onboard vertical loops, touchdown and auto-disarm (every ``period`` s)."""
        now, state, s = self.t, self.world.state, self.state
        if self.link_rejections is not None and now >= self._rejections_due:
            self._rejections_due = now + REJECTIONS_REPORT_S
            self._report_link_rejections()
        on_ground = state.on_ground or (state.position[2] < 0.01 and abs(state.velocity[2]) < 0.05)
        if on_ground and s.ground_since is None:
            s.ground_since = now
        elif not on_ground and state.position[2] > 0.05:
            s.ground_since = None
            s.took_off = True
        self._check_failsafes(now)
        if not s.armed:
            return
        self._flight.supervise(now, period)

    def _check_failsafes(self, now: float) -> None:
        s = self.state
        if FailsafeKind.GCS_LOSS in s.tripped and GcsLoss.cleared(self._failsafe_inputs(now)):
            s.tripped.discard(FailsafeKind.GCS_LOSS)
            self._status(MavSeverity.WARNING, "GCS Failsafe Cleared")
        if not s.armed:
            return
        inputs = self._failsafe_inputs(now)
        for failsafe in self._failsafes:
            trip = failsafe.check(inputs)
            if trip is not None:
                self._on_trip(trip)
                return

    def _failsafe_inputs(self, now: float) -> FailsafeInputs:
        last_gcs = self._hb.last_seen
        gcs_silence = math.inf if last_gcs is None else (self._wall() if self._wall else now) - last_gcs
        silence = self._stream.silent_for(now)
        if self.personality.ardupilot:     # GUID_TIMEOUT counts from the mode's start at the latest
            silence = min(silence, now - self.state.offboard_since)
        return FailsafeInputs(now=now, armed=self.armed, landed=self.landed, kind=self.kind,
                              tripped=frozenset(self.state.tripped), setpoint_silence=silence,
                              gcs_silence=gcs_silence, params=self.params)

    def _on_trip(self, trip: Trip) -> None:
        s = self.state
        self.counters.failsafes += 1
        s.tripped.add(trip.kind)
        if trip.text:
            self._status(trip.severity, trip.text)
        if trip.event is Event.GCS_LOST and self.landed:
            self._disarm("GCS failsafe on the ground")      # Copter: should_disarm_on_failsafe
            return
        if not self._transition(trip.event, trip.kind.value) and trip.event is Event.TARGETS_LOST:
            self._flight.hold("GUID_TIMEOUT")               # ArduPilot: level and hold in the mode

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

    def _battery(self, dt: float, steps: int = 1) -> None:
        """Battery drain over ``steps`` steps of ``dt`` s (:func:`reports.battery_amps`). One addition
        per step, so a stretch sums exactly as step by step."""
        drain = reports.battery_amps(self.world, self.armed) * dt / 3.6
        used = self._used_mah
        for _ in range(steps):
            used += drain
        self._used_mah = used

    # ------------------------------------------------------------------ telemetry out
    def _telemetry(self, k: int) -> tuple[list[Message], list[Message]]:
        """(messages the ground's answer may depend on, deferrable ones) due at step ``k``."""
        out: list[Message] = []
        sched = self._schedule
        now = self.t
        if sched.hb_due is None or now >= sched.hb_due:
            # our HEARTBEAT at 1 Hz of vehicle time, with the current arm state and mode
            sched.hb_due = now + self._hb.period - 1e-9
            out.append(self._heartbeat())
            # the ground's heartbeat is supervised on the clock it is sent by (the wall clock in
            # lockstep, where vehicle time runs faster); what poll would send is ours, sent above
            self._hb.poll(self._wall() if self._wall else now)
        due = sched.due(k, self.config.disabled_streams)
        later: list[Message] = []
        if not due:
            return out, later
        if sched.sent_ahead == k:
            due = [msg_id for msg_id in due if msg_id not in SENSOR_STREAMS]   # sent already (telemetry_ahead)
        sched.sent_ahead = None
        meas = None
        if not SENSOR_STREAMS.isdisjoint(due):
            meas = self.world.telemetry()
        for msg_id in due:
            if msg_id in SENSOR_STREAMS:
                if meas is not None:
                    out.append(reports.sensor_message(msg_id, meas))
                    if msg_id == MSG_LOCAL_POSITION_NED:
                        self._answers.sent(meas.t)
                continue
            dst = later if msg_id in DEFERRABLE_STREAMS else out
            msg = self._one_message(msg_id)
            if msg is not None:
                dst.append(msg)
            if msg_id == MSG_DEBUG_VECT:
                bound = reports.bound_estimate(self.world)
                if bound is not None:
                    dst.append(bound)
        return out, later

    def _one_message(self, msg_id: int) -> Message | None:
        """One instance of a message (for streams and REQUEST_MESSAGE); None if unknown."""
        world = self.world
        if msg_id == MSG_HEARTBEAT:
            return self._heartbeat()
        if msg_id == MSG_AUTOPILOT_VERSION:
            return reports.autopilot_version()
        if msg_id == MSG_HOME_POSITION:
            return reports.home_position(world)
        if msg_id in GNSS_STREAMS:
            if not world.scenario.gnss:
                return None
            if msg_id == MSG_GLOBAL_POSITION_INT:
                return gnss.global_position(world, reports.HOME_LAT_LON_ALT)
            return gnss.gps_raw(world, reports.HOME_LAT_LON_ALT)
        if msg_id == MSG_SYS_STATUS:
            return reports.sys_status(world, self.armed, self._used_mah, self.config.battery_capacity_mah)
        if msg_id == MSG_EXTENDED_SYS_STATE:
            return ExtendedSysState(landed_state=self.landed_state)
        if msg_id == MSG_ATTITUDE_TARGET:
            return reports.attitude_target(world)
        if msg_id == MSG_DEBUG_VECT:
            return reports.disturbance_estimate(world)
        if msg_id in SENSOR_STREAMS:
            meas = world.telemetry()
            return None if meas is None else reports.sensor_message(msg_id, meas)
        return None
