"""Typed, validating access to YAML configuration mappings.

Controllers and models never read files: they receive frozen dataclasses.
This module is the one place that turns a YAML mapping into those values,
and every failure is a :class:`~quadii.errors.ConfigError` that names the
file, the dotted key, the value found and what was expected.

Usage::

    node = ConfigNode.load(path)          # or ConfigNode(mapping, source="...")
    mass = node.number("mass_kg", minimum=0.0, exclusive_min=True, unit="kg")
    gains = node.child("gains")
    node.finish()                         # unknown keys are an error
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from quadii.errors import ConfigError

_MISSING = object()

MAX_CONFIG_BYTES = 4 * 1024 * 1024
"""Largest config file read, bytes (4 MiB: a waypoint list of ~100k points; the shipped files are
a few kB). A bigger file, or a device such as /dev/zero, is refused instead of read without bound."""


def read_capped(path: Path, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of ``path``, at most ``max_bytes`` of them; more is a ConfigError (nothing unbounded).

    Reads ``max_bytes + 1`` bytes at most, so an endless device (/dev/zero, a FIFO that keeps
    writing) is refused after that much, whatever its reported size.
    """
    with path.open("rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ConfigError(f"{path}: {what} larger than {max_bytes} bytes (or an endless device): "
                          f"expected a {what} of at most {max_bytes // 1024} KiB")
    return data


def find_config(spec: str | Path, kind: str, option: str) -> Path:
    """The file ``spec`` names: a path that exists, or the name of a shipped config of ``kind``.

    ``kind`` is the folder under the shipped configs (``scenarios``, ``vehicles``, ``controllers``,
    ``trajectories``, or ``""`` for ``ground.yaml``); ``paper-case1`` finds
    ``configs/scenarios/paper-case1.yaml``. Anything else is a ConfigError naming ``option``
    (``--config``) and the shipped names: a typo must not fall back to defaults.
    """
    from quadii.sim.scenario import CONFIG_DIR  # the one place that knows where shipped configs are

    p = Path(spec)
    try:
        if p.exists():
            return p
    except (OSError, ValueError) as err:          # a NUL or an over-long name
        raise ConfigError(f"{option} {str(spec)!r}: not a usable path: {err}") from err
    folder = CONFIG_DIR / kind if kind else CONFIG_DIR
    text = str(spec)
    if "/" not in text and "\\" not in text:
        for candidate in (folder / text, folder / f"{text}.yaml"):
            if candidate.is_file():
                return candidate
    names = sorted(f.stem for f in folder.glob("*.yaml")) if folder.is_dir() else []
    shipped = f" or a shipped name ({', '.join(names)})" if names else ""
    raise ConfigError(f"{option} {text!r}: file not found: expected an existing file{shipped}")


def as_number(value: object) -> float | None:
    """A finite float from an int, float or numeric string, else None.

    Strings are accepted because YAML 1.1 (PyYAML) reads ``1e-7`` (no dot) as
    the string "1e-7"; a parameter file must not fail on that spelling.
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return None
    else:
        return None
    return number if math.isfinite(number) else None


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


#: parsed YAML by file text (a sweep builds thousands of scenarios from the same few files);
#: callers get a copy, so none can change another's data
_PARSED: dict[str, Any] = {}
_PARSED_MAX = 64


def _parse(text: str, path: Path) -> Any:
    """The YAML document ``text`` (of ``path``, for errors): {} when empty."""
    if text in _PARSED:
        return copy.deepcopy(_PARSED[text])
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from err
    if data is None:
        data = {}
    if len(_PARSED) >= _PARSED_MAX:
        _PARSED.clear()
    _PARSED[text] = copy.deepcopy(data)
    return data


class ConfigNode:
    """A mapping from a config file, with its location, read key by key.

    Each accessor records the key as used; :meth:`finish` then rejects any key
    that was never read (a typo such as ``mas_kg`` must not be ignored).
    """

    def __init__(self, data: object, source: str, prefix: str = "") -> None:
        if not isinstance(data, Mapping):
            where = prefix or "top level"
            raise ConfigError(
                f"{source}: {where}: expected a mapping of keys to values, "
                f"found {type(data).__name__} {_describe(data)}"
            )
        for key in data:
            if not isinstance(key, str):
                raise ConfigError(f"{source}: {prefix or 'top level'}: key {key!r} is not a string")
        self._data: Mapping[str, Any] = data
        self.source = source
        self.prefix = prefix
        self._used: set[str] = set()

    # -- construction -----------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> ConfigNode:
        """Parse a YAML file into a node; a missing or unparsable file is a ConfigError."""
        p = Path(path)
        try:
            text = read_capped(p, MAX_CONFIG_BYTES, "config file").decode("utf-8")
        except FileNotFoundError as err:
            raise ConfigError(f"{p}: file not found") from err
        except (OSError, UnicodeDecodeError, ValueError) as err:   # ValueError: a NUL in the path
            raise ConfigError(f"{p!r}: cannot read: {err}") from err
        return cls(_parse(text, p), str(p))

    @property
    def path(self) -> Path:
        """The file this node came from (for resolving relative file references)."""
        return Path(self.source)

    def key_path(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, value: object, expected: str) -> ConfigError:
        """Build the standard error for ``key`` holding ``value`` instead of ``expected``."""
        return ConfigError(f"{self.source}: {self.key_path(key)} = {_describe(value)}: expected {expected}")

    def missing(self, key: str, expected: str) -> ConfigError:
        return ConfigError(f"{self.source}: missing key {self.key_path(key)}: expected {expected}")

    # -- access -----------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self._data

    def keys(self) -> list[str]:
        return list(self._data)

    def __iter__(self) -> Iterator[str]:
        """The keys present, in file order."""
        return iter(list(self._data))

    def raw(self, key: str, default: object = _MISSING) -> Any:
        """The value under ``key`` as parsed, marking it used."""
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is _MISSING:
                raise self.missing(key, "a value")
            return default
        return self._data[key]

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_min: bool = False,
        unit: str = "",
        required: bool | None = None,
    ) -> float:
        """A finite real number within [minimum, maximum] (``exclusive_min`` makes it > minimum)."""
        expected = self._number_expectation(minimum, maximum, exclusive_min, unit)
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is None or required:
                raise self.missing(key, expected)
            return float(default)
        return self._check_number(key, self._data[key], expected, minimum, maximum, exclusive_min)

    def integer(self, key: str, default: int | None = None, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        expected = "an integer" + (f" >= {minimum}" if minimum is not None else "") + (
            f" <= {maximum}" if maximum is not None else "")
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is None:
                raise self.missing(key, expected)
            return default
        value = self._data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, value, expected)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.error(key, value, expected)
        return value

    def boolean(self, key: str, default: bool | None = None) -> bool:
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is None:
                raise self.missing(key, "true or false")
            return default
        value = self._data[key]
        if not isinstance(value, bool):
            raise self.error(key, value, "true or false")
        return value

    def string(self, key: str, default: str | None = None, *, choices: Sequence[str] | None = None) -> str:
        expected = "one of " + ", ".join(repr(c) for c in choices) if choices else "a string"
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is None:
                raise self.missing(key, expected)
            return default
        value = self._data[key]
        if not isinstance(value, str) or (choices is not None and value not in choices):
            raise self.error(key, value, expected)
        return value

    def vector(
        self,
        key: str,
        length: int,
        default: Sequence[float] | None = None,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_min: bool = False,
        unit: str = "",
        allow_scalar: bool = False,
    ) -> tuple[float, ...]:
        """A list of ``length`` finite numbers (a scalar is broadcast if ``allow_scalar``)."""
        each = self._number_expectation(minimum, maximum, exclusive_min, unit)
        expected = f"a list of {length} numbers, each {each.removeprefix('a ')}"
        if allow_scalar:
            expected += " (or one number for all)"
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if default is None:
                raise self.missing(key, expected)
            return tuple(float(v) for v in default)
        given = value = self._data[key]     # errors show what the file says, not the broadcast list
        if allow_scalar and as_number(value) is not None:
            value = [value] * length
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(key, given, expected)
        out = []
        for item in value:
            number = as_number(item)
            if number is None or not self._in_range(number, minimum, maximum, exclusive_min):
                raise self.error(key, given, expected)
            out.append(number)
        return tuple(out)

    def child(self, key: str, default_empty: bool = False) -> ConfigNode:
        """The sub-mapping under ``key`` (an empty one if absent and ``default_empty``)."""
        self._used.add(key)
        if key not in self._data or self._data[key] is None:
            if not default_empty:
                raise self.missing(key, "a mapping")
            return ConfigNode({}, self.source, self.key_path(key))
        value = self._data[key]
        if not isinstance(value, Mapping):
            raise self.error(key, value, "a mapping of keys to values")
        return ConfigNode(value, self.source, self.key_path(key))

    def children(self, key: str) -> list[ConfigNode]:
        """A list of mappings under ``key`` (empty if absent)."""
        self._used.add(key)
        value = self._data.get(key)
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.error(key, value, "a list of mappings")
        return [ConfigNode(item, self.source, f"{self.key_path(key)}[{i}]") for i, item in enumerate(value)]

    def finish(self) -> None:
        """Reject keys that no accessor read: they are typos or unsupported options."""
        unknown = [k for k in self._data if k not in self._used]
        if unknown:
            known = ", ".join(sorted(self._used)) or "none"
            raise ConfigError(
                f"{self.source}: unknown key {self.key_path(unknown[0])}: expected one of {known}"
            )

    # -- helpers ----------------------------------------------------------------------
    @staticmethod
    def _number_expectation(minimum: float | None, maximum: float | None, exclusive_min: bool,
                            unit: str) -> str:
        text = "a number"
        if minimum is not None:
            text += f" {'>' if exclusive_min else '>='} {minimum:g}"
        if maximum is not None:
            text += f"{' and' if minimum is not None else ''} <= {maximum:g}"
        if unit:
            text += f" ({unit})"
        return text

    @staticmethod
    def _in_range(value: float, minimum: float | None, maximum: float | None, exclusive_min: bool) -> bool:
        if minimum is not None and (value <= minimum if exclusive_min else value < minimum):
            return False
        return not (maximum is not None and value > maximum)

    def _check_number(self, key: str, value: object, expected: str, minimum: float | None,
                      maximum: float | None, exclusive_min: bool) -> float:
        number = as_number(value)
        if number is None:
            raise self.error(key, value, expected)
        if not math.isfinite(number) or not self._in_range(number, minimum, maximum, exclusive_min):
            raise self.error(key, value, expected)
        return number
