"""The ``quadii`` command line.

Subcommands:
    simulate SCENARIO.yaml   the closed loop in-process (no MAVLink), scored.

Every error a user can cause ends in one line on stderr and an exit code from
:mod:`quadii.exitcodes`, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from quadii import __version__, exitcodes, jsonout
from quadii.errors import ConfigError, LinkError, QuadiiError
from quadii.flightlog.errors import LogError

if TYPE_CHECKING:
    from link.transport import Transport
    from quadii.sim.scenario import Scenario
    from quadii.sim.world import SimulatedWorld
    from quadii.simvehicle.autopilot import SimAutopilot
    from quadii.simvehicle.live import SimLivePublisher
    from quadii.simvehicle.runner import SimVehicleRunner

log = logging.getLogger("quadii")

#: --controller NAME -> (position law, attitude law): the paper's pairs.
CONTROLLER_PAIRS = {"ii": ("ii", "do"), "nominal": ("nominal", "nominal")}


def _simulate(args: argparse.Namespace) -> int:
    from quadii.configio import find_config
    from quadii.sim.closed_loop import ClosedLoopSim
    from quadii.sim.scenario import load_scenario

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise ConfigError(f"--duration {args.duration}: expected a finite number of seconds > 0")
    path = find_config(args.scenario, "scenarios", "scenario")
    if args.set:        # dotted scenario keys (quadii.sweep.runs), as a sweep run sets them
        from quadii.sweep.runs import parse_set_options, scenario_with_values
        scenario = scenario_with_values(path, parse_set_options(args.set), seed=args.seed, duration_s=args.duration)
    else:
        scenario = load_scenario(path, seed=args.seed, duration_s=args.duration)
    if args.controller:
        pos_law, att_law = CONTROLLER_PAIRS[args.controller]
        scenario = scenario.with_laws(pos_law, att_law)
    check_scenario_feasible(scenario)
    result = ClosedLoopSim(scenario).run()
    summary = {
        "scenario": scenario.name,
        "position_law": scenario.controller.position_law,
        "attitude_law": scenario.controller.attitude_law,
        "seed": scenario.seed,
        "score_after_s": scenario.score_after_s,
        **result.summary(),
    }
    if args.json:
        print(jsonout.dumps(summary))
    else:
        _print_table(summary)
    return exitcodes.RUN_FAILED if result.diverged else exitcodes.OK


def check_scenario_feasible(scenario: Scenario) -> None:
    """Refuse a scenario whose gains or trajectory the vehicle cannot fly (quadii.ground.feasibility).

    Its own loop rates judge the gains; the trajectory is sampled as flown (from the initial
    state) for the scenario's duration. Errors name the scenario and, for gains, its controller file.
    """
    from quadii.ground.feasibility import check_controller, check_trajectory, kind_hint
    from quadii.trajectory import StartFromState

    controller_file = f"{scenario.source} (its controller file, {_controller_ref(scenario.source)})"
    env = check_controller(scenario.controller, scenario.nominal, scenario.rates.position_hz, controller_file,
                           attitude_hz=scenario.rates.attitude_hz)
    inner = scenario.trajectory.inner if isinstance(scenario.trajectory, StartFromState) else scenario.trajectory
    check_trajectory(scenario.trajectory, scenario.duration_s, env,
                     f"{scenario.source}: trajectory (kind {type(inner).__name__})", kind_hint(inner))


def _controller_ref(scenario_path: str) -> str:
    """What the scenario's ``controller:`` key says (for naming it in errors)."""
    from quadii.configio import ConfigNode

    ref = ConfigNode.load(scenario_path).raw("controller", "paper-section5.yaml")
    return f"controller: {ref}"


def _check_sim_numbers(args: argparse.Namespace) -> None:
    """``quadii sim``'s numbers: a finite factor / time > 0 (inf and nan are refused, not run)."""
    if args.read_every < 1:
        raise ConfigError(f"--read-every {args.read_every}: expected a number of physics steps >= 1")
    for option, value in (("--speed", args.speed), ("--duration", args.duration),
                          ("--offboard-timeout", args.offboard_timeout)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"{option} {value}: expected a finite number > 0")


def _watch_parent(parent: int, stop: threading.Event) -> None:
    """End when the process that started us is gone (even by SIGKILL).

    ``parent``: its pid as it gave it (``--stop-with-parent PID``), or 0 for our parent now. With
    the pid given, a parent that died while we were still starting is noticed too (we were
    re-parented before we could look). On Linux the kernel sends us SIGTERM when it dies
    (PR_SET_PDEATHSIG, :func:`~quadii.simvehicle.stop_signals.die_with_parent`), which stops the loop
    as Ctrl-C does; elsewhere a thread sets ``stop`` within 0.5 s of it.
    """
    from quadii.simvehicle.stop_signals import die_with_parent

    expected = parent or os.getppid()
    kernel_watches = die_with_parent()
    if os.getppid() != expected:        # after the kernel's watch is set: no window left between the two
        raise QuadiiError(f"the process that started this vehicle ({expected}) is gone: not starting")
    if kernel_watches:
        return

    def watch() -> None:
        # the ground that started us died: the vehicle's own failsafe has had its chance;
        # do not linger as an orphan
        while not stop.wait(0.5):
            if os.getppid() != expected:
                stop.set()

    threading.Thread(target=watch, daemon=True).start()


def _sim(args: argparse.Namespace) -> int:
    from link.signing import (
        VEHICLE_UNSIGNED_OK,
        SignedPeerCheck,
        enable_signing,
        rejection_counts,
        signing_config_from_args,
    )
    from link.transport import UdpIn, open_transport
    from quadii.sim.scenario import load_scenario
    from quadii.sim.world import SimulatedWorld
    from quadii.simvehicle import READY_BANNER
    from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
    from quadii.simvehicle.runner import SimVehicleRunner
    from quadii.simvehicle.stop_signals import stop_on_signals

    _check_sim_numbers(args)
    stop = threading.Event()
    if args.stop_with_parent is not None:
        _watch_parent(args.stop_with_parent, stop)
    signing = signing_config_from_args(args.signing_key, args.signing_passphrase)   # bad key: fail first
    from quadii.configio import find_config

    scenario = load_scenario(find_config(args.scenario, "scenarios", "--scenario"), seed=args.seed)
    # -- link faults (link/faults.py): the scenario's link_faults:, then --fault KEY=VALUE on top --
    from link.faults import fault_rngs
    from link.transport import FaultyTransport
    from quadii.fault_config import parse_fault_overrides
    faults = parse_fault_overrides(args.fault or [], scenario.link_faults)
    if args.lockstep and faults.delays_packets:
        print("quadii sim: warning: delay_s/jitter_s/reorder are in simulated time, which --lockstep holds still "
              "while waiting for the ground's answer: each wait will time out (use real time)", file=sys.stderr)
    # -- end link faults --
    world = SimulatedWorld(scenario, attitude_law=args.attitude_law)
    config = SimVehicleConfig(system_id=args.system_id, offboard_timeout_s=args.offboard_timeout,
                              autopilot=args.autopilot or scenario.autopilot)
    autopilot = SimAutopilot(world, config, wall_clock=time.monotonic)
    transport: Transport = open_transport(args.connect)
    if signing is not None and isinstance(transport, UdpIn):
        transport.accept_peer = SignedPeerCheck(signing)   # only a sender with the key is answered
    if not faults.is_clean:  # both directions, seeded from the scenario seed, on simulated time (cut_at_s = world t)
        tx_rng, rx_rng = fault_rngs(scenario.seed)
        transport = FaultyTransport(transport, faults, tx_rng, clock=lambda: autopilot.t, rx_rng=rx_rng, epoch=0.0)
    runner = SimVehicleRunner(transport, autopilot, lockstep=args.lockstep, speed=args.speed,
                              realtime_chunk_steps=args.read_every,
                              console=None if args.quiet else (lambda text: print(f"quadii sim: {text}", flush=True)))
    if signing is not None:
        enable_signing(runner.codec, signing, VEHICLE_UNSIGNED_OK)
        autopilot.require_signed = True
        autopilot.link_rejections = lambda: rejection_counts(runner.codec.counters)
    live = _sim_live(world, args.live_port) if args.live else None
    mode = "lockstep" if args.lockstep else f"real time x{args.speed:g}"
    gc.collect()
    gc.freeze()      # long-lived objects out of the collector's way (shorter pauses in the loop)
    code = exitcodes.OK
    # from the banner on (the READY line tools wait for), Ctrl-C or SIGTERM ends the loop cleanly
    with stop_on_signals(stop):
        print(f"{READY_BANNER}{config.system_id} ({scenario.name}, autopilot {config.autopilot}, attitude law "
              f"{world.onboard.controller.name}) on {args.connect}, {mode}, link faults {faults.describe()}, "
              f"signing {'on (' + signing.source + ')' if signing else 'off'}; "
              "Ctrl-C to stop", flush=True)
        try:
            runner.run(duration_s=args.duration, stop=stop)
        except KeyboardInterrupt:   # a second Ctrl-C while the loop was ending
            pass
        except LinkError as err:    # the ground's end went away (a pty closed, an adapter unplugged)
            print(f"quadii sim: link error: {err}", file=sys.stderr)
            code = exitcodes.LINK_ERROR
        finally:
            with contextlib.suppress(LinkError, OSError):
                transport.close()
            if live is not None:
                live.stop()
    _print_sim_stats(world.t, autopilot, runner, transport, signed=signing is not None)
    return code


def _print_sim_stats(t: float, autopilot: SimAutopilot, runner: SimVehicleRunner, transport: Transport,
                     *, signed: bool) -> None:
    """The simulated vehicle's last words: its setpoints and failsafes, signing, the link's faults."""
    from link.signing import describe_rejections, rejection_counts
    from link.transport import FaultyTransport

    c = autopilot.counters
    print(f"quadii sim: stopped at t = {t:.1f} s; setpoints accepted {c.setpoints_accepted}, "
          f"rejected {c.setpoints_rejected_total} {c.setpoints_rejected or ''}, failsafes {c.failsafes}")
    if signed:
        print(f"quadii sim: signing: frames rejected {describe_rejections(rejection_counts(runner.codec.counters))}, "
              f"commands ignored {c.frames_ignored}")
    if isinstance(transport, FaultyTransport):  # link faults: what each fault did
        fs = transport.fault_stats
        print(f"quadii sim: link faults: to the ground {fs.tx.describe()}; from the ground {fs.rx.describe()}")


def _fmt_cm(values: object) -> str:
    if not isinstance(values, list):
        return "-"
    return "  ".join(f"{100.0 * float(v):7.2f}" if math.isfinite(float(v)) else "      -" for v in values)


def _print_table(s: dict[str, object]) -> None:
    mb_est = s["mb_estimate"]
    mb_true = s["mb_true"]
    assert isinstance(mb_est, float) and isinstance(mb_true, float)
    lines = [
        f"scenario {s['scenario']}  position law {s['position_law']}  attitude law {s['attitude_law']}"
        f"  seed {s['seed']}",
        f"scored after {s['score_after_s']} s          x        y        z"
        + ("" if isinstance(s["rms_error_m"], list) and all(math.isfinite(float(v)) for v in s["rms_error_m"])
           else "   (no score: the run ended before the scoring window)"),
        f"  RMS error (cm)       {_fmt_cm(s['rms_error_m'])}",
        f"  max error (cm)       {_fmt_cm(s['max_error_m'])}",
        f"  m/b estimate         {mb_est:.4g} kg rad^2/(N s^2)  (true {mb_true:.4g}, "
        f"{100.0 * (mb_est / mb_true - 1.0):+.1f} %)" if math.isfinite(mb_est) else "  m/b estimate -",
        f"  simulated {s['sim_seconds']:.1f} s in {s['wall_seconds']:.2f} s wall "
        f"({s['realtime_factor']:.0f}x real time)",
    ]
    if s["diverged"]:
        lines.append(f"  DIVERGED: {s['diverged_reason']}")
    print("\n".join(lines))


def build_parser() -> argparse.ArgumentParser:
    from quadii.simvehicle import REALTIME_CHUNK_STEPS

    parser = argparse.ArgumentParser(
        prog="quadii",
        description="Ground-station offboard flight controller for micro quadrotors "
                    "(robust I&I adaptive position control over MAVLink).")
    parser.add_argument("--version", action="version", version=f"quadii {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    sim = sub.add_parser("simulate", help="run a scenario's closed loop in-process and score it")
    sim.add_argument("scenario", help="scenario YAML file (see configs/scenarios/)")
    sim.add_argument("--controller", choices=sorted(CONTROLLER_PAIRS),
                     help="ii: I&I position + DO attitude (the paper's); nominal: eq. (47) + eq. (32)")
    sim.add_argument("--duration", type=float, help="simulated seconds (overrides the scenario)")
    sim.add_argument("--seed", type=int, help="random seed (overrides the scenario)")
    sim.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="set a dotted scenario key (repeatable), e.g. --set true_vehicle.mass_kg.scale=1.6")
    sim.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    sim.set_defaults(func=_simulate)

    veh = sub.add_parser("sim", help="run the loopback MAVLink vehicle (for quadii fly, MAVSDK, MAVProxy, QGC)")
    veh.add_argument("--connect", default="udpout:127.0.0.1:14550",
                     help="where the ground station is (default udpout:127.0.0.1:14550, QGC's port); "
                          "udpin:HOST:PORT to wait for it, serial:/dev/ttyX:BAUD, tcpin:HOST:PORT")
    veh.add_argument("--scenario", default=str(_default_sim_scenario()),
                     help="scenario file for the vehicle, disturbances and sensors (default paper-case1)")
    pace = veh.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    pace.add_argument("--lockstep", action="store_true",
                      help="advance only when the ground answers each telemetry frame (tests)")
    veh.add_argument("--read-every", type=int, default=REALTIME_CHUNK_STEPS, metavar="STEPS",
                     help=f"real time: read the link every this many physics steps (default {REALTIME_CHUNK_STEPS}: "
                          "4 ms at 1 kHz; 1: every step, at more CPU)")
    veh.add_argument("--attitude-law", choices=["do", "nominal", "px4"], help="onboard law (default: the scenario's)")
    veh.add_argument("--autopilot", choices=["px4", "ardupilot"],
                     help="who the vehicle acts as (default: the scenario's autopilot:, else px4): PX4 modes and "
                          "COM_OF_LOSS_T, or ArduPilot Copter modes, GUID_OPTIONS (climb-rate thrust) and GUID_TIMEOUT")
    veh.add_argument("--offboard-timeout", type=float, default=0.5,
                     help="offboard setpoint loss before the failsafe descent, s (COM_OF_LOSS_T)")
    veh.add_argument("--system-id", type=int, default=1, help="MAVLink system id of the vehicle")
    veh.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    veh.add_argument("--seed", type=int, help="random seed (overrides the scenario)")
    veh.add_argument("--fault", action="append", metavar="KEY=VALUE",
                     help="inject a link fault, both directions, over the scenario's link_faults (repeatable), "
                          "e.g. --fault loss=0.05 --fault delay_s=0.02 --fault cut_at_s=10 --fault cut_for_s=2; "
                          "keys: loss, burst_loss_enter/exit/bad, delay_s, jitter_s, jitter_distribution, reorder, "
                          "reorder_delay_s, duplicate, corrupt_per_byte, cut_at_s, cut_for_s, cuts=AT:FOR,...; "
                          "times in simulated s (see link/faults.py)")
    from link.signing import add_signing_args
    add_signing_args(veh)
    veh.add_argument("--quiet", action="store_true",
                     help="no console events (armed, mode changes, failsafes, status texts) during the run")
    veh.add_argument("--live", action="store_true", help="the vehicle's state to Foxglove: a Foxglove WebSocket "
                     "server on 127.0.0.1 (needs foxglove-sdk: pip install 'quadii[live]')")
    veh.add_argument("--live-port", type=int, default=8765, help="with --live: its port (0: a free one; default 8765)")
    veh.add_argument("--stop-with-parent", nargs="?", type=int, const=0, metavar="PID", help=argparse.SUPPRESS)
    veh.set_defaults(func=_sim)

    from quadii.ground.fly_command import add_fly_parser
    add_fly_parser(sub)
    from quadii.tools.replay_command import add_replay_parser
    add_replay_parser(sub)
    from quadii.tools.plot_command import add_plot_parser
    add_plot_parser(sub)
    from quadii.tools.log_command import add_log_parser
    add_log_parser(sub)
    from quadii.sweep.command import add_sweep_parser
    add_sweep_parser(sub)
    return parser


def _sim_live(world: SimulatedWorld, port: int) -> SimLivePublisher:
    """``quadii sim --live``: start publishing the world (quadii.simvehicle.live); says where."""
    from quadii.ground.live import LiveServer
    from quadii.simvehicle.live import SimLivePublisher

    server = LiveServer(port=port)
    publisher = SimLivePublisher(world, server)
    publisher.start()
    print(f"quadii sim: live on {server.url} (Foxglove: Open connection -> Foxglove WebSocket)", flush=True)
    return publisher


def _default_sim_scenario() -> object:
    from quadii.sim.scenario import CONFIG_DIR
    return CONFIG_DIR / "scenarios" / "paper-case1.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return exitcodes.BAD_INPUT
    try:
        code: int = args.func(args)
        return code
    except ConfigError as err:
        print(f"quadii: config error: {err}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    except LogError as err:
        print(f"quadii: log error: {err}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    except LinkError as err:
        print(f"quadii: link error: {err}", file=sys.stderr)
        return exitcodes.LINK_ERROR
    except QuadiiError as err:
        print(f"quadii: {err}", file=sys.stderr)
        return exitcodes.RUN_FAILED
    except KeyboardInterrupt:
        print("quadii: interrupted", file=sys.stderr)
        return exitcodes.INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
