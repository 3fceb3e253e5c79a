"""``quadii fly``: connect, check, arm, take off, fly, land, disarm — over MAVLink.

``--sim`` starts the loopback vehicle (``quadii sim``) as a child process on a
free UDP port on 127.0.0.1 and flies it over real MAVLink bytes: the same code
path as a real vehicle, only the connection differs.

Before anything connects or arms, the log path is checked (:func:`check_log_path`) and
the link is opened: a log that cannot be written, a port in use or a missing / busy
device is a one-line error naming it (exit codes 2 and 3), with nothing sent to a vehicle.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import logging
import math
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import FrameType
from typing import IO

from link.connection_string import is_usb_cdc, parse_connection_string
from link.signing import (
    GROUND_UNSIGNED_OK,
    SignedPeerCheck,
    SigningConfig,
    add_signing_args,
    describe_rejections,
    enable_signing,
    rejection_counts,
    signing_config_from_args,
)
from link.statustext import printable
from link.transport import Transport, UdpIn, open_transport
from quadii import jsonout
from quadii.configio import find_config
from quadii.control.gains import ControllerConfig, load_controller_config
from quadii.errors import ConfigError, QuadiiError
from quadii.exitcodes import RUN_FAILED
from quadii.fault_config import parse_fault_overrides
from quadii.flightlog import LogError
from quadii.ground.check_report import CheckReport
from quadii.ground.config import GroundConfig, load_ground_config
from quadii.ground.feasibility import check_controller, check_trajectory, kind_hint
from quadii.ground.flight import FlightDirector, FlightEvent, Outcome
from quadii.ground.flight_recorder import LOG_CONTENTS, FlightRecorder, check_log_path, resolve_log_path
from quadii.ground.live import start_live
from quadii.ground.runner import GroundRunner
from quadii.ground.sim_child import simulated_vehicle
from quadii.ground.status import StatusView
from quadii.model.params import VehicleParams, load_vehicle
from quadii.sim.scenario import CONFIG_DIR, Scenario, load_scenario
from quadii.trajectory import (
    NAMED_TRAJECTORIES,
    GoTo,
    StartFromState,
    Trajectory,
    load_trajectory,
    named_trajectory,
)

CONTROLLER_PAIRS = {"ii": "ii", "nominal": "nominal"}
DEFAULT_SIM_SCENARIO = CONFIG_DIR / "scenarios" / "paper-case1-realistic.yaml"

log = logging.getLogger(__name__)


def add_fly_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    fly = sub.add_parser("fly", help="fly a trajectory offboard over MAVLink (--sim: the built-in vehicle)")
    where = fly.add_mutually_exclusive_group()
    where.add_argument("--connect", help="the vehicle: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                                         "serial:/dev/ttyUSB0:115200, /dev/ttyACM0:921600, ..., or MAVSDK's "
                                         "udp://:14540, udpin://0.0.0.0:14540, udpout://HOST:PORT, tcp://HOST:PORT, "
                                         "serial:///dev/ttyUSB0:57600")
    where.add_argument("--sim", action="store_true", help="start the loopback simulated vehicle and fly it")
    fly.add_argument("--vehicle", default=str(CONFIG_DIR / "vehicles" / "paper-table1.yaml"),
                     help="nominal vehicle parameters (what the controller is told)")
    fly.add_argument("--trajectory", default="paper-case1",
                     help=f"trajectory file (YAML) or name: {', '.join(NAMED_TRAJECTORIES)}")
    fly.add_argument("--controller", choices=sorted(CONTROLLER_PAIRS),
                     help="position law: ii (eqs. 17-19) or nominal (eq. 47); with --sim, nominal also runs the "
                          "simulated firmware's nominal attitude law (eq. 32), as the paper's comparison does")
    fly.add_argument("--controller-config", default=str(CONFIG_DIR / "controllers" / "paper-section5.yaml"),
                     help="controller gains and limits")
    fly.add_argument("--config", default=str(CONFIG_DIR / "ground.yaml"), help="ground settings (timeouts, "
                     "geofence, failsafes)")
    fly.add_argument("--profile", choices=["px4", "ardupilot", "quadii"],
                     help="vehicle profile (default: from the HEARTBEAT's autopilot)")
    fly.add_argument("--duration", type=float,
                     help="seconds of the trajectory phase (default: a finite trajectory's length, "
                          "else trajectory_duration_s of the config); a finite one then holds its end point")
    fly.add_argument("--baud", type=int, help="baud rate for the link budget when not in the connection string")
    fly.add_argument("--vehicle-sysid", type=int, metavar="N",
                     help="MAVLink system id of the vehicle to fly (vehicle_system_id of the config; default: the "
                          "first flight controller heard, and no arming while another one is on the link)")
    fly.add_argument("--log", help="MCAP log path (default logs/YYYYMMDD-HHMMSS-<vehicle>.mcap)")
    fly.add_argument("--no-log", action="store_true", help="do not write a flight log")
    fly.add_argument("--log-content", choices=list(LOG_CONTENTS), default="full",
                     help="what the log holds: full (every topic, the default); compact (without the Foxglove "
                          "pose topics, the euler_rad fields, the frames sent (/mavlink/tx) and the MCAP message "
                          "indexes: about a third smaller; replay, --serve, plot and log work as on a full log); "
                          "minimal (compact without the frames received (/mavlink/rx) too: replay --serve "
                          "cannot play it)")
    fly.add_argument("--json", action="store_true", help="print one JSON summary at the end")
    fly.add_argument("--live", action="store_true", help="stream the log's topics to Foxglove while flying: a "
                     "Foxglove WebSocket server on 127.0.0.1 (needs foxglove-sdk: pip install 'quadii[live]')")
    fly.add_argument("--live-port", type=int, default=8765, help="with --live: its port (0: a free one; default 8765)")
    fly.add_argument("--check", action="store_true", help="bring-up: connect, run every preflight check and the "
                     "link budget, print the report, never arm (exit 0 passed, 5 failed)")
    fly.add_argument("--quiet", action="store_true", help="only failsafes and errors on the screen")
    fly.add_argument("--sim-scenario", default=str(DEFAULT_SIM_SCENARIO),
                     help="with --sim: the simulated world (vehicle, disturbances, sensors)")
    fly.add_argument("--lockstep", action="store_true",
                     help="with --sim: lockstep simulation (as fast as the two sides exchange messages)")
    fly.add_argument("--sim-attitude-law", choices=("do", "nominal", "px4"), default=None,
                     help="with --sim: the simulated vehicle's onboard attitude law: do (the paper's DO law), "
                          "nominal (eq. 32) or px4 (PX4's attitude and rate controller); default: the one that "
                          "goes with --controller")
    fly.add_argument("--sim-autopilot", choices=("px4", "ardupilot"), default=None,
                     help="with --sim: the simulated vehicle's autopilot (quadii sim --autopilot; default: the "
                          "scenario's, px4). As ardupilot, quadii sets GUID_OPTIONS bit 3 (thrust as thrust)")
    fly.add_argument("--sim-fault", action="append", default=[], metavar="KEY=VALUE",
                     help="with --sim: a link fault of the simulated vehicle (quadii sim --fault), e.g. "
                          "loss=0.05, delay_s=0.02, cut_at_s=20, cut_for_s=1 (repeatable)")
    fly.add_argument("--max-time", type=float, default=600.0,
                     help="abort and land after this many wall seconds (default 600)")
    add_signing_args(fly)   # with --sim the simulated vehicle gets the same key
    fly.set_defaults(func=run_fly)


def _trajectory(spec: str) -> Trajectory:
    if spec in NAMED_TRAJECTORIES:
        return named_trajectory(spec)
    path = Path(spec)
    if not path.exists():
        shipped = CONFIG_DIR / "trajectories" / f"{spec}.yaml"
        if "/" in spec or not shipped.is_file():
            raise ConfigError(f"--trajectory {spec!r}: no such file and not one of {', '.join(NAMED_TRAJECTORIES)} "
                              "(or a file name in configs/trajectories)")
        path = shipped
    return load_trajectory(path)


def _seconds(option: str, value: float | None) -> float | None:
    """A command-line duration: None (not given) or finite and > 0; inf and nan are refused."""
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{option} {value}: expected a finite number of seconds > 0")
    return value


def check_feasible(args: argparse.Namespace, config: GroundConfig, nominal: VehicleParams,
                   controller: ControllerConfig, trajectory: Trajectory) -> None:
    """Refuse gains and a trajectory the vehicle cannot fly (:mod:`quadii.ground.feasibility`).

    The trajectory is checked as the director flies it after the take-off: from rest at its
    start (a 3 s :class:`StartFromState` blend), for ``--duration`` or its length (an endless one
    for ``trajectory_duration_s``); the take-off as it is timed by ``takeoff_speed_mps`` (a
    minimum-jerk climb of at least 2 s from the ground below the start).
    """
    env = check_controller(controller, nominal, config.telemetry_hz, str(args.controller_config))
    start = trajectory.sample(0.0)
    # the take-off as the director times it, from the ground below the start (where the vehicle
    # is, it does not know before it connects): a steep climb at a high takeoff_speed_mps
    climb = max(start.position[2], 0.0)
    t_climb = max(2.0, climb / config.takeoff_speed_mps)
    ground = (start.position[0], start.position[1], 0.0)
    check_trajectory(GoTo(ground, start.position, t_climb), t_climb, env,
                     f"{args.config}: takeoff_speed_mps = {config.takeoff_speed_mps:g} (a take-off of "
                     f"{climb:.2f} m in {t_climb:.2f} s)", "a lower takeoff_speed_mps")
    plan = StartFromState(trajectory, start.position, (0.0, 0.0, 0.0), None, blend_s=3.0)
    duration = args.duration or (trajectory.duration if math.isfinite(trajectory.duration)
                                 else config.trajectory_duration_s)
    check_trajectory(plan, max(duration, plan.blend_s), env,
                     f"--trajectory {args.trajectory} (kind {type(trajectory).__name__}, vehicle {args.vehicle})",
                     kind_hint(trajectory))


def _load(args: argparse.Namespace) -> tuple[GroundConfig, VehicleParams, ControllerConfig, Trajectory]:
    # a named file that does not exist is an error, never the built-in defaults (a typo would fly on them)
    config = load_ground_config(find_config(args.config, "", "--config"))
    _seconds("--max-time", args.max_time)
    if args.baud is not None and not 0 < args.baud <= 100_000_000:
        raise ConfigError(f"--baud {args.baud}: expected a baud rate in bit/s, 1 to 100000000")
    if _seconds("--duration", args.duration) is not None:
        config = replace(config, trajectory_duration_s=args.duration)
    sysid = getattr(args, "vehicle_sysid", None)
    if sysid is not None:
        if not 1 <= sysid <= 255 or sysid == config.system_id:
            raise ConfigError(f"--vehicle-sysid {sysid}: expected the vehicle's MAVLink system id, 1..255, not the "
                              f"ground's own ({config.system_id})")
        config = replace(config, vehicle_system_id=sysid)
    nominal = load_vehicle(find_config(args.vehicle, "vehicles", "--vehicle"))
    controller = load_controller_config(find_config(args.controller_config, "controllers", "--controller-config"))
    if args.controller:
        controller = replace(controller, position_law=CONTROLLER_PAIRS[args.controller])
    trajectory = _trajectory(args.trajectory)
    check_feasible(args, config, nominal, controller, trajectory)
    return config, nominal, controller, trajectory


def run_fly(args: argparse.Namespace) -> int:
    signing = signing_config_from_args(args.signing_key, args.signing_passphrase)
    config, nominal, controller, trajectory = _load(args)
    config, sim_scenario = _check_fly_args(args, config)
    # the log first: a flight that cannot be recorded does not start (nothing connected yet)
    log_path, default_log, reserved = _prepare_log(args, config, nominal)
    with contextlib.ExitStack() as stack:
        if reserved is not None:
            stack.callback(reserved.release)
        # the paper's comparison pairs eq. (47) with the onboard eq. (32): with --sim the simulated
        # firmware runs the attitude law that goes with --controller
        sim_attitude = args.sim_attitude_law or ("nominal" if args.controller == "nominal" else None)
        conn = stack.enter_context(simulated_vehicle(
            args.sim_scenario, args.lockstep, sim_attitude, args.sim_fault,
            signing.key if signing is not None else None, config.vehicle_system_id,
            args.sim_autopilot)) if args.sim else args.connect
        if args.sim:
            controller = replace(controller, attitude_law=sim_attitude or controller.attitude_law)
        transport: Transport = _signed_transport(open_transport(conn, baud=args.baud), signing)
        runner_box: list[GroundRunner] = []
        # the runner may have replaced the transport by a reopened one: close whichever is current
        stack.callback(lambda: (runner_box[0].transport if runner_box else transport).close())
        director = FlightDirector(config, nominal, controller, trajectory, profile=args.profile,
                                  baud=budget_baud(conn, args.baud, transport), signed=signing is not None,
                                  lockstep=bool(args.sim and args.lockstep))
        director.flight_duration_s = args.duration
        director.check_only = args.check
        report = CheckReport()
        if sim_scenario is not None:
            director.mb_true = sim_scenario.true.mass_over_thrust
        recorder = _open_log(args, log_path, default_log, stack, director, nominal, controller, conn,
                             opener=reserved.take if reserved is not None else None)
        if args.live:
            server = start_live(args.live_port, recorder)
            stack.callback(server.close)
            print(f"quadii fly: live on {server.url} (Foxglove: Open connection -> Foxglove WebSocket)",
                  file=sys.stderr, flush=True)
        live = sys.stderr.isatty() and not args.quiet and not args.json

        def link_stats() -> tuple[int, int, int]:
            c = runner_box[0].codec.counters if runner_box else None
            return (c.frames_received, c.frames_dropped, c.crc_errors) if c else (0, 0, 0)

        view = StatusView(live=live, quiet=args.quiet, link_stats=link_stats,
                          log_size=recorder.size_bytes if recorder is not None else None)

        def on_event(ev: FlightEvent) -> None:
            report.event(ev)
            view.event(ev)

        runner = GroundRunner(transport, director, recorder=recorder, on_event=on_event, on_tick=view.tick,
                              reopen=(lambda: _signed_transport(open_transport(conn, baud=args.baud), signing))
                              if not args.sim else None)
        runner_box.append(runner)
        if signing is not None:
            enable_signing(runner.codec, signing, GROUND_UNSIGNED_OK)
        if recorder is not None:
            recorder.link_counters = lambda: _link_rejections(runner)
        outcome = _run_guarded(runner, director, view, args)
        if outcome is None:
            return RUN_FAILED
        summary = _fly_summary(args, director, runner, recorder, nominal, signing, report)
        if args.json:
            print(jsonout.dumps(summary))
        elif args.check:
            print("\n".join(printable(line) for line in report.lines(director)))
        else:
            _print_summary(summary)
        if outcome is Outcome.NO_VEHICLE and signing is not None and runner.codec.counters.unsigned_rejected:
            print(f"quadii fly: {runner.codec.counters.unsigned_rejected} unsigned frames were rejected: "
                  "does the vehicle sign with the same key?", file=sys.stderr)
        if runner.link_error and outcome is Outcome.FAILED:
            return 3
        return int(outcome)


def _check_fly_args(args: argparse.Namespace, config: GroundConfig) -> tuple[GroundConfig, Scenario | None]:
    """The options that go together (one-line ConfigErrors), the --sim scenario loaded and checked."""
    if not args.sim and not args.connect:
        raise ConfigError("quadii fly: say where the vehicle is: --connect CONN, or --sim for the simulator")
    if args.sim:
        args.sim_scenario = str(find_config(args.sim_scenario, "scenarios", "--sim-scenario"))
    sim_scenario = load_scenario(args.sim_scenario) if args.sim else None
    if sim_scenario is not None:
        # the child vehicle would refuse them too, but only after the ground gave up on its
        # HEARTBEAT: check its scenario and faults here, with their names in the error
        parse_fault_overrides(args.sim_fault, sim_scenario.link_faults, source="--sim-fault")
        # quadii's own simulated vehicle: its ArduPilot may be told to read thrust as thrust
        config = replace(config, allow_set_guid_options=True)
    elif args.sim_fault:
        raise ConfigError("--sim-fault: only with --sim (it sets the simulated vehicle's link faults)")
    elif args.sim_autopilot or args.sim_attitude_law:
        raise ConfigError("--sim-autopilot, --sim-attitude-law: only with --sim (they describe the simulated vehicle)")
    if args.live and args.no_log:
        raise ConfigError("--live streams the flight log's topics: not with --no-log")
    return config, sim_scenario


def _run_guarded(runner: GroundRunner, director: FlightDirector, view: StatusView,
                 args: argparse.Namespace) -> Outcome | None:
    """The flight, with the operator's signals; None (after one line saying so) if quadii itself failed."""
    def on_signal(signum: int, frame: FrameType | None) -> None:
        runner.interrupt()

    # everything imported and built so far lives for the whole flight: keep it out of the
    # collector's reach (a full collection mid-flight would cost tens of ms)
    gc.collect()
    gc.freeze()
    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    # the status view shows every flight event once; the director's own log records of them
    # would print each a second time (unless -v asks for everything)
    director_log = logging.getLogger("quadii.ground.flight")
    old_level = director_log.level
    if not getattr(args, "verbose", False):
        director_log.setLevel(logging.CRITICAL)
    try:
        return runner.run(max_wall_s=args.max_time)
    except (QuadiiError, ArithmeticError, ValueError, TypeError, KeyError, AttributeError, AssertionError) as err:
        # a bug in quadii: the flight cannot go on. Nothing more is sent, so the vehicle's own
        # offboard-loss failsafe takes over; the operator must know its state in one line
        log.debug("quadii fly failed", exc_info=True)
        armed = director.armed
        state = "is ARMED" if armed else ("may be armed" if armed is None else "is disarmed")
        print(f"quadii fly: internal error in phase {director.phase.value}: {type(err).__name__}: {err}; "
              f"nothing more is sent: the vehicle {state} and its own offboard-loss failsafe must land it"
              + ("; disarm it by RC or its kill switch" if armed is not False else ""), file=sys.stderr)
        return None
    finally:
        director_log.setLevel(old_level)
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        view.close(director)


def _fly_summary(args: argparse.Namespace, director: FlightDirector, runner: GroundRunner,
                 recorder: FlightRecorder | None, nominal: VehicleParams, signing: SigningConfig | None,
                 report: CheckReport) -> dict[str, object]:
    """What --json prints: the director's summary, the log's, the link's and the signing's counts."""
    summary = director.summary()
    if recorder is not None:
        recorder.close()        # final counts (idempotent: the exit stack closes it again)
        summary.update(recorder.summary())
    else:
        summary["log_path"] = None
    summary["link_error"] = runner.link_error
    summary["signing"] = {"enabled": signing is not None, "rejected": rejection_counts(runner.codec.counters)}
    summary["foreign_frames"] = director.stats.foreign_frames
    summary["link_reopens"] = runner.reopens
    summary["battery_v"] = director.battery_v    # the last SYS_STATUS voltage, V
    summary["mb_nominal"] = nominal.mass_over_thrust                # m_N / b_N, what the law was told
    summary["scored_samples"] = director.record.score.count   # how many samples the RMS above is of
    summary["trajectory_steps"] = director.record.trajectory_steps
    if args.check:
        summary["check"] = report.as_dict(director)
    return summary


def budget_baud(conn: str, explicit_baud: int | None, transport: object) -> int | None:
    """The baud rate the link budget is checked against; None when there is none to check.

    Network links have none; a USB CDC ACM device (``/dev/ttyACM0``: the flight controller's own
    USB) given without a baud rate has none either: it runs at USB speed whatever the baud rate
    says, so the default 57600 must not fail the budget. A baud rate given in the string or by
    ``--baud`` is always checked.
    """
    baud = getattr(transport, "baudrate", None)
    if not isinstance(baud, int):
        return None
    spec = parse_connection_string(conn)
    if (spec.kind == "serial" and not spec.is_url and spec.baud is None and explicit_baud is None
            and spec.path is not None and is_usb_cdc(spec.path)):
        return None
    return baud


def _prepare_log(args: argparse.Namespace, config: GroundConfig, nominal: VehicleParams
                 ) -> tuple[Path | None, bool, ReservedLog | None]:
    """The log path (None: --no-log), whether it is the default one, and its reservation.

    Checked before anything connects (:func:`check_log_path`); the default name is taken at once,
    so another flight started in the same second takes the next one.
    """
    if args.no_log:
        return None, False, None
    log_path, default_log = resolve_log_path(args.log, nominal.name)

    def check(path: Path) -> None:
        check_log_path(path, create_dirs=default_log, min_free_mb=config.log_min_free_mb)

    if not default_log:
        check(log_path)
        return log_path, False, None
    reserved = reserve_log_name(log_path, check)
    return reserved.path, True, reserved


def _signed_transport(transport: Transport, signing: SigningConfig | None) -> Transport:
    """With signing, a ``udpin`` link answers only a sender that proves the key."""
    if signing is not None and isinstance(transport, UdpIn):
        transport.accept_peer = SignedPeerCheck(signing)
    return transport


def _link_rejections(runner: GroundRunner) -> dict[str, int]:
    """For the log's /ground/link: signing rejections by reason, and frames of other systems."""
    counts = {f"signing_{k}": v for k, v in rejection_counts(runner.codec.counters).items()}
    counts["foreign_frames"] = runner.director.stats.foreign_frames
    return counts


def redacted_argv(argv: list[str]) -> list[str]:
    """The command line as the log may keep it: a signing passphrase replaced by ``***``
    (also after an abbreviation argparse accepts, e.g. ``--signing-pass``)."""
    out, hide = [], False
    for arg in argv:
        name, eq, _ = arg.partition("=")
        is_option = name.startswith("--signing-p") and "--signing-passphrase".startswith(name)
        if hide:
            out.append("***")
            hide = False
        elif is_option and eq:
            out.append(f"{name}=***")
        else:
            out.append(arg)
            hide = is_option
    return out


class ReservedLog:
    """A default log name taken at start-up: the file is created (empty, exclusively) at once.

    Two flights started in the same second pick the same ``logs/YYYYMMDD-HHMMSS-<vehicle>.mcap``;
    creating the file with O_EXCL makes the name this process's, and the next one takes
    ``...-2.mcap``. The writer then opens it through :meth:`take`; :meth:`release` removes it
    again if the flight ends before the log was written (nothing left behind).
    """

    def __init__(self, path: Path, file: IO[bytes]) -> None:
        self.path = path
        self._file: IO[bytes] | None = file

    def take(self, path: Path) -> IO[bytes]:
        """The writer's opener: the reserved file (for ``path``, the reserved one)."""
        if self._file is None or path != self.path:
            raise LogError(f"cannot create the flight log {path}: expected the reserved {self.path}")
        file, self._file = self._file, None
        return file

    def release(self) -> None:
        if self._file is not None:       # never handed to the writer: an empty file nobody wrote
            self._file.close()
            self._file = None
            with contextlib.suppress(OSError):
                self.path.unlink()


def reserve_log_name(path: Path, check: Callable[[Path], None] | None = None, tries: int = 1000) -> ReservedLog:
    """Create ``path`` exclusively, or ``<stem>-2<suffix>``, ``-3``, ... if it is taken.

    ``check`` (:func:`check_log_path`) runs on each free candidate first; its LogError ends the
    search unless another flight took that name meanwhile.
    """
    for n in range(1, tries + 1):
        candidate = path if n == 1 else path.with_name(f"{path.stem}-{n}{path.suffix}")
        if candidate.exists():
            continue
        if check is not None:
            try:
                check(candidate)
            except LogError:
                if candidate.exists():       # taken between the two looks: the next name
                    continue
                raise
        try:
            fd = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            continue
        except OSError as err:
            raise LogError(f"cannot create the flight log {candidate}: {err.strerror or err}") from err
        return ReservedLog(candidate, os.fdopen(fd, "wb"))
    raise LogError(f"cannot create the flight log {path}: it and {tries - 1} numbered variants exist")


def _open_log(args: argparse.Namespace, log_path: Path | None, create_dirs: bool, stack: contextlib.ExitStack,
              director: FlightDirector, nominal: VehicleParams, controller: ControllerConfig,
              conn: str, opener: Callable[[Path], IO[bytes]] | None = None) -> FlightRecorder | None:
    if log_path is None:
        return None
    from quadii.ground.flight_recorder import open_flight_recorder

    recorder = open_flight_recorder(log_path, director, nominal, controller, conn, argv=redacted_argv(sys.argv),
                                    sim_scenario=args.sim_scenario if args.sim else None,
                                    create_dirs=create_dirs, content=args.log_content, opener=opener)
    stack.callback(recorder.close)
    return recorder


def _failsafe_kinds(failsafes: object) -> str:
    if not isinstance(failsafes, list) or not failsafes:
        return "none"
    return ", ".join(str(f.get("kind")) for f in failsafes if isinstance(f, dict))


def _signing_line(signing: object) -> str:
    if not isinstance(signing, dict) or not signing.get("enabled"):
        return "signing: off"
    rejected = signing.get("rejected")
    return f"signing: on, frames rejected {describe_rejections(rejected) if isinstance(rejected, dict) else '-'}"


#: fewer scored samples than this (half a second at 100 Hz) make no score: an RMS of a few samples is noise
MIN_SCORED_SAMPLES = 50

MB_UNIT = "kg rad^2/(N s^2)"


def _score_lines(s: dict[str, object]) -> list[str]:
    """The tracking-error lines, or one line saying why there is no score."""
    def cm(v: object) -> str:
        if not isinstance(v, list):
            return "-"
        return " ".join("   -  " if not math.isfinite(float(x)) else f"{100 * float(x):6.2f}" for x in v)

    n = s.get("scored_samples")
    scored = n if isinstance(n, int) else 0
    after = s.get("score_after_s")
    if scored >= MIN_SCORED_SAMPLES:
        return [f"tracking error (cm, x y z), trajectory phase after {after} s ({scored} samples):",
                f"  RMS {cm(s['rms_error_m'])}   max {cm(s['max_error_m'])}"]
    steps = s.get("trajectory_steps")
    reached = isinstance(steps, int) and steps > 0
    if not reached:
        why = f"the flight ended ({s['outcome']}) before the trajectory phase"
    elif s.get("outcome") != "completed":
        why = (f"the flight ended ({s['outcome']}) with {scored} sample(s) scored (scoring starts {after} s into "
               "the trajectory phase)")
    else:
        why = f"the trajectory phase was too short to score ({scored} sample(s) after the first {after} s; " \
              f"fly longer, e.g. --duration {float(after) + 20:g})" if isinstance(after, (int, float)) else \
              "the trajectory phase was too short to score"
    return [f"tracking error: no score: {why}"]


def _mb_line(s: dict[str, object]) -> str:
    """The m/b estimate with its unit, and the true value when the simulation knows it."""
    est, true = s.get("mb_estimate"), s.get("mb_true")
    law = f", position law {s['position_law']}"
    if not isinstance(est, float) or not math.isfinite(est):
        return f"m/b estimate: - (the position law never ran){law}"
    line = f"m/b estimate {est:.4g} {MB_UNIT}"
    nominal = s.get("mb_nominal")
    if isinstance(true, float) and math.isfinite(true) and true > 0:
        line += f" (true {true:.4g}, {100.0 * (est / true - 1.0):+.1f} %)"
    elif isinstance(nominal, float) and nominal > 0:     # a real vehicle: the truth is unknown
        line += f" ({100.0 * (est / nominal - 1.0):+.1f} % from the nominal {nominal:.4g})"
    return line + law


def _battery_line(volts: object) -> str:
    if isinstance(volts, float) and math.isfinite(volts):
        return f"battery: {volts:.2f} V at the end (the vehicle's SYS_STATUS)"
    return "battery: - (the vehicle reported none)"


def _print_summary(s: dict[str, object]) -> None:
    lines = [f"outcome: {s['outcome']} (exit code {s['exit_code']})",
             *_score_lines(s),
             _mb_line(s),
             _battery_line(s.get("battery_v")),
             f"failsafes: {_failsafe_kinds(s['failsafes'])}",
             _signing_line(s.get("signing")),
             _log_line(s)]
    if s.get("link_error"):
        lines.append(f"link: {s['link_error']} (reopened {s.get('link_reopens', 0)} time(s))")
    path = s.get("log_path")
    if path and not s.get("log_error"):
        lines.append(f"next: quadii plot {path} (the paper's figures), quadii log info {path}, "
                     f"quadii replay {path}")
    print("\n".join(printable(line) for line in lines))     # failsafe reasons may quote the vehicle


def _log_line(s: dict[str, object]) -> str:
    """One line about the log: where, and whether anything is missing from it."""
    path = s.get("log_path")
    if not path:
        return "log: none"
    written, dropped, error = s.get("log_written"), s.get("log_dropped"), s.get("log_error")
    if error:
        return (f"log: {path} INCOMPLETE: {error}; {written} messages written, {dropped} dropped; it reads up to "
                f"the failure, `quadii log recover {path}` rewrites it as a complete file")
    if dropped:
        return f"log: {path} ({written} messages, {dropped} dropped: see /ground/log_stats)"
    return f"log: {path}"
