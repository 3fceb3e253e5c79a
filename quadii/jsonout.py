"""JSON for ``--json`` outputs: strict JSON, with ``null`` where a number is not finite.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which no JSON parser
has to accept (RFC 8259 has no such values): an RMS that could not be computed, or an
estimate that never came, is ``null`` instead.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

__all__ = ["dumps", "finite_or_null"]


def finite_or_null(value: object) -> object:
    """``value`` with every non-finite float (at any depth of dicts, lists, tuples) replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_null(v) for v in value]
    return value


def dumps(value: object) -> str:
    """Strict JSON of ``value`` (non-finite floats as null; other objects by ``str``)."""
    return json.dumps(finite_or_null(value), allow_nan=False, default=str)
