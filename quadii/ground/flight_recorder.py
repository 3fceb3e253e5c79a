"""The flight log of ``quadii fly``: what the runner sees, into :class:`FlightLogWriter` topics.

Implements :class:`quadii.ground.runner.Recorder`. Decoded telemetry goes to the
``/vehicle/*`` topics, the ground's reference, setpoint and controller internals to
``/ground/*`` (one of each per control step), phases and failsafes as events, and
every raw MAVLink frame in both directions to ``/mavlink/rx`` and ``/mavlink/tx``
with its Unix receive/send time. Nothing here blocks: the writer queues and drops.

Log faults never stop a flight: before it starts, :func:`check_log_path` refuses a log
path that cannot be written (a directory, a missing explicit directory, no permission,
too little free space); in flight, a write error (a full disk) stops the log, is shown
once as an ``error`` event and counted, and what was written before stays readable.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import shutil
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from link.codec import message_id_of
from link.messages import (
    AdaptiveBoundEstimate,
    AttitudeQuaternion,
    AttitudeTarget,
    DisturbanceEstimate,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    Message,
    Received,
    StatusText,
    SysStatus,
)
from quadii.control.gains import ControllerConfig, dump_controller_config
from quadii.flightlog import FlightLogWriter, LogError, default_log_path, flight_metadata
from quadii.flightlog import payloads as pl
from quadii.flightlog.topics import DERIVED_FIELDS, DERIVED_TOPICS
from quadii.flightlog.trail import Trail
from quadii.flightlog.writer import Opener
from quadii.ground.flight import FlightDirector, FlightEvent
from quadii.model.params import VehicleParams, dump_vehicle

#: Flight logs go to ./logs (relative to where quadii runs) unless --log says otherwise.
LOG_DIR = Path("logs")

#: What a flight log holds (``quadii fly --log-content``), and what each choice leaves out:
#:
#: * ``full``: every topic of the catalogue (the default);
#: * ``compact``: without what can be derived again or is only the ground's own traffic: the
#:   Foxglove topics (``/vehicle/pose``, ``/vehicle/tf``, ``/vehicle/path``,
#:   ``/ground/reference_pose``), the ``euler_rad`` fields (Euler angles of ``q_wxyz``;
#:   ``quadii plot`` computes them), the frames the ground sent (``/mavlink/tx``;
#:   ``/ground/setpoint`` holds what they carried) and the MCAP message indexes, and the
#:   diagnostic topics (:data:`DIAGNOSTIC_TOPICS`) at most at :data:`DIAGNOSTIC_HZ`;
#:   ``quadii replay`` (it needs none of these) and ``replay --serve`` work as on a full log,
#:   ``quadii plot`` draws every figure;
#: * ``minimal``: ``compact`` without the frames received (``/mavlink/rx``) too: ``replay
#:   --serve`` cannot play it (it says so), everything else works.
LOG_CONTENTS: dict[str, tuple[str, ...]] = {
    "full": (),
    "compact": (*DERIVED_TOPICS, *DERIVED_FIELDS, "/mavlink/tx", "message indexes", "diagnostics above 10 Hz"),
    "minimal": (*DERIVED_TOPICS, *DERIVED_FIELDS, "/mavlink/tx", "/mavlink/rx", "message indexes",
                "diagnostics above 10 Hz"),
}
#: Topics a compact log keeps at a lower rate: the law's internals (the m/b estimate, u; written
#: at every law change too) and the vehicle's echo of the setpoint and onboard estimates. Replay
#: does not read them (``replay --check-internals`` compares the steps that are logged).
DIAGNOSTIC_TOPICS = ("/ground/controller", "/vehicle/attitude_target", "/vehicle/onboard_estimates")
#: Their rate in a compact log, Hz of vehicle time.
DIAGNOSTIC_HZ = 10.0


def _ns() -> int:
    return time.time_ns()


class FlightRecorder:
    """Writes one flight's log (see the module docstring); ``content``: one of :data:`LOG_CONTENTS`."""

    def __init__(self, writer: FlightLogWriter, director: FlightDirector, content: str = "full") -> None:
        if content not in LOG_CONTENTS:
            raise ValueError(f"log content {content!r}: expected one of {', '.join(LOG_CONTENTS)}")
        self.writer = writer
        self.director = director
        self.content = content
        left_out = set(LOG_CONTENTS[content])
        # what this log holds, decided once (the hooks run for every frame)
        self._pose = "/vehicle/pose" not in left_out     # with /vehicle/tf and /vehicle/path
        self._trail = Trail()
        #: also called with every decoded message written (``quadii fly --live``), or None
        self.live: Callable[[str, Mapping[str, Any]], None] | None = None
        self._reference_pose = "/ground/reference_pose" not in left_out
        self._euler = "euler_rad" not in left_out
        self._rx = "/mavlink/rx" not in left_out
        self._tx = "/mavlink/tx" not in left_out
        #: vehicle time between two messages of a diagnostic topic, s (0: every one)
        self._diag_period = 1.0 / DIAGNOSTIC_HZ if "diagnostics above 10 Hz" in left_out else 0.0
        #: diagnostic topic -> vehicle time of its next message, s
        self._diag_next: dict[str, float] = {}
        self._logged_law = ""
        self._d_hat: tuple[float, float, float] | None = None
        self._eta_hat: tuple[float, float, float] | None = None
        self._next_link_ns = 0
        self._last_phase = ""
        #: vehicle time of the last control step logged, s (a duplicated sample runs none)
        self._last_step_t = -float("inf")
        #: extra numeric counters for /ground/link (signing rejections, foreign frames), or None
        self.link_counters: Callable[[], Mapping[str, int]] | None = None
        self._more_link_counters: list[Callable[[], Mapping[str, int]]] = []
        #: set from the writer thread (FlightLogWriter's on_error), shown once from the runner's
        self.write_error: str | None = None
        self._write_error_shown = False

    def _write(self, topic: str, payload: Mapping[str, Any]) -> None:
        """A decoded message into the log, and to the live stream when there is one."""
        self.writer.write(topic, payload)
        if self.live is not None:
            self.live(topic, payload)

    def add_link_counters(self, source: Callable[[], Mapping[str, int]]) -> None:
        """More numeric counters for every ``/ground/link`` message (the runner's codec
        counters: frames of other systems dropped), besides :attr:`link_counters`."""
        self._more_link_counters.append(source)

    def on_write_error(self, text: str) -> None:
        """The writer's ``on_error`` (writer thread): only a note; the runner's thread shows it."""
        self.write_error = text

    @property
    def path(self) -> str:
        return str(self.writer.path)

    def size_bytes(self) -> int:
        return int(self.writer.stats.bytes)

    # ------------------------------------------------------------------ Recorder
    def frame_in(self, rx: Received, wall_s: float) -> None:
        w = self.writer
        if self._rx:
            vt = getattr(rx.message, "t", None)
            w.write_raw_frame("rx", rx.raw, time.time(), msg_id=rx.msg_id, msg_name="",
                              sysid=rx.sysid, compid=rx.compid, seq=rx.seq,
                              vehicle_time_s=vt if isinstance(vt, float) else None)
        m = rx.message
        if isinstance(m, LocalPosition):
            self._write("/vehicle/local_position", pl.local_position(m.t, m.position, m.velocity))
            if self._pose:
                att = self.director.last_attitude or (1.0, 0.0, 0.0, 0.0)
                stamp = _ns()
                self._write("/vehicle/pose", pl.pose_in_frame(stamp, m.position, att))
                self._write("/vehicle/tf", pl.frame_transform(stamp, m.position, att))
                if self._trail.add(m.t, m.position, att):
                    self._write("/vehicle/path", pl.poses_in_frame(stamp, self._trail.poses()))
        elif isinstance(m, AttitudeQuaternion):
            self._write("/vehicle/attitude", pl.attitude(m.t, m.attitude, m.body_rates, euler=self._euler))
        elif isinstance(m, Heartbeat):
            self._write("/vehicle/heartbeat", pl.heartbeat(m, rx.sysid, rx.compid, self.director.mode_name or ""))
        elif isinstance(m, SysStatus):
            self._write("/vehicle/sys_status", pl.sys_status(m))
        elif isinstance(m, ExtendedSysState):
            self._write("/vehicle/extended_sys_state", pl.extended_sys_state(m))
        elif isinstance(m, AttitudeTarget):
            if not self._diagnostic_due("/vehicle/attitude_target", m.t):
                return
            self._write("/vehicle/attitude_target", pl.attitude_target(m.t, m.attitude, m.body_rates, m.thrust,
                                                                   m.type_mask, euler=self._euler))
        elif isinstance(m, (DisturbanceEstimate, AdaptiveBoundEstimate)):
            if isinstance(m, DisturbanceEstimate):
                self._d_hat = m.d_hat
            else:
                self._eta_hat = m.eta_hat
            if not self._diagnostic_due("/vehicle/onboard_estimates", m.t):
                return
            self._write("/vehicle/onboard_estimates", pl.onboard_estimates(m.t, self._d_hat, self._eta_hat))
        elif isinstance(m, StatusText):
            self._write("/vehicle/statustext", pl.statustext(m, rx.sysid, rx.compid))

    def _diagnostic_due(self, topic: str, t: float | None) -> bool:
        """Whether a diagnostic topic's message at vehicle time ``t`` (s) goes into the log."""
        if self._diag_period <= 0.0 or t is None:
            return True
        due = self._diag_next.get(topic, -math.inf)
        if t < due:
            return False
        # the next slot from the previous one (not from t), so the rate holds on jittery samples;
        # after a gap (or the first message) from t
        self._diag_next[topic] = max(due + self._diag_period, t + 0.5 * self._diag_period)
        return True

    def frame_out(self, frame: bytes, message: Message, wall_s: float) -> None:
        if not self._tx:
            return
        msg_id = message_id_of(message)
        vt = getattr(message, "t", None)
        seq = frame[4] if len(frame) > 4 and frame[0] == 0xFD else 0
        self.writer.write_raw_frame("tx", frame, time.time(), msg_id=msg_id, msg_name="",
                                    sysid=self.director.config.system_id,
                                    compid=self.director.config.component_id, seq=seq,
                                    vehicle_time_s=vt if isinstance(vt, float) else None)

    def after_frame(self, director: FlightDirector, rx: Received, wall_s: float) -> None:
        """After a position sample: the control step's reference, setpoint and internals."""
        if self.write_error is not None and not self._write_error_shown:
            self._write_error_shown = True
            director.report(wall_s, "error", f"{self.write_error}: the flight continues without a log; "
                            "further log messages are dropped and counted (see the summary)")
        m = rx.message
        if isinstance(m, LocalPosition) and m.t != self._last_step_t:
            # a duplicated sample is rejected by the director (no control step): the step of its
            # time is logged already, and logging it again would count one control step twice
            ref, sp = director.last_reference, director.last_setpoint
            step_log = director.last_step_log
            if ref is not None and step_log.get("t_sample_s", ref.t) == m.t:
                self._last_step_t = m.t
                self._write("/ground/reference", {**pl.reference(ref), **step_log})
                if self._reference_pose:
                    self._write("/ground/reference_pose", pl.reference_pose(ref, _ns()))
                law_changed = director.law != self._logged_law
                if law_changed or self._diagnostic_due("/ground/controller", ref.t):
                    internals = director.position_controller.internals()
                    if internals:
                        self._logged_law = director.law
                        self._write("/ground/controller", pl.controller(ref.t, director.law, internals))
            if sp is not None and (sp.t == m.t or (ref is not None and sp.t == ref.t
                                                   and step_log.get("t_sample_s") == m.t)):
                self._last_step_t = m.t
                self._write("/ground/setpoint", pl.setpoint(sp, euler=self._euler))
        now = _ns()
        if now >= self._next_link_ns:
            self._next_link_ns = now + 1_000_000_000
            self._link_stats(director)

    def event(self, ev: FlightEvent) -> None:
        if ev.kind == "phase":
            name, _, reason = ev.text.partition(": ")
            self._write("/ground/phase", pl.phase(ev.t_vehicle, name, self._last_phase, reason))
            self._last_phase = name
        elif ev.kind == "failsafe":
            kind, _, rest = ev.text.partition(": ")
            reason, _, action = rest.partition(" -> ")
            self._write("/ground/failsafe", pl.failsafe(ev.t_vehicle, kind, reason, action))

    def _link_stats(self, d: FlightDirector) -> None:
        rtt = d.rtt_s
        counts: dict[str, int] = {}
        for source in self._more_link_counters:
            counts.update(source())
        self._write("/ground/link", {
            "t_s": d.vehicle_time, "rtt_s": rtt, "rx_frames": d.stats.telemetry_samples,
            "tx_frames": d.stats.setpoints_sent, **counts,
            **(self.link_counters() if self.link_counters is not None else {})})

    def close(self) -> None:
        self.writer.close()

    def summary(self) -> dict[str, object]:
        """The log's part of ``quadii fly``'s summary (final after :meth:`close`).

        ``log_written``/``log_dropped``: messages in the file / lost (all reasons);
        ``log_dropped_by_reason``: queue full, write error, invalid, after close;
        ``log_error``: the write error that stopped logging, or None; ``log_complete``: the
        file was closed with its summary and footer (False: readable up to the last complete
        chunk; ``quadii log recover`` rewrites it complete).
        """
        s = self.writer.stats
        return {
            "log_path": self.path, "log_written": s.written, "log_dropped": s.dropped,
            "log_dropped_by_reason": {"queue_full": s.dropped_queue_full, "write_error": s.dropped_error,
                                      "invalid": s.dropped_invalid, "after_close": s.dropped_closed},
            "log_error": s.error, "log_complete": s.closed and s.error is None,
        }


def resolve_log_path(path: str | None, vehicle_name: str) -> tuple[Path, bool]:
    """The log file of a flight and whether it is the default one (``logs/YYYYMMDD-HHMMSS-<vehicle>.mcap``)."""
    if path:
        return Path(path), False
    return default_log_path(LOG_DIR, vehicle_name), True


def check_log_path(path: Path, *, create_dirs: bool, min_free_mb: float) -> None:
    """Refuse, before anything connects or arms, a log path the flight could not write.

    Checks, with a clear :class:`LogError` naming the path: it is not a directory and not an
    existing file (logs are never overwritten); its directory exists and is a directory (a
    missing one is acceptable only with ``create_dirs``: the default ``logs/``, not an explicit
    ``--log`` whose directory may be a mount point that is not mounted); a file can be created
    and written there (a probe file, removed again: permission bits alone do not tell, e.g.
    for root or a read-only mount); at least ``min_free_mb`` MB (10^6 bytes) are free there.
    Nothing is left behind except, with ``create_dirs``, the created directory.
    """
    if path.is_dir():
        raise LogError(f"cannot create the flight log {path}: it is a directory (give a file name, "
                       "e.g. --log DIR/flight.mcap)")
    if path.exists() or path.is_symlink():
        raise LogError(f"cannot create the flight log {path}: the file exists (refusing to overwrite a log)")
    parent = path.parent
    if not parent.is_dir():
        if parent.exists():
            raise LogError(f"cannot create the flight log {path}: {parent} is not a directory")
        if not create_dirs:
            raise LogError(f"cannot create the flight log {path}: directory {parent} does not exist "
                           "(create it first, or choose another --log)")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise LogError(f"cannot create the log directory {parent}: {err.strerror or err}") from err
    probe = parent / f".{path.name}.quadii-probe-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as err:
        raise LogError(f"cannot create the flight log {path}: {err.strerror or err} (directory {parent})") from err
    try:
        os.write(fd, b"\0" * 4096)
        os.fsync(fd)
    except OSError as err:
        why = "no space left on the device" if err.errno == errno.ENOSPC else (err.strerror or str(err))
        raise LogError(f"cannot write the flight log {path}: {why}") from err
    finally:
        os.close(fd)
        # (failing to remove it is harmless: a hidden file named after the log)
        with contextlib.suppress(OSError):
            os.unlink(probe)
    if min_free_mb > 0:
        free_mb = shutil.disk_usage(parent).free / 1e6
        if free_mb < min_free_mb:
            raise LogError(f"cannot start the flight log {path}: only {free_mb:.0f} MB free on its file system, "
                           f"at least {min_free_mb:g} MB wanted (log_min_free_mb in the ground config): free "
                           "some space or choose another --log")


def open_flight_recorder(path: str | Path | None, director: FlightDirector, nominal: VehicleParams,
                         controller: ControllerConfig, connection: str,
                         argv: list[str] | None = None, sim_scenario: str | None = None, *,
                         create_dirs: bool = True, opener: Opener | None = None,
                         content: str = "full") -> FlightRecorder:
    """Open the log (``logs/YYYYMMDD-HHMMSS-<vehicle>.mcap`` unless ``path``); LogError if it cannot.

    ``create_dirs``: create a missing log directory; ``opener``: the writer's file opener
    (tests inject a failing file); ``content``: what the log holds, one of :data:`LOG_CONTENTS`
    (recorded as ``log_content`` and ``log_left_out`` in the ``quadii`` metadata record).

    With ``sim_scenario`` (``fly --sim``) the simulated world is recorded too: its scenario
    text, the true m/b and the fan windows, so plots can show the truth and shade the wind.
    """
    log_path = Path(path) if path else default_log_path(LOG_DIR, nominal.name)
    extra: dict[str, dict[str, object]] = {}
    config = {
        "vehicle": dump_vehicle(nominal),
        "controller": dump_controller_config(controller),
        "ground": yaml.safe_dump(_plain(director.config), sort_keys=False),
        "connection": connection,
    }
    if sim_scenario is not None:
        from quadii.sim.scenario import load_scenario

        sc = load_scenario(sim_scenario)
        config["sim_scenario"] = Path(sim_scenario).read_text(encoding="utf-8")
        extra["simulation"] = {
            "scenario": sc.name, "mb_true": repr(sc.true.mass_over_thrust),
            "true_vehicle": dump_vehicle(sc.true),
            "fan_windows_s": repr(sc.disturbance.fan_windows),
            "note": "fan windows are in the simulator's time, which is the vehicle time of the telemetry",
        }
    if content not in LOG_CONTENTS:
        raise LogError(f"log content {content!r}: expected one of {', '.join(LOG_CONTENTS)}")
    left_out = LOG_CONTENTS[content]
    metadata = flight_metadata(vehicle_name=nominal.name, controller_law=f"{controller.position_law}",
                               config=config, command_line=argv, connection=connection,
                               attitude_law=controller.attitude_law, extra=extra, log_content=content,
                               log_left_out=",".join(left_out))
    holder: list[FlightRecorder] = []
    writer = FlightLogWriter(log_path, metadata=metadata, create_dirs=create_dirs, opener=opener,
                             on_error=lambda text: holder[0].on_write_error(text) if holder else None,
                             message_indexes="message indexes" not in left_out)
    recorder = FlightRecorder(writer, director, content)
    holder.append(recorder)
    return recorder


def _plain(obj: object) -> object:
    """A dataclass tree as plain YAML-able values."""
    import dataclasses
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_plain(v) for v in obj]
    return obj
