"""The flight director: one offboard flight from connection to disarm, sans-I/O.

Feed it every decoded frame (:meth:`FlightDirector.on_frame`) and call
:meth:`FlightDirector.poll` often; both return the messages to send. ``now`` is
the ground's monotonic wall clock (s) and drives the protocol timeouts; the
position controller runs on the **vehicle's** telemetry timestamps, one update
per accepted LOCAL_POSITION_NED sample, each answered by one SET_ATTITUDE_TARGET.

Phases: see :mod:`quadii.ground.phases` (their legal changes are one table there).

The parts: the position samples pass :mod:`~quadii.ground.telemetry_gate` (clock, order,
glitches, consistency); the law runs in :mod:`~quadii.ground.control_step` (shared with replay
and simulate); the failsafes are the objects of :mod:`~quadii.ground.failsafes` in priority
order; the state between frames is one :class:`~quadii.ground.flight_state.FlightState`.

Once the vehicle may be armed, every way out goes through DISARM (:mod:`~quadii.ground.disarm`):
a refusal after arming disarms, sees the disarm confirmed, then ends with the refusal's outcome;
a disarm never confirmed ends ``LEFT_ARMED`` (exit code 10); only a lost link ends without it,
saying in one line that the vehicle may still be armed.
"""

from __future__ import annotations

import logging
import math

from link.messages import LocalPosition, Message, Received, SetAttitudeTarget
from link.modes import profile_by_name
from quadii.control.base import PositionCommand
from quadii.control.gains import ControllerConfig
from quadii.errors import ControlError
from quadii.ground import preflight
from quadii.ground.config import GroundConfig
from quadii.ground.control_step import ControlStep
from quadii.ground.disarm import DisarmNews, DisarmSequence, DisarmState
from quadii.ground.failsafes import (
    LANDING_WHY,
    PER_SAMPLE,
    PERIODIC,
    Action,
    FailsafeAction,
    FailsafeKind,
    FlightContext,
    VehicleLost,
    first_fired,
)
from quadii.ground.flight_plan import (
    landing_plan,
    level_descent_setpoint,
    level_setpoint,
    reference_at,
    takeoff_plan,
    touchdown,
)
from quadii.ground.flight_state import FlightRecord, FlightState, FlightStats, TrackingScore
from quadii.ground.flight_view import FlightView
from quadii.ground.latency import LatencyEstimate
from quadii.ground.phases import ARMED_PHASES, FLYING, FlightEvent, Outcome, Phase, Trigger, next_phase
from quadii.ground.telemetry_gate import GateLimits, PositionGate, Rejection
from quadii.ground.thrust_check import CheckState, ThrustModeCheck
from quadii.ground.vehicle_link import VehicleLink
from quadii.model.params import VehicleParams
from quadii.rotation import euler_from_quat
from quadii.trajectory import Trajectory
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, VehicleState

__all__ = ["FLYING", "FlightDirector", "FlightEvent", "FlightRecord", "FlightStats", "Outcome", "Phase",
           "TrackingScore"]

log = logging.getLogger(__name__)

#: the level, slowly descending setpoints of a blind descent go out this often, wall s
BLIND_SEND_PERIOD_S = 0.02
#: the Python log level of an event's kind (every other kind: INFO)
_LOG_LEVELS = {"error": logging.ERROR, "failsafe": logging.WARNING, "warning": logging.WARNING}


class FlightDirector(FlightView):
    """One flight. See the module docstring.

    Args:
        config: the ground settings.
        nominal: nominal vehicle parameters (what the controllers are told).
        controller: the controller configuration (laws, gains, limits).
        trajectory: the path to fly (started from the vehicle's state).
        profile: "px4", "ardupilot", "quadii" or None to detect it from the HEARTBEAT.
        baud: the serial baud rate, for the link budget (None on UDP/TCP).
        signed: frames carry signatures (for the link budget).
        lockstep: the vehicle is a lockstep simulation (its clock waits for the ground's
            answers): the state predictor never runs (no delay to predict over).
    """

    def __init__(self, config: GroundConfig, nominal: VehicleParams, controller: ControllerConfig,
                 trajectory: Trajectory, *, profile: str | None = None, baud: int | None = None,
                 signed: bool = False, lockstep: bool = False) -> None:
        self.config = config
        self.nominal = nominal
        self.controller_config = controller
        self.trajectory = trajectory
        self.baud = baud
        self.signed = signed
        self.phase = Phase.CONNECT
        self.outcome: Outcome | None = None
        self.events: list[FlightEvent] = []
        self.record = FlightRecord()
        #: the trajectory phase is scored from this long after it began, vehicle s
        self.score_after_s = 10.0
        self.stats = FlightStats()
        self.state = FlightState()
        self.link = VehicleLink(config, profile_by_name(profile) if profile else None)
        if lockstep:        # a simulated vehicle whose clock waits for our answers: no state prediction
            self.link.delays.vehicle_clock_waits()
        self._gate = PositionGate(GateLimits.of(config), self.link.clock)
        self.step = ControlStep(nominal, controller)
        self.last_state: VehicleState | None = None
        self.last_telemetry_wall: float | None = None
        self._height_at_blind: float | None = None
        self._rate_window: list[float] = []      # wall s of each position sample during PREFLIGHT
        self._disarm = DisarmSequence(config)
        self._thrust_check: ThrustModeCheck | None = None
        self._plan: Trajectory | None = None
        self._started = False
        self.last_setpoint: AttitudeThrustSetpoint | None = None
        self.last_command: PositionCommand | None = None
        self.last_reference: ReferenceSample | None = None
        #: the last step's delay facts for /ground/reference: sample time, the law's flags, the delays
        self.last_step_log: dict[str, object] = {}
        self._out: list[Message] = []
        #: when set (``--duration``), the trajectory phase lasts this long whatever the trajectory
        self.flight_duration_s: float | None = None
        #: the simulator's true m/b when flying ``--sim`` (for the summary), else None
        self.mb_true: float | None = None
        #: ``quadii fly --check``: connect and run every preflight check, then end; never arm
        self.check_only = False

    # ================================================================== events and phases
    def _event(self, now: float, kind: str, text: str) -> None:
        ev = FlightEvent(now, self.vehicle_time, kind, text)
        self.events.append(ev)
        log.log(_LOG_LEVELS.get(kind, logging.INFO), "%s: %s", kind, text)

    def _go(self, trigger: Trigger, now: float, why: str = "") -> None:
        """Change phase through the table (an illegal change raises ProtocolError: a bug here)."""
        phase = next_phase(self.phase, trigger)
        self.phase = phase
        self.state.phase_since = now
        self.record.phases.append((phase.value, now, self.vehicle_time))
        self._event(now, "phase", f"{phase.value}" + (f": {why}" if why else ""))

    def _fail(self, outcome: Outcome, now: float, text: str) -> None:
        """End the flight now with ``outcome`` (nothing more can be sent, or nothing was armed)."""
        if self.phase in ARMED_PHASES and outcome is not Outcome.LEFT_ARMED and self.armed is not False:
            text += "; the vehicle may still be ARMED: disarm it by RC or its kill switch"
        self._event(now, "error", text)
        self.outcome = outcome
        self._go(Trigger.FAIL, now, text)

    def _refuse_armed(self, outcome: Outcome, now: float, text: str) -> None:
        """A refusal after arming: disarm (confirmed) first, then end with ``outcome``."""
        self._event(now, "error", text)
        self.state.pending_outcome = int(outcome)
        self.state.pending_text = text
        self._go(Trigger.DISARM, now, "disarming after: " + text)
        self._request_disarm(now)

    def _failsafe(self, now: float, kind: FailsafeKind, reason: str, action: str) -> None:
        self.record.failsafes.append((kind.value, reason, self.vehicle_time))
        self._event(now, "failsafe", f"{kind.value}: {reason} -> {action}")

    # ================================================================== input
    def on_frame(self, rx: Received, now: float) -> list[Message]:
        """One decoded frame from the link; returns what to send now."""
        if not self._started:
            self._start(now)
        out, news = self.link.on_frame(rx, now)
        self._out += out
        self.stats.foreign_frames = self.link.foreign_frames
        for kind, text in news.notes:
            self._event(now, kind, text)
        if news.position is not None:
            self._on_position(news.position, news.nonfinite, now)
        return self._take_out()

    def _take_out(self) -> list[Message]:
        out = self._out
        self._out = []
        return out

    def _start(self, now: float) -> None:
        self._started = True
        self.phase = Phase.CONNECT
        self.state.phase_since = now
        self.record.phases.append((Phase.CONNECT.value, now, None))
        self._event(now, "phase", "connect: waiting for the vehicle's HEARTBEAT")

    # ================================================================== telemetry and control
    def _on_position(self, m: LocalPosition, nonfinite: bool, now: float) -> None:
        if nonfinite:
            self.stats.telemetry_rejected += 1
            return
        verdict = self._gate.judge(m.t, m.position, m.velocity, now, predicting=self.last_setpoint is not None)
        if verdict.message:
            self._event(now, "warning", verdict.message)
        if verdict.rejected is not None:
            if verdict.rejected in (Rejection.GLITCH, Rejection.INCONSISTENT):
                self.stats.telemetry_glitches += 1
                if self.last_setpoint is not None and self.phase in FLYING and not self.state.stale:
                    self._send_setpoint(self.last_setpoint)     # keep the stream going, trust nothing new
            else:
                self.stats.telemetry_rejected += 1
            return
        if verdict.untrusted:
            return      # accepted by itself, but the stream is not trusted: the ground flies blind
        att = self.last_attitude or (1.0, 0.0, 0.0, 0.0)
        state = VehicleState(t=m.t, position=m.position, velocity=m.velocity, attitude=att)
        self.last_state = state
        self.stats.telemetry_samples += 1
        self.last_telemetry_wall = now
        if self.phase is Phase.PREFLIGHT:
            self._rate_window.append(now)       # only the preflight rate check reads it
        if self.state.stale:
            self._telemetry_back(now)
        if self.phase in (Phase.STREAM, Phase.ARM, Phase.OFFBOARD, Phase.DISARM) or \
                (self.phase is Phase.DONE and self.state.streamed_since is not None):
            self._send_idle(state)      # zero thrust, level; after the end only to go on with a stream
        elif self.phase in FLYING and not self.state.stale:
            self._control(state, now, self.link.delays.on_sample(m.t, now))
        else:
            self.link.delays.on_sample(m.t, now)

    def _telemetry_back(self, now: float) -> None:
        """Position samples flow again after a blind stretch: land from where the vehicle is."""
        st = self.state
        st.stale = False
        st.blind_since = None
        self._height_at_blind = None
        self._event(now, "info", "telemetry back")
        if self.phase in FLYING:
            self._begin_land(now, why=st.stale_why)

    def _send_idle(self, state: VehicleState) -> None:
        self._send_setpoint(level_setpoint(state, state.t, 0.0, 0.0))     # zero thrust, level

    def _streamed_for(self) -> float:
        """Vehicle seconds of setpoint streaming so far (PX4 counts in its own time)."""
        if self.state.streamed_since is None or self.last_state is None:
            return 0.0
        return self.last_state.t - self.state.streamed_since

    def _send_setpoint(self, sp: AttitudeThrustSetpoint) -> None:
        assert self.vehicle is not None
        if self.state.streamed_since is None:
            self.state.streamed_since = sp.t
        self.last_setpoint = sp
        self.stats.setpoints_sent += 1
        self._out.append(SetAttitudeTarget.from_setpoint(sp, self.vehicle[0], self.vehicle[1]))

    def _context(self, now: float) -> FlightContext:
        s = self.last_state
        return FlightContext(
            now=now, phase=self.phase, state=self.state, config=self.config,
            last_frame_wall=self.link.last_frame_wall, last_telemetry_wall=self.last_telemetry_wall,
            position=s.position if s is not None else None, height_at_blind=self._height_at_blind,
            landed=self.link.on_ground(now), untrusted=self._gate.untrusted,
            rtt_problem=preflight.rtt_problem(self.recent_rtt_s, self.config),
            left_offboard=self.link.left_offboard(), mode_name=self.mode_name, vehicle_t=s.t if s is not None else None)

    def _control(self, state: VehicleState, now: float, delays: LatencyEstimate) -> None:
        """One control step on an accepted sample in flight: failsafes, the law, touchdown, the setpoint.

        The law runs at the vehicle time its setpoint will act (the sample's time plus the delay
        estimate's horizon: docs/latency.md), on the sample predicted there; the score compares
        the sample with the reference at the sample's own time.
        """
        assert self._plan is not None
        st = self.state
        st.outside_count = st.outside_count + 1 if preflight.outside_fence(state.position, self.config) else 0
        st.note_height(state.position[2])
        fired = first_fired(PER_SAMPLE, self._context(now))
        if fired is not None:
            self._apply(fired, now)
        t = self.step.target_time(state.t, delays.horizon_s)
        ref = reference_at(self._plan.sample(t - st.plan_t0), t, self._hold_point(state, now))
        self.last_reference = ref
        adapt, airborne = not self.link.left_offboard(), not self.link.on_ground(now)
        self.last_step_log = {"t_sample_s": state.t, "adapt": adapt, "airborne": airborne,
                              "round_trip_s": self.step.round_trip_s, "horizon_s": delays.horizon_s,
                              "sample_age_s": delays.sample_age_s, "uplink_s": delays.uplink_s}
        try:
            out = self.step.update(t, state, ref, adapt=adapt, airborne=airborne)
            sp = out.setpoint
            if not all(math.isfinite(x) for x in (*sp.attitude, *sp.body_rates, sp.thrust)):
                raise ControlError(f"non-finite setpoint (thrust {sp.thrust}, q {sp.attitude})")
        except (ControlError, ArithmeticError, ValueError) as err:
            self._law_failed(now, str(err))
            return
        if out.fault:
            self._controller_fault(now, out.fault)
        self.last_command = out.command
        if self.phase is Phase.TRAJECTORY:
            ref_now = ref if t == state.t else self._plan.sample(state.t - st.plan_t0)
            self.record.add_sample(state.t, state.position, ref_now.position, self.score_after_s)
        if self.phase is Phase.LAND and self._touched_down(state):
            self._event(now, "info", f"touchdown at {preflight.fmt_vec(state.position)} m")
            self._go(Trigger.TOUCHDOWN, now, "touchdown")
            self._request_disarm(now)
            self._send_idle(state)
            return
        self._send_setpoint(sp)

    def _apply(self, fired: FailsafeAction, now: float) -> None:
        """Carry out a failsafe's action (see :class:`quadii.ground.failsafes.Action`)."""
        st = self.state
        kind, reason, action = fired.kind, fired.reason, fired.action
        if action is Action.END:
            self._fail(Outcome.LINK_LOST, now, f"vehicle lost: {reason}; its own failsafe must land it")
        elif action is Action.BLIND_DESCENT:
            self._failsafe(now, kind, reason, action.value)
            self._go_blind(now, "after the position stream was untrusted" if kind is FailsafeKind.TELEMETRY_UNTRUSTED
                           else "after stale telemetry")
        elif action is Action.DISARM:
            self._failsafe(now, kind, reason, "take it as landed and disarm")
            self._go(Trigger.DISARM, now, "blind descent over")
            self._request_disarm(now)
        elif action is Action.LAND_HERE:
            self._failsafe(now, kind, reason, "land")
            st.failsafe_landing = True
            self._begin_land(now, why=LANDING_WHY.get(kind, kind.value))
        elif action is Action.LAND_VEHICLE_IN_CHARGE:
            # its own failsafe (offboard loss) or the pilot flies it now and our setpoints are
            # ignored: never go on with the trajectory (we do not ask for offboard again). The law
            # is not switched here: if the ignored setpoints wind the I&I estimate up to its
            # bounds, the controller failsafe switches to eq. (47), and replay does the same
            st.vehicle_in_charge = True
            self._failsafe(now, kind, reason, action.value)
            if self.phase is not Phase.LAND:
                self._begin_land(now, why="the vehicle left offboard")

    def _touched_down(self, state: VehicleState) -> bool:
        st = self.state
        done, st.touchdown_since = touchdown(state, self.link.landed_state, st.touchdown_since, self.config)
        return done

    def _hold_point(self, state: VehicleState, now: float) -> tuple[float, float] | None:
        """The horizontal point a fault landing holds (world ENU, m); see FlightState.hold_point."""
        hold, moved = self.state.hold_point(state.position, self._gate.resets)
        if moved and hold is not None:
            self._event(now, "warning", f"the position jumped: the landing now holds ({hold[0]:.2f}, {hold[1]:.2f}) m")
        return hold

    def _go_blind(self, now: float, why: str) -> None:
        """Level, slowly descending setpoints from now on, until telemetry is back or the bound."""
        if self.state.go_blind(now, why):
            self._height_at_blind = self.last_state.position[2] if self.last_state is not None else None

    def _controller_fault(self, now: float, why: str) -> None:
        """The I&I law faulted and the step switched to eq. (47) (bumpless); land if so configured."""
        if self.config.on_estimator_fault == "nominal":
            self._failsafe(now, FailsafeKind.CONTROLLER, why, "switch to the nominal controller (eq. 47)")
            return
        self._failsafe(now, FailsafeKind.CONTROLLER, why, "land with the nominal controller")
        if self.phase is not Phase.LAND:
            self.state.failsafe_landing = True
            self._begin_land(now, why="controller fault")

    def _law_failed(self, now: float, why: str) -> None:
        """Even eq. (47) gives no usable setpoint (e.g. absurd gains): level, descend blind, disarm."""
        self._failsafe(now, FailsafeKind.CONTROLLER, f"no usable setpoint: {why}", Action.BLIND_DESCENT.value)
        self._gate.untrusted = True     # never fly on the law again this flight
        self._go_blind(now, "after the controller failed")
        if self.last_state is not None:
            self._send_stale_descent(self.last_state, 0.0)

    # ================================================================== the plan
    def _begin_takeoff(self, now: float) -> None:
        assert self.last_state is not None
        s = self.last_state
        plan = takeoff_plan(s, self.trajectory, self.config, self.flight_duration_s)
        st = self.state
        self._plan = plan.plan
        st.plan_t0 = s.t
        st.takeoff_s, st.trajectory_s = plan.takeoff_s, plan.trajectory_s
        st.begin_climb(s.position[2], self.trajectory.sample(0.0).position[2])
        self.step.reset(self.link.delays.rtt_s or 0.0)     # the gains for the round trip now
        self._go(Trigger.OFFBOARD, now, f"climbing {plan.climb_m:.2f} m in {plan.takeoff_s:.1f} s")

    def _begin_land(self, now: float, *, why: str, from_reference: bool = False) -> None:
        """Descend to the ground: from the measured state (a fault), or from the reference (the plan's end)."""
        s = self.last_state
        if s is None:
            return
        if from_reference and self.last_reference is not None:
            p0, v0 = self.last_reference.position, self.last_reference.velocity
        else:
            p0, v0 = s.position, s.velocity
        st = self.state
        self._plan = landing_plan(p0, v0, euler_from_quat(s.attitude)[2], self.config.land_speed_mps,
                                  brake=not from_reference)
        st.plan_t0 = s.t
        st.land_started_t = s.t
        st.touchdown_since = None
        st.land_hold = None if from_reference else (p0[0], p0[1])
        st.land_hold_resets = self._gate.resets
        self._go(Trigger.LAND, now, why)

    # ================================================================== time
    def poll(self, now: float) -> list[Message]:
        """Timeouts, phase transitions and periodic messages; returns what to send now."""
        if not self._started:
            self._start(now)
        out, notes = self.link.poll(now)
        self._out += out
        for kind, text in notes:
            self._event(now, kind, text)
        self._step(now)
        return self._take_out()

    def _step(self, now: float) -> None:
        phase = self.phase
        if phase is Phase.CONNECT:
            self._connect_step(now)
        elif phase is Phase.PREFLIGHT:
            check = self._thrust_check
            if check is not None:
                check.on_results(self.link.param_results(), now)
            waited = now - self.state.phase_since
            asking = check is not None and check.state is CheckState.PENDING and \
                waited < self.config.preflight_window_s + self.config.mode_timeout_s
            if waited >= self.config.preflight_window_s and not asking:
                problems = self._preflight_problems(now)
                if problems:
                    self._fail(Outcome.PREFLIGHT_FAILED, now, "preflight failed: " + "; ".join(problems))
                elif self.check_only:
                    self.outcome = Outcome.COMPLETED
                    self._event(now, "info", "preflight checks passed; a check only: not arming")
                    self._go(Trigger.ENDED, now, "preflight checks passed (check only)")
                else:
                    self._event(now, "info", "preflight checks passed")
                    self.state.streamed_since = None
                    self._go(Trigger.CHECKS_PASSED, now, "streaming setpoints before OFFBOARD")
        elif phase is Phase.STREAM:
            self._stream_step(now)
        elif phase in (Phase.ARM, Phase.OFFBOARD, Phase.DISARM):
            lost = VehicleLost().check(self._context(now))
            if lost is not None:        # armed on the ground or disarming: nobody answers any more
                self._apply(lost, now)
                return
            self._change_results(now)
            if self.phase is Phase.DISARM and self.link.modes is not None:
                self._disarm_news(now, self._disarm.wait(self.link.modes, now, self.armed))
        if self.phase in FLYING:
            self._flight_checks(now)

    def _connect_step(self, now: float) -> None:
        cfg = self.config
        peer = self.link.heartbeats.peer
        if peer is not None:
            self._identify(peer, now)
        elif now - self.state.phase_since > cfg.heartbeat_timeout_s:
            if cfg.vehicle_system_id:
                heard = ", ".join(str(i) for i in sorted(self.other_vehicles)) or "none"
                self._fail(Outcome.NO_VEHICLE, now,
                           f"no HEARTBEAT from vehicle system {cfg.vehicle_system_id} (vehicle_system_id) "
                           f"within {cfg.heartbeat_timeout_s:g} s; other flight controllers heard: {heard}")
            else:
                self._fail(Outcome.NO_VEHICLE, now,
                           f"no vehicle HEARTBEAT within {cfg.heartbeat_timeout_s:g} s: check --connect, "
                           "the cable or radio, and that the vehicle is powered")

    def _stream_step(self, now: float) -> None:
        cfg = self.config
        if self.state.aborting:
            self._finish_abort(now)
        elif self._streamed_for() >= cfg.stream_before_offboard_s and self.stats.setpoints_sent >= 2:
            assert self.link.modes is not None
            self.link.modes.request_arm(now, arm=True)
            self._go(Trigger.STREAMED, now)
        elif self.stats.setpoints_sent == 0 and now - self.state.phase_since > cfg.mode_timeout_s:
            self._fail(Outcome.FAILED, now, "no position telemetry to answer with setpoints")

    def _identify(self, peer: tuple[int, int], now: float) -> None:
        why = self.link.identify(peer, now)
        if why:
            self._fail(Outcome.REFUSED, now, why)
            return
        assert self.profile is not None and self.link.params is not None
        self._thrust_check = ThrustModeCheck(self.profile, self.link.params,
                                             allow_set=self.config.allow_set_guid_options)
        self._thrust_check.start(now)
        self._event(now, "info", f"vehicle {peer[0]}/{peer[1]} found, profile {self.profile.name}")
        self._rate_window.clear()
        self._go(Trigger.VEHICLE_FOUND, now, "checking telemetry, battery and link")

    def _preflight_problems(self, now: float) -> list[str]:
        cfg = self.config
        if cfg.max_rtt_s > 0.0 and self.recent_rtt_s is None:
            self._event(now, "warning", "the vehicle answered no TIMESYNC: the link's delay is not checked")
        untrusted = "" if self.telemetry_trusted else \
            f"the position stream is not trusted (rejected samples: {self.rejections})"
        check, thrust = self._thrust_check, ""
        if check is not None and check.state is not CheckState.OK:
            thrust = check.detail or "the vehicle did not answer about GUID_OPTIONS (how it reads thrust)"
        elif check is not None and check.detail:
            self._event(now, "info", check.detail)
        facts = preflight.PreflightFacts(
            now=now, arrivals=self._rate_window, vehicle=self.vehicle, other_vehicles=sorted(self.other_vehicles),
            has_position=self.last_state is not None, untrusted=untrusted, thrust=thrust,
            battery_v=self.link.battery_v, recent_rtt_s=self.recent_rtt_s, baud=self.baud, signed=self.signed)
        return preflight.problems(facts, self.trajectory, self.flight_duration_s, cfg)

    def _change_results(self, now: float) -> None:
        assert self.link.modes is not None
        for r in self.link.modes.results():
            if self.phase is Phase.ARM:
                if r.confirmed:
                    self._event(now, "info", "armed (confirmed by HEARTBEAT)")
                    if self.state.aborting:
                        self._finish_abort(now)
                        return
                    self.link.modes.request_offboard(now)
                    self._go(Trigger.ARMED, now)
                elif self.armed is False:
                    self._fail(Outcome.REFUSED, now, f"arming failed: {r.detail}; the vehicle is not armed")
                else:       # it may have armed after all (a late ACK, a lost HEARTBEAT): disarm to be sure
                    self._refuse_armed(Outcome.REFUSED, now, f"arming failed: {r.detail}")
            elif self.phase is Phase.OFFBOARD:
                if r.confirmed:
                    self._event(now, "info", f"{self.profile.offboard_mode if self.profile else 'offboard'} "
                                "confirmed by HEARTBEAT")
                    if self.state.aborting:
                        self._finish_abort(now)
                        return
                    self._begin_takeoff(now)
                else:
                    self._refuse_armed(Outcome.REFUSED, now, f"offboard mode failed: {r.detail}")
            elif self.phase is Phase.DISARM:
                self._disarm_news(now, self._disarm.on_result(self.link.modes, now, r.confirmed, r.what, r.detail))

    # ================================================================== disarm
    def _end_disarmed(self, now: float) -> None:
        pending = self.state.pending_outcome
        self.outcome = Outcome(pending) if pending is not None else self._landed_outcome()
        if pending is not None:
            why = "disarmed after: " + self.state.pending_text
        elif self.state.killed:
            h = self.state.killed_at_height_m
            why = "motors killed" + (f" {'in the air' if h > 0.1 else 'on the ground'} at {h:.1f} m"
                                     if h is not None else "")
        else:
            why = "landed and disarmed"
        self._go(Trigger.DISARMED, now, why)

    def _request_disarm(self, now: float) -> None:
        assert self.link.modes is not None
        self._disarm.request(self.link.modes, now)

    def _disarm_news(self, now: float, news: DisarmNews) -> None:
        """Carry out what the disarm sequence found (see :mod:`quadii.ground.disarm`)."""
        self.stats.disarm_refusals = self._disarm.refusals
        if news.state is DisarmState.GAVE_UP:
            self._fail(Outcome.LEFT_ARMED, now, news.text)
            return
        if news.kind:
            self._event(now, news.kind, news.text)
        if news.state is DisarmState.DISARMED:
            self._end_disarmed(now)

    def _landed_outcome(self) -> Outcome:
        st = self.state
        if st.killed:
            return Outcome.KILLED
        if st.operator_abort:
            return Outcome.ABORTED_LANDED
        if self.record.failsafes:
            return Outcome.FAILSAFE_LANDED
        return Outcome.COMPLETED

    def _flight_checks(self, now: float) -> None:
        """The periodic failsafes in priority order, the blind descent, then the plan's progress."""
        s = self.last_state
        if s is None:
            return
        fired = first_fired(PERIODIC, self._context(now))
        if fired is not None:
            self._apply(fired, now)
            if self.phase not in FLYING:
                return
        st = self.state
        if st.stale:
            if now >= st.stale_next_send and self.last_telemetry_wall is not None:
                st.stale_next_send = now + BLIND_SEND_PERIOD_S
                self._send_stale_descent(s, now - self.last_telemetry_wall)
            return
        if fired is not None:
            return
        cfg = self.config
        if self.phase is Phase.TRAJECTORY and s.t - st.plan_t0 >= st.takeoff_s + st.trajectory_s:
            self._begin_land(now, why="trajectory complete", from_reference=True)
        elif self.phase is Phase.TAKEOFF and s.t - st.plan_t0 >= st.takeoff_s:
            self.record.trajectory_t0 = s.t
            self._go(Trigger.CLIMBED, now, f"flying for {st.trajectory_s:.1f} s")
        elif self.phase is Phase.LAND and st.land_started_t is not None and \
                s.t - st.land_started_t > cfg.land_timeout_s:
            self._event(now, "warning", f"no touchdown within {cfg.land_timeout_s:g} s; disarming")
            self._go(Trigger.TOUCHDOWN, now, "land timeout")
            self._request_disarm(now)

    def _send_stale_descent(self, s: VehicleState, silence: float) -> None:
        mb = self.last_command.mb_estimate if self.last_command else self.nominal.mass_over_thrust
        self.stats.stale_descent_setpoints += 1
        self._send_setpoint(level_descent_setpoint(s, silence, mb, self.nominal, self.controller_config.setpoint,
                                                   self.config.stale_descent_thrust_ratio))

    # ================================================================== the operator
    def abort(self, now: float, why: str = "operator abort") -> None:
        """Abort the flight: land if flying, disarm if armed on the ground, else stop."""
        st = self.state
        if self.finished or st.operator_abort:
            return
        st.aborting = True
        st.operator_abort = True
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self._end_interrupted(now, why)
            return
        self._failsafe(now, FailsafeKind.ABORT, why, "land and disarm; a second interrupt kills the motors")
        if self.phase in (Phase.TAKEOFF, Phase.TRAJECTORY):
            self._begin_land(now, why=why, from_reference=True)

    def _end_interrupted(self, now: float, why: str) -> None:
        self.outcome = Outcome.INTERRUPTED
        self._event(now, "info", f"{why}: stopped before arming; nothing was armed")
        self._go(Trigger.ENDED, now, "interrupted before arming")

    def _finish_abort(self, now: float) -> None:
        if self.link.modes is not None and self.phase in (Phase.ARM, Phase.OFFBOARD):
            self._go(Trigger.DISARM, now, "aborted on the ground")
            self._request_disarm(now)
        else:
            self._end_interrupted(now, "operator abort")

    def kill(self, now: float) -> None:
        """Disarm immediately, in the air too (the kill switch)."""
        st = self.state
        if st.killed or self.link.modes is None or self.finished:
            return
        if self.phase not in ARMED_PHASES:
            self.abort(now, "kill before arming")
            if not self.finished:
                self._finish_abort(now)
            return
        st.killed = True
        s = self.last_state
        st.killed_at_height_m = s.position[2] if s is not None else None
        where = f"at {s.position[2]:.1f} m" if s is not None else "at an unknown height"
        self._failsafe(now, FailsafeKind.KILL, "second interrupt", f"motors killed {where} (forced disarm)")
        # a running change's result sends the forced disarm (DisarmSequence.on_result)
        self._disarm.kill(self.link.modes, now)
        self._go(Trigger.DISARM, now, "kill switch")

    # ================================================================== the link, from the runner
    def link_lost(self, now: float, reason: str, reopen_for_s: float) -> None:
        """The transport died (``reason``; reopened for ``reopen_for_s`` wall s, 0: not). In flight: a
        blind descent, landing from where the vehicle is once the link is back; before arming: the
        end (LINK_LOST); armed on the ground: abort (disarm once the link is back)."""
        if self.finished:
            return
        self.stats.link_losses += 1
        trying = f"reopening it for {reopen_for_s:g} s" if reopen_for_s > 0 else "not reopening it"
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT, Phase.STREAM):
            self._fail(Outcome.LINK_LOST, now, f"link lost before arming: {reason}; nothing was armed")
        elif self.phase in FLYING:
            self._failsafe(now, FailsafeKind.LINK, reason, f"{trying}; level slow descent, land when the link is back")
            self._go_blind(now, "after the link was lost")   # no telemetry can arrive: stale from now on
        else:
            self._failsafe(now, FailsafeKind.LINK, reason, f"{trying}; disarm when the link is back")
            if self.phase is not Phase.DISARM:
                self.state.aborting = True   # ARM / OFFBOARD: their results end the flight on the ground

    def link_restored(self, now: float, after_s: float, description: str) -> None:
        """The runner reopened the link after ``after_s`` wall seconds (``description`` names it)."""
        if self.finished:
            return
        action = "landing" if self.phase in FLYING else "continuing"
        self._event(now, "warning", f"link reopened after {after_s:.1f} s ({description}); {action}")

    def link_gone(self, now: float, reason: str) -> None:
        """The runner gave up reopening the link: the flight ends (LINK_LOST, exit code 3)."""
        if self.finished:
            return
        fate = "the vehicle's own offboard-loss failsafe must land it" if self.phase in FLYING else \
            "nothing more can be sent"
        self._fail(Outcome.LINK_LOST, now, f"link lost: {reason}; {fate}")

    def report(self, now: float, kind: str, text: str) -> None:
        """An event from outside the flight (the log failing, say), shown and logged: kind "info",
        "warning" or "error" ("phase" and "failsafe" change the flight: only the director makes them)."""
        if kind not in ("info", "warning", "error"):
            raise ValueError(f"report kind {kind!r}: expected 'info', 'warning' or 'error'")
        self._event(now, kind, text)
