"""Flight-log data for ``quadii plot``: the topics the figures need, as numpy arrays.

:func:`load_flight` reads only the topics the figures use (``fast_read_log(path, topics=...)``),
turns each into a time vector (vehicle time ``t_s``, s, sorted) and a value matrix (JSON
``null`` -> NaN), and checks that there is something to plot: a clear one-line
:class:`PlotInputError` (a :class:`~quadii.flightlog.LogError`) names the file and what is
missing otherwise. :func:`decimate` keeps long lines at a few thousand points (min/max per
bucket, so peaks survive) and :func:`match_exact` pairs two series on equal ``t_s``.
"""

from __future__ import annotations

import ast
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from quadii.flightlog import FlightLogData, LogError
from quadii.flightlog.fastread import fast_read_log
from quadii.rotation import euler_from_quat

__all__ = [
    "PLOT_TOPICS",
    "Event",
    "FlightData",
    "PlotInputError",
    "Series",
    "decimate",
    "gap_times",
    "insert_gaps",
    "load_flight",
    "match_exact",
]

FloatArray = npt.NDArray[np.float64]

POSITION = "/vehicle/local_position"
ATTITUDE = "/vehicle/attitude"
REFERENCE = "/ground/reference"
SETPOINT = "/ground/setpoint"
CONTROLLER = "/ground/controller"
ESTIMATES = "/vehicle/onboard_estimates"
PHASE = "/ground/phase"
FAILSAFE = "/ground/failsafe"

#: The topics the figures read (nothing else is decoded).
PLOT_TOPICS: tuple[str, ...] = (POSITION, ATTITUDE, REFERENCE, SETPOINT, CONTROLLER, ESTIMATES, PHASE, FAILSAFE)

_MCAP_MAGIC = b"\x89MCAP0\r\n"

#: A flight "left the ground" if the position spans more than this on some axis, m.
MOTION_THRESHOLD_M = 0.1


class PlotInputError(LogError):
    """A file cannot be plotted: missing, empty, not MCAP, or without the flight it needs."""


@dataclass(frozen=True)
class Series:
    """Samples of one topic: ``t`` (vehicle time, s, non-decreasing) and values ``v`` (N x k)."""

    t: FloatArray
    v: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def col(self, i: int) -> FloatArray:
        """Column ``i`` of the values."""
        return self.v[:, i]

    def after(self, t_min: float) -> Series:
        """The samples at ``t >= t_min``."""
        keep = self.t >= t_min
        return Series(self.t[keep], self.v[keep])

    def has_values(self) -> bool:
        """True if some value is finite."""
        return bool(len(self)) and bool(np.isfinite(self.v).any())


@dataclass(frozen=True)
class Event:
    """A phase change or a failsafe: vehicle time (s), name and text."""

    t: float
    name: str
    text: str


@dataclass
class FlightData:
    """What one log holds for the figures.

    Attributes:
        path: the file.
        stem: its name without ``.mcap``.
        law: the position law from the ``quadii`` metadata record (``controller_law``), or
            the first ``law`` of ``/ground/controller``, or ``"?"``.
        attitude_law: the onboard attitude law from the metadata, or ``""``.
        t0: the time origin, vehicle time, s: the first take-off phase, else the first position sample.
        t0_source: ``"take-off"`` or ``"first sample"``.
        t_end: the last position sample, vehicle time, s.
        position, velocity: ``/vehicle/local_position`` (m, m/s, world ENU).
        reference: ``/ground/reference`` position (m).
        attitude: ``/vehicle/attitude`` Euler angles (rad).
        desired: ``/ground/setpoint`` Euler angles (rad).
        thrust: ``/ground/setpoint`` normalized thrust (column 0) and collective f_bar (column 1, rad^2/s^2).
        mb: ``/ground/controller`` m/b estimate (rad^2/m).
        u: ``/ground/controller`` virtual input u (rad^2/s^2, world ENU).
        law_changes: when ``/ground/controller``'s ``law`` changes (e.g. a failsafe to nominal).
        d_hat, eta_hat: ``/vehicle/onboard_estimates`` (body FLU).
        phases, failsafes: ``/ground/phase`` and ``/ground/failsafe`` events with a time.
        fan_windows: ``(on, off)`` vehicle times of the fan (``simulation`` metadata).
        mb_true: the true m/b (``simulation`` metadata), or None.
        mb_nominal: the nominal m/b of the vehicle file given to the controller, or None.
        truncated: the log ends early (a killed writer).
        notes: what is missing or odd, for the figures' footers.
    """

    path: Path
    stem: str
    law: str
    attitude_law: str
    t0: float
    t0_source: str
    t_end: float
    position: Series
    velocity: Series
    reference: Series
    attitude: Series
    desired: Series
    thrust: Series
    mb: Series
    u: Series
    law_changes: list[Event]
    d_hat: Series
    eta_hat: Series
    phases: list[Event]
    failsafes: list[Event]
    fan_windows: list[tuple[float, float]]
    mb_true: float | None
    mb_nominal: float | None
    truncated: bool
    notes: list[str] = field(default_factory=list)
    label: str = ""


def _empty(k: int) -> Series:
    return Series(np.zeros(0), np.zeros((0, k)))


def _finite_float(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    f = float(x)
    return f if math.isfinite(f) else None


def _row(x: Any, k: int) -> list[float]:
    """One value as ``k`` floats (NaN where missing or not a number)."""
    if k == 1:
        x = [x]
    if not isinstance(x, list | tuple) or len(x) != k:
        return [math.nan] * k
    out = []
    for e in x:
        f = _finite_float(e)
        out.append(math.nan if f is None else f)
    return out


def _column(vals: list[Any], k: int) -> FloatArray:
    """``vals`` (each ``k`` numbers, or one number if ``k == 1``) as an N x k array; NaN where malformed."""
    n = len(vals)
    if k > 1:  # a row that is not a list of k values becomes NaN (e.g. eta_hat = null)
        nan_row = [None] * k
        vals = [x if type(x) is list and len(x) == k else nan_row for x in vals]
    try:  # fast path (JSON null -> NaN)
        arr = np.asarray(vals, dtype=np.float64)
        if arr.shape != ((n,) if k == 1 else (n, k)):
            raise ValueError("shape")
    except (TypeError, ValueError):  # strings, nested lists ...: element by element
        arr = np.asarray([_row(x, k) for x in vals], dtype=np.float64)
    return arr.reshape(n, k)


def _with_euler(payloads: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The payloads with ``euler_rad`` where a compact log left it out (derived from ``q_wxyz``).

    The same function the recorder uses (:func:`quadii.rotation.euler_from_quat`), so the angles
    are those a full log holds. Payloads are changed in place (they are this reader's copies).
    """
    for p in payloads:
        if "euler_rad" not in p:
            q = p.get("q_wxyz")
            if isinstance(q, list) and len(q) == 4 and all(isinstance(x, (int, float)) for x in q):
                p["euler_rad"] = list(euler_from_quat((float(q[0]), float(q[1]), float(q[2]), float(q[3]))))
    return payloads


def _series(payloads: Sequence[dict[str, Any]], keys: Sequence[tuple[str, int]]) -> Series:
    """``t_s`` and the columns ``keys`` (field, width) of ``payloads``, sorted by time.

    Messages without a finite ``t_s`` are dropped; a missing or malformed value is NaN (booleans
    count as numbers). Of consecutive messages with the same ``t_s`` the last one is kept.
    """
    width = sum(k for _, k in keys)
    ps = [p for p in payloads if isinstance(p, dict)]
    if not ps:
        return _empty(width)
    t = _column([p.get("t_s") for p in ps], 1)[:, 0]
    ok = np.isfinite(t)
    if not ok.all():
        ps = [p for p, good in zip(ps, ok.tolist(), strict=True) if good]
        t = t[ok]
        if not ps:
            return _empty(width)
    cols = [_column([p.get(key) for p in ps], k) for key, k in keys]
    v = np.concatenate(cols, axis=1) if len(cols) > 1 else cols[0]
    v[~np.isfinite(v)] = np.nan
    if np.any(np.diff(t) < 0):
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
    if t.shape[0] > 1:
        keep = np.append(t[1:] != t[:-1], True)
        if not keep.all():
            t, v = t[keep], v[keep]
    return Series(t, v)


def _events(payloads: Sequence[dict[str, Any]], name_key: str, text_keys: Sequence[str]) -> list[Event]:
    out = []
    for p in payloads:
        if not isinstance(p, dict):
            continue
        t = _finite_float(p.get("t_s"))
        if t is None:
            continue
        parts = [str(p[k]) for k in text_keys if p.get(k)]
        out.append(Event(t, str(p.get(name_key) or "?"), "; ".join(parts)))
    return out


def _fan_windows(text: str | None) -> list[tuple[float, float]]:
    if not text:
        return []
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return []
    out = []
    if isinstance(value, list | tuple):
        for w in value:
            if isinstance(w, list | tuple) and len(w) == 2:
                on, off = _finite_float(w[0]), _finite_float(w[1])
                if on is not None and off is not None and off > on:
                    out.append((on, off))
    return out


def _nominal_mb(vehicle_yaml: str | None) -> float | None:
    if not vehicle_yaml:
        return None
    try:
        doc = yaml.safe_load(vehicle_yaml)
    except yaml.YAMLError:
        return None
    if not isinstance(doc, dict):
        return None
    m, b = _finite_float(doc.get("mass_kg")), _finite_float(doc.get("thrust_coefficient"))
    return m / b if m is not None and b is not None and b > 0 else None


def _law_changes(payloads: Sequence[dict[str, Any]]) -> tuple[str | None, list[Event]]:
    first: str | None = None
    last: str | None = None
    changes = []
    for p in payloads:
        law = p.get("law") if isinstance(p, dict) else None
        if not isinstance(law, str):
            continue
        if first is None:
            first = law
        elif law != last:
            t = _finite_float(p.get("t_s"))
            if t is not None:
                changes.append(Event(t, law, f"law {last} -> {law}"))
        last = law
    return first, changes


def load_flight(path: str | os.PathLike[str]) -> FlightData:
    """Read one flight log for plotting.

    Raises:
        PlotInputError: the file is missing, empty, not an MCAP file, has no
            ``/vehicle/local_position`` samples, or is of a flight that never left the ground
            (no take-off phase and no motion).
    """
    p = Path(path)
    log = _read_plot_topics(p)
    position_all = _position_or_fail(p, log)
    phases = _events(log.payloads(PHASE), "phase", ["reason"])
    t0, t0_source = _time_origin(p, phases, position_all)

    meta_q = log.metadata.get("quadii", {})
    meta_sim = log.metadata.get("simulation", {})
    meta_cfg = log.metadata.get("config", {})
    controller_payloads = log.payloads(CONTROLLER)
    first_law, law_changes = _law_changes(controller_payloads)
    setpoint = _series(_with_euler(log.payloads(SETPOINT)),
                       [("euler_rad", 3), ("thrust", 1), ("collective_rad2ps2", 1)])
    controller = _series(controller_payloads, [("mb_estimate", 1), ("u", 3)])
    estimates = _series(log.payloads(ESTIMATES), [("d_hat", 3), ("eta_hat", 3)])
    return FlightData(
        path=p,
        stem=p.name[:-5] if p.name.endswith(".mcap") else p.name,
        law=meta_q.get("controller_law") or first_law or "?",
        attitude_law=meta_q.get("attitude_law", ""),
        t0=t0,
        t0_source=t0_source,
        t_end=float(np.nanmax(position_all.t)),
        position=Series(position_all.t, position_all.v[:, :3]),
        velocity=Series(position_all.t, position_all.v[:, 3:]),
        reference=_series(log.payloads(REFERENCE), [("position_m", 3)]),
        attitude=_series(_with_euler(log.payloads(ATTITUDE)), [("euler_rad", 3)]),
        desired=Series(setpoint.t, setpoint.v[:, :3]),
        thrust=Series(setpoint.t, setpoint.v[:, 3:5]),
        mb=Series(controller.t, controller.v[:, :1]),
        u=Series(controller.t, controller.v[:, 1:]),
        law_changes=law_changes,
        d_hat=Series(estimates.t, estimates.v[:, :3]),
        eta_hat=Series(estimates.t, estimates.v[:, 3:]),
        phases=phases,
        failsafes=_events(log.payloads(FAILSAFE), "kind", ["reason", "action"]),
        fan_windows=_fan_windows(meta_sim.get("fan_windows_s")),
        mb_true=_finite_float(_try_float(meta_sim.get("mb_true"))),
        mb_nominal=_nominal_mb(meta_cfg.get("vehicle")),
        truncated=log.truncated,
        notes=_log_notes(log),
    )


def _check_mcap_file(p: Path) -> None:
    """Raise :class:`PlotInputError` unless ``p`` is a non-empty file that starts with the MCAP magic."""
    if p.is_dir():
        raise PlotInputError(f"{p}: is a directory, not a flight log")
    if not p.exists():
        raise PlotInputError(f"{p}: no such file")
    try:
        size = p.stat().st_size
    except OSError as err:
        raise PlotInputError(f"{p}: cannot read: {err.strerror or err}") from err
    if size == 0:
        raise PlotInputError(f"{p}: empty file (0 bytes), not a flight log")
    try:
        with open(p, "rb") as fh:
            head = fh.read(len(_MCAP_MAGIC))
    except OSError as err:
        raise PlotInputError(f"{p}: cannot read: {err.strerror or err}") from err
    if head != _MCAP_MAGIC:
        if _MCAP_MAGIC.startswith(head):
            raise PlotInputError(f"{p}: the file ends inside the MCAP magic ({size} bytes): not a flight log")
        raise PlotInputError(f"{p}: not an MCAP file (it starts with {head!r}, an MCAP file with "
                             f"{_MCAP_MAGIC!r})")


def _read_plot_topics(p: Path) -> FlightLogData:
    """The log's :data:`PLOT_TOPICS`; :class:`PlotInputError` if it is not a readable MCAP file."""
    _check_mcap_file(p)
    try:
        log = fast_read_log(p, topics=PLOT_TOPICS)
    except PlotInputError:
        raise
    except LogError as err:
        raise PlotInputError(str(err).replace("\n", " ")) from err
    except (OSError, MemoryError) as err:
        raise PlotInputError(f"{p}: cannot read: {err}") from err
    if not log.messages and not log.metadata and not log.topics:
        raise PlotInputError(f"{p}: an MCAP file without any readable record ({log.error or 'empty'}): "
                             "nothing to plot")
    return log


def _position_or_fail(p: Path, log: FlightLogData) -> Series:
    """``/vehicle/local_position`` as position (m, columns 0-2) and velocity (m/s, columns 3-5).

    Raises:
        PlotInputError: no sample with a time and a position.
    """
    position_all = _series(log.payloads(POSITION), [("position_m", 3), ("velocity_mps", 3)])
    if not position_all.has_values():
        what = "no /vehicle/local_position messages" if not log.payloads(POSITION) else \
            "no /vehicle/local_position sample with a time and a position"
        trunc = f" (the file ends early: {log.error})" if log.truncated and log.error else ""
        raise PlotInputError(f"{p}: {what}: nothing to plot{trunc}")
    return position_all


def _time_origin(p: Path, phases: Sequence[Event], position_all: Series) -> tuple[float, str]:
    """``(t0, t0_source)``: the first take-off phase, else the first position sample (vehicle time, s).

    Raises:
        PlotInputError: no take-off phase and the position spans less than
            :data:`MOTION_THRESHOLD_M` on every axis (the flight never left the ground).
    """
    takeoffs = [e.t for e in phases if e.name == "takeoff"]
    pos = position_all.v[:, :3]
    span = float(np.nanmax(np.nanmax(pos, axis=0) - np.nanmin(pos, axis=0)))
    if not takeoffs and not span > MOTION_THRESHOLD_M:
        raise PlotInputError(
            f"{p}: the flight never left the ground (no take-off phase on /ground/phase and the position "
            f"moved {100.0 * span:.1f} cm, less than {100.0 * MOTION_THRESHOLD_M:.0f} cm): nothing to plot")
    if takeoffs:
        return takeoffs[0], "take-off"
    return float(position_all.t[0]), "first sample"


def _log_notes(log: FlightLogData) -> list[str]:
    """What is odd about the file itself (cut short, undecodable messages), for the footers."""
    notes: list[str] = []
    if log.truncated:
        notes.append(f"log cut short ({log.error or 'no summary'}): plotted up to its last complete chunk")
    if log.decode_errors:
        notes.append(f"{log.decode_errors} messages could not be decoded")
    return notes


def _try_float(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        return None


def match_exact(a: Series, b: Series) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The samples of ``a`` and ``b`` at the same ``t_s`` (exactly): ``(t, a_values, b_values)``."""
    t, ia, ib = np.intersect1d(a.t, b.t, assume_unique=True, return_indices=True)
    return t, a.v[ia], b.v[ib]


def decimate(t: FloatArray, y: FloatArray, max_points: int) -> tuple[FloatArray, FloatArray]:
    """At most about ``max_points`` samples of the line ``(t, y)``: the min and max of each bucket.

    Keeps the envelope (peaks, spikes) of long lines; short lines are returned as they are.
    NaN (gaps) are kept where a whole bucket is NaN.
    """
    n = int(t.shape[0])
    if max_points < 4 or n <= max_points:
        return t, y
    buckets = max_points // 2
    size = -(-n // buckets)
    buckets = -(-n // size)
    pad = buckets * size - n
    yy = np.concatenate([y, np.full(pad, np.nan)]).reshape(buckets, size)
    finite = np.isfinite(yy)
    lo = np.where(finite, yy, np.inf).argmin(axis=1)
    hi = np.where(finite, yy, -np.inf).argmax(axis=1)
    base = np.arange(buckets) * size
    idx = np.sort(np.stack([base + lo, base + hi], axis=1), axis=1).ravel()
    idx = np.unique(np.clip(np.concatenate([[0], idx, [n - 1]]), 0, n - 1))
    return t[idx], y[idx]


def gap_times(t: FloatArray, min_gap_s: float = 0.25) -> FloatArray:
    """Mid-times of the gaps of ``t``: steps longer than ``min_gap_s`` and 20 x the median step
    (lost telemetry), where a line should break instead of jumping straight across."""
    if t.shape[0] < 3:
        return np.zeros(0)
    dt = np.diff(t)
    gap = max(min_gap_s, 20.0 * float(np.median(dt)))
    where = np.nonzero(dt > gap)[0]
    return t[where] + 0.5 * dt[where]


def insert_gaps(t: FloatArray, y: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(t, y)`` with a NaN sample at each time of ``gaps`` (``y`` 1-D)."""
    if gaps.size == 0:
        return t, y
    idx = np.searchsorted(t, gaps)
    return np.insert(t, idx, gaps), np.insert(y, idx, np.nan)
