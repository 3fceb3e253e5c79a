"""Named state records of the vehicle loop: one definition, a compiled and a plain storage.

A record is a fixed set of named float64 fields, each a scalar or a short vector. The
vehicle loop's functions (:mod:`quadii.jit`) read and write them by name (``r.t_prev``,
``r.p[i]``) and receive them as the one-element container :attr:`Rec.data`, the record
itself at ``data[0]``:

* compiled (numba): ``data`` is a one-element numpy array of the structured dtype
  :attr:`RecordSpec.dtype`; numba's ``data[0]`` refers to it in place, so nothing is copied
  and no reference count is touched inside the loop;
* interpreted: ``data`` is a one-element list holding a ``__slots__`` object with float
  attributes and list-valued vectors, as fast as Python attribute access gets (numpy's
  structured scalars cost microseconds per field in the interpreter).

Both hold IEEE doubles, so the two storages give the same results bit for bit. Code outside
the loop reads and writes a record through :func:`field`, :func:`vector` and :func:`put`
(numpy views of the fields in the compiled storage).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadii import jit


class RecordSpec:
    """The fields of one record kind: ``{name: size}`` (size 0 = a scalar)."""

    def __init__(self, name: str, fields: dict[str, int]) -> None:
        self.name = name
        self.fields = dict(fields)
        self.dtype = np.dtype([(k, "f8") if n == 0 else (k, "f8", (n,)) for k, n in fields.items()])
        sizes = self.fields

        def init(obj: Any) -> None:
            for k, n in sizes.items():
                setattr(obj, k, 0.0 if n == 0 else [0.0] * n)

        self._plain = type(name, (), {"__slots__": tuple(fields), "__init__": init})

    def new(self) -> Rec:
        """A zeroed record in the storage of this process (see the module docstring)."""
        return Rec(self)


class Rec:
    """One record: :attr:`data` is what the compiled functions take."""

    __slots__ = ("_views", "data", "spec")

    def __init__(self, spec: RecordSpec) -> None:
        self.spec = spec
        self.data: Any
        self._views: dict[str, Any] = {}
        if jit.ENABLED:
            arr = np.zeros(1, dtype=spec.dtype)
            self.data = arr
            self._views = {k: arr[k].reshape(-1) for k in spec.fields}
        else:
            self.data = [spec._plain()]


def field(rec: Rec, name: str) -> float:
    """A scalar field as a Python float."""
    if rec._views:
        return float(rec._views[name][0])
    return float(getattr(rec.data[0], name))


def vector(rec: Rec, name: str) -> tuple[float, ...]:
    """A vector field as a tuple of Python floats."""
    if rec._views:
        return tuple(rec._views[name].tolist())
    return tuple(float(v) for v in getattr(rec.data[0], name))


def put(rec: Rec, name: str, value: float | tuple[float, ...] | list[float]) -> None:
    """Set a scalar field, or every element of a vector field."""
    if rec._views:
        rec._views[name][:] = value
    elif isinstance(value, (tuple, list)):
        target = getattr(rec.data[0], name)
        for i, v in enumerate(value):
            target[i] = float(v)
    else:
        setattr(rec.data[0], name, float(value))


def clear(rec: Rec) -> None:
    """Every field back to zero, in place."""
    for name, n in rec.spec.fields.items():
        put(rec, name, 0.0 if n == 0 else (0.0,) * n)
