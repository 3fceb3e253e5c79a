"""The simulated vehicle's own failsafes: objects that look at a snapshot and may trip.

Each failsafe has ``check(inputs) -> Trip | None``; the vehicle runs them at its telemetry
rate in the priority order of :func:`failsafes_for` and acts on the first that trips (the
action is the :class:`~quadii.simvehicle.flightmodes.Event` of the trip, looked up in the
personality's transition table). No I/O; times in s.

* :class:`OffboardLoss`: armed in an offboard-kind mode, no valid attitude target for the
  personality's timeout (PX4 COM_OF_LOSS_T: land; ArduPilot GUID_TIMEOUT: level and hold
  altitude inside GUIDED_NOGPS, resumed by the next valid target).
* :class:`GcsLoss` (ArduPilot, FS_GCS_ENABLE != 0): armed, a ground station seen before and
  silent for FS_GCS_TIMEOUT: land (disarm when on the ground), as Copter's
  ``failsafe_gcs_check``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from link.messages import MavSeverity
from quadii.simvehicle.flightmodes import Event, FailsafeKind, Kind


@dataclass(frozen=True, slots=True)
class FailsafeInputs:
    """What the failsafes look at, taken once per check.

    Attributes:
        now: vehicle time, s.
        armed, landed: motor and touchdown state.
        kind: the current mode's kind.
        tripped: the failsafes already holding (their trips are not repeated).
        setpoint_silence: s since the last valid attitude target (inf before the first).
        gcs_silence: s since the last ground-station HEARTBEAT on the clock it is sent by (inf:
            none yet).
        params: the parameter table's values.
    """

    now: float
    armed: bool
    landed: bool
    kind: Kind
    tripped: frozenset[FailsafeKind]
    setpoint_silence: float
    gcs_silence: float
    params: Mapping[str, float]


@dataclass(frozen=True, slots=True)
class Trip:
    """A failsafe tripped: what happened (``event``), and the STATUSTEXT to send ('' none)."""

    kind: FailsafeKind
    event: Event
    text: str
    severity: MavSeverity = MavSeverity.CRITICAL


class Failsafe(Protocol):
    kind: FailsafeKind

    def check(self, inputs: FailsafeInputs) -> Trip | None:
        """A trip, or None."""


class OffboardLoss:
    """No valid attitude target for ``params[timeout_param]`` s while armed in an offboard mode."""

    kind = FailsafeKind.OFFBOARD_LOSS

    def __init__(self, timeout_param: str, text: str, *, in_air_only: bool = False) -> None:
        self.timeout_param = timeout_param
        self.text = text
        self.in_air_only = in_air_only

    def check(self, inputs: FailsafeInputs) -> Trip | None:
        if not inputs.armed or inputs.kind is not Kind.OFFBOARD or self.kind in inputs.tripped:
            return None
        if self.in_air_only and inputs.landed:
            return None
        if inputs.setpoint_silence > inputs.params[self.timeout_param]:
            return Trip(self.kind, Event.TARGETS_LOST, self.text)
        return None


class GcsLoss:
    """ArduPilot's GCS failsafe: FS_GCS_ENABLE set, a ground station heard before, silent FS_GCS_TIMEOUT s."""

    kind = FailsafeKind.GCS_LOSS

    def check(self, inputs: FailsafeInputs) -> Trip | None:
        p = inputs.params
        if not p["FS_GCS_ENABLE"] or not inputs.armed or self.kind in inputs.tripped:
            return None
        silence = inputs.gcs_silence
        if math.isfinite(silence) and silence > p["FS_GCS_TIMEOUT"]:
            return Trip(self.kind, Event.GCS_LOST, "GCS Failsafe", MavSeverity.WARNING)
        return None

    @staticmethod
    def cleared(inputs: FailsafeInputs) -> bool:
        """The ground is heard again (ends the failsafe; the mode stays as ArduPilot leaves it)."""
        return inputs.gcs_silence <= inputs.params["FS_GCS_TIMEOUT"]


def failsafes_for(personality_name: str) -> list[Failsafe]:
    """The failsafes in priority order (the first to trip acts)."""
    if personality_name == "ardupilot":
        # a lost ground outranks lost targets: landing beats holding
        # GUID_TIMEOUT only matters in the air: on the ground the motors idle without a climb demand
        return [GcsLoss(), OffboardLoss("GUID_TIMEOUT", "", in_air_only=True)]
    return [OffboardLoss("COM_OF_LOSS_T", "Failsafe: offboard setpoints lost, landing")]
