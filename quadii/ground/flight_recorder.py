"""The flight log of ``quadii fly``: what the runner sees, into :class:`FlightLogWriter` topics.

Implements :class:`quadii.ground.runner.Recorder`. Decoded telemetry goes to the
``/vehicle/*`` topics, the ground's reference, setpoint and controller internals to
``/ground/*`` (one of each per control step), phases and failsafes as events, and
every raw MAVLink frame in both directions to ``/mavlink/rx`` and ``/mavlink/tx``
with its Unix receive/send time. Nothing here blocks: the writer queues and drops.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path

import yaml

from link.codec import message_id_of, message_name
from link.messages import (
    AdaptiveBoundEstimate,
    AttitudeQuaternion,
    AttitudeTarget,
    DisturbanceEstimate,
    ExtendedSysState,
    Heartbeat,
    LandedState,
    LocalPosition,
    Message,
    Received,
    StatusText,
    SysStatus,
)
from quadii.control.gains import ControllerConfig, dump_controller_config
from quadii.flightlog import FlightLogWriter, default_log_path, flight_metadata
from quadii.flightlog import payloads as pl
from quadii.ground.flight import FlightDirector, FlightEvent
from quadii.model.params import VehicleParams, dump_vehicle
from quadii.rotation import euler_from_quat

#: Flight logs go to ./logs (relative to where quadii runs) unless --log says otherwise.
LOG_DIR = Path("logs")


def _ns() -> int:
    return time.time_ns()


class FlightRecorder:
    """Writes one flight's log (see the module docstring)."""

    def __init__(self, writer: FlightLogWriter, director: FlightDirector) -> None:
        self.writer = writer
        self.director = director
        self._d_hat: tuple[float, float, float] | None = None
        self._eta_hat: tuple[float, float, float] | None = None
        self._next_link_ns = 0
        self._last_phase = ""
        #: extra numeric counters for /ground/link (signing rejections, foreign frames), or None
        self.link_counters: Callable[[], Mapping[str, int]] | None = None

    @property
    def path(self) -> str:
        return str(self.writer.path)

    def size_bytes(self) -> int:
        return int(self.writer.stats.bytes)

    # ------------------------------------------------------------------ Recorder
    def frame_in(self, rx: Received, wall_s: float) -> None:
        w = self.writer
        vt = getattr(rx.message, "t", None)
        w.write_raw_frame("rx", rx.raw, time.time(), msg_id=rx.msg_id, msg_name=message_name(rx.msg_id),
                          sysid=rx.sysid, compid=rx.compid, seq=rx.seq,
                          vehicle_time_s=vt if isinstance(vt, float) else None)
        m = rx.message
        if isinstance(m, LocalPosition):
            w.write("/vehicle/local_position", pl.local_position(m.t, m.position, m.velocity))
            att = self.director.last_attitude or (1.0, 0.0, 0.0, 0.0)
            w.write("/vehicle/pose", pl.pose_in_frame(_ns(), m.position, att))
        elif isinstance(m, AttitudeQuaternion):
            w.write("/vehicle/attitude", pl.attitude(m.t, m.attitude, m.body_rates))
        elif isinstance(m, Heartbeat):
            w.write("/vehicle/heartbeat", {
                "sysid": rx.sysid, "compid": rx.compid, "type": m.type, "autopilot": m.autopilot,
                "base_mode": m.base_mode, "custom_mode": m.custom_mode, "system_status": m.system_status,
                "mavlink_version": m.mavlink_version, "armed": m.armed,
                "mode": self.director.mode_name or ""})
        elif isinstance(m, SysStatus):
            w.write("/vehicle/sys_status", {
                "battery_voltage_v": m.battery_voltage, "battery_current_a": m.battery_current,
                "battery_remaining_pct": m.battery_remaining, "load": m.load,
                "drop_rate_comm": m.drop_rate_comm, "errors_comm": m.errors_comm,
                "sensors_present": m.sensors_present, "sensors_enabled": m.sensors_enabled,
                "sensors_health": m.sensors_health})
        elif isinstance(m, ExtendedSysState):
            try:
                name = LandedState(m.landed_state).name
            except ValueError:
                name = f"UNKNOWN_{m.landed_state}"
            w.write("/vehicle/extended_sys_state", {"landed_state": m.landed_state, "landed_state_name": name,
                                                    "vtol_state": m.vtol_state})
        elif isinstance(m, AttitudeTarget):
            w.write("/vehicle/attitude_target", {
                "t_s": m.t, "q_wxyz": m.attitude, "euler_rad": euler_from_quat(m.attitude),
                "body_rates_radps": m.body_rates, "thrust": m.thrust, "type_mask": m.type_mask})
        elif isinstance(m, (DisturbanceEstimate, AdaptiveBoundEstimate)):
            if isinstance(m, DisturbanceEstimate):
                self._d_hat = m.d_hat
            else:
                self._eta_hat = m.eta_hat
            w.write("/vehicle/onboard_estimates", {"t_s": m.t, "d_hat": self._d_hat, "eta_hat": self._eta_hat})
        elif isinstance(m, StatusText):
            w.write("/vehicle/statustext", {"sysid": rx.sysid, "compid": rx.compid, "severity": m.severity,
                                            "severity_name": m.severity_name, "text": m.text})

    def frame_out(self, frame: bytes, message: Message, wall_s: float) -> None:
        msg_id = message_id_of(message)
        vt = getattr(message, "t", None)
        seq = frame[4] if len(frame) > 4 and frame[0] == 0xFD else 0
        self.writer.write_raw_frame("tx", frame, time.time(), msg_id=msg_id, msg_name=message_name(msg_id),
                                    sysid=self.director.config.system_id,
                                    compid=self.director.config.component_id, seq=seq,
                                    vehicle_time_s=vt if isinstance(vt, float) else None)

    def after_frame(self, director: FlightDirector, rx: Received, wall_s: float) -> None:
        """After a position sample: the control step's reference, setpoint and internals."""
        w = self.writer
        if isinstance(rx.message, LocalPosition):
            ref, sp = director.last_reference, director.last_setpoint
            if ref is not None and ref.t == rx.message.t:
                w.write("/ground/reference", pl.reference(ref))
                w.write("/ground/reference_pose", pl.reference_pose(ref, _ns()))
                internals = director.position_controller.internals()
                if internals:
                    w.write("/ground/controller", pl.controller(ref.t, director.law, internals))
            if sp is not None and sp.t == rx.message.t:
                w.write("/ground/setpoint", pl.setpoint(sp))
        now = _ns()
        if now >= self._next_link_ns:
            self._next_link_ns = now + 1_000_000_000
            self._link_stats(director)

    def event(self, ev: FlightEvent) -> None:
        w = self.writer
        if ev.kind == "phase":
            name, _, reason = ev.text.partition(": ")
            w.write("/ground/phase", pl.phase(ev.t_vehicle, name, self._last_phase, reason))
            self._last_phase = name
        elif ev.kind == "failsafe":
            kind, _, rest = ev.text.partition(": ")
            reason, _, action = rest.partition(" -> ")
            w.write("/ground/failsafe", pl.failsafe(ev.t_vehicle, kind, reason, action))

    def _link_stats(self, d: FlightDirector) -> None:
        rtt = d.rtt_s
        self.writer.write("/ground/link", {
            "t_s": d.vehicle_time, "rtt_s": rtt, "rx_frames": d.stats.telemetry_samples,
            "tx_frames": d.stats.setpoints_sent,
            **(self.link_counters() if self.link_counters is not None else {})})

    def close(self) -> None:
        self.writer.close()


def open_flight_recorder(path: str | None, director: FlightDirector, nominal: VehicleParams,
                         controller: ControllerConfig, connection: str,
                         argv: list[str] | None = None, sim_scenario: str | None = None) -> FlightRecorder:
    """Open the log (``logs/YYYYMMDD-HHMMSS-<vehicle>.mcap`` unless ``path``); LogError if it cannot.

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
    metadata = flight_metadata(vehicle_name=nominal.name, controller_law=f"{controller.position_law}",
                               config=config, command_line=argv, connection=connection,
                               attitude_law=controller.attitude_law, extra=extra)
    writer = FlightLogWriter(log_path, metadata=metadata)
    return FlightRecorder(writer, director)


def _plain(obj: object) -> object:
    """A dataclass tree as plain YAML-able values."""
    import dataclasses
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_plain(v) for v in obj]
    return obj
