"""The vehicle's recent path, for ``/vehicle/path`` (a trail in Foxglove's 3D panel).

Keeps one pose every ``sample_period_s`` of vehicle time over the last ``span_s``, and says
when the next path message is due (every ``publish_period_s`` of vehicle time). No I/O; time
is the vehicle time of the samples, s.
"""

from __future__ import annotations

import math
from collections import deque

from quadii.types import Quat, Vec3

#: the trail's defaults: the last 10 s at 10 Hz, published at 1 Hz (about 13 kB of JSON each)
SPAN_S = 10.0
SAMPLE_PERIOD_S = 0.1
PUBLISH_PERIOD_S = 1.0


class Trail:
    """The recent poses (world ENU, m; attitude body FLU -> ENU), oldest first."""

    def __init__(self, span_s: float = SPAN_S, sample_period_s: float = SAMPLE_PERIOD_S,
                 publish_period_s: float = PUBLISH_PERIOD_S) -> None:
        if not (0.0 < sample_period_s <= span_s and publish_period_s > 0.0):
            raise ValueError(f"trail: expected 0 < sample_period_s ({sample_period_s}) <= span_s ({span_s}) "
                             f"and publish_period_s ({publish_period_s}) > 0, s")
        self.span_s = span_s
        self.sample_period_s = sample_period_s
        self.publish_period_s = publish_period_s
        self._poses: deque[tuple[float, Vec3, Quat]] = deque(maxlen=math.ceil(span_s / sample_period_s) + 1)
        self._next_sample = -math.inf
        self._next_publish = -math.inf

    def add(self, t: float, position: Vec3, attitude: Quat) -> bool:
        """Take the sample at vehicle time ``t`` if one is due; True when a path message is due now.

        A non-finite time or position is not taken (a path with NaN draws nothing sensible).
        """
        if not (math.isfinite(t) and all(math.isfinite(v) for v in position)):
            return False
        if t < self._next_sample - self.span_s:      # the clock went back (a new vehicle boot): start over
            self._poses.clear()
            self._next_sample = self._next_publish = -math.inf
        if t >= self._next_sample:
            self._poses.append((t, position, attitude))
            self._next_sample = max(self._next_sample + self.sample_period_s, t + 0.5 * self.sample_period_s) \
                if math.isfinite(self._next_sample) else t + self.sample_period_s
            while self._poses and self._poses[0][0] < t - self.span_s:
                self._poses.popleft()
        if t >= self._next_publish:
            self._next_publish = t + self.publish_period_s
            return True
        return False

    def poses(self) -> list[tuple[Vec3, Quat]]:
        """The poses kept, oldest first."""
        return [(p, q) for _, p, q in self._poses]
