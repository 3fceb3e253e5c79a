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

import math
import os
import re
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from link.codec import MavlinkCodec, message_name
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
    MavType,
    Message,
    Received,
    SetAttitudeTarget,
    StatusText,
    SysStatus,
)
from link.modes import detect_profile
from quadii.flightlog import LogError
from quadii.flightlog import payloads as pl
from quadii.rotation import quat_from_euler
from quadii.tools.import_sink import (
    ImportResult,
    ImportSink,
    SourceFormat,
    default_output,
    finish_import,
    open_writer,
)
from quadii.tools.ulog_import import import_ulog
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


_ULOG_MAGIC = b"ULog\x01\x12\x35"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_STX_V2 = 0xFD
_STX_V1 = 0xFE
# plausible tlog timestamps: 2000-01-01 .. 2100-01-01, µs since the Unix epoch
_TLOG_US_MIN = 946_684_800 * 1_000_000
_TLOG_US_MAX = 4_102_444_800 * 1_000_000
_STX_RE = re.compile(b"[\xfd\xfe]")
_NAN = math.nan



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

    def __init__(self, sink: ImportSink, survey: _TlogSurvey) -> None:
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


#: the largest telemetry log imported, bytes (read whole)
TLOG_MAX_BYTES = 1 << 30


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
    dst_p = Path(dst) if dst is not None else default_output(src_p)
    try:
        with src_p.open("rb") as f:
            # bounded: a path like /dev/zero must not read forever (a tlog is read whole)
            data = f.read(TLOG_MAX_BYTES + 1)
    except OSError as err:
        raise LogError(f"cannot read {src_p}: {err.strerror or err}") from err
    if len(data) > TLOG_MAX_BYTES:
        raise LogError(f"{src_p} is larger than {TLOG_MAX_BYTES >> 30} GiB: expected a MAVLink telemetry log "
                       "of one flight")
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
    writer = open_writer(dst_p, overwrite, first.time_us * 1000, quadii_md)
    sink = ImportSink(writer)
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
    finish_import(sink, result)
    return result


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
