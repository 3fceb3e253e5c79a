"""The summary of a flight: what ``quadii fly --json`` prints and the status line reads.

Errors are measured position minus reference (world ENU, m) during the trajectory phase,
from ``score_after_s`` after it began (take-off and landing are not scored).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from quadii.ground.flight_state import TrackingScore
from quadii.ground.phases import Outcome, Phase

if TYPE_CHECKING:
    from quadii.ground.flight_view import FlightView


def _score(director: FlightView, after: float) -> TrackingScore:
    record = director.record
    if after == director.score_after_s:
        return record.score
    if not record.keep_samples:
        raise ValueError(f"summary(score_after_s={after}): the director scored from {director.score_after_s} s "
                         "and kept no samples (set record.keep_samples = True before the flight)")
    score = TrackingScore()
    t0 = record.trajectory_t0
    for t, e in record.errors:
        if t0 is not None and t - t0 >= after:
            score.add(e)
    return score


def flight_summary(director: FlightView, score_after_s: float | None = None) -> dict[str, object]:
    """Scores and what happened, as a JSON-ready mapping (NaN where there is no value).

    Another ``score_after_s`` than the director's needs ``record.keep_samples``.
    """
    d = director
    after = d.score_after_s if score_after_s is None else score_after_s
    score = _score(d, after)
    rec = d.record
    wall0 = rec.phases[0][1] if rec.phases else 0.0
    vt = [v for _, _, v in rec.phases if v is not None]
    sim_seconds = (vt[-1] - vt[0]) if len(vt) >= 2 else 0.0
    wall_seconds = (rec.phases[-1][1] - wall0) if rec.phases else 0.0
    return {
        "outcome": d.outcome.name.lower() if d.outcome is not None else None,
        "exit_code": int(d.outcome) if d.outcome is not None else None,
        "rms_error_m": score.rms(), "max_error_m": score.max(),
        "mb_estimate": d.last_command.mb_estimate if d.last_command else math.nan, "score_after_s": after,
        "mb_true": d.mb_true if d.mb_true is not None else math.nan,
        "sim_seconds": sim_seconds, "wall_seconds": wall_seconds,
        "realtime_factor": sim_seconds / wall_seconds if wall_seconds > 0 else math.nan,
        "diverged": any(k in ("geofence", "controller") for k, _, _ in rec.failsafes),
        "phases": [{"phase": p, "t_wall_s": w - wall0, "t_vehicle_s": v} for p, w, v in rec.phases],
        "failsafes": [{"kind": k, "reason": r, "t_vehicle_s": t} for k, r, t in rec.failsafes],
        "landed": d.outcome in (Outcome.COMPLETED, Outcome.FAILSAFE_LANDED, Outcome.ABORTED_LANDED),
        "disarmed": d.phase is Phase.DONE,
        # the vehicle's own word (its latest HEARTBEAT), None when it never sent one
        "armed_at_end": d.armed,
        "position_law": d.law,
        "setpoints_sent": d.stats.setpoints_sent,
        "telemetry_samples": d.stats.telemetry_samples,
        "telemetry_rejected": d.rejections,
        "disarm_refusals": d.stats.disarm_refusals,
        "link_losses": d.stats.link_losses,
        "vehicle_system_id": d.vehicle[0] if d.vehicle is not None else None,
        "link_rtt_s": {"min": d.rtt_s, "recent": d.recent_rtt_s},
        "other_vehicles": sorted(d.other_vehicles),
    }
