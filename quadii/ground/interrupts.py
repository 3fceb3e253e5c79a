"""The operator's interrupts (Ctrl-C, SIGTERM): the first lands, a deliberate second one kills.

Two presses a fraction of a second apart are one impatient gesture, not a decision to cut the
motors in the air: a press within :data:`KILL_GUARD_S` of the first is ignored (and said so),
and only a later one is the kill switch. The policy has no I/O and takes time as an argument
(wall s, the runner's monotonic clock).
"""

from __future__ import annotations

import enum

#: a second interrupt sooner than this after the first is ignored, wall s
KILL_GUARD_S = 0.5

ANNOUNCE_LANDING = "Ctrl-C: landing; press Ctrl-C again to kill the motors"
ANNOUNCE_IGNORED = (f"Ctrl-C again within {KILL_GUARD_S:g} s of the first: ignored (still landing); "
                    "to kill the motors, press Ctrl-C once more")


class Press(enum.Enum):
    """What one interrupt means."""

    ABORT = "abort"          # the first: land (or stop, before arming)
    IGNORED = "ignored"      # too soon after the first: not a kill
    KILL = "kill"            # a deliberate later one: the kill switch


class InterruptPolicy:
    """Classifies interrupts in the order they came: :meth:`press` each one with its time."""

    def __init__(self, guard_s: float = KILL_GUARD_S) -> None:
        self.guard_s = guard_s
        self.first_at: float | None = None

    def press(self, t: float) -> Press:
        if self.first_at is None:
            self.first_at = t
            return Press.ABORT
        if t - self.first_at < self.guard_s:
            return Press.IGNORED
        return Press.KILL
