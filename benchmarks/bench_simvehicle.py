"""CPU cost of the simulated vehicle per simulated second, by autopilot personality.

Command (from the repository root)::

    python benchmarks/bench_simvehicle.py [--seconds 20] [--repeat 5]

In process, no sockets: a scripted ground answers every LOCAL_POSITION_NED with a
SET_ATTITUDE_TARGET (level, a hover thrust) through two MAVLink codecs, and the vehicle
runs as the lockstep runner drives it (telemetry, one step, the quiet steps in one call).
Variants, interleaved per round so load on the shared machine hits them alike:

* ``px4``: the default personality, normalized thrust;
* ``ardupilot climb``: ArduPilot, GUID_OPTIONS bit 3 clear: thrust 0.5 (hold) flown by the
  onboard altitude loop at every telemetry period;
* ``ardupilot thrust``: ArduPilot with GUID_OPTIONS = 8: thrust flown as sent.

Printed: best and median wall ms per simulated second over ``--repeat`` runs, and the
best as a ratio to ``px4`` in the same run. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from link.codec import MavlinkCodec
from link.messages import CommandLong, LocalPosition, ParamSet, SetAttitudeTarget
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1.yaml"
VARIANTS = {"px4": ("px4", None), "ardupilot climb": ("ardupilot", 0.0), "ardupilot thrust": ("ardupilot", 8.0)}


def _target(t: float, thrust: float) -> SetAttitudeTarget:
    return SetAttitudeTarget(t=t, target_system=1, target_component=1, type_mask=7,
                             attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0), thrust=thrust)


def _flight(autopilot: str, guid_options: float | None, seconds: float) -> float:
    """Wall seconds for ``seconds`` of simulated flight (after arming in the offboard mode)."""
    ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig(autopilot=autopilot))
    ground, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)

    def send(m: object) -> list[object]:
        replies: list[object] = []
        for rx in vehicle.feed(ground.encode(m)):  # type: ignore[arg-type]
            replies += ap.handle(rx)
        return replies

    nominal = ap.world.scenario.nominal
    hover = nominal.thrust_to_normalized(nominal.hover_collective)
    # climb to 0.5 m, then hold there: climb-rate 0.75 / 0.5, or thrust 0.6 / the hover thrust
    climb, hold = (0.75, 0.5) if guid_options == 0.0 else (0.6, hover)
    if guid_options is not None:
        send(ParamSet(1, 1, "GUID_OPTIONS", guid_options, 6))
        send(CommandLong(1, 1, 176, param1=1.0, param2=20.0))
    for _ in range(150):                                  # PX4 wants setpoints streaming before OFFBOARD
        send(_target(ap.t, hold))
        ap.advance(10)
    if guid_options is None:
        send(CommandLong(1, 1, 176, param1=1.0, param2=6.0))
    send(CommandLong(1, 1, 400, param1=1.0))
    while ap.world.state.position[2] < 0.5:
        send(_target(ap.t, climb))
        ap.advance(10)
    thrust = hold
    end = ap.world.steps + round(seconds / ap.world.dt)
    start = time.perf_counter()
    while ap.world.steps < end:
        first, later = ap.telemetry_parts()
        for m in first + later:
            for rx in ground.feed(vehicle.encode(m)):
                if isinstance(rx.message, LocalPosition):
                    send(_target(rx.message.t, thrust))
        ap.step()
        quiet = min(ap.quiet_steps(), end - ap.world.steps)
        if quiet > 0:
            ap.advance(quiet)
    wall = time.perf_counter() - start
    if not ap.world.state.position[2] > 0.2:
        raise RuntimeError(f"{autopilot}: the vehicle did not stay up (z = {ap.world.state.position[2]:.2f} m)")
    return wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=5, help="runs per variant")
    args = parser.parse_args(argv)
    walls: dict[str, list[float]] = {name: [] for name in VARIANTS}
    names = list(VARIANTS)
    for name in names:                    # warm-up, not counted (compilation, caches)
        _flight(*VARIANTS[name], 1.0)
    for r in range(args.repeat):
        for name in names[r % len(names):] + names[:r % len(names)]:
            walls[name].append(_flight(*VARIANTS[name], args.seconds) / args.seconds * 1000.0)
    base = min(walls["px4"])
    print(f"{'variant':<18} {'best ms/sim s':>14} {'median':>8} {'vs px4':>7}")
    for name, w in walls.items():
        print(f"{name:<18} {min(w):>14.1f} {statistics.median(w):>8.1f} {min(w) / base:>6.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
