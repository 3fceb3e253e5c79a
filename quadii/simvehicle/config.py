"""The simulated vehicle's configuration and counters (plain records, no behaviour)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quadii.simvehicle.telemetry import DEFAULT_RATES_HZ


@dataclass(frozen=True, slots=True)
class SimVehicleConfig:
    """How the simulated vehicle identifies itself and behaves.

    Attributes:
        system_id, component_id: its MAVLink address (1, 1 like PX4 and ArduPilot).
        offboard_timeout_s: COM_OF_LOSS_T default, s (PX4; ArduPilot has GUID_TIMEOUT, 3 s).
        rates_hz: telemetry rates by MAVLink message id, Hz (0 = off).
        battery_capacity_mah: for the battery model (SYS_STATUS).
        autopilot: the personality, "px4" or "ardupilot".
    """

    system_id: int = 1
    component_id: int = 1
    offboard_timeout_s: float = 0.5
    rates_hz: dict[int, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    battery_capacity_mah: float = 250.0
    #: misbehaviours, for testing the ground's refusals: commands never acknowledged
    #: (nor executed), a mode change ACKed but never made, streams never sent.
    ignore_commands: frozenset[int] = frozenset()
    fake_mode_change: bool = False
    disabled_streams: frozenset[int] = frozenset()
    autopilot: str = "px4"


@dataclass
class SimCounters:
    """What the vehicle saw, for tests and for the operator."""

    setpoints_accepted: int = 0
    setpoints_rejected: dict[str, int] = field(default_factory=dict)
    commands: int = 0
    commands_unsupported: int = 0
    frames_ignored: int = 0
    failsafes: int = 0
    #: frames the link rejected by reason (unsigned, bad_signature, replayed), as last reported
    link_rejected: dict[str, int] = field(default_factory=dict)

    def reject(self, reason: str) -> None:
        self.setpoints_rejected[reason] = self.setpoints_rejected.get(reason, 0) + 1

    @property
    def setpoints_rejected_total(self) -> int:
        return sum(self.setpoints_rejected.values())
