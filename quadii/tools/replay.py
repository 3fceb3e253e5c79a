"""Controller re-run on a flight log: the logged telemetry in, the setpoints compared.

The flight director logs every control step: the telemetry sample it answered
(``/vehicle/local_position``), the reference it used (``/ground/reference``), the
law's internals (``/ground/controller``) and the setpoint it sent
(``/ground/setpoint``), all stamped with the sample's vehicle time ``t_s``, plus
the events that change the controller (``/ground/phase``: take-off resets the law
and the thrust/attitude mapper; ``/ground/controller.law`` changes when a failsafe
switched to the nominal law). :func:`replay` feeds the same inputs, in logged
order, to a controller built from the configuration in the log's metadata and
compares the outputs. Same software version, same config: bit for bit.

Delay compensation (docs/latency.md): a step's time is when its setpoint acts onboard (the
sample's time plus the predicted horizon). Then ``/ground/reference`` is logged at the step's
time ``t_s`` with the sample's time ``t_sample_s`` (the key of ``/vehicle/local_position``),
the flags the director passed (``adapt``: offboard, ``airborne``) and the round trip the
take-off chose the gains for (``round_trip_s``); the replay feeds exactly those. A log
without them replays as it was flown: the step's time is the sample's, the estimates adapt
everywhere, no delay scaling; a log of a version without the predictor (no
``predictor`` in its controller configuration) replays with the predictor, the delay scaling
and the freeze at the mapper's limits off, as that version flew.

With another configuration (``overrides``) it is a *what-if*: the telemetry is
fixed (the vehicle is not re-simulated), so the outputs show what the other
law would have commanded on the same inputs, not how the flight would have gone.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quadii.configio import ConfigNode
from quadii.control.gains import ControllerConfig, controller_config_from_config
from quadii.errors import ConfigError, ControlError, QuadiiError
from quadii.flightlog import FlightLogWriter, read_log
from quadii.flightlog import payloads as pl
from quadii.flightlog.fastread import gc_paused, read_topics
from quadii.flightlog.float32 import restore_float32
from quadii.flightlog.topics import FULL_PRECISION_KEY
from quadii.ground.control_step import ControlStep
from quadii.model.params import VehicleParams, vehicle_from_config
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, VehicleState


class ReplayError(QuadiiError):
    """The log cannot be replayed (not a flight, no control steps, no configuration)."""


@dataclass
class ReplayResult:
    """What a replay found.

    Attributes:
        frames: control steps re-run (telemetry samples answered by the position law).
        compared: setpoints compared (idle setpoints at touchdown are not the law's).
        mismatches: steps whose output differs from the log.
        max_abs_diff: the largest difference over u (rad^2/s^2) and the setpoint fields
            (quaternion, rad/s, thrust), in their own units.
        max_rel_diff_u: the largest relative difference of u.
        wall_s: time spent re-running, s (reading the log excluded).
        read_s: time spent reading the log, s.
        what_if: the configuration differs from the logged one.
        outputs: (t, law, internals, setpoint) of every step, with ``keep_outputs``.
    """

    frames: int = 0
    compared: int = 0
    mismatches: int = 0
    max_abs_diff: float = 0.0
    max_rel_diff_u: float = 0.0
    wall_s: float = 0.0
    read_s: float = 0.0
    what_if: bool = False
    first_mismatch_t: float | None = None
    outputs: list[tuple[float, str, dict[str, Any], AttitudeThrustSetpoint]] = field(default_factory=list)
    log_times_ns: list[int] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        return self.mismatches == 0 and self.frames > 0

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else math.inf


def logged_config(metadata: Mapping[str, Mapping[str, str]], path: Path) -> tuple[VehicleParams, dict[str, Any]]:
    """The nominal vehicle and the raw controller mapping recorded with the flight."""
    cfg = metadata.get("config", {})
    if "vehicle" not in cfg or "controller" not in cfg:
        raise ReplayError(f"{path}: no vehicle/controller configuration in the log's metadata "
                          "(expected a log written by quadii fly)")
    try:
        vehicle = vehicle_from_config(ConfigNode(yaml.safe_load(cfg["vehicle"]), f"{path} [metadata vehicle]"))
        controller = yaml.safe_load(cfg["controller"])
    except yaml.YAMLError as err:
        raise ReplayError(f"{path}: unreadable configuration in the metadata: {err}") from err
    if not isinstance(controller, dict):
        raise ReplayError(f"{path}: the metadata's controller configuration is not a mapping")
    return vehicle, controller


def apply_sets(mapping: dict[str, Any], sets: Sequence[str]) -> dict[str, Any]:
    """``section.key=value`` assignments (value in YAML) applied to a controller mapping.

    The result is validated by the caller, so an unknown key or a bad value is a ConfigError
    naming it. ``--set position.k_p=[5,5,50]``, ``--set position.law=nominal``.
    """
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in mapping.items()}
    for item in sets:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. position.k_p=[5,5,50]")
        parts = key.strip().split(".")
        if len(parts) != 2 or parts[0] not in ("position", "setpoint", "attitude"):
            raise ConfigError(f"--set {item!r}: expected a key position.<name>, setpoint.<name> or "
                              "attitude.<name>")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ConfigError(f"--set {item!r}: the value is not valid YAML: {err}") from err
        section = out.setdefault(parts[0], {})
        if not isinstance(section, dict):
            raise ConfigError(f"--set {item!r}: {parts[0]} is not a mapping in the logged configuration")
        section[parts[1]] = value
    return out


def _slot_builder(cls: type, names: tuple[str, ...]) -> Callable[..., Any] | None:
    """``cls(*values)`` for a frozen slots dataclass whose fields are exactly ``names``, or None.

    A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__``; setting the
    slots through their descriptors gives the same object (equal, every field set) in about half
    the time, which counts twice per replayed step (the state and the reference). None (use the
    class) when the class is not such a dataclass any more, or validates in ``__post_init__``.
    """
    import dataclasses

    if (not dataclasses.is_dataclass(cls) or "__slots__" not in cls.__dict__ or hasattr(cls, "__post_init__")
            or tuple(f.name for f in dataclasses.fields(cls)) != names):
        return None
    setters = tuple(getattr(cls, name).__set__ for name in names)
    new = object.__new__
    if len(names) == 5:
        s0, s1, s2, s3, s4 = setters

        def build5(a: Any, b: Any, c: Any, d: Any, e: Any) -> Any:
            o = new(cls)
            s0(o, a), s1(o, b), s2(o, c), s3(o, d), s4(o, e)
            return o
        return build5
    if len(names) == 8:
        r0, r1, r2, r3, r4, r5, r6, r7 = setters

        def build8(a: Any, b: Any, c: Any, d: Any, e: Any, f: Any, g: Any, h: Any) -> Any:
            o = new(cls)
            r0(o, a), r1(o, b), r2(o, c), r3(o, d), r4(o, e), r5(o, f), r6(o, g), r7(o, h)
            return o
        return build8
    return None


_STATE_FIELDS = ("t", "position", "velocity", "attitude", "body_rates")
_REFERENCE_FIELDS = ("t", "position", "velocity", "acceleration", "jerk", "yaw", "yaw_rate", "yaw_accel")
_new_state = _slot_builder(VehicleState, _STATE_FIELDS)
_new_reference = _slot_builder(ReferenceSample, _REFERENCE_FIELDS)
#: the defaults of the fields the log does not hold (the director leaves them at their defaults too)
_STATE_ATTITUDE: Any = VehicleState.__dataclass_fields__["attitude"].default
_STATE_RATES: Any = VehicleState.__dataclass_fields__["body_rates"].default
_REFERENCE_YAW_ACCEL: Any = ReferenceSample.__dataclass_fields__["yaw_accel"].default


_F32x6 = struct.Struct("<6f")
#: the float32 fields of /vehicle/local_position that :func:`_state` rounds itself (log format 2)
_POSITION_FLOAT32 = ("position_m", "velocity_mps")


def _state(p: Mapping[str, Any], float32: bool = False) -> VehicleState:
    """A /vehicle/local_position payload as the director's VehicleState (the director's defaults).

    ``float32``: position and velocity are float32's digits as read (log format 2, read with
    ``raw_float32``): rounded through float32 here, in the one struct call that also makes the
    tuples, which gives the values as flown (:mod:`quadii.flightlog.float32`) for less than the
    reader's separate pass. A message marked full precision, or with a null, is taken as written.
    """
    if float32 and FULL_PRECISION_KEY not in p:
        try:
            v = _F32x6.unpack(_F32x6.pack(*p["position_m"], *p["velocity_mps"]))
        except (struct.error, TypeError, OverflowError):
            pass                # a null (not finite), not 3 + 3 numbers, too large: as written, below
        else:
            position, velocity = v[:3], v[3:]
            if _new_state is not None:
                rounded: VehicleState = _new_state(float(p["t_s"]), position, velocity, _STATE_ATTITUDE,
                                                   _STATE_RATES)
                return rounded
            return VehicleState(float(p["t_s"]), position, velocity)
    t, position, velocity = float(p["t_s"]), tuple(p["position_m"]), tuple(p["velocity_mps"])
    if _new_state is not None:
        state: VehicleState = _new_state(t, position, velocity, _STATE_ATTITUDE, _STATE_RATES)
        return state
    return VehicleState(t, position, velocity)


def _reference(p: Mapping[str, Any]) -> ReferenceSample:
    """A /ground/reference payload as the director's ReferenceSample (yaw acceleration 0, not logged)."""
    t, pos, vel = float(p["t_s"]), tuple(p["position_m"]), tuple(p["velocity_mps"])
    acc, jerk = tuple(p["acceleration_mps2"]), tuple(p["jerk_mps3"])
    yaw, yaw_rate = float(p["yaw_rad"]), float(p["yaw_rate_radps"])
    if _new_reference is not None:
        ref: ReferenceSample = _new_reference(t, pos, vel, acc, jerk, yaw, yaw_rate, _REFERENCE_YAW_ACCEL)
        return ref
    return ReferenceSample(t, pos, vel, acc, jerk, yaw, yaw_rate)


def _diff(a: Sequence[float], b: Sequence[Any]) -> float:
    worst = 0.0
    for x, y in zip(a, b, strict=True):
        if y is None:          # JSON null: the logged value was not finite
            return math.inf if math.isfinite(x) else 0.0
        d = abs(x - float(y))
        if d != d:
            return math.inf
        worst = max(worst, d)
    return worst


def replay(path: str | Path, *, overrides: Sequence[str] = (), config_file: str | Path | None = None,
           keep_outputs: bool = False, check_internals: bool = False) -> ReplayResult:
    """Re-run the logged flight's position law (see the module docstring).

    Args:
        overrides: ``section.key=value`` changes to the logged controller configuration (a what-if).
        config_file: a controller file to use instead of the logged configuration (a what-if).
        keep_outputs: keep every replayed output (for :func:`write_what_if`).
        check_internals: also compare the law's own output u with the logged internals.
    """
    # the log's payloads and the loop's outputs hold no reference cycles: the cyclic collector
    # would only rescan them (a 10-minute log's replay topics are 850,000 dicts and lists)
    with gc_paused():
        return _replay(Path(path), overrides, config_file, keep_outputs, check_internals)


@dataclass
class _LoggedSteps:
    """What a replay reads from the log, keyed by the sample's vehicle time (the last one of a t wins)."""

    meta: dict[str, dict[str, str]]
    positions: dict[float, Any]
    setpoints: dict[float, Any]
    references: list[tuple[int, Any]]
    takeoffs: list[float]
    logged_u: dict[float, Any]
    round_positions: bool
    read_s: float


def _read_steps(p: Path, check_internals: bool) -> _LoggedSteps:
    t_read = time.perf_counter()
    meta: dict[str, dict[str, str]] = {}
    wanted = ["/vehicle/local_position", "/ground/reference", "/ground/setpoint", "/ground/phase"] + (
        ["/ground/controller"] if check_internals else [])
    # the Euler angles of the logged setpoints are not compared (they follow from q_wxyz): not decoded
    # the positions' float32 digits are rounded by _state, which makes their tuples anyway
    float32: dict[str, tuple[str, ...]] = {}
    topics = read_topics(p, wanted, metadata=meta, skip_fields={"/ground/setpoint": ("euler_rad",)},
                         raw_float32=("/vehicle/local_position",), float32_fields=float32)
    position_f32 = float32.get("/vehicle/local_position", ())
    if position_f32 and position_f32 != _POSITION_FLOAT32:  # another layout: the reader's general rule
        restore_float32((m for _, m in topics.get("/vehicle/local_position", ())), position_f32)
    return _LoggedSteps(
        meta=meta,
        positions={m["t_s"]: m for _, m in topics.get("/vehicle/local_position", ())},
        setpoints={m["t_s"]: m for _, m in topics.get("/ground/setpoint", ())},
        references=topics.get("/ground/reference", []),
        takeoffs=sorted(m["t_s"] for _, m in topics.get("/ground/phase", ())
                        if m.get("phase") == "takeoff" and m.get("t_s") is not None),
        logged_u={m["t_s"]: m.get("u") for _, m in topics.get("/ground/controller", ())},
        round_positions=position_f32 == _POSITION_FLOAT32, read_s=time.perf_counter() - t_read)


def _replay_config(p: Path, meta: dict[str, dict[str, str]], overrides: Sequence[str],
                   config_file: str | Path | None) -> tuple[VehicleParams, ControllerConfig, bool, bool]:
    """(nominal vehicle, controller config, what-if, legacy): the logged configuration, a file's or
    the overrides'; a log of a version without delay compensation replays with it off (legacy)."""
    nominal, raw = logged_config(meta, p)
    what_if = bool(overrides) or config_file is not None
    if config_file is not None:
        node = ConfigNode.load(config_file)
        raw = {k: node.raw(k) for k in node}
    legacy = "predictor" not in raw         # a version without delay compensation flew it
    if legacy:
        raw = {**raw, "predictor": {"enabled": False},
               "position": {**(raw.get("position") or {}), "delay_scaling": 0.0}}
    raw = apply_sets(raw, overrides)
    config = controller_config_from_config(ConfigNode(raw, f"{p} [controller]" if not what_if else "what-if"))
    return nominal, config, what_if, legacy


def _replay(p: Path, overrides: Sequence[str], config_file: str | Path | None, keep_outputs: bool,
            check_internals: bool) -> ReplayResult:
    logged = _read_steps(p, check_internals)
    nominal, config, what_if, legacy = _replay_config(p, logged.meta, overrides, config_file)
    if not logged.references:
        raise ReplayError(f"{p}: no control steps in the log (the flight never left the ground?)")
    step = ControlStep(nominal, config, freeze_on_saturation=not legacy)
    result = ReplayResult(read_s=logged.read_s, what_if=what_if)
    reset_at = list(logged.takeoffs)
    keep = keep_outputs or check_internals
    # the loop runs 100 times per flight second: the bound method and counters in locals
    update, positions, setpoints = step.update, logged.positions, logged.setpoints
    frames = compared = 0
    t0 = time.perf_counter()
    for log_ns, ref_payload in logged.references:
        t = ref_payload["t_s"]                          # the step's time (the sample's without prediction)
        t_sample = ref_payload.get("t_sample_s", t)
        while reset_at and t_sample >= reset_at[0]:
            reset_at.pop(0)
            step.reset(float(ref_payload.get("round_trip_s") or 0.0))    # the take-off's gains
        pos = positions.get(t_sample)
        if pos is None:
            continue
        state, ref = _state(pos, logged.round_positions), _reference(ref_payload)
        try:
            # the same step as the flight's: the law switch to eq. (47) is redone where the law faults
            out = update(t, state, ref, adapt=ref_payload.get("adapt", True),
                         airborne=ref_payload.get("airborne", True))
        except ControlError as err:
            raise ReplayError(f"{p}: the controller rejected the logged input at t = {t} s ({err})") from err
        frames += 1
        if keep:
            result.outputs.append((t, out.law, step.controller.internals(), out.setpoint))
            result.log_times_ns.append(log_ns)
        logged_sp = setpoints.get(t)
        if logged_sp is None or not logged_sp.get("collective_rad2ps2"):
            continue                                       # no setpoint, or an idle one (not the law's)
        compared += 1
        _compare_setpoint(result, t, out.setpoint, logged_sp)
    result.frames, result.compared = frames, compared
    result.wall_s = time.perf_counter() - t0
    if check_internals:
        _compare_u(result, logged.logged_u)
    return result


def _compare_setpoint(result: ReplayResult, t: float, sp: AttitudeThrustSetpoint, logged: Mapping[str, Any]) -> None:
    """One replayed setpoint against the logged one: a mismatch counted with its largest difference."""
    if sp.thrust == logged["thrust"] and list(sp.attitude) == logged["q_wxyz"] and \
            list(sp.body_rates) == logged["body_rates_radps"]:
        return                                             # bit for bit (the common case)
    d = max(_diff(sp.attitude, logged["q_wxyz"]), _diff(sp.body_rates, logged["body_rates_radps"]),
            _diff((sp.thrust,), (logged["thrust"],)))
    if d != 0.0:
        result.mismatches += 1
        if result.first_mismatch_t is None:
            result.first_mismatch_t = t
        result.max_abs_diff = max(result.max_abs_diff, d)


def _compare_u(result: ReplayResult, logged: Mapping[float, Any]) -> None:
    """u of every step against the logged internals (the law's own output, before the mapper)."""
    for t, _law, internals, _sp in result.outputs:
        u_log = logged.get(t)
        u = internals.get("u")
        if u_log is None or not isinstance(u, tuple):
            continue
        d = _diff(u, u_log)
        if d != 0.0:
            result.mismatches += 1
            if result.first_mismatch_t is None:
                result.first_mismatch_t = t
        result.max_abs_diff = max(result.max_abs_diff, d)
        scale = max(abs(float(v)) for v in u_log if v is not None) if any(v is not None for v in u_log) else 1.0
        if scale > 0 and math.isfinite(d):
            result.max_rel_diff_u = max(result.max_rel_diff_u, d / scale)


def write_what_if(src: str | Path, dst: str | Path, result: ReplayResult, description: str) -> Path:
    """A new log with the logged telemetry and reference and the replayed controller and setpoints."""
    data = read_log(src, topics=("/vehicle/local_position", "/vehicle/attitude", "/ground/reference",
                                 "/ground/phase", "/ground/failsafe"))
    meta = {k: dict(v) for k, v in data.metadata.items()}
    meta["replay"] = {"source": str(src), "what_if": description,
                      "note": "telemetry is the logged flight's (fixed); the controller outputs are re-computed"}
    out = Path(dst)
    total = sum(len(m) for m in data.messages.values()) + 2 * len(result.outputs)
    # offline: a queue that holds everything, so nothing is dropped however fast we write
    with FlightLogWriter(out, metadata=meta, queue_size=total + 1000) as w:
        for topic, msgs in data.messages.items():
            for log_ns, payload in msgs:
                w.write(topic, payload, log_time_ns=log_ns)
        for (t, law, internals, sp), ns in zip(result.outputs, result.log_times_ns, strict=True):
            w.write("/ground/controller", pl.controller(t, law, internals), log_time_ns=ns)
            w.write("/ground/setpoint", pl.setpoint(sp), log_time_ns=ns)
    return out
