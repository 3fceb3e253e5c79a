"""The flight director: one offboard flight from connection to disarm, sans-I/O.

Feed it every decoded frame (:meth:`FlightDirector.on_frame`) and call
:meth:`FlightDirector.poll` often; both return the messages to send. ``now`` is
the ground's monotonic wall clock (s) and drives the protocol timeouts; the
position controller runs on the **vehicle's** telemetry timestamps, one update
per LOCAL_POSITION_NED sample, each answered by one SET_ATTITUDE_TARGET.

Phases (each step has a timeout and a message when it fails)::

    CONNECT    wait for the vehicle's HEARTBEAT, pick the profile, ask for telemetry rates
    PREFLIGHT  telemetry rates, valid position, battery, link budget
    STREAM     idle setpoints (level, zero thrust) for > 1 s: PX4 needs them before OFFBOARD
    ARM        arm, confirmed from HEARTBEAT
    OFFBOARD   switch mode, confirmed from HEARTBEAT (not from the ACK)
    TAKEOFF    smooth climb from where the vehicle is to the trajectory's start
    TRAJECTORY the trajectory, started from the vehicle's state
    LAND       descend at land_speed_mps until touchdown (EXTENDED_SYS_STATE or height/speed)
    DISARM     disarm, confirmed from HEARTBEAT
    DONE / FAILED

Ground-side failsafes (each one an event): stale telemetry -> level, slowly
descending attitude until telemetry returns, then land; the link device failing
(:meth:`FlightDirector.link_lost`, from the runner) -> the same, and land once it is
reopened (the trajectory is never resumed); geofence -> land; a non-finite value or
the adaptive estimate leaving its bounds -> the nominal law (eq. 47) or land; the
user's abort -> land and disarm; a second abort -> disarm now. A refused disarm
after touchdown is asked again after 1, 2, 4, 8, 8, ... s while zero thrust is
streamed; after ``disarm_warn_after`` refusals the operator is told to disarm by RC
or the kill switch, and after ``disarm_timeout_s`` the director stops (REFUSED).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass, field

from link.budget import LinkBudget, link_budget
from link.commands import CommandSender, CommandStatus, set_message_interval
from link.heartbeat import HeartbeatSupervisor, gcs_heartbeat, is_vehicle_heartbeat
from link.messages import (
    AttitudeQuaternion,
    ExtendedSysState,
    LandedState,
    LocalPosition,
    Message,
    Received,
    SetAttitudeTarget,
    StatusText,
    SysStatus,
)
from link.modes import ModeChanger, VehicleProfile, detect_profile, profile_by_name
from link.statustext import StatusTextAssembler
from link.timesync import TimeSync
from quadii.control.base import PositionCommand
from quadii.control.factory import PositionController, make_position_controller
from quadii.control.gains import ControllerConfig
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_position import NominalPositionController
from quadii.control.setpoint import ThrustAttitudeMapper
from quadii.errors import ControlError
from quadii.ground.config import GroundConfig
from quadii.model.params import VehicleParams
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.trajectory import Concat, GoTo, StartFromState, Trajectory
from quadii.types import AttitudeThrustSetpoint, Quat, ReferenceSample, Vec3, VehicleState

log = logging.getLogger(__name__)

#: time_boot_ms is a uint32 of ms: a setpoint cannot be stamped later than this, s
MAX_TIME_BOOT_S = (2**32 - 1) / 1000.0
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE_QUATERNION = 31
MSG_SET_ATTITUDE_TARGET = 82
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_EXTENDED_SYS_STATE = 245
MSG_TIMESYNC = 111
#: a refused disarm is asked again after 1 s, doubling up to this, s (a refusal comes back
#: within one round trip: asking at once would flood the vehicle with commands it refuses)
DISARM_RETRY_MAX_S = 8.0


class Phase(str, enum.Enum):
    CONNECT = "connect"
    PREFLIGHT = "preflight"
    STREAM = "stream"
    ARM = "arm"
    OFFBOARD = "offboard"
    TAKEOFF = "takeoff"
    TRAJECTORY = "trajectory"
    LAND = "land"
    DISARM = "disarm"
    DONE = "done"
    FAILED = "failed"


FLYING = (Phase.TAKEOFF, Phase.TRAJECTORY, Phase.LAND)


class Outcome(enum.IntEnum):
    """How a flight ended; the value is ``quadii fly``'s exit code (see the README)."""

    COMPLETED = 0
    FAILED = 1
    LINK_LOST = 3
    NO_VEHICLE = 4
    PREFLIGHT_FAILED = 5
    REFUSED = 6
    FAILSAFE_LANDED = 7
    ABORTED_LANDED = 8
    KILLED = 9


@dataclass(frozen=True, slots=True)
class FlightEvent:
    """Something the operator must see and the log must keep.

    Attributes:
        t_wall: ground monotonic time, s. t_vehicle: vehicle time, s (None before telemetry).
        kind: "phase", "failsafe", "info", "warning", "error" or "statustext".
        text: one line for the screen.
    """

    t_wall: float
    t_vehicle: float | None
    kind: str
    text: str


@dataclass
class FlightStats:
    telemetry_samples: int = 0
    telemetry_rejected: int = 0
    setpoints_sent: int = 0
    stale_descent_setpoints: int = 0
    telemetry_glitches: int = 0
    foreign_frames: int = 0
    disarm_refusals: int = 0
    link_losses: int = 0


@dataclass
class TrackingScore:
    """Running RMS and max of the position error per axis (world ENU, m), in constant memory.

    A flight of any length keeps four numbers per axis here instead of every sample, so a
    30-minute flight's memory stays flat (the samples themselves are in the MCAP log).
    """

    count: int = 0
    sum_sq: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    max_abs: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def add(self, e: Vec3) -> None:
        """One error sample e_P = xi - xi_d, m."""
        self.count += 1
        for i in range(3):
            v = e[i]
            self.sum_sq[i] += v * v
            if abs(v) > self.max_abs[i]:
                self.max_abs[i] = abs(v)

    def rms(self) -> list[float]:
        """RMS per axis, m (NaN before the first sample)."""
        return [math.sqrt(q / self.count) if self.count else math.nan for q in self.sum_sq]

    def max(self) -> list[float]:
        """Largest |error| per axis, m (NaN before the first sample)."""
        return list(self.max_abs) if self.count else [math.nan] * 3


@dataclass
class FlightRecord:
    """What the director did, for the summary and the log (times in s).

    ``keep_samples``: also keep every trajectory-phase (t, xi_d) and (t, e_P) in ``references``
    and ``errors`` (tests and benchmarks that compare against the truth; memory grows with the
    flight, ~0.5 kB per control step). Off in ``quadii fly``: the log has them.
    """

    phases: list[tuple[str, float, float | None]] = field(default_factory=list)   # (phase, wall, vehicle)
    failsafes: list[tuple[str, str, float | None]] = field(default_factory=list)   # (kind, reason, vehicle t)
    #: vehicle time the trajectory phase began (scores count from here + score_after_s)
    trajectory_t0: float | None = None
    #: the score of the trajectory phase from trajectory_t0 + the director's score_after_s
    score: TrackingScore = field(default_factory=TrackingScore)
    #: control steps of the trajectory phase (scored or not)
    trajectory_steps: int = 0
    keep_samples: bool = False
    errors: list[tuple[float, Vec3]] = field(default_factory=list)               # (vehicle t, e_P)
    references: list[tuple[float, Vec3]] = field(default_factory=list)           # (vehicle t, xi_d)


class FlightDirector:
    """One flight. See the module docstring.

    Args:
        config: the ground settings.
        nominal: nominal vehicle parameters (what the controllers are told).
        controller: the controller configuration (laws, gains, limits).
        trajectory: the path to fly (started from the vehicle's state).
        profile: "px4", "ardupilot", "quadii" or None to detect it from the HEARTBEAT.
        baud: the serial baud rate, for the link budget (None on UDP/TCP).
        signed: frames carry signatures (for the link budget).
    """

    def __init__(self, config: GroundConfig, nominal: VehicleParams, controller: ControllerConfig,
                 trajectory: Trajectory, *, profile: str | None = None, baud: int | None = None,
                 signed: bool = False) -> None:
        self.config = config
        self.nominal = nominal
        self.controller_config = controller
        self.trajectory = trajectory
        self.baud = baud
        self.signed = signed
        self._profile_name = profile
        self.profile: VehicleProfile | None = profile_by_name(profile) if profile else None
        self.phase = Phase.CONNECT
        self.outcome: Outcome | None = None
        self.events: list[FlightEvent] = []
        self.record = FlightRecord()
        #: the trajectory phase is scored from this long after it began, vehicle s
        self.score_after_s = 10.0
        self.stats = FlightStats()
        own = config.system_id
        # vehicle_system_id 0: the first flight controller heard becomes the vehicle
        self._hb = HeartbeatSupervisor(gcs_heartbeat(), own_sysid=own, peer_sysid=config.vehicle_system_id or None)
        #: flight controllers heard other than the one flown: system id -> when first heard, wall s
        self.other_vehicles: dict[int, float] = {}
        self._commands = CommandSender(own_system=own, own_component=config.component_id,
                                       timeout=config.command_timeout_s, tries=config.command_tries)
        self._modes: ModeChanger | None = None
        self._timesync = TimeSync(own_sysid=own, period=config.timesync_period_s)
        self._statustext = StatusTextAssembler()
        self.vehicle: tuple[int, int] | None = None
        self.position_controller: PositionController = make_position_controller(
            controller.position_law, nominal, controller.position)
        self.law = controller.position_law
        self.mapper = ThrustAttitudeMapper(nominal, controller.setpoint)
        # telemetry
        self.last_state: VehicleState | None = None
        self.last_attitude: Quat | None = None
        self.last_telemetry_wall: float | None = None
        self._last_vehicle_frame_wall: float | None = None     # wall s of the flight controller's latest frame
        self.battery_v: float | None = None
        self.landed_state: int | None = None
        self._rate_window: list[float] = []      # wall s of each position sample during PREFLIGHT
        # flight state
        self._phase_since = 0.0
        self._plan: Trajectory | None = None
        self._plan_t0 = 0.0
        self._land_started_t: float | None = None
        self._touchdown_since: float | None = None
        self._aborting = False          # stop at the next opportunity (operator or link loss)
        self._operator_abort = False    # ... and it was the operator's (exit code 8)
        self._failsafe_landing = False
        self._stale = False
        self._stale_why = "after stale telemetry"
        self._stale_next_send = 0.0
        self._killed = False
        self.last_setpoint: AttitudeThrustSetpoint | None = None
        self.last_command: PositionCommand | None = None
        self.last_reference: ReferenceSample | None = None
        self._out: list[Message] = []
        self._streamed_since: float | None = None
        self._started = False
        self._glitches_in_a_row = 0
        self._outside_count = 0
        self._land_in_place = False
        self._vehicle_in_charge = False     # it left offboard in flight (its failsafe, the pilot)
        self._disarm_retry_at: float | None = None
        self._disarm_first_at: float | None = None
        #: when set (``--duration``), the trajectory phase lasts this long whatever the trajectory
        self.flight_duration_s: float | None = None
        #: the simulator's true m/b when flying ``--sim`` (for the summary), else None
        self.mb_true: float | None = None

    # ================================================================== helpers
    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    @property
    def mode_name(self) -> str | None:
        """The vehicle's mode from its latest HEARTBEAT."""
        return self._modes.current_mode() if self._modes is not None else None

    @property
    def armed(self) -> bool | None:
        hb = self._modes.last_heartbeat if self._modes is not None else None
        return None if hb is None else hb.armed

    @property
    def rtt_s(self) -> float | None:
        """Round-trip time of the link from TIMESYNC (minimum-RTT filter), s."""
        rtt = self._timesync.rtt_ns
        return None if rtt is None else rtt / 1e9

    @property
    def recent_rtt_s(self) -> float | None:
        """The link's round trip now (median of the latest 3 TIMESYNC exchanges), s; None before any."""
        rtt = self._timesync.recent_rtt_ns(3)
        return None if rtt is None else rtt / 1e9

    @property
    def vehicle_time(self) -> float | None:
        return self.last_state.t if self.last_state else None

    def _event(self, now: float, kind: str, text: str) -> None:
        ev = FlightEvent(now, self.vehicle_time, kind, text)
        self.events.append(ev)
        level = {"error": logging.ERROR, "failsafe": logging.WARNING, "warning": logging.WARNING}.get(
            kind, logging.INFO)
        log.log(level, "%s: %s", kind, text)

    def _enter(self, phase: Phase, now: float, why: str = "") -> None:
        self.phase = phase
        self._phase_since = now
        self.record.phases.append((phase.value, now, self.vehicle_time))
        self._event(now, "phase", f"{phase.value}" + (f": {why}" if why else ""))

    def _fail(self, outcome: Outcome, now: float, text: str) -> None:
        self._event(now, "error", text)
        self.outcome = outcome
        self._enter(Phase.FAILED, now, text)

    def _failsafe(self, now: float, kind: str, reason: str, action: str) -> None:
        self.record.failsafes.append((kind, reason, self.vehicle_time))
        self._event(now, "failsafe", f"{kind}: {reason} -> {action}")

    def take_events(self) -> list[FlightEvent]:
        out = self.events
        self.events = []
        return out

    # ================================================================== input
    def on_frame(self, rx: Received, now: float) -> list[Message]:
        """One decoded frame from the link; returns what to send now."""
        if not self._started:
            self._start(now)
        if rx.sysid not in self.other_vehicles and is_vehicle_heartbeat(rx):
            self._note_other_vehicle(rx, now)
        if self.vehicle is not None and rx.sysid != self.vehicle[0]:
            self.stats.foreign_frames += 1      # another system on the link: never flown by it
            return self._take_out()
        self._hb.on_message(rx, now)
        if self._hb.peer == (rx.sysid, rx.compid):
            # any frame of the flight controller flown proves it is alive (not a companion
            # computer's on the same system: the autopilot could be dead while it talks on)
            self._last_vehicle_frame_wall = now
        self._commands.on_message(rx, now)
        if self._modes is not None:
            self._modes.on_message(rx, now)
        self._out += self._timesync.on_message(rx, now)
        m = rx.message
        if isinstance(m, LocalPosition):
            self._on_position(m, rx.nonfinite, now)
        elif isinstance(m, AttitudeQuaternion):
            if not rx.nonfinite:
                self.last_attitude = m.attitude
        elif isinstance(m, SysStatus):
            self.battery_v = m.battery_voltage
        elif isinstance(m, ExtendedSysState):
            self.landed_state = m.landed_state
        elif isinstance(m, StatusText):
            for ev in self._statustext.on_message(rx):
                self._event(now, "statustext", f"vehicle: {ev.line}")
        return self._take_out()

    def _take_out(self) -> list[Message]:
        out = self._out
        self._out = []
        return out

    def _start(self, now: float) -> None:
        self._started = True
        self._enter(Phase.CONNECT, now, "waiting for the vehicle's HEARTBEAT")

    # ================================================================== telemetry and control
    def _on_position(self, m: LocalPosition, nonfinite: bool, now: float) -> None:
        if nonfinite or not all(math.isfinite(v) for v in (*m.position, *m.velocity, m.t)):
            self.stats.telemetry_rejected += 1
            return
        if self.last_state is not None and m.t <= self.last_state.t:
            self.stats.telemetry_rejected += 1      # old or duplicated sample: time must advance
            return
        if self._glitch(m, now):
            if self.last_setpoint is not None and self.phase in FLYING:
                self._send_setpoint(self.last_setpoint)     # keep the stream going, trust nothing new
            return
        att = self.last_attitude or (1.0, 0.0, 0.0, 0.0)
        state = VehicleState(t=m.t, position=m.position, velocity=m.velocity, attitude=att)
        self.last_state = state
        self.stats.telemetry_samples += 1
        self.last_telemetry_wall = now
        if self.phase is Phase.PREFLIGHT:
            self._rate_window.append(now)       # only the preflight rate check reads it
        if self._stale:
            self._stale = False
            self._event(now, "info", "telemetry back")
            if self.phase in FLYING:
                self._begin_land(now, from_state=True, why=self._stale_why)
        if self.phase in (Phase.STREAM, Phase.ARM, Phase.OFFBOARD, Phase.DISARM, Phase.DONE):
            self._send_idle(state)
        elif self.phase in FLYING:
            self._control(state, now)

    def _glitch(self, m: LocalPosition, now: float) -> bool:
        """A position sample far from where the last one predicts (an estimator glitch): reject it.

        After ``glitch_accept_after`` rejections in a row the vehicle really is there (an estimator
        reset): accept it and say so.
        """
        last = self.last_state
        if last is None or m.t - last.t > 0.5 or self.last_setpoint is None:
            # nothing to predict from (or nothing to keep sending meanwhile): take the sample
            self._glitches_in_a_row = 0
            return False
        dt = m.t - last.t
        jump = math.dist(m.position, tuple(last.position[i] + last.velocity[i] * dt for i in range(3)))
        if jump <= self.config.max_position_jump_m:
            self._glitches_in_a_row = 0
            return False
        self._glitches_in_a_row += 1
        if self._glitches_in_a_row > self.config.glitch_accept_after:
            self._event(now, "warning", f"position jumped {jump:.2f} m and stayed: accepted after "
                        f"{self.config.glitch_accept_after} rejected samples")
            self._glitches_in_a_row = 0
            return False
        self.stats.telemetry_glitches += 1
        if self._glitches_in_a_row == 1:
            self._event(now, "warning", f"position sample {_fmt(m.position)} m is {jump:.2f} m from the "
                        "prediction: rejected as a glitch")
        return True

    def _send_idle(self, state: VehicleState) -> None:
        yaw = euler_from_quat(state.attitude)[2]
        self._send_setpoint(AttitudeThrustSetpoint(t=state.t, attitude=quat_from_euler(0.0, 0.0, yaw),
                                                   body_rates=(0.0, 0.0, 0.0), thrust=0.0, collective=0.0))

    def _streamed_for(self) -> float:
        """Vehicle seconds of setpoint streaming so far (PX4 counts in its own time)."""
        if self._streamed_since is None or self.last_state is None:
            return 0.0
        return self.last_state.t - self._streamed_since

    def _send_setpoint(self, sp: AttitudeThrustSetpoint) -> None:
        assert self.vehicle is not None
        if self._streamed_since is None:
            self._streamed_since = sp.t
        self.last_setpoint = sp
        self.stats.setpoints_sent += 1
        self._out.append(SetAttitudeTarget.from_setpoint(sp, self.vehicle[0], self.vehicle[1]))

    def _control(self, state: VehicleState, now: float) -> None:
        assert self._plan is not None
        if not self._vehicle_in_charge and self._vehicle_left_offboard():
            # its own failsafe (offboard loss) or the pilot flies it now and our setpoints are
            # ignored: never go on with the trajectory (we do not ask for offboard again). The law
            # is not switched here: if the ignored setpoints wind the I&I estimate up to its
            # bounds, the controller failsafe switches to eq. (47), as replay knows to redo
            self._vehicle_in_charge = True
            self._failsafe(now, "mode", f"the vehicle left offboard (mode {self.mode_name})",
                           "land (the vehicle flies itself until it is back in offboard)")
            if self.phase is not Phase.LAND:
                self._begin_land(now, from_state=True, why="the vehicle left offboard")
        t = state.t
        ref = self._plan.sample(t - self._plan_t0)
        if self._land_in_place:
            # after a fault, do not steer toward any horizontal target (the position that tripped
            # the fault may be a bogus one): hold still where the vehicle is and descend
            p, v, a, j = ref.position, ref.velocity, ref.acceleration, ref.jerk
            ref = ReferenceSample(t, (state.position[0], state.position[1], p[2]), (0.0, 0.0, v[2]),
                                  (0.0, 0.0, a[2]), (0.0, 0.0, j[2]), ref.yaw, 0.0, 0.0)
        else:
            ref = ReferenceSample(t, ref.position, ref.velocity, ref.acceleration, ref.jerk, ref.yaw,
                                  ref.yaw_rate, ref.yaw_accel)
        self.last_reference = ref
        self._outside_count = self._outside_count + 1 if self._outside_fence(state.position) else 0
        if self._outside_count >= self.config.geofence_samples and not self._failsafe_landing:
            self._failsafe(now, "geofence", f"position {_fmt(state.position)} m outside the box", "land")
            self._failsafe_landing = True
            self._begin_land(now, from_state=True, why="geofence")
            return self._control(state, now)
        try:
            cmd = self.position_controller.update(t, state, ref)
            fault = self._estimator_fault()
            if fault:
                raise ControlError(fault)
            sp = self.mapper.update(t, cmd.u, ref.yaw, ref.yaw_rate)
        except ControlError as err:
            self._controller_fault(now, str(err))
            cmd = self.position_controller.update(t, state, ref)
            sp = self.mapper.update(t, cmd.u, ref.yaw, ref.yaw_rate)
        self.last_command = cmd
        if self.phase is Phase.TRAJECTORY:
            self._score(t, state.position, ref.position)
        if self.phase is Phase.LAND and self._touchdown(state, now):
            self._event(now, "info", f"touchdown at {_fmt(state.position)} m")
            self._enter(Phase.DISARM, now, "touchdown")
            self._request_disarm(now)
            self._send_idle(state)
            return
        self._send_setpoint(sp)

    def _vehicle_left_offboard(self) -> bool:
        """The vehicle's latest HEARTBEAT shows a mode other than offboard (we fly it only in offboard)."""
        hb = self._modes.last_heartbeat if self._modes is not None else None
        return hb is not None and self.profile is not None and not self.profile.is_offboard(hb)

    def _switch_to_nominal(self) -> None:
        """The nominal law (eq. 47) from now on, bumpless: its integral starts from the I&I's."""
        if self.law == "nominal":
            return
        old = self.position_controller
        new = NominalPositionController(self.nominal, self.controller_config.position)
        if isinstance(old, IIAdaptivePositionController):
            new.e_I = list(old.e_I)
        self.position_controller = new
        self.law = "nominal"

    def _estimator_fault(self) -> str:
        c = self.position_controller
        if isinstance(c, IIAdaptivePositionController) and c.projection_active:
            return c.projection_active
        return ""

    def _controller_fault(self, now: float, why: str) -> None:
        """Switch to the nominal law (bumpless: its integral starts from the I&I's), or land."""
        if self.config.on_estimator_fault == "nominal" and self.law != "nominal":
            self._failsafe(now, "controller", why, "switch to the nominal controller (eq. 47)")
            self._switch_to_nominal()
        else:
            self._failsafe(now, "controller", why, "land with the nominal controller")
            self.position_controller = make_position_controller("nominal", self.nominal,
                                                                self.controller_config.position)
            self.law = "nominal"
            if self.phase is not Phase.LAND:
                self._failsafe_landing = True
                self._begin_land(now, from_state=True, why="controller fault")

    def _outside_fence(self, p: Vec3) -> bool:
        lo, hi = self.config.geofence_min_m, self.config.geofence_max_m
        return any(not lo[i] <= p[i] <= hi[i] for i in range(3))

    def _touchdown(self, state: VehicleState, now: float) -> bool:
        cfg = self.config
        if self.landed_state == int(LandedState.ON_GROUND) and state.position[2] < 0.1:
            return True
        low = state.position[2] < cfg.touchdown_height_m and abs(state.velocity[2]) < cfg.touchdown_speed_mps
        if not low:
            self._touchdown_since = None
            return False
        if self._touchdown_since is None:
            self._touchdown_since = state.t
        return state.t - self._touchdown_since >= cfg.touchdown_hold_s

    # ================================================================== the plan
    def _begin_takeoff(self, now: float) -> None:
        assert self.last_state is not None
        s = self.last_state
        start = self.trajectory.sample(0.0)
        climb = math.dist(s.position, start.position)
        t_climb = max(2.0, climb / self.config.takeoff_speed_mps)
        yaw0 = euler_from_quat(s.attitude)[2]
        takeoff = GoTo(s.position, start.position, t_climb, yaw=yaw0)
        # a finite trajectory is flown to its end and its end point held for the rest of
        # flight_duration_s (the paper's case 2 holds (1, 1, 1)); an endless one is cut there
        duration = self.config.trajectory_duration_s
        if math.isfinite(self.trajectory.duration) and self.flight_duration_s is None:
            duration = self.trajectory.duration
        self._trajectory_duration = duration
        path = StartFromState(self.trajectory, start.position, (0.0, 0.0, 0.0), yaw0, blend_s=3.0)
        self._plan = Concat([takeoff, path])
        self._plan_t0 = s.t
        self._takeoff_s = t_climb
        self.position_controller.reset()
        self.mapper.reset()
        self._enter(Phase.TAKEOFF, now, f"climbing {climb:.2f} m in {t_climb:.1f} s")

    def _begin_land(self, now: float, *, from_state: bool, why: str) -> None:
        """Descend from the reference (or, after a fault, from the measured state) to the ground."""
        s = self.last_state
        if s is None:
            return
        if from_state or self.last_reference is None:
            p0, v0 = s.position, s.velocity
        else:
            p0, v0 = self.last_reference.position, self.last_reference.velocity
        height = max(p0[2], 0.0) + 0.1
        # a minimum-jerk descent peaks at 1.875x its mean speed: time it so the peak is land_speed
        t_down = max(3.0, 1.875 * height / self.config.land_speed_mps)
        target = (p0[0], p0[1], -0.1)      # below the ground so the vehicle is pressed onto it
        yaw = euler_from_quat(s.attitude)[2]
        descent = GoTo(p0, target, t_down, yaw=yaw)
        # the blend takes over the velocity the vehicle (or the reference) had: 3 s keeps the
        # braking gentle (a 1 s blend from 0.35 m/s asked for ~2 m/s^2, 16 deg of tilt)
        self._plan = StartFromState(descent, p0, v0, yaw, blend_s=3.0)
        self._plan_t0 = s.t
        self._land_in_place = from_state
        self._land_started_t = s.t
        self._touchdown_since = None
        self._enter(Phase.LAND, now, why)

    # ================================================================== time
    def poll(self, now: float) -> list[Message]:
        """Timeouts, phase transitions and periodic messages; returns what to send now."""
        if not self._started:
            self._start(now)
        self._out += self._hb.poll(now)
        self._out += self._commands.poll(now)
        if self._modes is not None:
            self._out += self._modes.poll(now)
        if self.vehicle is not None:
            self._out += self._timesync.poll(now)
        for ev in self._hb.events():
            self._event(now, "warning" if ev.kind.value != "found" else "info", f"vehicle {ev.kind.value}")
        for r in self._commands.results():
            if r.status not in (CommandStatus.ACCEPTED, CommandStatus.IN_PROGRESS):
                self._event(now, "warning", f"command {r.command}: {r.status.value}")
        self._step(now)
        return self._take_out()

    def _note_other_vehicle(self, rx: Received, now: float) -> None:
        """Remember a flight controller's HEARTBEAT from a system other than the one flown (or to be)."""
        if rx.sysid == self.config.system_id:
            return
        if self.vehicle is not None:
            ours: int | None = self.vehicle[0]
        elif self.config.vehicle_system_id:
            ours = self.config.vehicle_system_id
        else:
            peer = self._hb.peer
            ours = peer[0] if peer is not None else None     # None: this one becomes the vehicle
        if ours is None or rx.sysid == ours:
            return
        self.other_vehicles[rx.sysid] = now
        self._event(now, "warning", f"another vehicle (system {rx.sysid}) on the link: its frames are ignored")

    def _step(self, now: float) -> None:
        cfg = self.config
        phase = self.phase
        if phase is Phase.CONNECT:
            peer = self._hb.peer
            if peer is not None:
                self._identify(peer, now)
            elif now - self._phase_since > cfg.heartbeat_timeout_s:
                if cfg.vehicle_system_id:
                    heard = ", ".join(str(i) for i in sorted(self.other_vehicles)) or "none"
                    self._fail(Outcome.NO_VEHICLE, now,
                               f"no HEARTBEAT from vehicle system {cfg.vehicle_system_id} (vehicle_system_id) "
                               f"within {cfg.heartbeat_timeout_s:g} s; other flight controllers heard: {heard}")
                else:
                    self._fail(Outcome.NO_VEHICLE, now,
                               f"no vehicle HEARTBEAT within {cfg.heartbeat_timeout_s:g} s: check --connect, "
                               "the cable or radio, and that the vehicle is powered")
        elif phase is Phase.PREFLIGHT:
            if now - self._phase_since >= cfg.preflight_window_s:
                problems = self._preflight_problems(now)
                if problems:
                    self._fail(Outcome.PREFLIGHT_FAILED, now, "preflight failed: " + "; ".join(problems))
                else:
                    self._event(now, "info", "preflight checks passed")
                    self._streamed_since = None
                    self._enter(Phase.STREAM, now, "streaming setpoints before OFFBOARD")
        elif phase is Phase.STREAM:
            if self._aborting:
                self._finish_abort(now)
            elif self._streamed_for() >= cfg.stream_before_offboard_s and self.stats.setpoints_sent >= 2:
                assert self._modes is not None
                self._modes.request_arm(now, arm=True)
                self._enter(Phase.ARM, now)
            elif self.stats.setpoints_sent == 0 and now - self._phase_since > cfg.mode_timeout_s:
                self._fail(Outcome.FAILED, now, "no position telemetry to answer with setpoints")
        elif phase in (Phase.ARM, Phase.OFFBOARD, Phase.DISARM):
            self._change_results(now)
            if self.phase is Phase.DISARM:
                self._disarm_wait(now)
        if self.phase in FLYING:
            self._flight_checks(now)

    def _identify(self, peer: tuple[int, int], now: float) -> None:
        self.vehicle = peer
        hb = self._hb.peer_heartbeat
        if self.profile is None:
            self.profile = detect_profile(hb) if hb is not None else None
            if self.profile is None:
                self._fail(Outcome.REFUSED, now, f"vehicle {peer[0]}: unknown autopilot "
                           f"{hb.autopilot if hb else '?'}; pass --profile px4|ardupilot|quadii")
                return
        self._modes = ModeChanger(self.profile, peer[0], peer[1], own_system=self.config.system_id,
                                  own_component=self.config.component_id, timeout=self.config.mode_timeout_s,
                                  ack_timeout=self.config.command_timeout_s, tries=self.config.command_tries)
        if hb is not None:
            self._modes.on_message(Received(hb, peer[0], peer[1], 0, 0, 2, False, None, b""), now)
        self._event(now, "info", f"vehicle {peer[0]}/{peer[1]} found, profile {self.profile.name}")
        for msg_id, hz in ((MSG_LOCAL_POSITION_NED, self.config.telemetry_hz),
                           (MSG_ATTITUDE_QUATERNION, self.config.telemetry_hz),
                           (MSG_EXTENDED_SYS_STATE, 5.0), (MSG_SYS_STATUS, 2.0)):
            self._commands.submit(set_message_interval(peer[0], peer[1], msg_id, hz))
        self._rate_window.clear()
        self._enter(Phase.PREFLIGHT, now, "checking telemetry, battery and link")

    def _preflight_problems(self, now: float) -> list[str]:
        cfg = self.config
        problems = []
        window = [t for t in self._rate_window if now - t <= cfg.preflight_window_s]
        rate = len(window) / cfg.preflight_window_s
        if rate < cfg.min_rate_fraction * cfg.telemetry_hz:
            problems.append(f"position telemetry at {rate:.0f} Hz, expected {cfg.telemetry_hz:.0f} Hz "
                            f"(at least {cfg.min_rate_fraction:.0%})")
        if self.other_vehicles and not cfg.vehicle_system_id and self.vehicle is not None:
            others = ", ".join(str(i) for i in sorted(self.other_vehicles))
            problems.append(f"more than one vehicle on the link (systems {self.vehicle[0]} and {others}): set "
                            "vehicle_system_id in the ground config (or --vehicle-sysid) to say which to fly")
        s = self.last_state
        if s is None:
            problems.append("no valid position estimate (LOCAL_POSITION_NED) from the vehicle")
        if cfg.require_battery and self.battery_v is None:
            problems.append("the vehicle reports no battery state (SYS_STATUS)")
        elif self.battery_v is not None and self.battery_v < cfg.battery_min_v:
            problems.append(f"battery {self.battery_v:.2f} V below {cfg.battery_min_v:.2f} V")
        outside = self._plan_outside_fence()
        if outside:
            problems.append(outside)
        if self.baud is not None:
            budget = self.link_budget()
            if budget is not None and not budget.fits:
                problems.append(budget.message)
        slow = self._rtt_over_limit()
        if slow:
            problems.append(f"{slow}: the position loop does not fly with that delay")
        elif cfg.max_rtt_s > 0.0 and self.recent_rtt_s is None:
            self._event(now, "warning", "the vehicle answered no TIMESYNC: the link's delay is not checked")
        return problems

    def _rtt_over_limit(self) -> str:
        """What is wrong when the link's recent round trip is above ``max_rtt_s``, '' when it is not (or unknown)."""
        limit, rtt = self.config.max_rtt_s, self.recent_rtt_s
        if limit > 0.0 and rtt is not None and rtt > limit:
            return f"link round trip {1000 * rtt:.0f} ms (TIMESYNC) above max_rtt_s {1000 * limit:.0f} ms"
        return ""

    def _plan_outside_fence(self) -> str:
        """Where the trajectory leaves the geofence (sampled at 10 Hz), '' if it stays inside."""
        if not self.config.check_plan_in_fence:
            return ""
        duration = self.flight_duration_s or (self.trajectory.duration if math.isfinite(self.trajectory.duration)
                                              else self.config.trajectory_duration_s)
        n = max(1, int(duration * 10))
        for k in range(n + 1):
            t = duration * k / n
            p = self.trajectory.sample(t).position
            if self._outside_fence(p):
                return (f"the trajectory leaves the geofence at t = {t:.1f} s, position {_fmt(p)} m "
                        f"(box {list(self.config.geofence_min_m)} .. {list(self.config.geofence_max_m)} m)")
        return ""

    def link_budget(self) -> LinkBudget | None:
        """The serial link budget at the configured rates (None on network links)."""
        if self.baud is None:
            return None
        hz = self.config.telemetry_hz
        sync_hz = 1.0 / self.config.timesync_period_s        # our requests up, the answers down
        uplink = [(MSG_SET_ATTITUDE_TARGET, hz), (MSG_HEARTBEAT, 1.0), (MSG_TIMESYNC, sync_hz)]
        downlink = [(MSG_LOCAL_POSITION_NED, hz), (MSG_ATTITUDE_QUATERNION, hz), (MSG_HEARTBEAT, 1.0),
                    (MSG_EXTENDED_SYS_STATE, 5.0), (MSG_SYS_STATUS, 2.0), (MSG_TIMESYNC, sync_hz)]
        return link_budget(self.baud, uplink, downlink, signed=self.signed, margin=self.config.link_budget_margin)

    def _change_results(self, now: float) -> None:
        assert self._modes is not None
        for r in self._modes.results():
            if self.phase is Phase.ARM:
                if r.confirmed:
                    self._event(now, "info", "armed (confirmed by HEARTBEAT)")
                    if self._aborting:
                        self._finish_abort(now)
                        return
                    self._modes.request_offboard(now)
                    self._enter(Phase.OFFBOARD, now)
                else:
                    self._fail(Outcome.REFUSED, now, f"arming failed: {r.detail}")
            elif self.phase is Phase.OFFBOARD:
                if r.confirmed:
                    self._event(now, "info", f"{self.profile.offboard_mode if self.profile else 'offboard'} "
                                "confirmed by HEARTBEAT")
                    if self._aborting:
                        self._finish_abort(now)
                        return
                    self._begin_takeoff(now)
                else:
                    self._fail(Outcome.REFUSED, now, f"offboard mode failed: {r.detail}")
                    self._modes.request_arm(now, arm=False)
            elif self.phase is Phase.DISARM:
                if r.confirmed and r.what == "disarm":
                    self._event(now, "info", "disarmed (confirmed by HEARTBEAT)")
                    self.outcome = self._landed_outcome()
                    self._enter(Phase.DONE, now, "landed and disarmed")
                elif self._killed:
                    self._modes.request_arm(now, arm=False, force=True)
                elif r.what != "disarm":
                    # an arm or mode change that was still running when the disarm was decided
                    self._request_disarm(now)
                else:
                    self._disarm_refused(now, r.detail)

    # ================================================================== disarm
    def _request_disarm(self, now: float) -> None:
        """Ask for a disarm (the first request starts the ``disarm_timeout_s`` clock)."""
        assert self._modes is not None
        if self._disarm_first_at is None:
            self._disarm_first_at = now
        self._disarm_retry_at = None
        if self._modes.busy:
            return      # the running change's result asks again (see _change_results)
        self._modes.request_arm(now, arm=False)

    def _disarm_refused(self, now: float, detail: str) -> None:
        """The vehicle does not think it has landed: ask again later, with back-off, and say so."""
        self.stats.disarm_refusals += 1
        n = self.stats.disarm_refusals
        delay = min(2.0 ** (n - 1), DISARM_RETRY_MAX_S)
        self._disarm_retry_at = now + delay
        if n == self.config.disarm_warn_after:
            # the operator has to act: an error, so that --quiet shows it too
            self._event(now, "error", f"the vehicle refused to disarm {n} times ({detail}); it is landed at zero "
                        "thrust: disarm it by RC or its kill switch, or press Ctrl-C twice to force a disarm. "
                        f"quadii keeps asking every {DISARM_RETRY_MAX_S:g} s for up to "
                        f"{self.config.disarm_timeout_s:g} s")
        elif n < self.config.disarm_warn_after:
            self._event(now, "warning", f"disarm not confirmed ({detail}); asking again in {delay:g} s")

    def _disarm_wait(self, now: float) -> None:
        """Between refused disarm requests: notice a disarm by RC, retry when due, give up in the end."""
        if self._disarm_retry_at is None or self._modes is None or self._killed:
            return      # a request is running (its result decides)
        if self.armed is False:
            self._event(now, "info", "disarmed (HEARTBEAT shows it: by RC, or by the vehicle itself)")
            self.outcome = self._landed_outcome()
            self._enter(Phase.DONE, now, "landed and disarmed")
            return
        first = self._disarm_first_at if self._disarm_first_at is not None else now
        if now - first >= self.config.disarm_timeout_s:
            self._fail(Outcome.REFUSED, now, f"the vehicle is still armed {now - first:.0f} s after the first disarm "
                       f"request ({self.stats.disarm_refusals} refusals); quadii stops streaming: disarm it by RC "
                       "or its kill switch")
            return
        if now >= self._disarm_retry_at:
            self._request_disarm(now)

    def _landed_outcome(self) -> Outcome:
        if self._killed:
            return Outcome.KILLED
        if self._operator_abort:
            return Outcome.ABORTED_LANDED
        if self.record.failsafes:
            return Outcome.FAILSAFE_LANDED
        return Outcome.COMPLETED

    def _flight_checks(self, now: float) -> None:
        cfg = self.config
        s = self.last_state
        if s is None:
            return
        # Any frame counts, not only HEARTBEATs: on a lossy radio (50 % loss) ten heartbeats in a
        # row can be lost while positions keep arriving, and the vehicle is plainly still there.
        seen = self._last_vehicle_frame_wall
        if seen is not None and now - seen > cfg.vehicle_lost_s:
            self._fail(Outcome.LINK_LOST, now, f"vehicle lost: nothing heard for {now - seen:.1f} s; "
                       "its own failsafe must land it")
            return
        last = self.last_telemetry_wall
        # _stale already set: the link was lost (link_lost), so no need to wait for the timeout
        if last is not None and (self._stale or now - last > cfg.telemetry_stale_s):
            if not self._stale:
                self._stale = True
                self._failsafe(now, "telemetry_stale", f"no position for {now - last:.2f} s",
                               "level attitude, slow descent")
            if now >= self._stale_next_send:
                self._stale_next_send = now + 0.02
                self._send_stale_descent(s, now - last)
            return
        slow = self._rtt_over_limit() if self.phase in (Phase.TAKEOFF, Phase.TRAJECTORY) else ""
        if slow:
            self._failsafe(now, "latency", slow, "land")
            self._failsafe_landing = True
            self._begin_land(now, from_state=True, why="link latency")
            return
        if self.phase is Phase.TRAJECTORY and s.t - self._plan_t0 >= self._takeoff_s + self._trajectory_duration:
            self._begin_land(now, from_state=False, why="trajectory complete")
        elif self.phase is Phase.TAKEOFF and s.t - self._plan_t0 >= self._takeoff_s:
            self.record.trajectory_t0 = s.t
            self._enter(Phase.TRAJECTORY, now, f"flying for {self._trajectory_duration:.1f} s")
        elif self.phase is Phase.LAND and self._land_started_t is not None and \
                s.t - self._land_started_t > cfg.land_timeout_s:
            self._event(now, "warning", f"no touchdown within {cfg.land_timeout_s:g} s; disarming")
            self._enter(Phase.DISARM, now, "land timeout")
            self._request_disarm(now)

    def _send_stale_descent(self, s: VehicleState, silence: float) -> None:
        mb = self.last_command.mb_estimate if self.last_command else self.nominal.mass_over_thrust
        hover = mb * self.nominal.gravity_mps2 / self.nominal.max_collective
        lim = self.controller_config.setpoint
        thrust = min(max(self.config.stale_descent_thrust_ratio * hover, lim.thrust_min), lim.thrust_max)
        self.stats.stale_descent_setpoints += 1
        yaw = euler_from_quat(s.attitude)[2]
        self._send_setpoint(AttitudeThrustSetpoint(
            t=min(s.t + silence, MAX_TIME_BOOT_S), attitude=quat_from_euler(0.0, 0.0, yaw), body_rates=(0.0, 0.0, 0.0),
            thrust=thrust, collective=self.nominal.normalized_to_collective(thrust)))

    # ================================================================== the operator
    def abort(self, now: float, why: str = "operator abort") -> None:
        """Abort the flight: land if flying, disarm if armed on the ground, else stop."""
        if self.finished or self._operator_abort:
            return
        self._aborting = True
        self._operator_abort = True
        self._failsafe(now, "abort", why, "land and disarm")
        if self.phase in (Phase.TAKEOFF, Phase.TRAJECTORY):
            self._begin_land(now, from_state=False, why=why)
        elif self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self.outcome = Outcome.ABORTED_LANDED
            self._enter(Phase.DONE, now, "aborted before arming")

    def _finish_abort(self, now: float) -> None:
        if self._modes is not None and self.phase in (Phase.ARM, Phase.OFFBOARD):
            self._enter(Phase.DISARM, now, "aborted on the ground")
            self._request_disarm(now)
        else:
            self.outcome = self._landed_outcome()
            self._enter(Phase.DONE, now, "aborted before arming")

    def kill(self, now: float) -> None:
        """Disarm immediately, in the air too (the kill switch)."""
        if self._killed or self._modes is None:
            return
        self._killed = True
        self._failsafe(now, "kill", "second abort", "disarm now (force)")
        self._disarm_retry_at = None
        if not self._modes.busy:
            self._modes.request_arm(now, arm=False, force=True)
        # else: the running change's result sends the forced disarm (see _change_results)
        self._enter(Phase.DISARM, now, "kill switch")

    # ================================================================== the link (from the runner)
    def link_lost(self, now: float, reason: str, reopen_for_s: float) -> None:
        """The transport died (device gone): the fail-safe rule is "level the vehicle and land".

        In flight: a ``link`` failsafe; level, slowly descending setpoints are prepared (they go
        out as soon as a link exists again) and the first position sample after the link is back
        starts a landing from where the vehicle is: the trajectory is never resumed. Before
        arming: the flight ends (LINK_LOST, nothing was armed). Armed on the ground: the flight
        is aborted (disarm when the link is back).

        Args:
            now: ground monotonic time, s.
            reason: what the transport said (names the device).
            reopen_for_s: how long the runner will try to reopen it, wall s (0: it will not).
        """
        if self.finished:
            return
        self.stats.link_losses += 1
        trying = f"reopening it for {reopen_for_s:g} s" if reopen_for_s > 0 else "not reopening it"
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT, Phase.STREAM):
            self._fail(Outcome.LINK_LOST, now, f"link lost before arming: {reason}; nothing was armed")
        elif self.phase in FLYING:
            self._failsafe(now, "link", reason, f"{trying}; level slow descent, land when the link is back")
            self._stale = True          # no telemetry can arrive: treat it as stale from now on
            self._stale_next_send = now
            self._stale_why = "after the link was lost"
        else:
            self._failsafe(now, "link", reason, f"{trying}; disarm when the link is back")
            if self.phase is not Phase.DISARM:
                self._aborting = True   # ARM / OFFBOARD: their results end the flight on the ground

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
        if self.phase in FLYING:
            fate = "the vehicle's own offboard-loss failsafe must land it"
        else:
            fate = "the vehicle may still be armed on the ground: disarm it by RC or its kill switch"
        self._fail(Outcome.LINK_LOST, now, f"link lost: {reason}; {fate}")

    def report(self, now: float, kind: str, text: str) -> None:
        """An event from outside the flight (e.g. the flight log failing): shown and logged.

        ``kind`` is one of FlightEvent's kinds except "phase" and "failsafe" (those change the
        flight and only the director makes them).
        """
        if kind not in ("info", "warning", "error"):
            raise ValueError(f"report kind {kind!r}: expected 'info', 'warning' or 'error'")
        self._event(now, kind, text)

    def _score(self, t: float, position: Vec3, reference: Vec3) -> None:
        """One trajectory-phase sample: into the running score once score_after_s has passed."""
        rec = self.record
        rec.trajectory_steps += 1
        e = (position[0] - reference[0], position[1] - reference[1], position[2] - reference[2])
        if rec.trajectory_t0 is not None and t - rec.trajectory_t0 >= self.score_after_s:
            rec.score.add(e)
        if rec.keep_samples:
            rec.references.append((t, reference))
            rec.errors.append((t, e))

    # ================================================================== summary
    def summary(self, score_after_s: float | None = None) -> dict[str, object]:
        """Scores and what happened (the ``--json`` of ``quadii fly``).

        Errors are measured position minus reference (world ENU, m) during the trajectory
        phase, from ``score_after_s`` (default: the director's ``score_after_s``, 10 s) after it
        began (take-off and landing are not scored). Another ``score_after_s`` than the
        director's needs ``record.keep_samples``.
        """
        after = self.score_after_s if score_after_s is None else score_after_s
        if after == self.score_after_s:
            score = self.record.score
        elif self.record.keep_samples:
            t0 = self.record.trajectory_t0
            score = TrackingScore()
            for t, e in self.record.errors:
                if t0 is not None and t - t0 >= after:
                    score.add(e)
        else:
            raise ValueError(f"summary(score_after_s={after}): the director scored from {self.score_after_s} s "
                             "and kept no samples (set record.keep_samples = True before the flight)")
        rms, mx = score.rms(), score.max()
        wall0 = self.record.phases[0][1] if self.record.phases else 0.0
        mb = self.last_command.mb_estimate if self.last_command else math.nan
        vt = [v for _, _, v in self.record.phases if v is not None]
        sim_seconds = (vt[-1] - vt[0]) if len(vt) >= 2 else 0.0
        wall_seconds = (self.record.phases[-1][1] - wall0) if self.record.phases else 0.0
        diverged = any(k in ("geofence", "controller") for k, _, _ in self.record.failsafes)
        return {
            "outcome": self.outcome.name.lower() if self.outcome is not None else None,
            "exit_code": int(self.outcome) if self.outcome is not None else None,
            "rms_error_m": rms, "max_error_m": mx, "mb_estimate": mb, "score_after_s": after,
            "mb_true": self.mb_true if self.mb_true is not None else math.nan,
            "sim_seconds": sim_seconds, "wall_seconds": wall_seconds,
            "realtime_factor": sim_seconds / wall_seconds if wall_seconds > 0 else math.nan,
            "diverged": diverged,
            "phases": [{"phase": p, "t_wall_s": w - wall0, "t_vehicle_s": v} for p, w, v in self.record.phases],
            "failsafes": [{"kind": k, "reason": r, "t_vehicle_s": t} for k, r, t in self.record.failsafes],
            "landed": self.outcome in (Outcome.COMPLETED, Outcome.FAILSAFE_LANDED, Outcome.ABORTED_LANDED),
            "disarmed": self.phase is Phase.DONE,
            "position_law": self.law,
            "setpoints_sent": self.stats.setpoints_sent,
            "telemetry_samples": self.stats.telemetry_samples,
            "disarm_refusals": self.stats.disarm_refusals,
            "link_losses": self.stats.link_losses,
            "vehicle_system_id": self.vehicle[0] if self.vehicle is not None else None,
            "link_rtt_s": {"min": self.rtt_s, "recent": self.recent_rtt_s},
            "other_vehicles": sorted(self.other_vehicles),
        }


def _fmt(v: Vec3) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"
