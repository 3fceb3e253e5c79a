"""The flight log's topic catalogue, as data.

Every topic of a quadii flight log is a :class:`TopicSpec`: its name, a JSON Schema
(draft 2020-12, with a ``title`` that becomes the MCAP schema name and a ``description``
with units and frames on every property), and its nominal rate. Messages are JSON
(MCAP message encoding ``"json"``, schema encoding ``"jsonschema"``), which Foxglove and
PlotJuggler open and plot without plugins.

Conventions in every payload:

* ``t_s`` is **vehicle time**, s (telemetry timestamps; the time the controllers integrate
  over). It is ``null`` where the vehicle's time is not known yet.
* World vectors are **ENU** (x east, y north, z up), body vectors **FLU** (x forward,
  y left, z up). Quaternions ``q_wxyz`` are ``[w, x, y, z]``, body FLU -> world ENU.
  Euler angles ``euler_rad`` are the paper's Z-Y-X set ``[phi, theta, psi]``
  (roll, pitch, yaw; ``R = Rz(psi) Ry(theta) Rx(phi)``), rad.
* SI units; a field's name carries its unit where it has one (``_m``, ``_mps``, ``_radps``).
* JSON has no NaN or infinity: a non-finite number is written as ``null`` (and counted in
  ``/ground/log_stats.nonfinite``). The schemas still say ``"number"``, because Foxglove's
  JSON Schema reader accepts only a single type per field.
* ``bytes`` values are written as base64 strings (``contentEncoding: base64``).

The MCAP ``log_time`` and ``publish_time`` of every message are the **ground's wall clock**
(Unix epoch, ns; ``time.time_ns()`` unless the writer is given another clock) when the
message was handed to the writer, or, for raw MAVLink frames, their receive/send time.

Schemas are restricted to what Foxglove's JSON Schema reader understands (checked by
``tests/test_flightlog.py``): every property has one ``type`` out of ``boolean``,
``string``, ``number``, ``integer``, ``object``, ``array`` (or is a ``oneOf`` of numeric
``const`` values, as in ``foxglove.Log``), arrays have typed ``items``, objects have
``properties``.

Adding a topic: build a :class:`TopicSpec` with :func:`message_schema` and the field helpers
(:func:`number`, :func:`vector`, ...) and pass it to the writer
(``FlightLogWriter(..., topics=with_topics(TOPICS, my_spec))``), or add it to ``_SPECS`` below
and regenerate ``README_TOPICS.md`` with :func:`topic_table_markdown`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from link.catalogue import MsgId

__all__ = [
    "DERIVED_FIELDS",
    "DERIVED_TOPICS",
    "FLOAT32_FIELDS_KEY",
    "FOXGLOVE_LEVEL_ERROR",
    "FOXGLOVE_LEVEL_INFO",
    "FOXGLOVE_LEVEL_WARNING",
    "FULL_PRECISION_KEY",
    "JSON_SCHEMA_DIALECT",
    "LOG_STATS_TOPIC",
    "LOG_TOPIC",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "TOPICS",
    "TopicSpec",
    "boolean",
    "enum",
    "integer",
    "message_schema",
    "number",
    "obj",
    "string",
    "topic_table_markdown",
    "vector",
    "with_topics",
]

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

#: The topic the writer mirrors events into as ``foxglove.Log`` (Foxglove's Log panel).
LOG_TOPIC = "/log"
#: The topic the writer reports its own counters on, once a second.
LOG_STATS_TOPIC = "/ground/log_stats"
#: A message of a topic with ``float32_fields`` has this key (``true``) when one of those fields
#: held a value that is not a float32 (e.g. an imported log's float64): its numbers are then
#: written with float64's digits and must not be rounded to float32 when read.
FULL_PRECISION_KEY = "full_precision"
#: The MCAP channel metadata key listing a channel's float32 fields (comma-separated).
FLOAT32_FIELDS_KEY = "float32_fields"
#: Topics derived from other topics (for Foxglove's 3D panel), left out of a compact log.
DERIVED_TOPICS = ("/vehicle/pose", "/vehicle/tf", "/vehicle/path", "/ground/reference_pose")
#: Fields derived from other fields of the same message (Euler angles of ``q_wxyz``), left out
#: of a compact log.
DERIVED_FIELDS = ("euler_rad",)

# foxglove.LogLevel values
FOXGLOVE_LEVEL_DEBUG = 1
FOXGLOVE_LEVEL_INFO = 2
FOXGLOVE_LEVEL_WARNING = 3
FOXGLOVE_LEVEL_ERROR = 4
FOXGLOVE_LEVEL_FATAL = 5

Schema = dict[str, Any]
LogLine = Callable[[Mapping[str, Any]], "tuple[int, str] | None"]


# ----------------------------------------------------------------------------- field helpers


def number(description: str) -> Schema:
    """A JSON number (float). ``description`` should name the unit and frame."""
    return {"type": "number", "description": description}


def integer(description: str, minimum: int | None = None, maximum: int | None = None) -> Schema:
    """A JSON integer, optionally bounded."""
    s: Schema = {"type": "integer", "description": description}
    if minimum is not None:
        s["minimum"] = minimum
    if maximum is not None:
        s["maximum"] = maximum
    return s


def string(description: str, *, base64: bool = False) -> Schema:
    """A JSON string; ``base64=True`` marks binary data (Foxglove shows it as bytes)."""
    s: Schema = {"type": "string", "description": description}
    if base64:
        s["contentEncoding"] = "base64"
    return s


def boolean(description: str) -> Schema:
    """A JSON boolean."""
    return {"type": "boolean", "description": description}


def vector(n: int, description: str) -> Schema:
    """A fixed-length array of ``n`` numbers (a vector or quaternion)."""
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


def enum(description: str, values: Mapping[int, str]) -> Schema:
    """An integer enumeration as ``oneOf`` numeric constants (how foxglove.* schemas do it)."""
    return {
        "description": description,
        "oneOf": [{"title": name, "const": value} for value, name in values.items()],
    }


def obj(
    title: str,
    description: str,
    properties: Mapping[str, Schema],
    required: Iterable[str] | None = None,
    *,
    additional: bool | Schema = False,
) -> Schema:
    """A nested object schema; ``required`` defaults to every property."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": dict(properties),
        "required": list(properties) if required is None else list(required),
        "additionalProperties": additional,
    }


def message_schema(
    title: str,
    description: str,
    properties: Mapping[str, Schema],
    required: Iterable[str] | None = None,
    *,
    additional: bool | Schema = False,
) -> Schema:
    """A top-level message schema (an :func:`obj` with the ``$schema`` dialect)."""
    return {"$schema": JSON_SCHEMA_DIALECT, **obj(title, description, properties, required,
                                                  additional=additional)}


# ------------------------------------------------------------------------------- the spec


@dataclass(frozen=True, eq=False)
class TopicSpec:
    """One topic of the flight log.

    Attributes:
        name: MCAP topic, e.g. ``"/vehicle/local_position"``.
        schema: the JSON Schema of a message (``schema["title"]`` is the MCAP schema name).
        rate: nominal rate in words, e.g. ``"telemetry rate (50-100 Hz)"`` or ``"on event"``.
        rate_hz: nominal rate, Hz (``None`` for event topics), for budgets and checks.
        summary: one line on what the topic holds.
        units: units and frames, one line, for the topic table.
        log_line: optional ``payload -> (foxglove level, text)``; when set, the writer
            mirrors each message as a ``foxglove.Log`` on :data:`LOG_TOPIC` (``None``
            result: not mirrored).
        float32_fields: fields (numbers or arrays of numbers) whose values are float32 on the
            wire (MAVLink): the writer writes them with float32's shortest digits, which the
            readers round back through float32, so that they read back bit for bit (see
            :data:`FULL_PRECISION_KEY` for a value that is not a float32).
    """

    name: str
    schema: Mapping[str, Any]
    rate: str
    rate_hz: float | None
    summary: str
    units: str = ""
    log_line: LogLine | None = field(default=None, repr=False)
    float32_fields: tuple[str, ...] = ()

    @property
    def schema_name(self) -> str:
        """The MCAP schema name: the schema's ``title``."""
        return str(self.schema["title"])

    def schema_bytes(self) -> bytes:
        """The schema as the UTF-8 JSON stored in the MCAP Schema record."""
        return json.dumps(self.schema, ensure_ascii=False, separators=(",", ":")).encode("utf-8")


def with_topics(base: Mapping[str, TopicSpec], *extra: TopicSpec) -> Mapping[str, TopicSpec]:
    """A catalogue of ``base`` plus ``extra`` topics (a name may not appear twice)."""
    out = dict(base)
    for spec in extra:
        if spec.name in out:
            raise ValueError(f"topic {spec.name!r} is already in the catalogue")
        out[spec.name] = spec
    return MappingProxyType(out)


# ------------------------------------------------------------------------ shared schemas

_T_S = number("vehicle time of the sample, s (telemetry timestamps); null if not known")
_Q = vector(4, "attitude quaternion [w, x, y, z], body FLU -> world ENU")
_EULER = vector(3, "Z-Y-X Euler angles [phi roll, theta pitch, psi yaw] of q_wxyz, rad "
                   "(R = Rz(psi) Ry(theta) Rx(phi); yaw counter-clockwise from east)")
_RATES = vector(3, "body angular velocity [p, q, r] about body FLU x, y, z, rad/s")
_FULL_PRECISION = boolean("present (true) only when a float32 field held a value that is not a float32: "
                          "its numbers are float64 as written (otherwise they are float32's shortest digits)")

_TIME = obj("time", "ground wall clock (Unix epoch) of the sample",
            {"sec": integer("whole seconds since the Unix epoch, s", minimum=0),
             "nsec": integer("nanoseconds within the second, ns", minimum=0, maximum=999_999_999)})

_POSE_IN_FRAME = message_schema(
    "foxglove.PoseInFrame",
    "A timestamped pose for an object or reference frame in 3D space (Foxglove's 3D panel).",
    {
        "timestamp": _TIME,
        "frame_id": string('frame of the pose: "world" (world ENU, m)'),
        "pose": obj("foxglove.Pose", "position and orientation in frame_id", {
            "position": obj("foxglove.Vector3", "position of the body origin in world ENU, m", {
                "x": number("east, m"), "y": number("north, m"), "z": number("up, m")}),
            "orientation": obj("foxglove.Quaternion",
                               "attitude, body FLU -> world ENU (x, y, z, w order of foxglove)", {
                                   "x": number("quaternion x"), "y": number("quaternion y"),
                                   "z": number("quaternion z"), "w": number("quaternion w")}),
        }),
    },
)

_VECTOR3 = obj("foxglove.Vector3", "a vector in world ENU, m", {
    "x": number("east, m"), "y": number("north, m"), "z": number("up, m")})
_QUATERNION = obj("foxglove.Quaternion", "rotation body FLU -> world ENU (x, y, z, w order of foxglove)", {
    "x": number("quaternion x"), "y": number("quaternion y"), "z": number("quaternion z"),
    "w": number("quaternion w")})

_FRAME_TRANSFORM = message_schema(
    "foxglove.FrameTransform",
    "The transform from a parent frame to a child frame (Foxglove's 3D panel: the body frame following "
    "the vehicle).",
    {
        "timestamp": _TIME,
        "parent_frame_id": string('the parent frame: "world" (world ENU, m)'),
        "child_frame_id": string('the child frame: "base_link" (the body, FLU)'),
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
)

_POSES_IN_FRAME = message_schema(
    "foxglove.PosesInFrame",
    "An array of timestamped poses in one frame (Foxglove's 3D panel draws them as a path).",
    {
        "timestamp": _TIME,
        "frame_id": string('frame of the poses: "world" (world ENU, m)'),
        "poses": {"type": "array", "description": "the poses, oldest first",
                  "items": obj("foxglove.Pose", "position and orientation in frame_id",
                               {"position": _VECTOR3, "orientation": _QUATERNION})},
    },
)

_LOG = message_schema(
    "foxglove.Log",
    "A log message (Foxglove's Log panel): STATUSTEXT, phase changes, failsafes, log warnings.",
    {
        "timestamp": _TIME,
        "level": enum("log level", {0: "UNKNOWN", 1: "DEBUG", 2: "INFO", 3: "WARNING", 4: "ERROR",
                                    5: "FATAL"}),
        "message": string("the text"),
        "name": string("source: the topic the event was logged on, e.g. /vehicle/statustext"),
        "file": string("source file (empty)"),
        "line": integer("source line (0)", minimum=0),
    },
)

_MAVLINK_FRAME = message_schema(
    "quadii.MavlinkFrame",
    "One raw MAVLink frame exactly as received or sent, with its ground time.",
    {
        # the receive/send time is the message's log_time; the name follows from msg_id and the
        # length from the bytes (log format 1 also wrote wall_time_s, msg_name and len)
        "vehicle_time_s": number("vehicle time the frame carries or refers to, s; null if none"),
        "msg_id": integer("MAVLink message id", minimum=0),
        "sysid": integer("sender's system id", minimum=0, maximum=255),
        "compid": integer("sender's component id", minimum=0, maximum=255),
        "seq": integer("the frame's sequence number", minimum=0, maximum=255),
        "data_b64": string("the frame's bytes (header to CRC/signature), base64", base64=True),
    },
)

# MAV_SEVERITY -> foxglove level
_SEVERITY_LEVEL = {0: FOXGLOVE_LEVEL_FATAL, 1: FOXGLOVE_LEVEL_FATAL, 2: FOXGLOVE_LEVEL_FATAL,
                   3: FOXGLOVE_LEVEL_ERROR, 4: FOXGLOVE_LEVEL_WARNING, 5: FOXGLOVE_LEVEL_INFO,
                   6: FOXGLOVE_LEVEL_INFO, 7: FOXGLOVE_LEVEL_DEBUG}


def _statustext_line(p: Mapping[str, Any]) -> tuple[int, str]:
    sev = p.get("severity")
    level = _SEVERITY_LEVEL.get(sev, FOXGLOVE_LEVEL_WARNING) if isinstance(sev, int) else 0
    return level, f"[{p.get('sysid')}/{p.get('compid')} {p.get('severity_name', sev)}] {p.get('text', '')}"


def _phase_line(p: Mapping[str, Any]) -> tuple[int, str]:
    reason = p.get("reason")
    tail = f": {reason}" if reason else ""
    return FOXGLOVE_LEVEL_INFO, f"phase {p.get('previous', '')} -> {p.get('phase', '')}{tail}"


def _failsafe_line(p: Mapping[str, Any]) -> tuple[int, str]:
    kind, reason, action = p.get("kind", ""), p.get("reason", ""), p.get("action", "")
    return FOXGLOVE_LEVEL_ERROR, f"failsafe {kind}: {reason} -> {action}"


_TELEMETRY = "telemetry rate (50-100 Hz)"
_LOOP = "position-loop rate (100 Hz)"

_SPECS: tuple[TopicSpec, ...] = (
    TopicSpec(
        "/vehicle/local_position",
        message_schema("quadii.LocalPosition", "Vehicle position and velocity (LOCAL_POSITION_NED in ENU).", {
            "t_s": _T_S,
            "position_m": vector(3, "position [x east, y north, z up], world ENU, m"),
            "velocity_mps": vector(3, "velocity [x east, y north, z up], world ENU, m/s"),
            FULL_PRECISION_KEY: _FULL_PRECISION,
        }, required=["t_s", "position_m", "velocity_mps"]),
        _TELEMETRY, 100.0,
        "decoded LOCAL_POSITION_NED: position and velocity",
        "world ENU; m, m/s; t_s vehicle time, s",
        float32_fields=("position_m", "velocity_mps"),
    ),
    TopicSpec(
        "/vehicle/attitude",
        message_schema("quadii.Attitude", "Vehicle attitude and body rates (ATTITUDE_QUATERNION/ATTITUDE).", {
            "t_s": _T_S, "q_wxyz": _Q, "euler_rad": _EULER, "body_rates_radps": _RATES,
            FULL_PRECISION_KEY: _FULL_PRECISION,
        }, required=["t_s", "q_wxyz", "body_rates_radps"]),   # euler_rad: not in a compact log
        _TELEMETRY, 100.0,
        "decoded ATTITUDE_QUATERNION (or ATTITUDE): quaternion, Euler angles, body rates",
        "q body FLU -> world ENU; Z-Y-X Euler rad; body FLU rad/s",
        float32_fields=("body_rates_radps",),
    ),
    TopicSpec(
        "/vehicle/pose",
        _POSE_IN_FRAME,
        _TELEMETRY, 100.0,
        "the vehicle's pose for Foxglove's 3D panel (timestamp = ground wall clock)",
        'frame_id "world" = world ENU, m; orientation body FLU -> ENU (x, y, z, w)',
    ),
    TopicSpec(
        "/vehicle/tf",
        _FRAME_TRANSFORM,
        _TELEMETRY, 100.0,
        "world -> base_link: the body frame following the vehicle, for Foxglove's 3D panel",
        "translation world ENU, m; rotation body FLU -> ENU (x, y, z, w); timestamp = ground wall clock",
    ),
    TopicSpec(
        "/vehicle/path",
        _POSES_IN_FRAME,
        "1 Hz of vehicle time", 1.0,
        "the recent path (the last 10 s at 10 Hz), a trail for Foxglove's 3D panel",
        'frame_id "world" = world ENU, m; oldest pose first',
    ),
    TopicSpec(
        "/vehicle/heartbeat",
        message_schema("quadii.Heartbeat", "The vehicle's HEARTBEAT (raw MAVLink fields, decoded mode).", {
            "sysid": integer("sender's system id", 0, 255),
            "compid": integer("sender's component id", 0, 255),
            "type": integer("MAV_TYPE (2 quadrotor)", minimum=0),
            "autopilot": integer("MAV_AUTOPILOT (12 PX4, 3 ArduPilot)", minimum=0),
            "base_mode": integer("MAV_MODE_FLAG bits (128 armed, 1 custom mode enabled)", minimum=0),
            "custom_mode": integer("autopilot-specific mode (PX4: main << 16 | sub << 24)", minimum=0),
            "system_status": integer("MAV_STATE (3 standby, 4 active, 5 critical, 6 emergency)", minimum=0),
            "mavlink_version": integer("MAVLink protocol version field", minimum=0),
            "armed": boolean("base_mode has MAV_MODE_FLAG_SAFETY_ARMED"),
            "mode": string("decoded flight mode, e.g. OFFBOARD; empty if unknown"),
        }, required=["type", "autopilot", "base_mode", "custom_mode", "system_status"]),
        "1 Hz", 1.0,
        "decoded HEARTBEAT: type, autopilot, modes, armed, system status",
        "raw MAVLink enums and bit masks",
    ),
    TopicSpec(
        "/vehicle/sys_status",
        message_schema("quadii.SysStatus", "The vehicle's SYS_STATUS in SI units; null where not sent.", {
            "battery_voltage_v": number("battery voltage, V; null if not sent"),
            "battery_current_a": number("battery current, A; null if not sent"),
            "battery_remaining_pct": number("remaining battery, percent 0..100; null if not sent"),
            "load": number("main-loop load, fraction 0..1"),
            "drop_rate_comm": number("fraction 0..1 of corrupted packets on the vehicle's links"),
            "errors_comm": integer("count of communication errors", minimum=0),
            "sensors_present": integer("MAV_SYS_STATUS_SENSOR bits present", minimum=0),
            "sensors_enabled": integer("MAV_SYS_STATUS_SENSOR bits enabled", minimum=0),
            "sensors_health": integer("MAV_SYS_STATUS_SENSOR bits healthy", minimum=0),
        }, required=["battery_voltage_v", "battery_remaining_pct"]),
        "1-2 Hz", 1.0,
        "decoded SYS_STATUS: battery voltage, current, percent, load, link errors",
        "V, A, %, fractions 0..1",
    ),
    TopicSpec(
        "/vehicle/extended_sys_state",
        message_schema("quadii.ExtendedSysState", "The vehicle's EXTENDED_SYS_STATE.", {
            "landed_state": integer("MAV_LANDED_STATE (0 undefined, 1 on ground, 2 in air, 3 takeoff, "
                                    "4 landing)", minimum=0),
            "landed_state_name": string("landed_state's name, e.g. IN_AIR"),
            "vtol_state": integer("MAV_VTOL_STATE (0 for a quadrotor)", minimum=0),
        }, required=["landed_state"]),
        "1-5 Hz", 1.0,
        "decoded EXTENDED_SYS_STATE: landed state",
        "MAV_LANDED_STATE",
    ),
    TopicSpec(
        "/vehicle/attitude_target",
        message_schema("quadii.AttitudeTarget", "ATTITUDE_TARGET: the setpoint the vehicle says it tracks.", {
            "t_s": _T_S, "q_wxyz": vector(4, "desired attitude [w, x, y, z], body FLU -> world ENU"),
            "euler_rad": _EULER, "body_rates_radps": vector(3, "desired body rates, body FLU, rad/s"),
            "thrust": number("normalized collective thrust, 0..1"),
            "type_mask": integer("ATTITUDE_TARGET_TYPEMASK bits (1/2/4 ignore rates, 64 thrust, "
                                 "128 attitude)", minimum=0),
            FULL_PRECISION_KEY: _FULL_PRECISION,
        }, required=["t_s", "q_wxyz", "body_rates_radps", "thrust"]),
        "as the vehicle streams it (10-50 Hz)", 50.0,
        "decoded ATTITUDE_TARGET: the vehicle's echo of the setpoint",
        "q body FLU -> world ENU; body FLU rad/s; thrust 0..1",
        float32_fields=("body_rates_radps", "thrust"),
    ),
    TopicSpec(
        "/vehicle/onboard_estimates",
        message_schema("quadii.OnboardEstimates",
                       "The onboard DO attitude law's estimates (eqs. 34-35), when the vehicle publishes "
                       "them (DEBUG_VECT DOBS / ETA).", {
                           "t_s": _T_S,
                           "d_hat": vector(3, "disturbance-observer estimate D_hat, body FLU, rad/s^2"),
                           "eta_hat": vector(3, "adaptive bound estimate eta_hat, body FLU axes, rad/s^2"),
                           FULL_PRECISION_KEY: _FULL_PRECISION,
                       }, required=["t_s"]),
        "when published (typically 10-50 Hz)", 20.0,
        "onboard disturbance-observer estimates D_hat and eta_hat",
        "body FLU, rad/s^2",
        float32_fields=("d_hat", "eta_hat"),
    ),
    TopicSpec(
        "/vehicle/statustext",
        message_schema("quadii.StatusText", "A complete STATUSTEXT from the vehicle (chunks joined).", {
            "sysid": integer("sender's system id", 0, 255),
            "compid": integer("sender's component id", 0, 255),
            "severity": integer("MAV_SEVERITY (0 emergency .. 7 debug)", 0, 255),
            "severity_name": string("severity's name, e.g. WARNING"),
            "text": string("the text, UTF-8"),
            "incomplete": boolean("chunks were missing"),
        }, required=["severity", "text"]),
        "on event", None,
        "STATUSTEXT from the vehicle (also mirrored on /log)",
        "MAV_SEVERITY",
        log_line=_statustext_line,
    ),
    TopicSpec(
        "/ground/reference",
        message_schema("quadii.Reference", "The desired trajectory sample the position loop used.", {
            "t_s": number("trajectory time = vehicle time of the loop step, s"),
            "position_m": vector(3, "desired position xi_d, world ENU, m"),
            "velocity_mps": vector(3, "desired velocity, world ENU, m/s"),
            "acceleration_mps2": vector(3, "desired acceleration, world ENU, m/s^2"),
            "jerk_mps3": vector(3, "desired jerk, world ENU, m/s^3"),
            "yaw_rad": number("desired yaw psi_d, rad, counter-clockwise from east"),
            "yaw_rate_radps": number("desired yaw rate, rad/s"),
        }),
        _LOOP, 100.0,
        "the reference: position, velocity, acceleration, jerk, yaw, yaw rate",
        "world ENU; m, m/s, m/s^2, m/s^3; rad, rad/s",
    ),
    TopicSpec(
        "/ground/reference_pose",
        _POSE_IN_FRAME,
        _LOOP, 100.0,
        "the reference as a pose for Foxglove's 3D panel (orientation from yaw only)",
        'frame_id "world" = world ENU, m',
    ),
    TopicSpec(
        "/ground/setpoint",
        message_schema("quadii.Setpoint", "The attitude + thrust setpoint sent (SET_ATTITUDE_TARGET).", {
            "t_s": number("vehicle time the setpoint was computed for, s"),
            "q_wxyz": vector(4, "desired attitude [w, x, y, z], body FLU -> world ENU"),
            "euler_rad": _EULER,
            "body_rates_radps": vector(3, "body-rate feed-forward Omega_d, body FLU, rad/s"),
            "thrust": number("normalized collective thrust sent, 0..1"),
            "collective_rad2ps2": number("collective f_bar = sum of omega_i^2, rad^2/s^2"),
            "type_mask": integer("SET_ATTITUDE_TARGET type_mask (0: rates used, 7: rates ignored)",
                                 minimum=0),
        }, required=["t_s", "q_wxyz", "body_rates_radps", "thrust", "collective_rad2ps2"]),  # euler: not compact
        _LOOP, 100.0,
        "the setpoint sent: attitude, body-rate feed-forward, thrust, collective",
        "q body FLU -> world ENU; rad/s; thrust 0..1; rad^2/s^2",
    ),
    TopicSpec(
        "/ground/controller",
        message_schema("quadii.ControllerInternals",
                       "The position law's internals after each step (Controller.internals()). Extra "
                       "signals of a law appear as additional number or number-array properties.", {
                           "t_s": number("vehicle time of the step, s"),
                           "law": string('position law: "ii" (I&I adaptive, eqs. 14-19) or "nominal" '
                                         "(eq. 47)"),
                           "e_I": vector(3, "integral of the position error, world ENU, m s"),
                           "e_P": vector(3, "position error xi - xi_d, world ENU, m"),
                           "e_D": vector(3, "velocity error, world ENU, m/s"),
                           "theta_hat_1": vector(3, "damping estimate theta_hat_1 (K/m), per axis, 1/s"),
                           "theta_hat_2": vector(3, "m/b estimate theta_hat_2 per axis (0 if not adapted), "
                                                    "rad^2/m"),
                           "beta_1": vector(3, "I&I term beta_1 (eq. 19), per axis, 1/s"),
                           "beta_2": vector(3, "I&I term beta_2 (eq. 19), per axis, rad^2/m"),
                           "r": vector(3, "r of eq. (17), world ENU, m/s^2"),
                           "u": vector(3, "u = f_bar R_d e3 (eq. 11), world ENU, rad^2/s^2"),
                           "mb_estimate": number("m/b used (theta_hat_23 + beta_23; nominal for eq. 47), "
                                                 "kg rad^2/(N s^2) = rad^2/m"),
                       }, required=["t_s", "law", "e_I", "e_P", "e_D", "r", "u", "mb_estimate"],
                       additional={"type": ["number", "array"], "items": {"type": "number"}}),
        _LOOP, 100.0,
        "controller internals: e_I, e_P, e_D, theta_hat, beta, r, u, the m/b estimate",
        "world ENU; m s, m, m/s; 1/s; rad^2/m; m/s^2; rad^2/s^2",
    ),
    TopicSpec(
        "/ground/phase",
        message_schema("quadii.Phase", "A flight phase change (e.g. connect, arm, takeoff, track, land).", {
            "t_s": _T_S,
            "phase": string("the new phase"),
            "previous": string("the phase left (empty at start)"),
            "reason": string("why, if not the normal sequence"),
        }, required=["t_s", "phase", "previous"]),
        "on event", None,
        "flight phase changes (also mirrored on /log)",
        "t_s vehicle time, s",
        log_line=_phase_line,
    ),
    TopicSpec(
        "/ground/failsafe",
        message_schema("quadii.Failsafe", "A failsafe event: what happened and what the ground did.", {
            "t_s": _T_S,
            "kind": string("failsafe kind, e.g. telemetry_timeout, control_error, operator_abort"),
            "reason": string("human-readable cause"),
            "action": string("action taken, e.g. land, hold, disarm"),
        }, required=["t_s", "kind", "reason", "action"]),
        "on event", None,
        "failsafe events (also mirrored on /log)",
        "t_s vehicle time, s",
        log_line=_failsafe_line,
    ),
    TopicSpec(
        "/ground/link",
        message_schema("quadii.LinkStats",
                       "Link health: time sync and frame counters. Other numeric counters may be added "
                       "as additional properties.", {
                           "t_s": _T_S,
                           "rtt_s": number("TIMESYNC round-trip time, s; null before the first answer"),
                           "offset_s": number("vehicle clock minus ground clock (TIMESYNC), s"),
                           "rx_frames": integer("frames received (total)", minimum=0),
                           "tx_frames": integer("frames sent (total)", minimum=0),
                           "dropped": integer("frames lost, from sequence gaps (total)", minimum=0),
                           "crc_errors": integer("frames with bad CRC (total)", minimum=0),
                           "rx_bytes_per_s": number("received bytes per second, B/s"),
                           "tx_bytes_per_s": number("sent bytes per second, B/s"),
                       }, required=["t_s"], additional={"type": "number"}),
        "1 Hz", 1.0,
        "link health: RTT, clock offset, frame counters, losses, CRC errors",
        "s; counts; B/s",
    ),
    TopicSpec(
        LOG_STATS_TOPIC,
        message_schema("quadii.LogStats", "The flight log writer's own counters (written by the writer).", {
            "written": integer("messages flushed to the file so far", minimum=0),
            "dropped": integer("messages dropped so far (all reasons)", minimum=0),
            "dropped_queue_full": integer("dropped because the writer's queue was full", minimum=0),
            "dropped_invalid": integer("dropped because the payload was not JSON-serializable", minimum=0),
            "nonfinite": integer("non-finite numbers written as null so far", minimum=0),
            "queued": integer("messages waiting in the writer's queue", minimum=0),
            "bytes": integer("file size so far, bytes", minimum=0),
            "flushes": integer("flushes to the operating system so far", minimum=0),
            "max_flush_gap_s": number("longest time between two flushes so far, s"),
        }),
        "1 Hz", 1.0,
        "the log writer's counters: written, dropped, queue depth, bytes",
        "counts; bytes; s",
    ),
    TopicSpec(
        "/mavlink/rx",
        _MAVLINK_FRAME,
        "every frame received (200-600 Hz)", 400.0,
        "every raw MAVLink frame received (its receive time is the log time)",
        "log time = ground receive time; bytes as base64",
    ),
    TopicSpec(
        "/mavlink/tx",
        _MAVLINK_FRAME,
        "every frame sent (100-200 Hz)", 100.0,
        "every raw MAVLink frame sent (its send time is the log time)",
        "log time = ground send time; bytes as base64",
    ),
    TopicSpec(
        LOG_TOPIC,
        _LOG,
        "on event", None,
        "events as foxglove.Log for Foxglove's Log panel (written by the writer)",
        "timestamp = ground wall clock",
    ),
)

#: The catalogue: topic name -> spec.
TOPICS: Mapping[str, TopicSpec] = with_topics({}, *_SPECS)

#: The topic a decoded frame of each message of the link's catalogue (:class:`link.catalogue.MsgId`)
#: goes to, in the flight recorder and the log importer (besides ``/mavlink/rx``/``/mavlink/tx``);
#: the payloads are the builders of :mod:`quadii.flightlog.payloads`. ATTITUDE feeds
#: ``/vehicle/attitude`` only in an imported log without ATTITUDE_QUATERNION.
MESSAGE_TOPICS: Mapping[MsgId, str] = {
    MsgId.LOCAL_POSITION_NED: "/vehicle/local_position",
    MsgId.ATTITUDE_QUATERNION: "/vehicle/attitude",
    MsgId.ATTITUDE: "/vehicle/attitude",
    MsgId.HEARTBEAT: "/vehicle/heartbeat",
    MsgId.SYS_STATUS: "/vehicle/sys_status",
    MsgId.EXTENDED_SYS_STATE: "/vehicle/extended_sys_state",
    MsgId.ATTITUDE_TARGET: "/vehicle/attitude_target",
    MsgId.DEBUG_VECT: "/vehicle/onboard_estimates",
    MsgId.STATUSTEXT: "/vehicle/statustext",
    MsgId.SET_ATTITUDE_TARGET: "/ground/setpoint",
}


def topic_table_markdown(topics: Mapping[str, TopicSpec] = TOPICS) -> str:
    """The topic table of ``README_TOPICS.md`` (Markdown), generated from the catalogue."""
    lines = ["| topic | schema | rate | what it holds (fields) | units / frames |", "|---|---|---|---|---|"]
    for spec in topics.values():
        fields = ", ".join(f"`{name}`" for name in spec.schema.get("properties", {}))
        units = spec.units.replace("|", "\\|")
        what = f"{spec.summary}; {fields}"
        lines.append(f"| `{spec.name}` | `{spec.schema_name}` | {spec.rate} | {what} | {units} |")
    return "\n".join(lines) + "\n"
