"""``quadii fly --live``: the flight log's topics, live, on a Foxglove WebSocket server.

Foxglove (the app, or its web version) connects to ``ws://127.0.0.1:PORT`` ("Open connection"
-> "Foxglove WebSocket") and sees the same topics, schemas and payloads as in the MCAP log
(:mod:`quadii.flightlog.topics`: ``/vehicle/pose``, ``/vehicle/tf``, ``/vehicle/path``,
``/ground/reference``, ...; the raw frames ``/mavlink/rx`` and ``/mavlink/tx`` are log-only), while
the flight runs. The server is `foxglove-sdk <https://pypi.org/project/foxglove-sdk/>`_ (the
``live`` extra: ``pip install 'quadii[live]'``); it listens on 127.0.0.1 only, unless told otherwise.

A message costs its JSON encoding only while a client is subscribed to its topic; publishing
never blocks the flight (the SDK queues per client and drops for a client that falls behind).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from quadii.errors import ConfigError
from quadii.flightlog.topics import TOPICS, TopicSpec

DEFAULT_PORT = 8765
#: topics never streamed: the raw frames (bytes as base64: large, and only for replay)
LOG_ONLY_TOPICS = frozenset({"/mavlink/rx", "/mavlink/tx"})


def _finite(value: Any) -> Any:
    """``value`` with non-finite floats as None, as the log writes them (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


class LiveServer:
    """A Foxglove WebSocket server with one channel per log topic (all advertised from the start).

    Args:
        host, port: where it listens (port 0: a free one; see :attr:`port`).
        topics: the catalogue (default: the log's).

    Raises:
        ConfigError: foxglove-sdk is not installed, or the port cannot be opened.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 topics: Mapping[str, TopicSpec] = TOPICS) -> None:
        try:
            import foxglove
        except ImportError as err:
            raise ConfigError("--live: needs the Foxglove SDK: pip install 'quadii[live]' "
                              "(or pip install foxglove-sdk)") from err
        self._foxglove = foxglove
        self._topics = topics
        self._context = foxglove.Context()        # our own: nothing else logged into it
        try:
            self._server = foxglove.start_server(name="quadii", host=host, port=port, context=self._context)
        except Exception as err:      # the SDK raises its own error types (a port in use, ...)
            raise ConfigError(f"--live: cannot listen on {host}:{port}: {err}") from err
        self._channels: dict[str, Any] = {}
        self.host = host
        for topic in topics:          # advertised at once: a client sees every topic before it flows
            if topic not in LOG_ONLY_TOPICS:
                self._channel(topic)

    @property
    def port(self) -> int:
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _channel(self, topic: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            spec = self._topics[topic]
            schema = self._foxglove.Schema(name=spec.schema_name, encoding="jsonschema", data=spec.schema_bytes())
            ch = self._foxglove.Channel(topic, schema=schema, message_encoding="json", context=self._context)
            self._channels[topic] = ch
        return ch

    def publish(self, topic: str, payload: Mapping[str, Any], log_time_ns: int | None = None) -> None:
        """One message of a log topic (the recorder's ``live`` hook); unknown and log-only topics are
        not streamed."""
        if topic in LOG_ONLY_TOPICS or topic not in self._topics:
            return
        ch = self._channel(topic)
        if not ch.has_sinks():
            return
        data = json.dumps(_finite(payload), separators=(",", ":"), default=str).encode("utf-8")
        ch.log(data, log_time=log_time_ns)

    def __call__(self, topic: str, payload: Mapping[str, Any]) -> None:
        self.publish(topic, payload)

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()
        self._server.stop()


def start_live(port: int, recorder: object | None, host: str = "127.0.0.1") -> LiveServer:
    """The server for ``fly --live``, hooked to the flight's recorder (its ``live`` attribute).

    Raises ConfigError without a recorder (``--no-log``: the live stream is the log's topics, as
    the recorder writes them).
    """
    if recorder is None or not hasattr(recorder, "live"):
        raise ConfigError("--live streams the flight log's topics: not with --no-log")
    server = LiveServer(host, port)
    recorder.live = server
    return server
