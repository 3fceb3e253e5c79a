"""Accepting the ground's SET_ATTITUDE_TARGET: validity, the stream's liveness, lockstep answers.

No I/O; times are vehicle seconds. Three parts:

* :func:`setpoint_problem`: why a frame must not reach the attitude loop ('' if it may);
* :class:`SetpointStream`: when valid setpoints came (PX4 allows OFFBOARD only while they
  stream at >= 2 Hz for more than a second; both personalities time their offboard loss on it);
* :class:`AnswerMatcher`: which setpoint answers the position frame lockstep waits for.
"""

from __future__ import annotations

import math
from collections import deque

from link.messages import AttitudeTargetMask, SetAttitudeTarget

#: time_boot_ms carries ms: a setpoint stamped within this of a position frame's time answers it, s
ANSWER_STAMP_TOLERANCE_S = 0.0015
_ANSWER_STAMP_TOLERANCE_MS = int(ANSWER_STAMP_TOLERANCE_S * 1000.0)     # the same, on whole ms
#: position frames remembered for learning how the ground stamps its setpoints (5 s at 100 Hz)
ANSWER_HISTORY_FRAMES = 500
#: setpoints in a row stamped with the time of a frame we sent before we trust the stamps (a
#: ground on its own clock matches one by chance, ten in a row only if it copies ours)
ANSWER_STAMP_MATCHES = 10
#: a gap longer than this between valid setpoints starts a new stream (>= 2 Hz), s
STREAM_GAP_S = 0.5

_RATE_BITS = (AttitudeTargetMask.BODY_ROLL_RATE_IGNORE | AttitudeTargetMask.BODY_PITCH_RATE_IGNORE
              | AttitudeTargetMask.BODY_YAW_RATE_IGNORE)


def setpoint_problem(m: SetAttitudeTarget, system_id: int, *, ardupilot: bool = False) -> str:
    """Why a SET_ATTITUDE_TARGET must not be applied ('' if it may).

    Both personalities: addressed to ``system_id``, a finite unit quaternion (|q| within 1e-3
    of 1, as ArduPilot's ``is_unit_length``), attitude not ignored, finite rates. PX4 rejects a
    thrust outside 0..1; ArduPilot clamps a finite one (``constrain_float``) and instead rejects
    an ignored thrust and rates ignored on some axes but not all (its handler then stops).
    """
    if m.target_system != system_id:
        return "wrong_target_system"
    q = m.attitude
    if not all(math.isfinite(v) for v in q):
        return "non_finite_quaternion"
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > 1e-3:
        return "non_unit_quaternion"
    if m.type_mask & AttitudeTargetMask.ATTITUDE_IGNORE:
        return "attitude_ignored"
    if not all(math.isfinite(v) for v in m.body_rates):
        return "non_finite_rates"
    thrust_used = not m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE
    if ardupilot:
        if not thrust_used:
            return "thrust_ignored"
        if not math.isfinite(m.thrust):
            return "thrust_out_of_range"
        if m.type_mask & _RATE_BITS not in (0, _RATE_BITS):
            return "rates_partly_ignored"
        return ""
    if thrust_used and (not math.isfinite(m.thrust) or not 0.0 <= m.thrust <= 1.0):
        return "thrust_out_of_range"
    return ""


class SetpointStream:
    """The times of the valid setpoints received, vehicle s.

    Attributes:
        last_t: the newest one (None before the first).
        start_t: the first of the current stream (gaps of at most :data:`STREAM_GAP_S`).
    """

    def __init__(self) -> None:
        self.last_t: float | None = None
        self.start_t: float | None = None

    def note(self, now: float) -> None:
        """A valid setpoint arrived at ``now``."""
        if self.last_t is None or now - self.last_t > STREAM_GAP_S:
            self.start_t = now
        self.last_t = now

    def streaming(self, now: float) -> bool:
        """Valid setpoints at >= 2 Hz for more than a second (PX4's condition for OFFBOARD)."""
        start, last = self.start_t, self.last_t
        return start is not None and last is not None and now - last <= STREAM_GAP_S and now - start > 1.0

    def silent_for(self, now: float) -> float:
        """Seconds since the newest valid setpoint (infinite before the first)."""
        return math.inf if self.last_t is None else now - self.last_t


class AnswerMatcher:
    """Which setpoint answers the position frame lockstep waits for.

    quadii's ground stamps each setpoint with the time of the sample it answers; a setpoint
    stamped earlier is a duplicate or a late answer to an older frame (a backlog the ground
    works through after it stalled, or an answer after a lockstep timeout), and taking it
    as the answer would leave the vehicle one frame behind the ground for the rest of the
    flight (each one more). Once ``ANSWER_STAMP_MATCHES`` setpoints in a row carried the
    time of a frame sent in the last ``ANSWER_HISTORY_FRAMES``, only a setpoint stamped at
    or after the awaited frame answers it. A ground that stamps with its own clock
    (MAVSDK, QGroundControl) is never learned, and any setpoint answers it.

    Attributes:
        awaiting: a position frame was sent and its answer has not come.
        stamped: the ground's stamps have been learned.
    """

    def __init__(self) -> None:
        self.awaiting = False
        self.stamped = False
        self._awaited_t = -math.inf
        #: until learned: the sent position frames' times (ms, newest last) and the matches in a row
        self._sent_ms: deque[int] = deque()
        self._sent_ms_set: set[int] = set()
        self._matches = 0

    def sent(self, t: float) -> None:
        """A position frame stamped ``t`` (s) was sent: wait for the setpoint answering it."""
        self.awaiting = True
        self._awaited_t = t
        if not self.stamped:
            ms = round(t * 1000.0)
            self._sent_ms.append(ms)
            self._sent_ms_set.add(ms)
            if len(self._sent_ms) > ANSWER_HISTORY_FRAMES:
                self._sent_ms_set.discard(self._sent_ms.popleft())

    def received(self, t: float) -> None:
        """A valid setpoint stamped ``t`` (s) arrived (call for every one: it learns the stamps)."""
        if self._answers(t):
            self.awaiting = False

    def _answers(self, t: float) -> bool:
        if not self.stamped:
            ms = round(t * 1000.0)
            sent = self._sent_ms_set
            if any(ms + d in sent for d in range(-_ANSWER_STAMP_TOLERANCE_MS, _ANSWER_STAMP_TOLERANCE_MS + 1)):
                self._matches += 1
                if self._matches >= ANSWER_STAMP_MATCHES:
                    self.stamped = True
                    self._sent_ms.clear()
                    self._sent_ms_set.clear()
            else:
                self._matches = 0
            if not self.stamped:
                return True
        return t >= self._awaited_t - ANSWER_STAMP_TOLERANCE_S
