"""The MCAP flight log: what ``quadii fly`` records and replay/plot tools read.

* :mod:`~quadii.flightlog.topics`: the topic catalogue (names, JSON Schemas, rates);
  ``README_TOPICS.md`` beside this file is its table.
* :mod:`~quadii.flightlog.writer`: :class:`FlightLogWriter`, non-blocking and crash safe
  (flushes every 0.25 s from its own thread; bounded queue; drops counted).
* :mod:`~quadii.flightlog.reader`: :func:`read_log` for complete and truncated files,
  :func:`recover_log`, :func:`topic_counts`, :func:`default_log_path`.
* :mod:`~quadii.flightlog.payloads`: builders of the payloads from quadii's typed values.

Messages are JSON with JSON Schemas (``foxglove.PoseInFrame`` and ``foxglove.Log`` where
one fits), which Foxglove and PlotJuggler open without plugins. ``log_time`` is the
ground's wall clock (ns since the Unix epoch); vehicle time is in the payloads (``t_s``).
"""

from quadii.flightlog.errors import LogError
from quadii.flightlog.reader import (
    FlightLogData,
    RawFrame,
    TopicInfo,
    default_log_path,
    read_log,
    recover_log,
    topic_counts,
)
from quadii.flightlog.topics import TOPICS, TopicSpec, topic_table_markdown, with_topics
from quadii.flightlog.writer import FlightLogWriter, LogStats, flight_metadata

__all__ = [
    "TOPICS",
    "FlightLogData",
    "FlightLogWriter",
    "LogError",
    "LogStats",
    "RawFrame",
    "TopicInfo",
    "TopicSpec",
    "default_log_path",
    "flight_metadata",
    "read_log",
    "recover_log",
    "topic_counts",
    "topic_table_markdown",
    "with_topics",
]
