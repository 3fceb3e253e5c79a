"""The disarm sequence: ask, see it confirmed by HEARTBEAT, back off when refused, give up in the end.

A refused disarm is asked again after 1, 2, 4, 8, 8, ... s (a refusal comes back within one
round trip: asking at once would flood the vehicle with commands it refuses). After
``disarm_warn_after`` refusals the operator is told to disarm by RC or the kill switch; after
``disarm_timeout_s`` from the first request the sequence gives up (the director then ends
``LEFT_ARMED``). A forced disarm (the kill switch) is asked again on every result until it
shows. Sans-I/O: ``now`` is the ground's wall clock, s.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from link.modes import ModeChanger
from quadii.ground.config import GroundConfig

#: the longest wait between two disarm requests, s
DISARM_RETRY_MAX_S = 8.0


class DisarmState(enum.Enum):
    WAITING = "waiting"         # a request runs, or the next one is due later
    DISARMED = "disarmed"       # the vehicle shows it is disarmed
    GAVE_UP = "gave up"         # still armed after disarm_timeout_s


@dataclass(frozen=True, slots=True)
class DisarmNews:
    """What a step of the sequence found: its state and an event to show ('', or (kind, text))."""

    state: DisarmState
    kind: str = ""
    text: str = ""


class DisarmSequence:
    """Asks ``modes`` for a disarm until it is confirmed or ``config.disarm_timeout_s`` passes."""

    def __init__(self, config: GroundConfig) -> None:
        self.config = config
        self.refusals = 0
        self.first_at: float | None = None
        self.retry_at: float | None = None
        self.force = False

    def request(self, modes: ModeChanger, now: float) -> None:
        """Ask now (the first request starts the timeout's clock); a running change asks when it ends."""
        if self.first_at is None:
            self.first_at = now
        self.retry_at = None
        if not modes.busy:
            modes.request_arm(now, arm=False, force=self.force)

    def kill(self, modes: ModeChanger, now: float) -> None:
        """The kill switch: a forced disarm from now on, asked again until it shows."""
        self.force = True
        self.request(modes, now)

    def on_result(self, modes: ModeChanger, now: float, confirmed: bool, what: str, detail: str) -> DisarmNews:
        """A mode/arming change ended while disarming."""
        if confirmed and what == "disarm":
            return DisarmNews(DisarmState.DISARMED, "info", "disarmed (confirmed by HEARTBEAT)")
        if self.force or what != "disarm":
            # forced: ask again at once; else an arm or mode change that was still running when the
            # disarm was decided: now ask for the disarm
            self.request(modes, now)
            return DisarmNews(DisarmState.WAITING)
        return self._refused(now, detail)

    def _refused(self, now: float, detail: str) -> DisarmNews:
        self.refusals += 1
        n, cfg = self.refusals, self.config
        delay = min(2.0 ** (n - 1), DISARM_RETRY_MAX_S)
        self.retry_at = now + delay
        if n == cfg.disarm_warn_after:
            # the operator has to act: an error, so that --quiet shows it too
            return DisarmNews(DisarmState.WAITING, "error",
                              f"the vehicle refused to disarm {n} times ({detail}); it is landed at zero thrust: "
                              "disarm it by RC or its kill switch, or press Ctrl-C twice to force a disarm. quadii "
                              f"keeps asking every {DISARM_RETRY_MAX_S:g} s for up to {cfg.disarm_timeout_s:g} s")
        if n < cfg.disarm_warn_after:
            return DisarmNews(DisarmState.WAITING, "warning", f"disarm not confirmed ({detail}); asking again in "
                              f"{delay:g} s")
        return DisarmNews(DisarmState.WAITING)

    def wait(self, modes: ModeChanger, now: float, armed: bool | None) -> DisarmNews:
        """Between refused requests: notice a disarm by RC, retry when due, give up in the end."""
        if self.retry_at is None or self.force:
            return DisarmNews(DisarmState.WAITING)      # a request is running (its result decides)
        if armed is False:
            return DisarmNews(DisarmState.DISARMED, "info",
                              "disarmed (HEARTBEAT shows it: by RC, or by the vehicle itself)")
        first = self.first_at if self.first_at is not None else now
        if now - first >= self.config.disarm_timeout_s:
            return DisarmNews(DisarmState.GAVE_UP, "error",
                              f"the vehicle is still ARMED {now - first:.0f} s after the first disarm request "
                              f"({self.refusals} refusals); quadii stops streaming: disarm it by RC or its kill switch")
        if now >= self.retry_at:
            self.request(modes, now)
        return DisarmNews(DisarmState.WAITING)
