"""Smooth paths through waypoints, and the CSV / YAML waypoint file formats.

World ENU, z up, m; time s; yaw rad about z, counter-clockwise from east.

Path
----
:class:`Waypoints` passes through every waypoint at its time, starting and
ending at rest. By default it is the **minimum-jerk spline**: piecewise quintic,
minimizing the integral of the squared jerk, hence continuous in position,
velocity, acceleration, jerk and snap through every interior waypoint (velocity
is not zero there; the path may bulge a little between waypoints, like any
interpolating spline). With ``stop_at_waypoints=True`` each segment is instead
a rest-to-rest minimum-jerk quintic along the straight line (velocity and
acceleration zero at every waypoint, jerk bounded but stepping there): use it
for waits (repeat a waypoint with a later time) and for sharp corners.

Yaw (optional per waypoint) is interpolated the same way, turning the short way
between consecutive waypoints; a waypoint without a yaw keeps the previous one
(the first defaults to the ``yaw`` argument).

Timing: either every waypoint has a time ``t`` (s, the first 0, strictly
increasing), or none has and times are derived from ``max_speed`` (m/s) and
``max_yaw_rate`` (rad/s): segment times proportional to their length (or yaw
change), then scaled so that the peak speed (or yaw rate) of the whole path
equals the limit exactly; with ``stop_at_waypoints`` each segment gets
``1.875 * max(length / max_speed, |yaw change| / max_yaw_rate)`` (1.875 is the
peak of the minimum-jerk step's slope). Consecutive identical waypoints need
explicit times (closer than 1 um and turning less than 1 urad counts as identical).
Derived segment times are at least ``MIN_SEGMENT_S`` = 0.1 s and at least 1 % of
the longest segment's (slower than the limit there, never faster).

Bounds (:mod:`quadii.trajectory.limits`): coordinates within +-10000 m, yaws within
+-1000 rad, times at most 10000 s and at least 0.01 s apart.

CSV format
----------
A header row naming the columns, then one waypoint per row::

    # square at 1 m, yaw in rad, times in s   <- lines starting with '#' are comments
    x,y,z,yaw,t
    0,0,1,0,0
    1,0,1,,4          <- empty yaw: keep the previous yaw
    1,1,1,1.5708,8

Columns ``x``, ``y``, ``z`` (m) are required, ``yaw`` (rad) and ``t`` (s) optional,
in any order; ``x_m, y_m, z_m, yaw_rad, t_s`` are accepted as aliases. Blank lines
are ignored. If there is a ``t`` column every row must have a time.

YAML format
-----------
A mapping with one key ``points``: a list whose items are either ``[x, y, z]``
(m) or a mapping with ``position_m: [x, y, z]`` and optional ``yaw_rad`` and ``t_s``::

    points:
      - [0.0, 0.0, 1.0]
      - {position_m: [1.0, 0.0, 1.0], yaw_rad: 1.5708}
      - position_m: [1.0, 1.0, 1.0]

The same ``points`` list may be given inline in a trajectory config (see
:mod:`quadii.trajectory`). Errors in either format are
:class:`~quadii.errors.ConfigError` naming the file, the row or key, the value
and what was expected.
"""

from __future__ import annotations

import csv
import io
import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from quadii.configio import MAX_CONFIG_BYTES, ConfigNode, as_number, read_capped
from quadii.errors import ConfigError
from quadii.rotation import wrap_pi
from quadii.trajectory.base import TrajectoryBase, as_vec3, check_finite
from quadii.trajectory.limits import (
    MAX_ANGLE_RAD,
    MAX_DISTANCE_M,
    MAX_SPEED_MPS,
    MAX_TIME_S,
    MIN_SPEED_MPS,
    MIN_TIME_S,
)
from quadii.trajectory.polynomial import (
    Quintic,
    eval_quintic,
    min_jerk_knot_derivatives,
    peak_abs_rate,
    peak_speed,
    quintic_coefficients,
)
from quadii.types import ReferenceSample

__all__ = [
    "Waypoint",
    "WaypointError",
    "Waypoints",
    "load_waypoints",
    "waypoints_from_node",
]

_REST_TO_REST_PEAK = 1.875  # max of d/ds (10 s^3 - 15 s^4 + 6 s^5)
_SAME_POINT_M = 1e-6  # consecutive waypoints closer than this (and turning less than
_SAME_YAW_RAD = 1e-6  # this) are the same point: they need explicit times
_MIN_SPAN = 1e-2  # derived segment times are at least this fraction of the longest one
MIN_SEGMENT_S = 0.1
"""Shortest derived segment time, s (a 1 mm hop must not become a jerk spike)."""
_POSITION_EXPECTED = f"3 numbers, each >= {-MAX_DISTANCE_M:g} and <= {MAX_DISTANCE_M:g} (m)"
_YAW_EXPECTED = f"a number >= {-MAX_ANGLE_RAD:g} and <= {MAX_ANGLE_RAD:g} (rad)"


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One waypoint.

    Attributes:
        position: world ENU, m.
        yaw: rad, or ``None`` to keep the previous waypoint's yaw.
        t: time of arrival from the trajectory's start, s, or ``None`` (derived).
    """

    position: tuple[float, float, float]
    yaw: float | None = None
    t: float | None = None


class WaypointError(ValueError):
    """A waypoint list is invalid; ``index`` (None: the whole list) and ``field`` say where."""

    def __init__(self, index: int | None, field: str, value: object, expected: str) -> None:
        self.index = index
        self.field = field
        self.value = value
        self.expected = expected
        where = "waypoints" if index is None else f"waypoint {index}"
        super().__init__(f"{where}: {field} = {value!r}: expected {expected}")


class Waypoints(TrajectoryBase):
    """A smooth rest-to-rest path through waypoints (see the module docstring).

    Args:
        points: at least two :class:`Waypoint`.
        max_speed: peak speed when times are derived, m/s (> 0).
        max_yaw_rate: peak yaw rate when times are derived, rad/s (> 0).
        stop_at_waypoints: rest-to-rest segments instead of the minimum-jerk spline.
        yaw: yaw of the first waypoint if it gives none, rad.

    Raises:
        WaypointError: a waypoint is invalid (``index`` and ``field`` say which).
    """

    __slots__ = ("_coeffs", "_points", "_stop", "_times")

    def __init__(self, points: Sequence[Waypoint], *, max_speed: float = 0.5,
                 max_yaw_rate: float = 1.0, stop_at_waypoints: bool = False,
                 yaw: float = 0.0) -> None:
        vmax = check_finite(max_speed, "max_speed", "m/s")
        rmax = check_finite(max_yaw_rate, "max_yaw_rate", "rad/s")
        if vmax <= 0.0 or rmax <= 0.0:
            raise ValueError(f"max_speed = {max_speed!r}, max_yaw_rate = {max_yaw_rate!r}: "
                             "expected numbers > 0")
        pts = list(points)
        if len(pts) < 2:
            raise WaypointError(None, "count", len(pts), "at least 2 waypoints")
        positions = []
        for i, p in enumerate(pts):
            try:
                position = as_vec3(p.position, "position")
            except ValueError:
                raise WaypointError(i, "position", p.position, _POSITION_EXPECTED) from None
            if max(abs(v) for v in position) > MAX_DISTANCE_M:
                raise WaypointError(i, "position", p.position, _POSITION_EXPECTED)
            positions.append(position)
        yaws = self._unwrapped_yaws(pts, check_finite(yaw, "yaw", "rad"))
        times = self._check_times(pts)
        self._stop = bool(stop_at_waypoints)
        channels = [[p[0] for p in positions], [p[1] for p in positions],
                    [p[2] for p in positions], yaws]
        if times is None:
            times = self._derive_times(positions, yaws, channels, vmax, rmax)
        self._times = tuple(times)
        self._coeffs = self._fit(self._times, channels)
        self._points = tuple(Waypoint(p, wrap_pi(y), t)
                             for p, y, t in zip(positions, yaws, self._times, strict=True))
        super().__init__(self._times[-1])

    # -- construction helpers ---------------------------------------------------------
    @staticmethod
    def _unwrapped_yaws(pts: Sequence[Waypoint], first: float) -> list[float]:
        yaws: list[float] = []
        for i, p in enumerate(pts):
            if p.yaw is None:
                yaws.append(yaws[-1] if yaws else first)
                continue
            if not math.isfinite(p.yaw):
                raise WaypointError(i, "yaw", p.yaw, "a finite number (rad)")
            if abs(p.yaw) > MAX_ANGLE_RAD:
                raise WaypointError(i, "yaw", p.yaw, _YAW_EXPECTED)
            yaws.append(yaws[-1] + wrap_pi(p.yaw - yaws[-1]) if yaws else float(p.yaw))
        return yaws

    @staticmethod
    def _check_times(pts: Sequence[Waypoint]) -> list[float] | None:
        given = [p.t is not None for p in pts]
        if not any(given):
            return None
        if not all(given):
            i = given.index(False)
            raise WaypointError(i, "t", None, "a time, as every other waypoint has one (s)")
        times: list[float] = []
        for i, p in enumerate(pts):
            assert p.t is not None
            t = float(p.t)
            if i == 0 and t != 0.0:
                raise WaypointError(0, "t", p.t, "0 for the first waypoint (s)")
            if not math.isfinite(t):
                raise WaypointError(i, "t", p.t, "a finite number (s)")
            if t > MAX_TIME_S:
                raise WaypointError(i, "t", p.t, f"a number <= {MAX_TIME_S:g} (s)")
            if i > 0 and not t > times[-1]:
                raise WaypointError(i, "t", p.t,
                                    f"a time > {times[-1]:g} s (the previous waypoint's)")
            # a gap far below one position-loop step makes the quintics' 1 / h^5 overflow
            if i > 0 and not t >= times[-1] + MIN_TIME_S:
                raise WaypointError(i, "t", p.t, f"a time >= {times[-1] + MIN_TIME_S:g} s (the previous "
                                    f"waypoint's + {MIN_TIME_S:g} s)")
            times.append(t)
        return times

    def _derive_times(self, positions: Sequence[tuple[float, float, float]],
                      yaws: Sequence[float], channels: list[list[float]], vmax: float,
                      rmax: float) -> list[float]:
        spans: list[float] = []
        for i in range(len(positions) - 1):
            d = math.dist(positions[i], positions[i + 1])
            turn = abs(yaws[i + 1] - yaws[i])
            h = max(d / vmax, turn / rmax)
            if d < _SAME_POINT_M and turn < _SAME_YAW_RAD:
                raise WaypointError(i + 1, "position", positions[i + 1],
                                    "a point different from the previous waypoint's "
                                    "(or give times to wait at a point)")
            spans.append(h * _REST_TO_REST_PEAK if self._stop else h)
        # keep very short segments from dominating (the spline's peaks are rescaled below)
        floor = _MIN_SPAN * max(spans)
        spans = [max(h, floor) for h in spans]
        if not self._stop:
            # the spline's speeds scale exactly as 1/k when every time is scaled by k
            k = self._peak_ratio(spans, channels, vmax, rmax)
            spans = [h * k for h in spans]
        if min(spans) < MIN_SEGMENT_S:
            spans = [max(h, MIN_SEGMENT_S) for h in spans]
            if not self._stop:  # lengthening segments rarely raises a peak; if it did, rescale
                k = self._peak_ratio(spans, channels, vmax, rmax)
                if k > 1.0:
                    spans = [h * k for h in spans]
        return _cumulative(spans)

    def _peak_ratio(self, spans: list[float], channels: list[list[float]], vmax: float,
                    rmax: float) -> float:
        """max(peak speed / vmax, peak yaw rate / rmax) of the spline timed by ``spans``."""
        coeffs = self._fit(_cumulative(spans), channels)
        speed = peak_speed([c[:3] for c in coeffs], spans)
        rate = peak_abs_rate([c[3] for c in coeffs], spans)
        return max(speed / vmax, rate / rmax)

    def _fit(self, times: Sequence[float], channels: list[list[float]]) -> list[list[Quintic]]:
        """Per segment, the quintic of each channel (x, y, z, yaw)."""
        n = len(times) - 1
        if self._stop:
            knots = [[(0.0, 0.0)] * (n + 1) for _ in channels]
        else:
            knots = min_jerk_knot_derivatives(times, channels)
        out: list[list[Quintic]] = []
        for i in range(n):
            h = times[i + 1] - times[i]
            seg = []
            for c, vals in enumerate(channels):
                v0, a0 = knots[c][i]
                v1, a1 = knots[c][i + 1]
                seg.append(quintic_coefficients(vals[i], v0, a0, vals[i + 1], v1, a1, h))
            out.append(seg)
        return out

    # -- properties -------------------------------------------------------------------
    @property
    def times(self) -> tuple[float, ...]:
        """Time of each waypoint, s (the segment boundaries)."""
        return self._times

    @property
    def points(self) -> tuple[Waypoint, ...]:
        """The waypoints with their resolved yaw (wrapped) and time."""
        return self._points

    @property
    def stop_at_waypoints(self) -> bool:
        return self._stop

    # -- sampling ---------------------------------------------------------------------
    def _evaluate(self, t: float) -> ReferenceSample:
        times = self._times
        i = bisect_right(times, t) - 1
        last = len(self._coeffs) - 1
        if i > last:
            i = last
        tau = t - times[i]
        cx, cy, cz, cyaw = self._coeffs[i]
        x = eval_quintic(cx, tau)
        y = eval_quintic(cy, tau)
        z = eval_quintic(cz, tau)
        yaw = eval_quintic(cyaw, tau)
        return ReferenceSample(
            t,
            (x[0], y[0], z[0]),
            (x[1], y[1], z[1]),
            (x[2], y[2], z[2]),
            (x[3], y[3], z[3]),
            wrap_pi(yaw[0]),
            yaw[1],
            yaw[2],
        )

    def _end(self) -> ReferenceSample:
        last = self._points[-1]
        return ReferenceSample(self._duration, last.position,
                               yaw=0.0 if last.yaw is None else last.yaw)

    def __repr__(self) -> str:
        return (f"Waypoints({len(self._points)} points, duration={self._duration:g} s, "
                f"stop_at_waypoints={self._stop})")


def _cumulative(spans: Sequence[float]) -> list[float]:
    times = [0.0]
    for h in spans:
        times.append(times[-1] + h)
    return times


# -- files ----------------------------------------------------------------------------

_CSV_COLUMNS = {"x": "x", "x_m": "x", "y": "y", "y_m": "y", "z": "z", "z_m": "z",
                "yaw": "yaw", "yaw_rad": "yaw", "t": "t", "t_s": "t"}
_CSV_UNITS = {"x": "m", "y": "m", "z": "m", "yaw": "rad", "t": "s"}


#: accepted range of each field (quadii.trajectory.limits)
_CSV_RANGES = {"x": (-MAX_DISTANCE_M, MAX_DISTANCE_M), "y": (-MAX_DISTANCE_M, MAX_DISTANCE_M),
               "z": (-MAX_DISTANCE_M, MAX_DISTANCE_M), "yaw": (-MAX_ANGLE_RAD, MAX_ANGLE_RAD),
               "t": (0.0, MAX_TIME_S)}


def _csv_number(path: Path, row: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    field = _CSV_COLUMNS[column]
    low, high = _CSV_RANGES[field]
    if not math.isfinite(value):
        raise ConfigError(f"{path}: row {row}, column {column} = {text!r}: "
                          f"expected a finite number ({_CSV_UNITS[field]})")
    if not low <= value <= high:
        raise ConfigError(f"{path}: row {row}, column {column} = {text!r}: "
                          f"expected a number >= {low:g} and <= {high:g} ({_CSV_UNITS[field]})")
    return value


def _load_csv(path: Path) -> tuple[list[Waypoint], list[str], dict[str, str]]:
    """Waypoints, a label per waypoint (``row N``) and the header's name for each field."""
    try:
        # capped like every config read: a path of /dev/zero must not be read without bound
        text = read_capped(path, MAX_CONFIG_BYTES, "waypoint file").decode("utf-8")
        lines = list(enumerate(io.StringIO(text, newline=""), start=1))
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: file not found") from err
    except (OSError, UnicodeDecodeError, ValueError) as err:   # ValueError: a NUL in the path
        raise ConfigError(f"{path!r}: cannot read: {err}") from err
    rows = [(n, line) for n, line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise ConfigError(f"{path}: empty: expected a header row 'x,y,z[,yaw][,t]' and waypoints")
    parsed = [(n, [cell.strip() for cell in next(csv.reader([line]), [])]) for n, line in rows]
    header_row, header = parsed[0]
    names: dict[str, str] = {}  # field -> header text
    index: dict[str, int] = {}
    for col, name in enumerate(header):
        field = _CSV_COLUMNS.get(name.lower())
        if field is None or field in index:
            why = "a column given once" if field is not None else "a column name"
            raise ConfigError(f"{path}: row {header_row} (header), column {col + 1} = {name!r}: "
                              f"expected {why} among x, y, z, yaw, t "
                              "(or x_m, y_m, z_m, yaw_rad, t_s)")
        names[field] = name
        index[field] = col
    for field in ("x", "y", "z"):
        if field not in index:
            raise ConfigError(f"{path}: row {header_row} (header) = {','.join(header)!r}: "
                              f"missing column {field}: expected x, y, z and optionally yaw, t")
    points: list[Waypoint] = []
    labels: list[str] = []
    for n, cells in parsed[1:]:
        if len(cells) != len(header):
            raise ConfigError(f"{path}: row {n} = {','.join(cells)!r}: expected {len(header)} "
                              f"values ({','.join(header)})")
        pos = tuple(_csv_number(path, n, names[f], cells[index[f]]) for f in ("x", "y", "z"))
        yaw = None
        if "yaw" in index and cells[index["yaw"]] != "":
            yaw = _csv_number(path, n, names["yaw"], cells[index["yaw"]])
        t = None
        if "t" in index:
            if cells[index["t"]] == "":
                raise ConfigError(f"{path}: row {n}, column {names['t']} = '': expected a time "
                                  "(s); with a t column every row needs one")
            t = _csv_number(path, n, names["t"], cells[index["t"]])
        points.append(Waypoint((pos[0], pos[1], pos[2]), yaw, t))
        labels.append(f"row {n}")
    return points, labels, names


def _points_from_node(node: ConfigNode, key: str) -> tuple[list[Waypoint], list[str]]:
    """Parse the ``points`` list under ``key``: items ``[x, y, z]`` or mappings."""
    items = node.raw(key)
    expected_item = (f"a list [x, y, z] (m, each >= {-MAX_DISTANCE_M:g} and <= {MAX_DISTANCE_M:g}) or a "
                     "mapping with position_m: [x, y, z] and optional yaw_rad, t_s")
    if not isinstance(items, list):
        raise node.error(key, items, "a list of waypoints, each " + expected_item)
    points: list[Waypoint] = []
    labels: list[str] = []
    for i, item in enumerate(items):
        label = f"{key}[{i}]"
        if isinstance(item, list):
            # numbers as ConfigNode.vector takes them (YAML 1.1 reads 1e-3 as a string)
            xyz = [as_number(v) for v in item]
            if len(xyz) != 3 or any(v is None or abs(v) > MAX_DISTANCE_M for v in xyz):
                raise node.error(label, item, expected_item)
            x, y, z = (float(v) for v in xyz if v is not None)
            points.append(Waypoint((x, y, z)))
        elif isinstance(item, dict):
            child = ConfigNode(item, node.source, node.key_path(label))
            pos = child.vector("position_m", 3, minimum=-MAX_DISTANCE_M, maximum=MAX_DISTANCE_M, unit="m")
            yaw = (child.number("yaw_rad", minimum=-MAX_ANGLE_RAD, maximum=MAX_ANGLE_RAD, unit="rad")
                   if child.has("yaw_rad") else None)
            t = child.number("t_s", minimum=0.0, maximum=MAX_TIME_S, unit="s") if child.has("t_s") else None
            child.finish()
            points.append(Waypoint((pos[0], pos[1], pos[2]), yaw, t))
        else:
            raise node.error(label, item, expected_item)
        labels.append(node.key_path(label))
    return points, labels


def load_waypoints(path: str | Path) -> list[Waypoint]:
    """Read a waypoint file (``.csv``, or ``.yaml`` / ``.yml``), without building a path."""
    return _load_file(Path(path))[0]


def _load_file(path: Path) -> tuple[list[Waypoint], list[str], dict[str, str]]:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _load_csv(path)
    if suffix in (".yaml", ".yml"):
        node = ConfigNode.load(path)
        points, labels = _points_from_node(node, "points")
        node.finish()
        return points, labels, _YAML_FIELDS
    raise ConfigError(f"{path}: unknown waypoint file type {suffix!r}: "
                      "expected .csv, .yaml or .yml")


_YAML_FIELDS = {"position": "position_m", "yaw": "yaw_rad", "t": "t_s", "count": "points"}


def _build(points: list[Waypoint], labels: list[str], fields: dict[str, str], source: str,
           list_key: str, *, csv_style: bool, max_speed: float, max_yaw_rate: float,
           stop_at_waypoints: bool, yaw: float) -> Waypoints:
    try:
        return Waypoints(points, max_speed=max_speed, max_yaw_rate=max_yaw_rate,
                         stop_at_waypoints=stop_at_waypoints, yaw=yaw)
    except WaypointError as err:
        if err.index is None:
            raise ConfigError(f"{source}: {list_key}: {len(points)} waypoints: "
                              f"expected {err.expected}") from err
        label = labels[err.index]
        if csv_style:
            column = fields.get(err.field, "x,y,z" if err.field == "position" else err.field)
            where = f"{label}, column {column}"
        else:
            where = f"{label}.{fields.get(err.field, err.field)}"
        value = err.value
        shown = list(value) if isinstance(value, tuple) else value
        raise ConfigError(f"{source}: {where} = {shown!r}: expected {err.expected}") from err


_FILE_EXPECTED = "a readable .csv, .yaml or .yml waypoint file (relative to the config file)"


def _waypoint_file(node: ConfigNode, base_dir: Path) -> Path:
    """The path under ``file`` (relative to ``base_dir``); a name no file can have is a key error."""
    name = node.string("file")
    if not name.strip() or "\0" in name:
        raise node.error("file", name, _FILE_EXPECTED)
    path = Path(name)
    return path if path.is_absolute() else base_dir / path


def _referenced_file(node: ConfigNode, path: Path) -> tuple[list[Waypoint], list[str], dict[str, str]]:
    """Load the waypoint file ``node`` names; a missing / unreadable / unknown-type file is an
    error naming the config file and its ``file`` key (errors inside the file name that file)."""
    if path.suffix.lower() not in (".csv", ".yaml", ".yml"):
        raise node.error("file", node.raw("file"), f"{_FILE_EXPECTED}, not a {path.suffix or 'suffix-less'} "
                                                   "file")
    try:
        return _load_file(path)
    except ConfigError as err:
        if isinstance(err.__cause__, (OSError, ValueError)):   # not found, a directory, NUL, bad UTF-8
            raise node.error("file", node.raw("file"), f"{_FILE_EXPECTED}: {err}") from err
        raise


def waypoints_from_node(node: ConfigNode, base_dir: Path) -> Waypoints:
    """Build :class:`Waypoints` from a ``kind: waypoints`` mapping (keys: :mod:`quadii.trajectory`).

    Reads ``file`` (relative to ``base_dir``) or inline ``points``, and ``max_speed_mps``,
    ``max_yaw_rate_radps``, ``stop_at_waypoints``, ``yaw_rad``. Does not call ``node.finish()``.
    """
    has_file, has_points = node.has("file"), node.has("points")
    if has_file == has_points:
        if has_file:
            raise ConfigError(f"{node.source}: {node.key_path('points')}: expected either file "
                              "or points, not both")
        raise node.missing("points", "either file: (a .csv/.yaml waypoint file) "
                           "or points: (a list)")
    stop = node.boolean("stop_at_waypoints", False)
    yaw = node.number("yaw_rad", 0.0, minimum=-MAX_ANGLE_RAD, maximum=MAX_ANGLE_RAD, unit="rad")
    vmax = node.number("max_speed_mps", 0.5, minimum=MIN_SPEED_MPS, maximum=MAX_SPEED_MPS, unit="m/s")
    rmax = node.number("max_yaw_rate_radps", 1.0, minimum=MIN_SPEED_MPS, maximum=MAX_SPEED_MPS,
                       unit="rad/s")
    if has_file:
        path = _waypoint_file(node, base_dir)
        points, labels, fields = _referenced_file(node, path)
        source, list_key, csv_style = str(path), "points", path.suffix.lower() == ".csv"
    else:
        points, labels = _points_from_node(node, "points")
        fields = _YAML_FIELDS
        source, list_key, csv_style = node.source, node.key_path("points"), False
    if points and all(p.t is not None for p in points):
        for key in ("max_speed_mps", "max_yaw_rate_radps"):
            if node.has(key):
                raise node.error(key, node.raw(key), "no speed limit: the waypoints have times, "
                                 "so the limit would be ignored")
    return _build(points, labels, fields, source, list_key, csv_style=csv_style,
                  max_speed=vmax, max_yaw_rate=rmax, stop_at_waypoints=stop, yaw=yaw)
