"""Trajectories one after another in time (e.g. take-off -> path -> land).

World ENU, z up, m; time s.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

from quadii.trajectory.base import Trajectory, TrajectoryBase, check_finite
from quadii.trajectory.blend import StartFromState
from quadii.types import ReferenceSample

__all__ = ["Concat"]


class Concat(TrajectoryBase):
    """Play ``pieces`` one after the other; piece ``k`` runs on its own clock from its start time.

    Every piece but the last must have a finite duration; the total duration is their
    sum (``math.inf`` if the last one is endless). At a boundary the later piece is
    sampled.

    Without ``blend_s`` the pieces are joined as given, so the caller must make each
    start where the previous one ends (the reference jumps otherwise). With ``blend_s``
    (s, > 0) every piece after the first is wrapped in
    :class:`~quadii.trajectory.blend.StartFromState` from the previous piece's held end
    (its end position and yaw, zero velocity and acceleration), so the joined reference
    is continuous up to acceleration, with bounded jerk; a piece shorter than ``blend_s``
    then lasts ``blend_s`` (the blend outlives it).
    """

    __slots__ = ("_pieces", "_starts")

    def __init__(self, pieces: Sequence[Trajectory], blend_s: float | None = None) -> None:
        items = list(pieces)
        if not items:
            raise ValueError("pieces = []: expected at least one trajectory")
        for i, piece in enumerate(items[:-1]):
            if not math.isfinite(piece.duration):
                raise ValueError(f"pieces[{i}] = {piece!r} is endless: only the last piece "
                                 "may have an infinite duration")
        if blend_s is not None:
            blend = check_finite(blend_s, "blend_s", "s")
            if blend <= 0.0:
                raise ValueError(f"blend_s = {blend_s!r}: expected a number > 0 s")
            joined: list[Trajectory] = [items[0]]
            for piece in items[1:]:
                end = joined[-1].sample(joined[-1].duration)
                joined.append(StartFromState(piece, end.position, end.velocity, end.yaw, blend,
                                             acceleration0=end.acceleration))
            items = joined
        starts = [0.0]
        for piece in items[:-1]:
            starts.append(starts[-1] + piece.duration)
        self._pieces = tuple(items)
        self._starts = tuple(starts)
        super().__init__(starts[-1] + items[-1].duration)

    @property
    def pieces(self) -> tuple[Trajectory, ...]:
        """The pieces as played (wrapped in StartFromState when ``blend_s`` was given)."""
        return self._pieces

    @property
    def starts(self) -> tuple[float, ...]:
        """Start time of each piece, s."""
        return self._starts

    def _evaluate(self, t: float) -> ReferenceSample:
        i = bisect_right(self._starts, t) - 1
        s = self._pieces[i].sample(t - self._starts[i])
        return ReferenceSample(t, s.position, s.velocity, s.acceleration, s.jerk, s.yaw,
                               s.yaw_rate, s.yaw_accel)

    def _end(self) -> ReferenceSample:
        last = self._pieces[-1]
        s = last.sample(last.duration)
        return ReferenceSample(self._duration, s.position, yaw=s.yaw)

    def __repr__(self) -> str:
        return f"Concat({list(self._pieces)!r})"
