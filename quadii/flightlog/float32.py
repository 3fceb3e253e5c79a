"""float32 values in JSON with float32's digits, read back bit for bit.

Telemetry from MAVLink is float32 on the wire (positions, velocities, body rates, thrust, the
onboard estimates); quadii holds it as the float64 of the same value. Written with float64's
shortest digits it takes up to 17 significant digits (``0.18170765042304993``); float32's
shortest digits that identify it are at most 9 (``0.18170765``). Read back as float64 those
digits are not the value the controller saw, so a reader rounds them through float32
(:func:`restore_float32`), which gives that value exactly: the writer only writes the short
digits after checking that this round trip gives the value back (:func:`float32_text`; a
decimal string near a float32 rounding midpoint could round the other way through float64),
else it writes float64's digits, which the round trip keeps too (the value is a float32).

Which fields are float32 is part of the topic catalogue
(:attr:`quadii.flightlog.topics.TopicSpec.float32_fields`) and of each MCAP channel's metadata
(:data:`~quadii.flightlog.topics.FLOAT32_FIELDS_KEY`), so a reader needs nothing else. A message
of such a topic whose float32 fields hold a value that is not a float32 (an int, a float64 from
an imported log) is written with float64 digits and the key
:data:`~quadii.flightlog.topics.FULL_PRECISION_KEY`, and is read as written.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from itertools import chain
from typing import Any

import numpy as np

from quadii.flightlog.topics import FLOAT32_FIELDS_KEY, FULL_PRECISION_KEY

__all__ = ["as_float32", "channel_float32_fields", "float32_text", "restore_float32"]

_F32 = struct.Struct("<f")
_F32x3 = struct.Struct("<3f")


def as_float32(x: float) -> float:
    """``x`` rounded to the nearest float32 (round half to even), as a Python float."""
    result: float = _F32.unpack(_F32.pack(x))[0]
    return result


def float32_text(x: float) -> str | None:
    """JSON text of ``x`` that reads back as ``x`` through float32; None if ``x`` is not a float32.

    ``x`` must be finite. The text is float32's shortest digits (numpy's, e.g. ``0.18170765``)
    when they survive the reader's round trip (decimal -> float64 -> float32), else float64's
    ``repr`` (exact for any float).
    """
    try:
        if as_float32(x) != x:
            return None
    except OverflowError:       # beyond float32's range
        return None
    text = str(np.float32(x))
    return text if as_float32(float(text)) == x else repr(x)


def channel_float32_fields(metadata: Mapping[str, str] | None) -> tuple[str, ...]:
    """The float32 fields a channel's MCAP metadata declares (empty: none, e.g. log format 1)."""
    text = (metadata or {}).get(FLOAT32_FIELDS_KEY, "")
    return tuple(name for name in text.split(",") if name)


def _round_list(v: list[Any]) -> list[Any]:
    out: list[Any] = []
    for x in v:
        out.append(as_float32(x) if type(x) is float and math.isfinite(x) else x)
    return out


def restore_float32(payloads: Iterable[dict[str, Any]], fields: Sequence[str]) -> None:
    """Round the ``fields`` of every payload through float32, in place (module docstring).

    A payload with :data:`FULL_PRECISION_KEY` is left as written; ``null`` stays ``None``.
    """
    if not fields:
        return
    todo = [p for p in payloads if FULL_PRECISION_KEY not in p]
    for k in fields:
        values = [p.get(k) for p in todo]
        if not _restore_vectors(todo, k, values):
            for p in todo:              # a null, a missing field, a scalar field, ...: one by one
                _restore_one(p, k)


def _restore_vectors(todo: list[dict[str, Any]], k: str, values: list[Any]) -> bool:
    """Field ``k`` of every payload when it is a list of 3 floats in all of them: one numpy pass.

    (A replay reads 60,000 positions: one conversion for all of them, not one per message.)
    False, changing nothing, when it is not.
    """
    if not values or any(type(v) is not list or len(v) != 3 for v in values):
        return False
    flat = np.array(list(chain.from_iterable(values)))
    if flat.dtype != np.float64 or not np.isfinite(flat).all():     # a null makes an object array
        return False
    # float64 -> float32 -> float64 rounds to nearest even, as struct's "f" (and C's cast) does
    r = flat.astype(np.float32).astype(np.float64).tolist()
    for i, p in enumerate(todo):
        j = 3 * i
        p[k] = r[j:j + 3]
    return True


def _restore_one(p: dict[str, Any], k: str) -> None:
    v = p.get(k)
    if type(v) is list:
        if len(v) == 3:
            try:        # the common case, one struct call for a 3-vector
                p[k] = list(_F32x3.unpack(_F32x3.pack(*v)))
                return
            except (struct.error, TypeError, OverflowError):
                pass    # a null (not finite) in it: element by element
        p[k] = _round_list(v)
    elif type(v) is float and math.isfinite(v):
        p[k] = as_float32(v)
