"""Typed MAVLink messages in quadii's internal frames and units.

Every class here is a frozen, slotted dataclass that :class:`link.codec.MavlinkCodec`
can both decode and encode, so the ground station (decodes telemetry, encodes commands)
and the loopback simulator (the reverse) share one vocabulary. No pymavlink object ever
leaves :mod:`link.codec`; this module does not even import pymavlink.

Conventions (see :mod:`link.frames` for the conversions, which happen only in the codec):

* world vectors are **ENU** (x east, y north, z up), m and m/s;
* body vectors are **FLU** (x forward, y left, z up), rad/s and rad/s^2;
* attitudes are quaternions ``(w, x, y, z)`` rotating FLU body vectors into ENU,
  or the paper's Z-Y-X Euler angles (phi, theta, psi) of that rotation, rad;
* times are vehicle times in seconds (``t``): ``time_boot_ms / 1000`` or
  ``time_usec / 1e6`` as sent. The integer wire value is recovered exactly with the
  ``time_boot_ms`` / ``time_usec`` properties (``round(t * 1000)`` inverts
  ``ms / 1000`` exactly for every uint32), so replays are bit exact;
* anything MAVLink leaves as raw integers (modes, bit masks, enum values) stays an
  ``int`` so a value from a newer dialect never breaks decoding; the ``IntEnum``s below
  compare equal to those ints.

Decoding never validates numbers: a NaN in telemetry arrives as NaN (and the
:class:`Received` envelope says so in ``nonfinite``); the consumer decides.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

from link.enums import DEBUG_VECT_NAME_DOBS as DEBUG_VECT_NAME_DOBS
from link.enums import DEBUG_VECT_NAME_ETA as DEBUG_VECT_NAME_ETA
from link.enums import GCS_SYSTEM_ID as GCS_SYSTEM_ID
from link.enums import MAV_COMP_ID_AUTOPILOT1 as MAV_COMP_ID_AUTOPILOT1
from link.enums import MAV_COMP_ID_MISSIONPLANNER as MAV_COMP_ID_MISSIONPLANNER
from link.enums import TYPE_MASK_ATTITUDE_RATES_THRUST as TYPE_MASK_ATTITUDE_RATES_THRUST
from link.enums import TYPE_MASK_ATTITUDE_THRUST as TYPE_MASK_ATTITUDE_THRUST

# The enums and well-known ids live in link.enums; importing them from here keeps working.
from link.enums import AttitudeTargetMask as AttitudeTargetMask
from link.enums import LandedState as LandedState
from link.enums import MavAutopilot as MavAutopilot
from link.enums import MavCmd as MavCmd
from link.enums import MavModeFlag as MavModeFlag
from link.enums import MavResult as MavResult
from link.enums import MavSeverity as MavSeverity
from link.enums import MavState as MavState
from link.enums import MavType as MavType
from link.gnss_messages import GlobalPosition as GlobalPosition
from link.gnss_messages import GpsRaw as GpsRaw
from link.types import IDENTITY_QUAT, ZERO3, AttitudeThrustSetpoint, Quat, Vec3


def _ms(t: float) -> int:
    return round(t * 1000.0)


def _us(t: float) -> int:
    return round(t * 1_000_000.0)


# ----------------------------------------------------------------------- messages


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """HEARTBEAT (0). Raw MAVLink fields; see :mod:`link.modes` for mode decoding.

    Attributes:
        type: MAV_TYPE of the sender (2 quadrotor, 6 GCS).
        autopilot: MAV_AUTOPILOT (12 PX4, 3 ArduPilot, 8 invalid = not a flight controller).
        base_mode: MAV_MODE_FLAG bits (128 armed, 1 custom mode enabled).
        custom_mode: autopilot-specific mode (PX4: ``main << 16 | sub << 24``).
        system_status: MAV_STATE.
        mavlink_version: MAVLink protocol version field (3 for v1.0 / v2).
    """

    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mavlink_version: int = 3

    @property
    def armed(self) -> bool:
        """True when base_mode has MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & MavModeFlag.SAFETY_ARMED)


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED (32), converted to ENU.

    Attributes:
        t: vehicle time, s (time_boot_ms / 1000).
        position: world ENU position, m.
        velocity: world ENU velocity, m/s.
    """

    t: float
    position: Vec3
    velocity: Vec3

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class AttitudeQuaternion:
    """ATTITUDE_QUATERNION (31), converted to FLU -> ENU.

    Attributes:
        t: vehicle time, s.
        attitude: body FLU -> world ENU quaternion (w, x, y, z).
        body_rates: body FLU angular velocity, rad/s.

    ``repr_offset_q`` is not kept (PX4 and ArduPilot send zeros); it encodes as zeros.
    """

    t: float
    attitude: Quat
    body_rates: Vec3

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE (30), Euler angles converted to the internal Z-Y-X set of FLU -> ENU.

    Attributes:
        t: vehicle time, s.
        roll, pitch, yaw: quadii's (phi, theta, psi), rad. Relative to MAVLink:
            roll unchanged, pitch negated (nose up is negative theta about y-left),
            yaw = pi/2 - yaw_ned wrapped to [-pi, pi) (counter-clockwise from east).
        body_rates: body FLU angular velocity, rad/s (MAVLink rollspeed/pitchspeed/yawspeed
            are body FRD rates).
    """

    t: float
    roll: float
    pitch: float
    yaw: float
    body_rates: Vec3

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """ATTITUDE_TARGET (83), the vehicle's echo of the setpoint it is tracking.

    Attributes:
        t: vehicle time, s.
        attitude: desired body FLU -> world ENU quaternion (w, x, y, z).
        body_rates: desired body FLU rates, rad/s.
        thrust: normalized collective thrust, 0..1 (meaning per vehicle profile).
        type_mask: :class:`AttitudeTargetMask` bits.
    """

    t: float
    attitude: Quat
    body_rates: Vec3
    thrust: float
    type_mask: int = TYPE_MASK_ATTITUDE_RATES_THRUST

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class SetAttitudeTarget:
    """SET_ATTITUDE_TARGET (82): the ground's attitude + thrust setpoint.

    Attributes:
        t: time the setpoint was computed for, s (sent as time_boot_ms).
        target_system, target_component: the vehicle (1, 1 for our simulator).
        attitude: desired body FLU -> world ENU quaternion (w, x, y, z). On the wire it
            becomes MAVLink's FRD -> NED quaternion.
        body_rates: desired body FLU rates (feed-forward Omega_d), rad/s.
        thrust: normalized collective thrust, 0..1.
        type_mask: :class:`AttitudeTargetMask` bits; 0 uses attitude, rates and thrust,
            7 ignores the rates.

    The pymavlink on PyPI has no ``thrust_body`` extension field; it is not modelled.
    """

    t: float
    target_system: int
    target_component: int
    attitude: Quat
    body_rates: Vec3 = ZERO3
    thrust: float = 0.0
    type_mask: int = TYPE_MASK_ATTITUDE_RATES_THRUST

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)

    @classmethod
    def from_setpoint(
        cls,
        setpoint: AttitudeThrustSetpoint,
        target_system: int,
        target_component: int = MAV_COMP_ID_AUTOPILOT1,
        *,
        send_body_rates: bool = True,
    ) -> SetAttitudeTarget:
        """The wire message for a controller output.

        ``send_body_rates=True`` (default) sends Omega_d as feed-forward (type_mask 0,
        erratum 8); ``False`` sends attitude + thrust only (type_mask 7).
        """
        return cls(
            t=setpoint.t,
            target_system=target_system,
            target_component=target_component,
            attitude=setpoint.attitude,
            body_rates=setpoint.body_rates if send_body_rates else ZERO3,
            thrust=setpoint.thrust,
            type_mask=(
                TYPE_MASK_ATTITUDE_RATES_THRUST if send_body_rates else TYPE_MASK_ATTITUDE_THRUST
            ),
        )


@dataclass(frozen=True, slots=True)
class CommandLong:
    """COMMAND_LONG (76).

    Attributes:
        target_system, target_component: addressee.
        command: MAV_CMD id.
        confirmation: 0 for the first transmission, +1 for each retransmission.
        param1..param7: command parameters (units per MAV_CMD).
    """

    target_system: int
    target_component: int
    command: int
    confirmation: int = 0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    param5: float = 0.0
    param6: float = 0.0
    param7: float = 0.0

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        return (
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.param5,
            self.param6,
            self.param7,
        )


@dataclass(frozen=True, slots=True)
class CommandAck:
    """COMMAND_ACK (77).

    Attributes:
        command: the MAV_CMD acknowledged.
        result: MAV_RESULT (compare with :class:`MavResult`).
        progress: percent done for IN_PROGRESS (255 unknown), or extra reason for a denial.
        result_param2: command-specific extra result.
        target_system, target_component: who sent the command (0 if the sender did not fill
            them in; older autopilots).
    """

    command: int
    result: int
    progress: int = 0
    result_param2: int = 0
    target_system: int = 0
    target_component: int = 0

    @property
    def result_name(self) -> str:
        """MAV_RESULT name without prefix, e.g. ``"DENIED"``; ``"RESULT_42"`` if unknown."""
        try:
            return MavResult(self.result).name
        except ValueError:
            return f"RESULT_{self.result}"


@dataclass(frozen=True, slots=True)
class StatusText:
    """STATUSTEXT (253).

    Attributes:
        severity: MAV_SEVERITY (0 emergency .. 7 debug).
        text: up to 50 bytes of UTF-8 text (longer texts arrive in chunks, see ``id``).
        id: non-zero when the text is split over several messages; all chunks share it.
        chunk_seq: index of this chunk.
    """

    severity: int
    text: str
    id: int = 0
    chunk_seq: int = 0

    @property
    def severity_name(self) -> str:
        try:
            return MavSeverity(self.severity).name
        except ValueError:
            return f"SEVERITY_{self.severity}"


@dataclass(frozen=True, slots=True)
class Timesync:
    """TIMESYNC (111). A request has ``tc1 == 0``; the answer copies ``ts1``.

    Attributes:
        tc1: responder's time, ns (0 in a request).
        ts1: requester's time, ns.
    """

    tc1: int
    ts1: int


@dataclass(frozen=True, slots=True)
class SysStatus:
    """SYS_STATUS (1), in SI units; ``None`` where MAVLink says "not sent".

    Attributes:
        sensors_present, sensors_enabled, sensors_health: MAV_SYS_STATUS_SENSOR bit masks
            (health: 1 = healthy).
        load: main-loop load, fraction 0..1 (wire: d%).
        battery_voltage: V, None if not sent (wire UINT16_MAX mV).
        battery_current: A, None if not sent (wire -1 cA).
        battery_remaining: percent 0..100, None if not sent (wire -1).
        drop_rate_comm: fraction 0..1 of corrupted packets on the vehicle's links (wire c%).
        errors_comm: count of communication errors.
    """

    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    load: float = 0.0
    battery_voltage: float | None = None
    battery_current: float | None = None
    battery_remaining: int | None = None
    drop_rate_comm: float = 0.0
    errors_comm: int = 0


@dataclass(frozen=True, slots=True)
class ExtendedSysState:
    """EXTENDED_SYS_STATE (245).

    Attributes:
        landed_state: MAV_LANDED_STATE (compare with :class:`LandedState`).
        vtol_state: MAV_VTOL_STATE (0 undefined for a quadrotor).
    """

    landed_state: int
    vtol_state: int = 0


@dataclass(frozen=True, slots=True)
class HomePosition:
    """HOME_POSITION (242), local parts converted to ENU.

    Attributes:
        latitude, longitude: degrees (wire degE7).
        altitude: m above mean sea level (wire mm).
        position: home in the local world ENU frame, m.
        attitude: ground surface orientation/heading as a FLU -> ENU quaternion (MAVLink
            sends it like a body attitude in NED; converted the same way).
        approach: local ENU approach vector, m.
        t: vehicle time, s (wire time_usec, 0 if not sent).
    """

    latitude: float
    longitude: float
    altitude: float
    position: Vec3 = ZERO3
    attitude: Quat = IDENTITY_QUAT
    approach: Vec3 = ZERO3
    t: float = 0.0

    @property
    def time_usec(self) -> int:
        return _us(self.t)


@dataclass(frozen=True, slots=True)
class AutopilotVersion:
    """AUTOPILOT_VERSION (148). Raw fields; custom versions as bytes.

    Attributes:
        capabilities: MAV_PROTOCOL_CAPABILITY bits.
        flight_sw_version, middleware_sw_version, os_sw_version: 0xMMmmppTT encoded versions.
        board_version: board id.
        vendor_id, product_id: USB ids.
        uid: 64-bit hardware uid.
        flight_custom_version, middleware_custom_version, os_custom_version: 8 bytes each
            (e.g. the first 8 bytes of a git hash).
        uid2: 18-byte uid (zeros if unused).
    """

    capabilities: int
    flight_sw_version: int
    middleware_sw_version: int = 0
    os_sw_version: int = 0
    board_version: int = 0
    vendor_id: int = 0
    product_id: int = 0
    uid: int = 0
    flight_custom_version: bytes = bytes(8)
    middleware_custom_version: bytes = bytes(8)
    os_custom_version: bytes = bytes(8)
    uid2: bytes = bytes(18)

    @property
    def flight_version(self) -> tuple[int, int, int, int]:
        """(major, minor, patch, type) from flight_sw_version."""
        v = self.flight_sw_version
        return ((v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF)


@dataclass(frozen=True, slots=True)
class ParamValue:
    """PARAM_VALUE (22).

    ``value`` is the raw wire float. Integer parameters are sent either cast (ArduPilot)
    or bit-for-bit in the float's bytes (PX4); the vehicle profile decides which.
    """

    param_id: str
    value: float
    param_type: int
    param_count: int
    param_index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET (23)."""

    target_system: int
    target_component: int
    param_id: str
    value: float
    param_type: int


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ (20): by name, or by ``param_index`` (>= 0, then name ignored)."""

    target_system: int
    target_component: int
    param_id: str = ""
    param_index: int = -1


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST (21)."""

    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class SetMode:
    """SET_MODE (11), deprecated for MAV_CMD_DO_SET_MODE but still sent by ground stations
    (MAVProxy's ``mode``). ArduPilot answers it with a COMMAND_ACK whose command is 11.

    Attributes:
        target_system: the vehicle.
        base_mode: MAV_MODE_FLAG bits; CUSTOM_MODE_ENABLED (1) for ``custom_mode`` to count.
        custom_mode: the autopilot's mode number (ArduPilot Copter: 20 = GUIDED_NOGPS).
    """

    target_system: int
    base_mode: int
    custom_mode: int


@dataclass(frozen=True, slots=True)
class NamedValueFloat:
    """NAMED_VALUE_FLOAT (251).

    Attributes:
        t: vehicle time, s.
        name: up to 10 ASCII characters.
        value: the value; units by convention of the name.
    """

    t: float
    name: str
    value: float

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class DebugVect:
    """DEBUG_VECT (250) with a name quadii does not interpret: raw x, y, z, no frame change.

    Attributes:
        t: vehicle time, s (wire time_usec).
        name: up to 10 ASCII characters.
        value: (x, y, z) exactly as sent.
    """

    t: float
    name: str
    value: Vec3

    @property
    def time_usec(self) -> int:
        return _us(self.t)


@dataclass(frozen=True, slots=True)
class DisturbanceEstimate:
    """The onboard disturbance observer's estimate D_hat (paper eq. 35), DEBUG_VECT "DOBS".

    Attributes:
        t: vehicle time, s.
        d_hat: D_hat = J^-1 d per body axis, FLU, rad/s^2.

    Wire encoding: DEBUG_VECT(name="DOBS", time_usec=t*1e6, x, y, z) with (x, y, z) the
    estimate in body **FRD** (the usual MAVLink body frame), i.e. (Dx, -Dy, -Dz) of FLU.
    """

    t: float
    d_hat: Vec3

    @property
    def time_usec(self) -> int:
        return _us(self.t)


@dataclass(frozen=True, slots=True)
class AdaptiveBoundEstimate:
    """The onboard adaptive bound estimate eta_hat (paper eq. 33), DEBUG_VECT "ETA".

    Attributes:
        t: vehicle time, s.
        eta_hat: per-axis bound on the model error (roll, pitch, yaw axes), rad/s^2.

    Wire encoding: DEBUG_VECT(name="ETA", time_usec=t*1e6, x, y, z) = eta_hat unchanged.
    eta_hat bounds magnitudes per axis, so the FRD/FLU change (which only flips the sign of
    the y and z axes, not which axis is which) leaves it as is.
    """

    t: float
    eta_hat: Vec3

    @property
    def time_usec(self) -> int:
        return _us(self.t)


#: The typed onboard estimates the simulator publishes (one DEBUG_VECT each).
OnboardEstimates: TypeAlias = DisturbanceEstimate | AdaptiveBoundEstimate


@dataclass(frozen=True, slots=True)
class RadioStatus:
    """RADIO_STATUS (109), as sent by SiK-style telemetry radios (raw device units).

    Attributes:
        rssi, remrssi: local / remote signal strength (SiK: 0..254, ~dBm*1.9+127).
        txbuf: free space in the radio's transmit buffer, percent.
        noise, remnoise: local / remote background noise level.
        rxerrors: receive errors count.
        fixed: count of error-corrected packets.
    """

    rssi: int
    remrssi: int
    txbuf: int
    noise: int
    remnoise: int
    rxerrors: int = 0
    fixed: int = 0


@dataclass(frozen=True, slots=True)
class Unknown:
    """A frame quadii has no type for: a dialect message it does not use, or an id not in
    the dialect (``name`` then is ``"UNKNOWN_<id>"``). The raw frame is in
    :attr:`Received.raw`. Cannot be encoded."""

    msg_id: int
    name: str


#: Every message type the codec decodes and encodes.
Message: TypeAlias = (
    Heartbeat
    | LocalPosition
    | AttitudeQuaternion
    | Attitude
    | AttitudeTarget
    | SetAttitudeTarget
    | CommandLong
    | CommandAck
    | StatusText
    | Timesync
    | SysStatus
    | ExtendedSysState
    | HomePosition
    | GlobalPosition
    | GpsRaw
    | AutopilotVersion
    | ParamValue
    | ParamSet
    | ParamRequestRead
    | ParamRequestList
    | SetMode
    | NamedValueFloat
    | DebugVect
    | DisturbanceEstimate
    | AdaptiveBoundEstimate
    | RadioStatus
    | Unknown
)


@dataclass(frozen=True, slots=True)
class Received:
    """One decoded frame and who sent it.

    Attributes:
        message: the typed message.
        sysid, compid: sender's system and component id (from the frame header).
        seq: the frame's sequence number, 0..255.
        msg_id: MAVLink message id.
        mavlink_version: 1 or 2 (frame format).
        signed: True only when signing is set up and the frame's signature verified.
        link_id: signature link id of a signed frame, else None.
        raw: the exact frame bytes as received (for raw MAVLink logs).
        nonfinite: True when a float field of the frame is NaN or infinite; the message
            still decodes, the consumer decides what to do with it.
    """

    message: Message
    sysid: int
    compid: int
    seq: int
    msg_id: int
    mavlink_version: int
    signed: bool
    link_id: int | None
    raw: bytes
    nonfinite: bool = False
