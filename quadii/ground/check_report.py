"""``quadii fly --check``: the bring-up report of a connection that never arms.

The director runs with ``check_only`` (connect, every preflight check, then end: COMPLETED when
they pass, PREFLIGHT_FAILED when not; nothing is armed and no setpoint is streamed). This module
collects what the operator needs to read before a first flight: which vehicle answered, its
profile and battery, the link's round trip, the serial link budget at the configured rates (or
why there is none), and every preflight problem, one per line.
"""

from __future__ import annotations

import math

from quadii.ground.flight import FlightDirector, FlightEvent, Outcome

#: the director's prefix of a failed preflight's error event (its problems follow, "; "-separated)
PREFLIGHT_FAILED_PREFIX = "preflight failed: "


class CheckReport:
    """Collects the preflight verdict from the flight's events (pass :meth:`event` every event)."""

    def __init__(self) -> None:
        self.problems: list[str] = []
        self.errors: list[str] = []

    def event(self, ev: FlightEvent) -> None:
        if ev.kind != "error":
            return
        if ev.text.startswith(PREFLIGHT_FAILED_PREFIX):
            self.problems += [p for p in ev.text[len(PREFLIGHT_FAILED_PREFIX):].split("; ") if p]
        else:
            self.errors.append(ev.text)

    def as_dict(self, director: FlightDirector) -> dict[str, object]:
        """The report as JSON-ready values (the ``check`` key of ``--json``)."""
        budget = director.link_budget()
        profile = director.profile
        return {
            "passed": director.outcome is Outcome.COMPLETED,
            "vehicle_system_id": director.vehicle[0] if director.vehicle is not None else None,
            "profile": profile.name.lower() if profile is not None else None,
            "battery_v": director.battery_v,
            "link_rtt_recent_s": director.recent_rtt_s,
            "link_budget": None if budget is None else {
                "baud": budget.baud, "fits": budget.fits, "utilisation": budget.utilisation,
                "margin": budget.margin, "message": budget.message},
            "problems": list(self.problems),
            "errors": list(self.errors),
            "armed": False,
        }

    def lines(self, director: FlightDirector) -> list[str]:
        """The report for the screen, one fact per line."""
        r = self.as_dict(director)
        sysid, profile = r["vehicle_system_id"], r["profile"]
        who = "none answered" if sysid is None else f"system {sysid}, profile {profile}"
        out = [f"check: {'PASSED' if r['passed'] else 'FAILED'} (nothing was armed)", f"  vehicle: {who}"]
        volts = r["battery_v"]
        out.append(f"  battery: {volts:.2f} V" if isinstance(volts, float) and math.isfinite(volts)
                   else "  battery: - (none reported)")
        rtt = r["link_rtt_recent_s"]
        out.append(f"  link round trip: {1000 * rtt:.1f} ms" if isinstance(rtt, float)
                   else "  link round trip: - (no TIMESYNC answer)")
        budget = director.link_budget()
        out.append("  link budget: network link, no serial budget to check" if budget is None
                   else f"  link budget: {'fits' if budget.fits else 'DOES NOT FIT'}: {budget.message}")
        out += [f"  problem: {p}" for p in self.problems]
        out += [f"  error: {e}" for e in self.errors]
        return out
