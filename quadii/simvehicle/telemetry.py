"""When the simulated vehicle sends what: the telemetry schedule (no I/O, no message content).

Streams run at rates in Hz that become periods in physics steps (``physics_hz / rate``,
rounded, at least 1). A stream is due at step ``k`` when ``k`` is a multiple of its period;
the HEARTBEAT runs on its own 1 Hz clock of vehicle time. :class:`StreamSchedule` answers
"which streams are due at step k, in which order" and "how many steps from now are quiet",
which lets the vehicle run the quiet steps in one call.
"""

from __future__ import annotations

import math

from link.catalogue import MsgId

# the telemetry the vehicle streams, by message id (the catalogue's)
MSG_HEARTBEAT = int(MsgId.HEARTBEAT)
MSG_SYS_STATUS = int(MsgId.SYS_STATUS)
MSG_GPS_RAW_INT = int(MsgId.GPS_RAW_INT)
MSG_ATTITUDE = int(MsgId.ATTITUDE)
MSG_ATTITUDE_QUATERNION = int(MsgId.ATTITUDE_QUATERNION)
MSG_LOCAL_POSITION_NED = int(MsgId.LOCAL_POSITION_NED)
MSG_GLOBAL_POSITION_INT = int(MsgId.GLOBAL_POSITION_INT)
MSG_ATTITUDE_TARGET = int(MsgId.ATTITUDE_TARGET)
MSG_AUTOPILOT_VERSION = int(MsgId.AUTOPILOT_VERSION)
MSG_DEBUG_VECT = int(MsgId.DEBUG_VECT)
MSG_HOME_POSITION = int(MsgId.HOME_POSITION)
MSG_EXTENDED_SYS_STATE = int(MsgId.EXTENDED_SYS_STATE)

DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_LOCAL_POSITION_NED: 100.0,
    MSG_ATTITUDE_QUATERNION: 100.0,
    MSG_ATTITUDE: 10.0,
    MSG_ATTITUDE_TARGET: 50.0,
    MSG_DEBUG_VECT: 50.0,
    MSG_SYS_STATUS: 2.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_HOME_POSITION: 0.5,
    MSG_GLOBAL_POSITION_INT: 5.0,       # PX4's rate on a telemetry radio link; QGC's map, MAVSDK's position()
    MSG_GPS_RAW_INT: 1.0,
}

#: Streams of a vehicle with GNSS only (scenario ``gnss: true``; see quadii.simvehicle.gnss).
GNSS_STREAMS = frozenset({MSG_GLOBAL_POSITION_INT, MSG_GPS_RAW_INT})

#: Streams no answer to LOCAL_POSITION_NED depends on: the echo of the ground's own command
#: (ATTITUDE_TARGET), the onboard loop's internals (DEBUG_VECT), HOME_POSITION and the global
#: position (GLOBAL_POSITION_INT, GPS_RAW_INT). In lockstep
#: they leave in a second datagram right after the position frame, so the vehicle encodes them
#: and the ground decodes them while the other side computes (off the lockstep's critical path).
DEFERRABLE_STREAMS = frozenset({MSG_ATTITUDE_TARGET, MSG_DEBUG_VECT, MSG_HOME_POSITION, *GNSS_STREAMS})
#: Streams sampled from the telemetry sensor (one sample per step serves all of them).
SENSOR_STREAMS = frozenset({MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION, MSG_ATTITUDE})


def send_rank(msg_id: int) -> int:
    """Where a stream goes in a step's telemetry: LOCAL_POSITION_NED after the other streams the
    ground's answer may use (the attitude of the same sample must be there when it answers), the
    deferrable ones after it."""
    return 2 if msg_id in DEFERRABLE_STREAMS else (1 if msg_id == MSG_LOCAL_POSITION_NED else 0)


class StreamSchedule:
    """Stream periods in physics steps, and the heartbeat's due time.

    Args:
        dt: the physics step, s.
        rates_hz: initial rates by MAVLink message id, Hz (0 or less = off).

    Attributes:
        hb_due: vehicle time the next HEARTBEAT is due, s (None: at once).
        sent_ahead: the step whose sensor telemetry was produced in advance, or None.
    """

    def __init__(self, dt: float, rates_hz: dict[int, float]) -> None:
        self.dt = dt
        self.every: dict[int, int] = {}
        #: no stream is due between multiples of the periods' gcd: those steps are skipped cheaply
        self.gcd = 1
        #: (message id, period in steps) of the streams in sending order (see send_rank)
        self.streams: list[tuple[int, int]] = []
        self.hb_due: float | None = None
        self.sent_ahead: int | None = None
        for msg_id, hz in rates_hz.items():
            self.set_rate(msg_id, hz)

    def set_rate(self, msg_id: int, hz: float) -> None:
        """Stream ``msg_id`` at ``hz`` (<= 0: stop it); rates above the physics rate are capped."""
        physics_hz = 1.0 / self.dt
        if hz <= 0.0:
            self.every.pop(msg_id, None)
        else:
            self.every[msg_id] = max(1, round(physics_hz / min(hz, physics_hz)))
        self.gcd = math.gcd(*self.every.values()) if self.every else 1
        self.streams = sorted(self.every.items(), key=lambda item: send_rank(item[0]))

    def period(self, msg_id: int, default: int) -> int:
        """The period of a stream in steps, ``default`` when it is off."""
        return self.every.get(msg_id, default)

    def due(self, k: int, disabled: frozenset[int]) -> list[int]:
        """The streams due at step ``k`` in sending order but ``disabled`` (the HEARTBEAT not included)."""
        if k % self.gcd:
            return []
        return [msg_id for msg_id, n in self.streams if k % n == 0 and msg_id not in disabled]

    def quiet_steps(self, k: int) -> int:
        """Steps from step ``k`` on with no telemetry due (0: some is due at ``k``)."""
        n = -k % self.gcd                     # steps to the next multiple of the periods' gcd
        hb_due = self.hb_due
        if hb_due is None:
            return 0
        if n:
            dt = self.dt
            # the first step whose time (steps * dt, as SimulatedWorld.t) reaches the heartbeat
            i = max(k, math.ceil(hb_due / dt) - 1)
            while i * dt < hb_due:
                i += 1
            n = min(n, i - k)
        return n
