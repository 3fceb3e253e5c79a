"""Import a PX4 ULog (``.ulg``) into a quadii flight log: see :mod:`quadii.tools.log_import`
for the mapping (``quadii log import`` takes either format)."""

from __future__ import annotations

import heapq
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from link.codec import MavlinkCodec
from link.frames import euler_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu, quat_ned_frd_to_enu_flu
from link.messages import (
    AttitudeQuaternion,
    AttitudeTarget,
    Heartbeat,
    LocalPosition,
    MavAutopilot,
    MavModeFlag,
    MavState,
    MavType,
    Message,
    StatusText,
)
from link.modes import PX4_MODES, px4_custom_mode
from quadii.flightlog import LogError
from quadii.flightlog import payloads as pl
from quadii.rotation import quat_from_euler
from quadii.tools.import_sink import ImportResult, ImportSink, default_output, finish_import, open_writer, synth_frame
from quadii.types import Quat, Vec3

__all__ = ["PX4_NAV_STATES", "import_ulog"]

_NAN3: Vec3 = (math.nan, math.nan, math.nan)
_NAN = math.nan
# a plausible UTC time: after 2000-01-01, µs since the Unix epoch
_UTC_US_MIN = 946_684_800 * 1_000_000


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
            if u > _UTC_US_MIN:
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
    dst_p = Path(dst) if dst is not None else default_output(src_p)
    ulog = _read_ulog(src_p)
    datasets = {(d.name, int(d.multi_id)): d for d in ulog.data_list}
    offset_us, time_base = _utc_offset_us(datasets)
    all_ts = [int(d.data["timestamp"][-1]) for d in ulog.data_list if len(d.data.get("timestamp", ()))]
    end_us = max([*all_ts, int(ulog.last_timestamp)]) if all_ts else int(ulog.last_timestamp)
    mapper = _map_ulog(ulog, datasets, end_us)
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
    writer = open_writer(dst_p, overwrite, (start_us + offset_us) * 1000, quadii_md)
    sink = ImportSink(writer)
    try:
        _write_events(sink, mapper, offset_us, frames)
    except BaseException:
        writer.close()
        raise

    unmapped: dict[str, int] = {}
    for (name, multi), d in datasets.items():
        if (name, multi) in mapper.used:
            continue
        key = name if multi == 0 else f"{name}[{multi}]"
        unmapped[key] = len(d.data["timestamp"]) if "timestamp" in d.data else 0
    result = ImportResult(source=src_p, output=dst_p, format="ulog", counts=dict(sink.counts),
                          unmapped=dict(sorted(unmapped.items(), key=lambda kv: (-kv[1], kv[0]))),
                          notes=_notes(ulog, mapper, sink, time_base, frames), vehicle=vehicle)
    finish_import(sink, result)
    return result


def _read_ulog(src_p: Path) -> Any:
    """The parsed ULog (pyulog's ``ULog``); LogError naming the file if it cannot be."""
    try:
        from pyulog import ULog
    except ImportError as err:
        raise LogError(f"importing {src_p} needs pyulog (pip install pyulog): {err}") from err
    if not src_p.is_file():
        raise LogError(f"cannot read {src_p}: no such file")
    if src_p.stat().st_size == 0:
        raise LogError(f"{src_p} is empty (0 bytes): expected a PX4 ULog")
    try:
        return ULog(str(src_p))
    except Exception as err:  # pyulog raises many kinds on a bad file
        raise LogError(f"{src_p}: cannot parse as a PX4 ULog ({type(err).__name__}: {err})") from err


def _map_ulog(ulog: Any, datasets: Mapping[tuple[str, int], Any], end_us: int) -> _UlogMapper:
    """Every mapped ULog topic as time-sorted event streams."""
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
    return mapper


def _write_events(sink: ImportSink, mapper: _UlogMapper, offset_us: int, frames: bool) -> None:
    """The events of every stream in time order, the derived pose, and the synthesized frames."""
    codec = MavlinkCodec(system_id=1, component_id=1)
    attitude: Quat | None = None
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
            synth_frame(sink, codec, ev.frame, t_ns)


def _notes(ulog: Any, mapper: _UlogMapper, sink: ImportSink, time_base: str, frames: bool) -> list[str]:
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
    return notes
