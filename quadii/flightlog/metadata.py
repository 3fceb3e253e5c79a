"""The metadata records of a flight log: what the caller gives and what the writer adds.

An MCAP metadata record is a name and a ``str -> str`` map. :func:`flight_metadata` builds a
flight's records from typed values; :func:`normalize_metadata` turns the writer's ``metadata``
argument into records; :func:`default_quadii_record` is what the writer adds to the ``quadii``
record (format, versions, clocks, frames).
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Iterable, Mapping
from datetime import datetime, timezone
from typing import Any

import mcap

from quadii import __version__ as quadii_version
from quadii.flightlog.topics import FULL_PRECISION_KEY

__all__ = [
    "LOG_FORMAT",
    "MetadataArg",
    "default_quadii_record",
    "flight_metadata",
    "mcap_version",
    "metadata_value",
    "normalize_metadata",
]

#: Value of the ``format`` key of the ``quadii`` metadata record. Format 2: float32 fields with
#: float32's digits (:mod:`quadii.flightlog.float32`), raw frames without ``wall_time_s``,
#: ``msg_name`` and ``len`` (the log time, ``msg_id`` and the bytes say them). Format 1 logs
#: have them; the readers read both.
LOG_FORMAT = "quadii-flightlog/2"

#: The writer's ``metadata`` argument: record name -> key/value map, or flat ``str`` values
#: of the ``quadii`` record.
MetadataArg = Mapping[str, "str | Mapping[str, Any]"]


def metadata_value(v: Any) -> str:
    """A metadata value as text: strings as they are, anything else as JSON."""
    if isinstance(v, str):
        return v
    return json.dumps(v, default=str, ensure_ascii=False)


def iso_utc(ns: int) -> str:
    """ISO 8601 UTC time, ms resolution, of a Unix time in ns."""
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(timespec="milliseconds")


def flight_metadata(
    *,
    vehicle_name: str,
    controller_law: str,
    config: Mapping[str, str] | None = None,
    command_line: Iterable[str] | None = None,
    extra: Mapping[str, Mapping[str, Any]] | None = None,
    **quadii_fields: Any,
) -> dict[str, dict[str, str]]:
    """The metadata records of a flight, for ``FlightLogWriter(metadata=...)``.

    Args:
        vehicle_name: the vehicle's name (also in the file name).
        controller_law: e.g. ``"ii+do"`` or ``"nominal"``.
        config: the resolved configuration as YAML texts, e.g.
            ``{"vehicle": ..., "controller": ..., "trajectory": ..., "scenario": ...}``;
            becomes the ``config`` record.
        command_line: the command line (default ``sys.argv``).
        extra: further records, name -> key/value mapping.
        **quadii_fields: further keys of the ``quadii`` record (values made strings).

    The writer adds the software version, start time, clocks and frames to ``quadii``.
    """
    argv = list(sys.argv if command_line is None else command_line)
    records: dict[str, dict[str, str]] = {
        "quadii": {"vehicle": vehicle_name, "controller_law": controller_law,
                   "command_line": shlex.join(argv),
                   **{k: metadata_value(v) for k, v in quadii_fields.items()}},
    }
    if config:
        records["config"] = {k: metadata_value(v) for k, v in config.items()}
    for name, rec in (extra or {}).items():
        records[name] = {k: metadata_value(v) for k, v in rec.items()}
    return records


def normalize_metadata(metadata: MetadataArg | None) -> dict[str, dict[str, str]]:
    """Flat string values go into the ``quadii`` record; mapping values are records."""
    out: dict[str, dict[str, str]] = {"quadii": {}}
    for key, value in (metadata or {}).items():
        if isinstance(value, Mapping):
            out.setdefault(str(key), {}).update({str(k): metadata_value(v) for k, v in value.items()})
        else:
            out["quadii"][str(key)] = metadata_value(value)
    return out


def default_quadii_record(start_ns: int, flush_interval_s: float) -> dict[str, str]:
    """The keys the writer adds to the ``quadii`` record (the caller's keys win over them).

    Args:
        start_ns: the log's start, ground wall clock, ns since the Unix epoch.
        flush_interval_s: the writer's longest time between two flushes, s.
    """
    return {
        "format": LOG_FORMAT,
        "software_version": quadii_version,
        "start_time_utc": iso_utc(start_ns),
        "start_time_ns": str(start_ns),
        "log_time_clock": "ground wall clock, ns since the Unix epoch (log_time = publish_time)",
        "payload_time": "t_s: vehicle time, s (telemetry timestamps)",
        "frames": "world ENU, body FLU, quaternions [w,x,y,z] body->world, Euler Z-Y-X, SI units",
        "float32_fields": "numbers of a channel's float32_fields (channel metadata) are float32's "
                          "shortest digits: round them through float32 to get the values as flown, "
                          f"unless the message has {FULL_PRECISION_KEY}",
        "raw_frames": "receive/send time = log_time; msg_name from msg_id; length from data_b64",
        "flush_interval_s": repr(flush_interval_s),
        "python": sys.version.split()[0],
        "mcap_python": mcap_version(),
    }


def mcap_version() -> str:
    """The installed mcap library's version (``"unknown"`` without package metadata)."""
    try:
        from importlib.metadata import version

        return version("mcap")
    except Exception:  # pragma: no cover - metadata missing
        return str(getattr(mcap, "__version__", "unknown"))
