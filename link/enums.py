"""MAVLink enums and well-known ids, the subsets the link uses (re-exported by :mod:`link.messages`).

Values from MAVLink common.xml / minimal.xml (tests check them against the dialect). They
are ``IntEnum``/``IntFlag`` so that they compare equal to the raw ints the messages carry.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

__all__ = [
    "DEBUG_VECT_NAME_DOBS",
    "DEBUG_VECT_NAME_ETA",
    "GCS_SYSTEM_ID",
    "MAV_COMP_ID_AUTOPILOT1",
    "MAV_COMP_ID_MISSIONPLANNER",
    "TYPE_MASK_ATTITUDE_RATES_THRUST",
    "TYPE_MASK_ATTITUDE_THRUST",
    "AttitudeTargetMask",
    "LandedState",
    "MavAutopilot",
    "MavCmd",
    "MavModeFlag",
    "MavResult",
    "MavSeverity",
    "MavState",
    "MavType",
]



class MavAutopilot(IntEnum):
    """HEARTBEAT.autopilot (MAV_AUTOPILOT), the subset quadii cares about."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    INVALID = 8
    PX4 = 12


class MavType(IntEnum):
    """HEARTBEAT.type (MAV_TYPE), the subset quadii uses."""

    GENERIC = 0
    QUADROTOR = 2
    GCS = 6
    ONBOARD_CONTROLLER = 18


class MavState(IntEnum):
    """HEARTBEAT.system_status (MAV_STATE)."""

    UNINIT = 0
    BOOT = 1
    CALIBRATING = 2
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6
    POWEROFF = 7
    FLIGHT_TERMINATION = 8


class MavModeFlag(IntFlag):
    """HEARTBEAT.base_mode bits (MAV_MODE_FLAG)."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class MavResult(IntEnum):
    """COMMAND_ACK.result (MAV_RESULT). CANCELLED (6) is from newer common.xml."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class MavSeverity(IntEnum):
    """STATUSTEXT.severity (MAV_SEVERITY, RFC 5424 levels)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class LandedState(IntEnum):
    """EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE)."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MavCmd(IntEnum):
    """The MAV_CMD values quadii sends."""

    DO_SET_MODE = 176
    COMPONENT_ARM_DISARM = 400
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520


class AttitudeTargetMask(IntFlag):
    """SET_ATTITUDE_TARGET / ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK).

    A set bit means "ignore this field". The FRD <-> FLU change is axis by axis, so the
    rate bits keep their meaning in both frames.
    """

    BODY_ROLL_RATE_IGNORE = 1
    BODY_PITCH_RATE_IGNORE = 2
    BODY_YAW_RATE_IGNORE = 4
    THRUST_BODY_SET = 32
    THROTTLE_IGNORE = 64
    ATTITUDE_IGNORE = 128


#: Attitude + thrust, body rates ignored (what MAVSDK's offboard attitude mode sends).
TYPE_MASK_ATTITUDE_THRUST = 7
#: Attitude + thrust + body-rate feed-forward (erratum 8: send Omega_d).
TYPE_MASK_ATTITUDE_RATES_THRUST = 0

# Well-known MAVLink ids (used as defaults by the protocol helpers).
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_MISSIONPLANNER = 190
GCS_SYSTEM_ID = 255

#: DEBUG_VECT name carrying the onboard disturbance-observer estimate D_hat.
DEBUG_VECT_NAME_DOBS = "DOBS"
#: DEBUG_VECT name carrying the onboard adaptive bound estimate eta_hat.
DEBUG_VECT_NAME_ETA = "ETA"
