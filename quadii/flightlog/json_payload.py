"""JSON of flight-log payloads: compact, finite, float32 fields with float32's digits.

:class:`PayloadEncoder` turns a payload mapping into the UTF-8 JSON bytes of one MCAP
message. NaN and inf become ``null`` (counted in :attr:`PayloadEncoder.nonfinite`);
``bytes`` become base64 strings; numpy arrays and scalars become Python values. A topic's
float32 fields (:attr:`~quadii.flightlog.topics.TopicSpec.float32_fields`) are written with
float32's shortest digits (:mod:`quadii.flightlog.float32`) when every value in them is a
float32; otherwise the payload is written with float64 digits and marked with
:data:`~quadii.flightlog.topics.FULL_PRECISION_KEY` so that no reader rounds it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from typing import Any

from quadii.flightlog.float32 import float32_text
from quadii.flightlog.topics import FULL_PRECISION_KEY

__all__ = ["PayloadEncoder", "float32_json", "json_default", "sanitize"]

_MAX_DEPTH = 32


def json_default(o: object) -> Any:
    """JSON fallback: bytes -> base64, numpy arrays/scalars -> Python values."""
    if isinstance(o, (bytes, bytearray, memoryview)):
        import base64

        return base64.b64encode(bytes(o)).decode("ascii")
    tolist = getattr(o, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serializable")


def float32_json(value: Any, nonfinite: list[int]) -> str | None:
    """JSON of a float32 field's value (a float or a list/tuple of floats); None if not all float32."""
    tolist = getattr(value, "tolist", None)
    if callable(tolist) and not isinstance(value, (float, list, tuple)):
        value = tolist()                # numpy arrays and scalars, as the plain encoder takes them
    if value is None:
        return "null"
    if type(value) is float:
        if not math.isfinite(value):
            nonfinite[0] += 1
            return "null"
        return float32_text(value)
    if isinstance(value, (list, tuple)):
        items = []
        for x in value:
            text = float32_json(x, nonfinite) if x is None or type(x) is float else None
            if text is None:
                return None
            items.append(text)
        return "[" + ",".join(items) + "]"
    return None


def sanitize(o: Any, counter: list[int], depth: int = 0) -> Any:
    """``o`` with every non-finite float replaced by ``None`` (counted in ``counter[0]``).

    Raises:
        ValueError: nested deeper than 32 levels (a circular payload).
    """
    if depth > _MAX_DEPTH:
        raise ValueError("payload nested too deeply (circular?)")
    if isinstance(o, float):
        if math.isfinite(o):
            return o
        counter[0] += 1
        return None
    if o is None or isinstance(o, (str, int)):
        return o
    if isinstance(o, Mapping):
        return {k: sanitize(v, counter, depth + 1) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [sanitize(v, counter, depth + 1) for v in o]
    if isinstance(o, (bytes, bytearray, memoryview)):
        return o
    tolist = getattr(o, "tolist", None)
    if callable(tolist):
        return sanitize(tolist(), counter, depth + 1)
    return o


class PayloadEncoder:
    """Encodes payloads to JSON bytes; counts the non-finite numbers written as ``null``.

    Not thread safe: the flight-log writer uses one on its writer thread.

    Attributes:
        nonfinite: NaN/inf numbers written as ``null`` so far.
        encode: compact JSON text of any value (raises ``ValueError`` on NaN/inf,
            ``TypeError`` on what JSON cannot hold).
    """

    def __init__(self) -> None:
        self.nonfinite = 0
        self.encode: Callable[[Any], str] = json.JSONEncoder(
            allow_nan=False, ensure_ascii=False, separators=(",", ":"), default=json_default
        ).encode

    def payload_bytes(self, payload: Mapping[str, Any], float32_fields: tuple[str, ...]) -> bytes:
        """The UTF-8 JSON of one message.

        Raises:
            TypeError, ValueError: the payload is not JSON-serializable (or circular).
        """
        try:
            text = self._encode_float32(payload, float32_fields) if float32_fields else None
            return (text if text is not None else self.encode(payload)).encode("utf-8", "replace")
        except ValueError:  # NaN or inf (or a circular payload)
            counter = [0]
            # written with float64 digits: a float32 topic's message must then say so
            plain = {**payload, FULL_PRECISION_KEY: True} if float32_fields else payload
            data = self.encode(sanitize(plain, counter)).encode("utf-8", "replace")
            self.nonfinite += counter[0]
            return data

    def _encode_float32(self, payload: Mapping[str, Any], fields: tuple[str, ...]) -> str | None:
        """JSON of a payload with its float32 fields in float32's digits (:mod:`~quadii.flightlog.float32`).

        None when a float32 field holds anything but floats that are float32 (and ``None``):
        the caller then writes the payload as usual, marked with ``FULL_PRECISION_KEY`` so that
        no reader rounds it. Non-finite numbers become ``null`` and are counted.
        """
        encode = self.encode
        parts = []
        nonfinite = [0]
        for key, value in payload.items():
            if key in fields:
                text = float32_json(value, nonfinite)
                if text is None:
                    return self._encode_full_precision(payload)
            else:
                try:
                    text = encode(value)
                except ValueError:          # NaN or inf: null, counted
                    text = encode(sanitize(value, nonfinite))
            parts.append(f"{encode(str(key))}:{text}")
        self.nonfinite += nonfinite[0]
        return "{" + ",".join(parts) + "}"

    def _encode_full_precision(self, payload: Mapping[str, Any]) -> str:
        marked = {**payload, FULL_PRECISION_KEY: True}
        try:
            return self.encode(marked)
        except ValueError:
            counter = [0]
            text = self.encode(sanitize(marked, counter))
            self.nonfinite += counter[0]
            return text
