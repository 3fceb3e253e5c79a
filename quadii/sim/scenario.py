"""Scenario files: what to simulate, validated into a frozen :class:`Scenario`.

A scenario names the nominal vehicle (what the controllers are told), the true
parameter overrides (what the simulated world uses), the controller file, the
trajectory, the disturbances, the sensing and latency, the loop rates, the
duration and when scoring starts. Paths are relative to the scenario file.
The format is documented in the README ("Scenario files").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from link.faults import NO_FAULTS, FaultConfig
from quadii.configio import ConfigNode
from quadii.control.gains import ControllerConfig, load_controller_config
from quadii.errors import ConfigError
from quadii.fault_config import faults_from_config  # the link_faults: mapping
from quadii.model.disturbances import DisturbanceModel, disturbance_from_config
from quadii.model.params import (
    VehicleParams,
    apply_overrides,
    load_vehicle_mapping,
    vehicle_from_config,
)
from quadii.model.sensing import SensingParams, sensing_from_config
from quadii.shipped import config_dir
from quadii.trajectory import StartFromState, Trajectory, trajectory_from_config
from quadii.trajectory.limits import MAX_ANGLE_RAD, MAX_DISTANCE_M, MAX_TIME_S, MIN_TIME_S
from quadii.types import Vec3

T = TypeVar("T")

#: Where the shipped configs live (used when a scenario names a bare file).
CONFIG_DIR = config_dir()


@dataclass(frozen=True, slots=True)
class LoopRates:
    """physics_hz: integration step 1/physics_hz; attitude_hz: onboard loop; position_hz: ground loop."""

    physics_hz: float = 1000.0
    attitude_hz: float = 1000.0
    position_hz: float = 100.0

    @property
    def attitude_every(self) -> int:
        return round(self.physics_hz / self.attitude_hz)

    @property
    def position_every(self) -> int:
        return round(self.physics_hz / self.position_hz)


@dataclass(frozen=True, slots=True)
class LatencyParams:
    """The in-process link's latency beyond ``sensing.delay_s`` (the downlink's fixed part).

    Attributes:
        uplink_s: delay of every setpoint from the ground to the onboard loop, s.
        jitter_s: half-width of a uniform draw added to each telemetry sample's and each
            setpoint's delay (the sum clipped at 0), s; seeded from the scenario's seed.
    """

    uplink_s: float = 0.0
    jitter_s: float = 0.0

    @property
    def ideal(self) -> bool:
        return self.uplink_s == 0.0 and self.jitter_s == 0.0


@dataclass(frozen=True, slots=True)
class InitialState:
    """Where the vehicle starts: world ENU position (m) and yaw (rad); z = 0 is on the ground."""

    position: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def on_ground(self) -> bool:
        return self.position[2] <= 0.0


@dataclass(frozen=True, slots=True)
class Scenario:
    """A validated scenario. ``trajectory`` already starts from the initial state if asked."""

    name: str
    source: str
    nominal: VehicleParams
    true: VehicleParams
    controller: ControllerConfig
    trajectory: Trajectory
    initial: InitialState
    disturbance: DisturbanceModel
    sensing: SensingParams
    rates: LoopRates
    duration_s: float
    score_after_s: float
    seed: int
    start_from_state: bool
    #: the in-process link's uplink delay and jitter (``latency:``); the downlink's is ``sensing.delay_s``
    latency: LatencyParams = LatencyParams()
    #: faults of the vehicle's MAVLink link (``quadii sim``): the ``link_faults:`` mapping, see link/faults.py
    link_faults: FaultConfig = NO_FAULTS
    #: the simulated vehicle's autopilot personality (``quadii sim``): "px4" or "ardupilot"
    autopilot: str = "px4"
    #: the simulated vehicle has GNSS (``gnss:``, default true): it sends GLOBAL_POSITION_INT and
    #: GPS_RAW_INT and reports the GPS sensor healthy; false: local position only (indoor, motion capture)
    gnss: bool = True

    def with_laws(self, position_law: str | None = None, attitude_law: str | None = None) -> Scenario:
        """The same scenario flown with other control laws."""
        c = self.controller
        c = replace(c, position_law=position_law or c.position_law,
                    attitude_law=attitude_law or c.attitude_law)
        return replace(self, controller=c)

    def with_predictor(self, enabled: bool) -> Scenario:
        """The same scenario with the ground's state predictor on or off."""
        c = self.controller
        return replace(self, controller=replace(c, predictor=replace(c.predictor, enabled=enabled)))

    def with_latency(self, downlink_s: float, uplink_s: float, jitter_s: float) -> Scenario:
        """The same scenario with these delays each way (s) and jitter (s)."""
        return replace(self, sensing=replace(self.sensing, delay_s=downlink_s),
                       latency=LatencyParams(uplink_s=uplink_s, jitter_s=jitter_s))


def _resolve(base: Path, ref: str, kind: str) -> Path:
    """A path relative to the scenario file, or a bare name under configs/<kind>/."""
    p = (base / ref)
    if p.exists():
        return p
    shipped = CONFIG_DIR / kind / ref
    if shipped.exists():
        return shipped
    if not ref.endswith(".yaml") and (CONFIG_DIR / kind / f"{ref}.yaml").exists():
        return CONFIG_DIR / kind / f"{ref}.yaml"
    return p


def _referenced(node: ConfigNode, key: str, ref: str, load: Callable[[], T]) -> T:
    """Load a file the scenario names; a missing one is an error naming the scenario and the key."""
    try:
        return load()
    except ConfigError as err:
        if "file not found" in str(err) or "cannot read" in str(err):
            raise node.error(key, ref, f"a readable file (relative to the scenario, or a name in configs/): "
                                       f"{err}") from err
        raise


def _rates_from_config(rates_node: ConfigNode) -> LoopRates:
    """The loop rates (``rates:``), each a divisor of the physics rate."""
    rates = LoopRates(
        physics_hz=rates_node.number("physics_hz", 1000.0, minimum=10.0, maximum=100000.0, unit="Hz"),
        attitude_hz=rates_node.number("attitude_hz", 1000.0, minimum=10.0, unit="Hz"),
        position_hz=rates_node.number("position_hz", 100.0, minimum=1.0, unit="Hz"),
    )
    for key, hz in (("attitude_hz", rates.attitude_hz), ("position_hz", rates.position_hz)):
        ratio = rates.physics_hz / hz
        if hz > rates.physics_hz or abs(ratio - round(ratio)) > 1e-9:
            raise rates_node.error(key, hz, f"a rate that divides physics_hz = {rates.physics_hz:g} Hz")
    rates_node.finish()
    return rates


def _latency_from_config(lat_node: ConfigNode) -> LatencyParams:
    """The in-process uplink delay and jitter (``latency:``), s."""
    latency = LatencyParams(
        uplink_s=lat_node.number("uplink_s", 0.0, minimum=0.0, maximum=1.0, unit="s"),
        jitter_s=lat_node.number("jitter_s", 0.0, minimum=0.0, maximum=0.2, unit="s"),
    )
    lat_node.finish()
    return latency


def load_scenario(path: str | Path, *, seed: int | None = None,
                  duration_s: float | None = None) -> Scenario:
    """Load and validate a scenario file; ``seed``/``duration_s`` override the file's values."""
    return _scenario_from_node(ConfigNode.load(path), seed, duration_s)


def load_scenario_mapping(path: str | Path) -> dict[str, Any]:
    """A scenario file's top-level mapping as parsed, unvalidated (to edit, then
    :func:`scenario_from_mapping`); an unreadable or non-mapping file is a ConfigError."""
    node = ConfigNode.load(path)
    return {key: node.raw(key, None) for key in node}


def scenario_from_mapping(data: Mapping[str, Any], source: str | Path, *, seed: int | None = None,
                          duration_s: float | None = None) -> Scenario:
    """Validate a scenario mapping as :func:`load_scenario` does a file.

    ``source`` is the file the mapping stands for: errors name it, and the files it refers to
    (vehicle, controller, trajectory) are resolved relative to it.
    """
    return _scenario_from_node(ConfigNode(data, str(source)), seed, duration_s)


def _scenario_from_node(node: ConfigNode, seed: int | None, duration_s: float | None) -> Scenario:
    base = node.path.parent
    name = node.string("name", node.path.stem)

    vehicle_ref = node.string("vehicle", "paper-table1.yaml")
    vehicle_path = _resolve(base, vehicle_ref, "vehicles")
    nominal_raw = _referenced(node, "vehicle", vehicle_ref, lambda: load_vehicle_mapping(vehicle_path))
    nominal = vehicle_from_config(ConfigNode(nominal_raw, str(vehicle_path)))
    overrides = node.child("true_vehicle", default_empty=True)
    true_raw = apply_overrides(nominal_raw, overrides)
    true = vehicle_from_config(ConfigNode(true_raw, f"{node.source} (true_vehicle over {vehicle_path})"))

    controller_ref = node.string("controller", "paper-section5.yaml")
    controller_path = _resolve(base, controller_ref, "controllers")
    controller = _referenced(node, "controller", controller_ref, lambda: load_controller_config(controller_path))

    init_node = node.child("initial_state", default_empty=True)
    # the trajectory's bounds (quadii.trajectory.limits): the blend subtracts one from the other
    pos = init_node.vector("position_m", 3, (0.0, 0.0, 0.0), minimum=-MAX_DISTANCE_M,
                           maximum=MAX_DISTANCE_M, unit="m")
    max_deg = math.degrees(MAX_ANGLE_RAD)
    initial = InitialState(position=(pos[0], pos[1], max(pos[2], 0.0)),
                           yaw=math.radians(init_node.number("yaw_deg", 0.0, minimum=-max_deg,
                                                             maximum=max_deg, unit="deg")))
    init_node.finish()

    traj_node = node.child("trajectory")
    inner = trajectory_from_config(traj_node, base)
    start_from_state = node.boolean("start_from_state", True)
    blend_s = node.number("blend_s", 3.0, minimum=MIN_TIME_S, maximum=MAX_TIME_S, unit="s")
    trajectory: Trajectory = (StartFromState(inner, initial.position, (0.0, 0.0, 0.0),
                                             initial.yaw, blend_s)
                              if start_from_state else inner)

    seed_value = node.integer("seed", 0, minimum=0)
    if seed is not None:
        if seed < 0:
            raise ConfigError(f"--seed {seed}: expected an integer >= 0")
        seed_value = seed
    rng = np.random.default_rng(seed_value)
    disturbance = disturbance_from_config(node.child("disturbance", default_empty=True), rng)
    sensing = sensing_from_config(node.child("sensing", default_empty=True))

    rates = _rates_from_config(node.child("rates", default_empty=True))

    duration = node.number("duration_s", 30.0, minimum=0.0, exclusive_min=True, unit="s")
    if duration_s is not None:
        if not duration_s > 0.0:
            raise ConfigError(f"--duration {duration_s!r}: expected a number of seconds > 0")
        duration = duration_s
    score_after = node.number("score_after_s", 10.0, minimum=0.0, unit="s")
    latency = _latency_from_config(node.child("latency", default_empty=True))
    link_faults = faults_from_config(node.child("link_faults", default_empty=True))  # keys: link.faults.FAULT_KEYS
    autopilot = node.string("autopilot", "px4", choices=("px4", "ardupilot"))
    gnss = node.boolean("gnss", True)
    node.finish()
    return Scenario(
        name=name, source=node.source, nominal=nominal, true=true, controller=controller,
        trajectory=trajectory, initial=initial, disturbance=disturbance, sensing=sensing,
        rates=rates, duration_s=duration, score_after_s=score_after, seed=seed_value,
        start_from_state=start_from_state, latency=latency, link_faults=link_faults, autopilot=autopilot,
        gnss=gnss,
    )
