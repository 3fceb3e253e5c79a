"""``quadii log import``: flights logged by other stacks into quadii's MCAP layout.

Two sources, mapped "as far as the data allows" onto the topics of
:mod:`quadii.flightlog.topics`, written with :class:`~quadii.flightlog.FlightLogWriter` and the
payload builders of :mod:`quadii.flightlog.payloads`, so ``quadii plot``, ``quadii replay`` and
``quadii replay --serve`` work on them:

**MAVLink telemetry logs** (``.tlog``, QGroundControl and MAVProxy): a sequence of records, each
an 8-byte big-endian timestamp (µs since the Unix epoch, the ground's clock when it logged the
frame) followed by one MAVLink 1 or 2 frame. Frames are checked and decoded by
:class:`link.codec.MavlinkCodec`, the one place where NED/FRD become ENU/FLU:

* every frame from the vehicle (and from other systems the ground heard) -> ``/mavlink/rx``,
  every frame from the ground station -> ``/mavlink/tx``, bytes unchanged, ``wall_time_s`` = the
  tlog time;
* vehicle frames: LOCAL_POSITION_NED -> ``/vehicle/local_position`` and ``/vehicle/pose``;
  ATTITUDE_QUATERNION -> ``/vehicle/attitude`` (ATTITUDE instead when the log has no
  ATTITUDE_QUATERNION); HEARTBEAT (autopilot component) -> ``/vehicle/heartbeat``; STATUSTEXT ->
  ``/vehicle/statustext``; SYS_STATUS, EXTENDED_SYS_STATE, ATTITUDE_TARGET and DEBUG_VECT
  "DOBS"/"ETA" -> their ``/vehicle/*`` topics;
* ground frames: SET_ATTITUDE_TARGET -> ``/ground/setpoint`` (without ``collective_rad2ps2``,
  which is not on the wire: ``null``).

The vehicle is the first system whose HEARTBEAT is neither a ground station (MAV_TYPE_GCS) nor
``MAV_AUTOPILOT_INVALID`` (``sysid`` chooses another); ground stations are the systems that send a
GCS heartbeat, and system 255.

**PX4 ULog** (``.ulg``, read with pyulog): ``vehicle_local_position`` (NED, converted with
:mod:`link.frames`) -> ``/vehicle/local_position`` and ``/vehicle/pose``; ``vehicle_attitude``
(quaternion FRD -> NED, converted) with the rates of ``vehicle_angular_velocity`` (held from the
latest sample) -> ``/vehicle/attitude``; ``vehicle_attitude_setpoint`` (``q_d``, thrust = norm of
``thrust_body``) with ``vehicle_rates_setpoint`` -> ``/vehicle/attitude_target`` (PX4's attitude
setpoint is what its attitude loop tracks, the counterpart of ATTITUDE_TARGET; there is no
ground setpoint in a ULog); ``vehicle_status`` (arming state, nav state as the PX4 mode) ->
``/vehicle/heartbeat`` at every change and at least once a second; the log's text messages ->
``/vehicle/statustext``. Vehicle time ``t_s`` is the ULog timestamp (µs since boot) in s; the MCAP
log time is that plus the GPS's UTC offset when ``vehicle_gps_position``/``sensor_gps`` has a UTC
time, else the boot time itself (log times then start at 1970-01-01, and the ``quadii`` metadata
says so). ``/mavlink/rx`` gets MAVLink frames *synthesized* from those samples (encoded by the
codec: LOCAL_POSITION_NED, ATTITUDE_QUATERNION, ATTITUDE_TARGET, HEARTBEAT, STATUSTEXT; a rate
that is not in the log is sent as 0), so that ``replay --serve`` can play the flight to a ground
station.

What is not mapped (message types with their counts, ULog topics with their sample counts) is
returned in :attr:`ImportResult.unmapped`, printed by the command, and stored as JSON in the
``import`` metadata record of the output, with the source's name and format.
"""

from __future__ import annotations

import heapq
import json
import math
import os
import re
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from link.codec import MavlinkCodec, message_name
from link.frames import euler_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu, quat_ned_frd_to_enu_flu
from link.messages import (
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    DisturbanceEstimate,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    MavAutopilot,
    MavModeFlag,
    MavState,
    MavType,
    Message,
    Received,
    SetAttitudeTarget,
    StatusText,
    SysStatus,
)
from link.modes import PX4_MODES, detect_profile, px4_custom_mode
from quadii.flightlog import FlightLogWriter, LogError
from quadii.flightlog import payloads as pl
from quadii.rotation import quat_from_euler
from quadii.types import AttitudeThrustSetpoint, Quat, Vec3

__all__ = [
    "ImportResult",
    "SourceFormat",
    "TlogRecord",
    "detect_format",
    "import_log",
    "import_tlog",
    "import_ulog",
    "read_tlog",
]

SourceFormat = Literal["tlog", "ulog"]

_ULOG_MAGIC = b"ULog\x01\x12\x35"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_STX_V2 = 0xFD
_STX_V1 = 0xFE
# plausible tlog timestamps: 2000-01-01 .. 2100-01-01, µs since the Unix epoch
_TLOG_US_MIN = 946_684_800 * 1_000_000
_TLOG_US_MAX = 4_102_444_800 * 1_000_000
_STX_RE = re.compile(b"[\xfd\xfe]")
_NAN3: Vec3 = (math.nan, math.nan, math.nan)
_NAN = math.nan

#: Writer queue: throttle the import when this many messages wait (the writer never blocks).
_QUEUE_SIZE = 50_000
_QUEUE_HIGH = 20_000
_QUEUE_LOW = 2_000


@dataclass
class ImportResult:
    """What an import wrote.

    Attributes:
        source: the file imported.
        output: the MCAP written.
        format: ``"tlog"`` or ``"ulog"``.
        counts: topic -> messages written.
        unmapped: message type / ULog topic not mapped to a decoded topic -> count (for a tlog,
            ``"NAME"`` for the vehicle's frames, ``"NAME (from the ground)"`` and
            ``"NAME (from system N)"`` for others' frames; all are still in ``/mavlink/*``).
        notes: one-line remarks (vehicle chosen, time base, corrupt records, ...).
        vehicle: the vehicle's description in the ``quadii`` metadata record.
        first_time_s, last_time_s: log time of the first and last message, s since the Unix epoch.
    """

    source: Path
    output: Path
    format: SourceFormat
    counts: dict[str, int] = field(default_factory=dict)
    unmapped: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    vehicle: str = ""
    first_time_s: float | None = None
    last_time_s: float | None = None

    @property
    def message_count(self) -> int:
        """Messages written, all topics."""
        return sum(self.counts.values())


# ----------------------------------------------------------------------------- format detection


def detect_format(path: str | os.PathLike[str]) -> SourceFormat:
    """``"tlog"`` or ``"ulog"`` from the file's first bytes (the extension only breaks no tie).

    Raises:
        LogError: the file cannot be read, is empty, is already MCAP, or is neither format.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as err:
        raise LogError(f"cannot read {p}: {err.strerror or err}") from err
    if not head:
        raise LogError(f"{p} is empty (0 bytes): expected a MAVLink telemetry log (.tlog) or a PX4 ULog (.ulg)")
    if head.startswith(_ULOG_MAGIC):
        return "ulog"
    if head.startswith(_MCAP_MAGIC):
        raise LogError(f"{p} is already an MCAP log: nothing to import (quadii log info {p})")
    if len(head) >= 10 and _TLOG_US_MIN <= int.from_bytes(head[:8], "big") <= _TLOG_US_MAX \
            and head[8] in (_STX_V1, _STX_V2):
        return "tlog"
    raise LogError(f"{p}: unknown log format (starts with {head[:8].hex()}): expected a MAVLink telemetry log "
                   "(.tlog: 8-byte big-endian µs timestamp + frame) or a PX4 ULog (.ulg: 'ULog' magic)")


def _default_output(src: Path) -> Path:
    return src.with_suffix(".mcap")


# ----------------------------------------------------------------------------- tlog


@dataclass(frozen=True, slots=True)
class TlogRecord:
    """One tlog record: the ground's time (µs since the Unix epoch) and one frame's bytes."""

    time_us: int
    frame: bytes


def _frame_total(data: bytes, at: int) -> int | None:
    """Length of the frame starting at ``at`` from its header, or None if there is no frame start."""
    n = len(data)
    if at >= n:
        return None
    stx = data[at]
    if stx == _STX_V2:
        if at + 3 > n:
            return None
        signed = data[at + 2] & 0x01
        return 10 + data[at + 1] + 2 + (13 if signed else 0)
    if stx == _STX_V1:
        if at + 2 > n:
            return None
        return 6 + data[at + 1] + 2
    return None


def read_tlog(data: bytes, skipped: list[int] | None = None) -> Iterator[TlogRecord]:
    """The records of a tlog's bytes, in file order (frames not CRC-checked here).

    A record whose timestamp is implausible (not 2000-2100) or that does not start a frame is
    skipped by searching for the next plausible ``timestamp + frame start``; the bytes skipped are
    added to ``skipped[0]`` (if given). A record cut short by the end of the file is dropped (and
    counted).
    """
    n = len(data)
    pos = 0
    last_us: int | None = None
    while pos + 9 <= n:
        us = int.from_bytes(data[pos:pos + 8], "big")
        total = _frame_total(data, pos + 8)
        plausible = _TLOG_US_MIN <= us <= _TLOG_US_MAX and (last_us is None or us >= last_us - 60_000_000)
        if total is not None and plausible and pos + 8 + total <= n:
            yield TlogRecord(us, data[pos + 8:pos + 8 + total])
            last_us = us
            pos += 8 + total
            continue
        if total is not None and plausible and pos + 8 + total > n:
            if skipped is not None:
                skipped[0] += n - pos
            return
        # resynchronise: the next frame start 8 bytes after a plausible timestamp
        nxt = pos + 1
        found = None
        while True:
            m = _STX_RE.search(data, nxt + 8)
            if m is None:
                break
            q = m.start() - 8
            us_q = int.from_bytes(data[q:q + 8], "big")
            if _TLOG_US_MIN <= us_q <= _TLOG_US_MAX and (last_us is None or us_q >= last_us - 60_000_000):
                found = q
                break
            nxt = q + 1
        if skipped is not None:
            skipped[0] += (found if found is not None else n) - pos
        if found is None:
            return
        pos = found
    if skipped is not None and pos < n:
        skipped[0] += n - pos


def _tlog_events(records: Iterator[TlogRecord], rejected: list[int]) -> Iterator[tuple[int, Received]]:
    """(time_us, decoded frame) for every record whose frame the codec verifies (CRC, framing).

    The frames are fed to one :class:`MavlinkCodec` back to back (timestamps removed), so it sees
    a clean stream; each event is matched to its record by its bytes. Frames the codec rejects
    are counted in ``rejected[0]``.
    """
    codec = MavlinkCodec(system_id=255, component_id=190)
    pending: deque[TlogRecord] = deque()
    for rec in records:
        pending.append(rec)
        codec.receive_data(rec.frame)
        for rx in codec.events():
            while pending and pending[0].frame != rx.raw:
                pending.popleft()
                rejected[0] += 1
            if pending:
                yield pending.popleft().time_us, rx
    # left over: frames the codec refused, or an unknown id at the very end (it cannot be verified)
    rejected[0] += len(pending)


@dataclass
class _TlogSurvey:
    vehicle_sysid: int | None = None
    ground_sysids: set[int] = field(default_factory=lambda: {255})
    has_attitude_quaternion: bool = False
    frames: int = 0
    autopilot: int | None = None
    vehicle_type: int | None = None


def _survey_tlog(data: bytes, sysid: int | None) -> _TlogSurvey:
    s = _TlogSurvey(vehicle_sysid=sysid)
    counts: dict[int, int] = {}
    first_telemetry: int | None = None
    quaternion_senders: set[int] = set()
    rejected = [0]
    for _, rx in _tlog_events(read_tlog(data), rejected):
        s.frames += 1
        counts[rx.sysid] = counts.get(rx.sysid, 0) + 1
        m = rx.message
        if isinstance(m, AttitudeQuaternion):
            quaternion_senders.add(rx.sysid)
        if isinstance(m, Heartbeat):
            if m.type == MavType.GCS:
                s.ground_sysids.add(rx.sysid)
            elif m.autopilot != MavAutopilot.INVALID and s.vehicle_sysid is None:
                s.vehicle_sysid = rx.sysid
            if rx.sysid == s.vehicle_sysid and m.autopilot != MavAutopilot.INVALID and s.autopilot is None:
                s.autopilot, s.vehicle_type = m.autopilot, m.type
        elif isinstance(m, (LocalPosition, AttitudeQuaternion, Attitude)) and first_telemetry is None:
            first_telemetry = rx.sysid
    if s.vehicle_sysid is None:
        s.vehicle_sysid = first_telemetry if first_telemetry is not None else \
            max(counts, key=lambda k: counts[k]) if counts else None
    s.ground_sysids.discard(s.vehicle_sysid if s.vehicle_sysid is not None else -1)
    s.has_attitude_quaternion = s.vehicle_sysid in quaternion_senders
    return s


class _Sink:
    """The writer plus counting and throttling (the writer's queue never blocks: it drops)."""

    def __init__(self, writer: FlightLogWriter) -> None:
        self.writer = writer
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self._since_check = 0

    def _note(self, topic: str, t_ns: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.first_ns is None or t_ns < self.first_ns:
            self.first_ns = t_ns
        if self.last_ns is None or t_ns > self.last_ns:
            self.last_ns = t_ns
        self._since_check += 1
        if self._since_check >= 1000:
            self._since_check = 0
            self._throttle()

    def _throttle(self) -> None:
        if self.writer.stats.queued < _QUEUE_HIGH:
            return
        while True:
            s = self.writer.stats
            if s.queued < _QUEUE_LOW or s.error is not None:
                return
            time.sleep(0.005)

    def write(self, topic: str, payload: Mapping[str, Any], t_ns: int) -> None:
        if not self.writer.write(topic, payload, log_time_ns=t_ns):
            why = self.writer.stats.error or "queue full"
            raise LogError(f"{self.writer.path}: the writer dropped a message ({why})")
        self._note(topic, t_ns)

    def frame(self, direction: Literal["rx", "tx"], frame: bytes, t_ns: int, *, msg_id: int, sysid: int,
              compid: int, seq: int, vehicle_time_s: float | None) -> None:
        ok = self.writer.write_raw_frame(direction, frame, t_ns / 1e9, msg_id=msg_id, msg_name=message_name(msg_id),
                                         sysid=sysid, compid=compid, seq=seq, vehicle_time_s=vehicle_time_s)
        if not ok:
            why = self.writer.stats.error or "queue full"
            raise LogError(f"{self.writer.path}: the writer dropped a frame ({why})")
        self._note(f"/mavlink/{direction}", t_ns)

    def close(self) -> None:
        s = self.writer.close(timeout_s=120.0)
        if s.error is not None or s.dropped:
            raise LogError(f"writing {self.writer.path} failed: {s.error or f'{s.dropped} message(s) dropped'}")


def _open_writer(dst: Path, overwrite: bool, start_ns: int, quadii: Mapping[str, str]) -> FlightLogWriter:
    if dst.exists() and not overwrite:
        raise LogError(f"{dst} exists: refusing to overwrite it (choose another -o, or --force)")
    return FlightLogWriter(dst, metadata={"quadii": dict(quadii)}, queue_size=_QUEUE_SIZE,
                           clock=lambda: start_ns, stats_interval_s=None, fsync_interval_s=None,
                           overwrite=overwrite)


def _autopilot_name(autopilot: int | None) -> str:
    if autopilot is None:
        return "unknown autopilot"
    try:
        return {"PX4": "PX4", "ARDUPILOTMEGA": "ArduPilot"}.get(MavAutopilot(autopilot).name,
                                                                 MavAutopilot(autopilot).name)
    except ValueError:
        return f"autopilot {autopilot}"


def _heartbeat_payload(m: Heartbeat, sysid: int, compid: int) -> dict[str, Any]:
    profile = detect_profile(m)
    return pl.heartbeat(m, sysid, compid, profile.mode_name(m) if profile is not None else "")


class _TlogMapper:
    """Pass 2 of a tlog import: frames -> topics (same payloads as the flight recorder)."""

    def __init__(self, sink: _Sink, survey: _TlogSurvey) -> None:
        self.sink = sink
        self.survey = survey
        self.unmapped: dict[str, int] = {}
        self._attitude: Quat | None = None
        self._d_hat: Vec3 | None = None
        self._eta_hat: Vec3 | None = None

    def _skip(self, key: str) -> None:
        self.unmapped[key] = self.unmapped.get(key, 0) + 1

    def frame(self, time_us: int, rx: Received) -> None:
        t_ns = time_us * 1000
        m = rx.message
        vt = getattr(m, "t", None)
        vehicle = rx.sysid == self.survey.vehicle_sysid
        ground = rx.sysid in self.survey.ground_sysids
        self.sink.frame("tx" if ground else "rx", rx.raw, t_ns, msg_id=rx.msg_id, sysid=rx.sysid, compid=rx.compid,
                        seq=rx.seq, vehicle_time_s=float(vt) if isinstance(vt, float) else None)
        name = message_name(rx.msg_id)
        if ground:
            if isinstance(m, SetAttitudeTarget):
                self._setpoint(m, t_ns)
            else:
                self._skip(f"{name} (from the ground)")
            return
        if not vehicle:
            self._skip(f"{name} (from system {rx.sysid})")
            return
        if not self._vehicle(m, rx, t_ns):
            self._skip(name)

    def _setpoint(self, m: SetAttitudeTarget, t_ns: int) -> None:
        payload = pl.setpoint(AttitudeThrustSetpoint(t=m.t, attitude=m.attitude, body_rates=m.body_rates,
                                                     thrust=m.thrust, collective=_NAN), m.type_mask)
        payload["collective_rad2ps2"] = None  # not on the wire
        self.sink.write("/ground/setpoint", payload, t_ns)

    def _vehicle(self, m: Message, rx: Received, t_ns: int) -> bool:
        w = self.sink.write
        if isinstance(m, LocalPosition):
            w("/vehicle/local_position", pl.local_position(m.t, m.position, m.velocity), t_ns)
            w("/vehicle/pose", pl.pose_in_frame(t_ns, m.position, self._attitude or (1.0, 0.0, 0.0, 0.0)), t_ns)
        elif isinstance(m, AttitudeQuaternion):
            self._attitude = m.attitude
            w("/vehicle/attitude", pl.attitude(m.t, m.attitude, m.body_rates), t_ns)
        elif isinstance(m, Attitude):
            if self.survey.has_attitude_quaternion:
                return False  # ATTITUDE_QUATERNION is the attitude topic's source
            q = quat_from_euler(m.roll, m.pitch, m.yaw)
            self._attitude = q
            w("/vehicle/attitude", pl.attitude(m.t, q, m.body_rates), t_ns)
        elif isinstance(m, Heartbeat):
            if m.autopilot == MavAutopilot.INVALID:
                return False  # a camera, gimbal, radio... of the vehicle
            w("/vehicle/heartbeat", _heartbeat_payload(m, rx.sysid, rx.compid), t_ns)
        elif isinstance(m, StatusText):
            w("/vehicle/statustext", pl.statustext(m, rx.sysid, rx.compid), t_ns)
        elif isinstance(m, SysStatus):
            w("/vehicle/sys_status", pl.sys_status(m), t_ns)
        elif isinstance(m, ExtendedSysState):
            w("/vehicle/extended_sys_state", pl.extended_sys_state(m), t_ns)
        elif isinstance(m, AttitudeTarget):
            w("/vehicle/attitude_target", pl.attitude_target(m.t, m.attitude, m.body_rates, m.thrust, m.type_mask),
              t_ns)
        elif isinstance(m, (DisturbanceEstimate, AdaptiveBoundEstimate)):
            if isinstance(m, DisturbanceEstimate):
                self._d_hat = m.d_hat
            else:
                self._eta_hat = m.eta_hat
            w("/vehicle/onboard_estimates", pl.onboard_estimates(m.t, self._d_hat, self._eta_hat), t_ns)
        else:
            return False
        return True


def import_tlog(src: str | os.PathLike[str], dst: str | os.PathLike[str] | None = None, *,
                overwrite: bool = False, sysid: int | None = None) -> ImportResult:
    """Import a MAVLink telemetry log (QGroundControl / MAVProxy ``.tlog``) into a quadii MCAP log.

    Args:
        src: the ``.tlog``.
        dst: the ``.mcap`` to write (default: ``src`` with the suffix ``.mcap``).
        overwrite: replace ``dst`` if it exists.
        sysid: the vehicle's system id (default: the first autopilot HEARTBEAT's sender).

    Raises:
        LogError: ``src`` cannot be read, is empty or has no MAVLink frame; ``dst`` exists
            (without ``overwrite``) or cannot be written.
    """
    src_p = Path(src)
    dst_p = Path(dst) if dst is not None else _default_output(src_p)
    try:
        data = src_p.read_bytes()
    except OSError as err:
        raise LogError(f"cannot read {src_p}: {err.strerror or err}") from err
    if not data:
        raise LogError(f"{src_p} is empty (0 bytes): expected a MAVLink telemetry log")
    survey = _survey_tlog(data, sysid)
    if survey.frames == 0:
        raise LogError(f"{src_p}: no valid MAVLink frame found: expected a MAVLink telemetry log "
                       "(8-byte big-endian µs timestamp + frame, repeated)")
    first = next(read_tlog(data))
    vehicle = (f"{_autopilot_name(survey.autopilot)} system {survey.vehicle_sysid}"
               if survey.vehicle_sysid is not None else "unknown vehicle")
    quadii_md = {
        "vehicle": vehicle, "controller_law": "unknown (imported)", "source_format": "tlog",
        "source_file": str(src_p), "log_time_clock": "the tlog's timestamps: the logging ground station's wall "
                                                     "clock, ns since the Unix epoch",
        "command_line": f"quadii log import {src_p}",
    }
    writer = _open_writer(dst_p, overwrite, first.time_us * 1000, quadii_md)
    sink = _Sink(writer)
    mapper = _TlogMapper(sink, survey)
    skipped, rejected = [0], [0]
    try:
        for time_us, rx in _tlog_events(read_tlog(data, skipped), rejected):
            mapper.frame(time_us, rx)
    except BaseException:
        writer.close()
        raise
    notes = [f"vehicle: system {survey.vehicle_sysid} ({vehicle}); ground station system(s) "
             f"{', '.join(str(s) for s in sorted(survey.ground_sysids))}"]
    if not survey.has_attitude_quaternion:
        notes.append("no ATTITUDE_QUATERNION in the log: /vehicle/attitude is from ATTITUDE (Euler angles)")
    if "/ground/setpoint" in sink.counts:
        notes.append("/ground/setpoint from SET_ATTITUDE_TARGET: collective_rad2ps2 is not on the wire (null)")
    if skipped[0] or rejected[0]:
        notes.append(f"corrupt data skipped: {skipped[0]} byte(s) outside records, {rejected[0]} frame(s) "
                     "that failed the MAVLink checks")
        if rejected[0]:
            mapper.unmapped["(frames failing the CRC or framing checks)"] = rejected[0]
    result = ImportResult(source=src_p, output=dst_p, format="tlog", counts=dict(sink.counts),
                          unmapped=dict(sorted(mapper.unmapped.items(), key=lambda kv: (-kv[1], kv[0]))),
                          notes=notes, vehicle=vehicle)
    _finish(sink, result)
    return result


def _finish(sink: _Sink, result: ImportResult) -> None:
    result.first_time_s = None if sink.first_ns is None else sink.first_ns / 1e9
    result.last_time_s = None if sink.last_ns is None else sink.last_ns / 1e9
    sink.writer.add_metadata("import", {
        "source": str(result.source), "format": result.format, "vehicle": result.vehicle,
        "mapped": json.dumps(result.counts, sort_keys=True), "unmapped": json.dumps(result.unmapped),
        "notes": json.dumps(result.notes), "imported_by": "quadii log import",
    })
    sink.close()


# ----------------------------------------------------------------------------- ULog

#: PX4 vehicle_status.nav_state -> the PX4 mode name of :data:`link.modes.PX4_MODES` (or a name
#: of its own where PX4_MODES has none).
PX4_NAV_STATES: dict[int, str] = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO.MISSION", 4: "AUTO.LOITER", 5: "AUTO.RTL",
    10: "ACRO", 12: "AUTO.LAND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STABILIZED",
    17: "AUTO.TAKEOFF", 18: "AUTO.LAND", 19: "AUTO.FOLLOW_TARGET", 20: "AUTO.PRECLAND", 21: "ORBIT",
    22: "AUTO.VTOL_TAKEOFF",
}
_PX4_ARMED = 2  # vehicle_status.arming_state ARMING_STATE_ARMED (old and new PX4)
_PX4_VEHICLE_TYPE = {1: int(MavType.QUADROTOR), 2: 1, 3: 10}  # rotary wing, fixed wing, rover -> MAV_TYPE
_HEARTBEAT_PERIOD_US = 1_000_000


@dataclass(frozen=True, slots=True)
class _Event:
    t_us: int
    order: int
    topic: str
    payload: dict[str, Any]
    frame: Message | None = None


def _field(data: Mapping[str, Any], *names: str) -> Any | None:
    for n in names:
        if n in data:
            return data[n]
    return None


def _vec(data: Mapping[str, Any], names: Sequence[str]) -> list[list[float]] | None:
    """Rows ``[data[n0][i], data[n1][i], ...]`` of the named columns (None if one is missing)."""
    cols = [data.get(name) for name in names]
    if any(c is None for c in cols):
        return None
    return [[float(v) for v in row] for row in zip(*(c.tolist() for c in cols if c is not None), strict=True)]


def _held(times: Any, values: list[list[float]] | None, at: Any) -> list[list[float]] | None:
    """``values`` sampled at ``times`` (µs), held from the latest sample at or before each ``at``."""
    if values is None or not len(values):
        return None
    idx = np.searchsorted(np.asarray(times), np.asarray(at), side="right") - 1
    return [values[i] if i >= 0 else [_NAN] * len(values[0]) for i in idx.tolist()]


def _finite_or_zero(v: Vec3) -> Vec3:
    return (v[0] if math.isfinite(v[0]) else 0.0, v[1] if math.isfinite(v[1]) else 0.0,
            v[2] if math.isfinite(v[2]) else 0.0)


def _utc_offset_us(datasets: Mapping[tuple[str, int], Any]) -> tuple[int, str]:
    for name in ("vehicle_gps_position", "sensor_gps"):
        d = datasets.get((name, 0))
        if d is None or "time_utc_usec" not in d.data:
            continue
        utc = d.data["time_utc_usec"].tolist()
        ts = d.data["timestamp"].tolist()
        for u, t in zip(utc, ts, strict=True):
            if u > _TLOG_US_MIN:
                return int(u) - int(t), f"UTC from {name}.time_utc_usec"
    return 0, "vehicle boot time (no GPS UTC time in the log): log times start at 1970-01-01"


def _severity(level: int) -> int:
    if ord("0") <= level <= ord("7"):
        return level - ord("0")
    return max(0, min(7, level))


class _UlogMapper:
    def __init__(self, datasets: Mapping[tuple[str, int], Any]) -> None:
        self.ds = datasets
        self.events: list[list[_Event]] = []
        self.used: set[tuple[str, int]] = set()
        self.notes: list[str] = []

    def _get(self, name: str) -> Any | None:
        d = self.ds.get((name, 0))
        if d is not None:
            self.used.add((name, 0))
        return d

    def local_position(self) -> None:
        d = self._get("vehicle_local_position")
        if d is None:
            return
        t = d.data["timestamp"].tolist()
        pos = _vec(d.data, ("x", "y", "z"))
        vel = _vec(d.data, ("vx", "vy", "vz"))
        if pos is None:
            self.notes.append("vehicle_local_position has no x, y, z: not mapped")
            return
        out = []
        for i, ti in enumerate(t):
            p = ned_to_enu((pos[i][0], pos[i][1], pos[i][2]))
            v = ned_to_enu((vel[i][0], vel[i][1], vel[i][2])) if vel is not None else _NAN3
            ts = ti / 1e6
            out.append(_Event(ti, 0, "/vehicle/local_position", pl.local_position(ts, p, v),
                              LocalPosition(ts, p, v)))
        self.events.append(out)

    def attitude(self) -> None:
        d = self._get("vehicle_attitude")
        if d is None:
            return
        t = d.data["timestamp"].tolist()
        q = _vec(d.data, ("q[0]", "q[1]", "q[2]", "q[3]"))
        if q is None:
            self.notes.append("vehicle_attitude has no q[4]: not mapped")
            return
        rates = _vec(d.data, ("rollspeed", "pitchspeed", "yawspeed"))
        if rates is None:
            av = self._get("vehicle_angular_velocity")
            if av is not None:
                rates = _held(av.data["timestamp"], _vec(av.data, ("xyz[0]", "xyz[1]", "xyz[2]")),
                              d.data["timestamp"])
        if rates is None:
            self.notes.append("no body rates (vehicle_angular_velocity) in the log: body_rates_radps is null")
        out = []
        for i, ti in enumerate(t):
            qa = quat_ned_frd_to_enu_flu((q[i][0], q[i][1], q[i][2], q[i][3]))
            r = frd_to_flu((rates[i][0], rates[i][1], rates[i][2])) if rates is not None else _NAN3
            ts = ti / 1e6
            out.append(_Event(ti, 1, "/vehicle/attitude", pl.attitude(ts, qa, r),
                              AttitudeQuaternion(ts, qa, _finite_or_zero(r))))
        self.events.append(out)

    def attitude_setpoint(self) -> None:
        d = self._get("vehicle_attitude_setpoint")
        if d is None:
            return
        t = d.data["timestamp"].tolist()
        q = _vec(d.data, ("q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]"))
        euler = None if q is not None else _vec(d.data, ("roll_body", "pitch_body", "yaw_body"))
        if q is None and euler is None:
            self.notes.append("vehicle_attitude_setpoint has neither q_d nor roll/pitch/yaw_body: not mapped")
            return
        thrust_body = _vec(d.data, ("thrust_body[0]", "thrust_body[1]", "thrust_body[2]"))
        thrust_col = _field(d.data, "thrust")
        thrust = ([math.sqrt(a * a + b * b + c * c) for a, b, c in thrust_body] if thrust_body is not None
                  else [float(x) for x in thrust_col.tolist()] if thrust_col is not None else [_NAN] * len(t))
        rs = self._get("vehicle_rates_setpoint")
        rates = None
        if rs is not None:
            rates = _held(rs.data["timestamp"], _vec(rs.data, ("roll", "pitch", "yaw")), d.data["timestamp"])
        out = []
        for i, ti in enumerate(t):
            if q is not None:
                qa = quat_ned_frd_to_enu_flu((q[i][0], q[i][1], q[i][2], q[i][3]))
            else:
                assert euler is not None
                qa = quat_from_euler(*euler_ned_frd_to_enu_flu(euler[i][0], euler[i][1], euler[i][2]))
            r = frd_to_flu((rates[i][0], rates[i][1], rates[i][2])) if rates is not None else _NAN3
            ts = ti / 1e6
            frame = AttitudeTarget(ts, qa, _finite_or_zero(r), thrust[i] if math.isfinite(thrust[i]) else 0.0,
                                   type_mask=0 if rates is not None else 7)
            payload = pl.attitude_target(ts, qa, r, thrust[i], frame.type_mask)
            out.append(_Event(ti, 2, "/vehicle/attitude_target", payload, frame))
        self.events.append(out)

    def status(self, end_us: int) -> None:
        d = self._get("vehicle_status")
        if d is None:
            return
        t = d.data["timestamp"].tolist()
        arming = _field(d.data, "arming_state")
        nav = _field(d.data, "nav_state")
        vtype = _field(d.data, "vehicle_type")
        if arming is None or nav is None:
            self.notes.append("vehicle_status has no arming_state/nav_state: not mapped")
            return
        arming_l, nav_l = arming.tolist(), nav.tolist()
        vtype_l = vtype.tolist() if vtype is not None else [1] * len(t)
        out = []

        def beat(at_us: int, i: int) -> None:
            armed = int(arming_l[i]) == _PX4_ARMED
            mode = PX4_NAV_STATES.get(int(nav_l[i]), f"NAV_STATE_{int(nav_l[i])}")
            main_sub = PX4_MODES.get(mode)
            custom = px4_custom_mode(*main_sub) if main_sub is not None else 0
            base = int(MavModeFlag.CUSTOM_MODE_ENABLED) | (int(MavModeFlag.SAFETY_ARMED) if armed else 0)
            hb = Heartbeat(type=_PX4_VEHICLE_TYPE.get(int(vtype_l[i]), int(MavType.QUADROTOR)),
                           autopilot=int(MavAutopilot.PX4), base_mode=base, custom_mode=custom,
                           system_status=int(MavState.ACTIVE if armed else MavState.STANDBY))
            payload = pl.heartbeat(hb, 1, 1, mode)
            out.append(_Event(at_us, 3, "/vehicle/heartbeat", payload, hb))

        for i, ti in enumerate(t):
            beat(ti, i)
            nxt = t[i + 1] if i + 1 < len(t) else end_us + 1
            at = ti + _HEARTBEAT_PERIOD_US
            while at < nxt and at <= end_us:
                beat(at, i)
                at += _HEARTBEAT_PERIOD_US
        self.events.append(out)

    def text(self, logged: Sequence[Any]) -> None:
        out = []
        for msg in logged:
            sev = _severity(int(msg.log_level))
            text = str(msg.message)
            payload = pl.statustext(StatusText(sev, text), 1, 1)
            short = text.encode("utf-8")[:50].decode("utf-8", "ignore")
            out.append(_Event(int(msg.timestamp), 4, "/vehicle/statustext", payload, StatusText(sev, short)))
        if out:
            self.events.append(out)


def import_ulog(src: str | os.PathLike[str], dst: str | os.PathLike[str] | None = None, *,
                overwrite: bool = False, frames: bool = True) -> ImportResult:
    """Import a PX4 ULog (``.ulg``) into a quadii MCAP log (see the module docstring for the mapping).

    Args:
        src: the ``.ulg``.
        dst: the ``.mcap`` to write (default: ``src`` with the suffix ``.mcap``).
        overwrite: replace ``dst`` if it exists.
        frames: also write MAVLink frames synthesized from the mapped samples to ``/mavlink/rx``
            (for ``replay --serve``).

    Raises:
        LogError: ``src`` cannot be read or parsed as ULog; pyulog is missing; ``dst`` exists
            (without ``overwrite``) or cannot be written.
    """
    src_p = Path(src)
    dst_p = Path(dst) if dst is not None else _default_output(src_p)
    try:
        from pyulog import ULog
    except ImportError as err:
        raise LogError(f"importing {src_p} needs pyulog (pip install pyulog): {err}") from err
    if not src_p.is_file():
        raise LogError(f"cannot read {src_p}: no such file")
    if src_p.stat().st_size == 0:
        raise LogError(f"{src_p} is empty (0 bytes): expected a PX4 ULog")
    try:
        ulog = ULog(str(src_p))
    except Exception as err:  # pyulog raises many kinds on a bad file
        raise LogError(f"{src_p}: cannot parse as a PX4 ULog ({type(err).__name__}: {err})") from err
    datasets = {(d.name, int(d.multi_id)): d for d in ulog.data_list}
    offset_us, time_base = _utc_offset_us(datasets)
    all_ts = [int(d.data["timestamp"][-1]) for d in ulog.data_list if len(d.data.get("timestamp", ()))]
    end_us = max([*all_ts, int(ulog.last_timestamp)]) if all_ts else int(ulog.last_timestamp)

    mapper = _UlogMapper(datasets)
    mapper.local_position()
    mapper.attitude()
    mapper.attitude_setpoint()
    mapper.status(end_us)
    logged = list(ulog.logged_messages)
    for tagged in getattr(ulog, "logged_messages_tagged", {}).values():
        logged.extend(tagged)
    mapper.text(logged)
    for stream in mapper.events:
        stream.sort(key=lambda e: e.t_us)
    if not mapper.events:
        raise LogError(f"{src_p}: none of vehicle_local_position, vehicle_attitude, vehicle_attitude_setpoint, "
                       "vehicle_status or text messages in this ULog: nothing to import")

    info = ulog.msg_info_dict
    vehicle = " ".join(str(info[k]) for k in ("sys_name", "ver_hw") if k in info) or "PX4"
    start_us = min(int(ev[0].t_us) for ev in mapper.events if ev)
    quadii_md = {
        "vehicle": vehicle, "controller_law": "unknown (imported from a PX4 ULog)", "source_format": "ulog",
        "source_file": str(src_p), "log_time_clock": f"ns since the Unix epoch: {time_base}",
        "payload_time": "t_s: the ULog timestamp (vehicle time since boot), s",
        "command_line": f"quadii log import {src_p}",
    }
    writer = _open_writer(dst_p, overwrite, (start_us + offset_us) * 1000, quadii_md)
    sink = _Sink(writer)
    codec = MavlinkCodec(system_id=1, component_id=1)
    attitude: Quat | None = None
    try:
        for ev in heapq.merge(*mapper.events, key=lambda e: (e.t_us, e.order)):
            t_ns = (ev.t_us + offset_us) * 1000
            sink.write(ev.topic, ev.payload, t_ns)
            if ev.topic == "/vehicle/attitude":
                q = ev.payload["q_wxyz"]
                attitude = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
            elif ev.topic == "/vehicle/local_position":
                sink.write("/vehicle/pose", pl.pose_in_frame(t_ns, ev.payload["position_m"],
                                                             attitude or (1.0, 0.0, 0.0, 0.0)), t_ns)
            if frames and ev.frame is not None:
                _synth_frame(sink, codec, ev.frame, t_ns)
    except BaseException:
        writer.close()
        raise

    unmapped: dict[str, int] = {}
    for (name, multi), d in datasets.items():
        if (name, multi) in mapper.used:
            continue
        key = name if multi == 0 else f"{name}[{multi}]"
        unmapped[key] = len(d.data["timestamp"]) if "timestamp" in d.data else 0
    notes = [f"log time: {time_base}", *mapper.notes]
    if frames:
        notes.append("/mavlink/rx holds MAVLink frames synthesized from the mapped samples (not in the ULog)")
    if "/vehicle/attitude_target" in sink.counts:
        notes.append("vehicle_attitude_setpoint -> /vehicle/attitude_target (PX4's attitude setpoint; a ULog has "
                     "no ground setpoint)")
    if "/vehicle/heartbeat" in sink.counts:
        notes.append("/vehicle/heartbeat is derived from vehicle_status (at each change, at least once a second)")
    dropouts = list(getattr(ulog, "dropouts", []))
    if dropouts:
        notes.append(f"the ULog has {len(dropouts)} dropout(s), {sum(int(x.duration) for x in dropouts)} ms in total")
    result = ImportResult(source=src_p, output=dst_p, format="ulog", counts=dict(sink.counts),
                          unmapped=dict(sorted(unmapped.items(), key=lambda kv: (-kv[1], kv[0]))), notes=notes,
                          vehicle=vehicle)
    _finish(sink, result)
    return result


def _synth_frame(sink: _Sink, codec: MavlinkCodec, message: Message, t_ns: int) -> None:
    seq = codec.next_sequence
    frame = codec.encode(message)
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    vt = getattr(message, "t", None)
    sink.frame("rx", frame, t_ns, msg_id=msg_id, sysid=codec.system_id, compid=codec.component_id, seq=seq,
               vehicle_time_s=float(vt) if isinstance(vt, float) else None)


# ----------------------------------------------------------------------------- either


def import_log(src: str | os.PathLike[str], dst: str | os.PathLike[str] | None = None, *,
               fmt: SourceFormat | None = None, overwrite: bool = False, sysid: int | None = None,
               progress: Callable[[str], None] | None = None) -> ImportResult:
    """Import a ``.tlog`` or ``.ulg`` (``fmt``, default: detected from the content).

    Raises:
        LogError: an unknown format, an unreadable or empty file, an existing output (see
            :func:`import_tlog`, :func:`import_ulog`).
    """
    kind = fmt or detect_format(src)
    if progress is not None:
        progress(f"importing {src} as {'a MAVLink telemetry log' if kind == 'tlog' else 'a PX4 ULog'}")
    if kind == "tlog":
        return import_tlog(src, dst, overwrite=overwrite, sysid=sysid)
    if sysid is not None:
        raise LogError(f"--sysid applies to tlogs only ({src} is a ULog)")
    return import_ulog(src, dst, overwrite=overwrite)
