"""What a flight shows: the read-only side of the director, for the runner, the log and the screen.

:class:`FlightView` holds the flight's public state (declared here, set by
:class:`~quadii.ground.flight.FlightDirector`) and everything derived from it: whether the flight
is over, the law in use, what the vehicle last said (mode, armed, battery, round trip), the
position gate's verdicts, the summary. Nothing here changes the flight.
"""

from __future__ import annotations

from link.budget import LinkBudget
from link.modes import VehicleProfile
from quadii.control.base import PositionCommand
from quadii.control.factory import PositionController
from quadii.control.gains import ControllerConfig
from quadii.ground import preflight
from quadii.ground.config import GroundConfig
from quadii.ground.control_step import ControlStep
from quadii.ground.flight_state import FlightRecord, FlightState, FlightStats
from quadii.ground.phases import FlightEvent, Outcome, Phase
from quadii.ground.summary import flight_summary
from quadii.ground.telemetry_gate import PositionGate
from quadii.ground.vehicle_link import VehicleLink
from quadii.model.params import VehicleParams
from quadii.types import AttitudeThrustSetpoint, Quat, ReferenceSample, VehicleState


class FlightView:
    """The flight's public state and what follows from it (see the module docstring)."""

    config: GroundConfig
    nominal: VehicleParams
    controller_config: ControllerConfig
    baud: int | None
    signed: bool
    phase: Phase
    outcome: Outcome | None
    events: list[FlightEvent]
    record: FlightRecord
    score_after_s: float
    stats: FlightStats
    state: FlightState
    link: VehicleLink
    step: ControlStep
    last_state: VehicleState | None
    last_setpoint: AttitudeThrustSetpoint | None
    last_command: PositionCommand | None
    last_reference: ReferenceSample | None
    flight_duration_s: float | None
    mb_true: float | None
    _gate: PositionGate

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    @property
    def position_controller(self) -> PositionController:
        """The position law in use (it changes when the I&I law faults)."""
        return self.step.controller

    @property
    def law(self) -> str:
        return self.step.law

    @property
    def profile(self) -> VehicleProfile | None:
        return self.link.profile

    @property
    def vehicle(self) -> tuple[int, int] | None:
        """The flight controller flown (system, component), None until its HEARTBEAT."""
        return self.link.vehicle

    @property
    def other_vehicles(self) -> dict[int, float]:
        """Flight controllers heard other than the one flown: system id -> first heard, wall s."""
        return self.link.other_vehicles

    @property
    def last_attitude(self) -> Quat | None:
        return self.link.last_attitude

    @property
    def battery_v(self) -> float | None:
        """The vehicle's battery voltage from its latest SYS_STATUS, V (None before one)."""
        return self.link.battery_v

    @property
    def mode_name(self) -> str | None:
        """The vehicle's mode from its latest HEARTBEAT."""
        return self.link.mode_name

    @property
    def armed(self) -> bool | None:
        """The vehicle's latest HEARTBEAT's armed flag (None before one)."""
        return self.link.armed

    @property
    def rtt_s(self) -> float | None:
        """Round-trip time of the link from TIMESYNC (minimum-RTT filter), s."""
        return self.link.rtt_s

    @property
    def recent_rtt_s(self) -> float | None:
        """The link's round trip now (median of the latest 3 TIMESYNC exchanges), s; None before any."""
        return self.link.recent_rtt_s

    @property
    def vehicle_time(self) -> float | None:
        return self.last_state.t if self.last_state else None

    @property
    def telemetry_trusted(self) -> bool:
        """False once the position stream is untrusted (too many rejections, or the law failed)."""
        return not self._gate.untrusted

    @property
    def rejections(self) -> dict[str, int]:
        """Position samples rejected by the gate, by reason."""
        return {k.value: n for k, n in self._gate.counts.items()}

    def take_events(self) -> list[FlightEvent]:
        out = self.events
        self.events = []
        return out

    def link_budget(self) -> LinkBudget | None:
        """The serial link budget at the configured rates (None on network links)."""
        return preflight.serial_link_budget(self.baud, self.config, self.signed)

    def summary(self, score_after_s: float | None = None) -> dict[str, object]:
        """Scores and what happened (the ``--json`` of ``quadii fly``; see :func:`flight_summary`)."""
        return flight_summary(self, score_after_s)
