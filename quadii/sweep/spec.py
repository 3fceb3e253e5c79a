"""Sweep spec files (``quadii sweep SPEC.yaml``): parsed and checked into a frozen :class:`SweepSpec`.

The format (documented in docs/sweeps.md)::

    scenario: paper-case2-realistic   # a name in configs/scenarios/ or a path relative to the spec
    controllers: [ii, nominal]        # position laws, each with its paired onboard law
    seeds: 4                          # a count (seeds 0..3) or a list of distinct integers >= 0
    duration_s: 20.0                  # optional: the scenario's own duration otherwise
    vary:                             # optional: the grid is the product of these lists
      true_vehicle.mass_kg.scale: [1.0, 1.3, 1.6]
    sample:                           # optional: seeded uniform draws; each draw sets every key
      count: 16
      seed: 7
      ranges:
        true_vehicle.thrust_coefficient.scale: [0.7, 1.1]

This module checks the spec's own structure (keys, lists, ranges, seeds, laws), each error one
line naming the file and the key. Whether a dotted key and its values are valid *scenario* input
is the scenario loader's call (:mod:`quadii.sweep.runs` asks it). No I/O beyond reading the file.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadii.configio import ConfigNode, as_number, find_config
from quadii.errors import ConfigError

#: the spec's top-level keys, in the order the docs give them
SPEC_KEYS = ("scenario", "controllers", "seeds", "duration_s", "vary", "sample")
_SAMPLE_KEYS = ("count", "seed", "ranges")
#: scenario keys a spec sets through its own keys, not through vary/sample (the reproduce
#: command passes them as --seed and --duration, which override any --set of them)
_RESERVED = {"seed": "seeds:", "duration_s": "duration_s:"}
#: most runs one spec may ask for (a typo such as ``seeds: 100000`` is refused, not queued)
MAX_RUNS = 1_000_000


@dataclass(frozen=True, slots=True)
class SampleSpec:
    """``sample:``: ``count`` draws from a generator seeded with ``seed``; each draw takes every
    key of ``ranges`` uniformly in its closed interval [low, high] (in ``ranges`` order)."""

    count: int
    seed: int
    ranges: tuple[tuple[str, float, float], ...]

    def draws(self) -> list[dict[str, object]]:
        """The draws, in order: one mapping key -> value (a Python float) per draw."""
        rng = np.random.default_rng(self.seed)
        out: list[dict[str, object]] = []
        for _ in range(self.count):
            out.append({key: float(rng.uniform(low, high)) for key, low, high in self.ranges})
        return out


@dataclass(frozen=True, slots=True)
class SweepSpec:
    """A checked spec. ``scenario_path`` is the file; ``scenario_arg`` names it on a command line
    run from the same directory as the sweep (a shipped name, or the path as resolved)."""

    path: Path
    scenario_path: Path
    scenario_arg: str
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    duration_s: float | None
    vary: tuple[tuple[str, tuple[object, ...]], ...]
    sample: SampleSpec | None

    @property
    def varied_keys(self) -> list[str]:
        """The dotted keys a run sets: vary's, then sample's (the table's value columns)."""
        keys = [key for key, _ in self.vary]
        if self.sample is not None:
            keys += [key for key, _, _ in self.sample.ranges]
        return keys

    def points(self) -> list[dict[str, object]]:
        """Grid points x sample draws, in that nesting order (the last vary key varies fastest)."""
        grid = [dict(zip([k for k, _ in self.vary], combo, strict=True))
                for combo in itertools.product(*(values for _, values in self.vary))]
        draws = self.sample.draws() if self.sample is not None else [{}]
        return [{**point, **draw} for point in grid for draw in draws]

    @property
    def run_count(self) -> int:
        grid = math.prod(len(values) for _, values in self.vary)
        draws = self.sample.count if self.sample is not None else 1
        return grid * draws * len(self.controllers) * len(self.seeds)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a spec file; every problem is a one-line ConfigError naming the file."""
    node = ConfigNode.load(path)
    return parse_spec({key: node.raw(key, None) for key in node}, Path(path))


def parse_spec(data: Mapping[str, object], path: Path) -> SweepSpec:
    """Check a parsed spec mapping (``path``: the file it came from, for errors and relative paths)."""
    where = str(path)
    for key in data:
        if key not in SPEC_KEYS:
            raise ConfigError(f"{where}: unknown key {key!r}: expected one of {', '.join(SPEC_KEYS)}")
    scenario_path, scenario_arg = _scenario(data.get("scenario"), path)
    vary = _vary(data.get("vary"), where)
    sample = _sample(data.get("sample"), where)
    if sample is not None:
        both = sorted({k for k, _ in vary} & {k for k, _, _ in sample.ranges})
        if both:
            raise ConfigError(f"{where}: {both[0]} is in both vary and sample.ranges: expected each key in one")
    keys = [k for k, _ in vary] + ([k for k, _, _ in sample.ranges] if sample else [])
    _check_keys(keys, where)
    spec = SweepSpec(path=path, scenario_path=scenario_path, scenario_arg=scenario_arg,
                     controllers=_controllers(data.get("controllers"), where),
                     seeds=_seeds(data.get("seeds"), where), duration_s=_duration(data.get("duration_s"), where),
                     vary=vary, sample=sample)
    if spec.run_count > MAX_RUNS:
        raise ConfigError(f"{where}: {spec.run_count} runs: expected at most {MAX_RUNS}")
    return spec


def _scenario(value: object, path: Path) -> tuple[Path, str]:
    """The base scenario: a path relative to the spec file, else a shipped name."""
    if value is None:
        raise ConfigError(f"{path}: missing key scenario: expected a scenario name or file")
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{path}: scenario = {value!r}: expected a scenario name or file")
    relative = path.parent / value
    if relative.is_file():
        return relative, str(relative)
    try:
        found = find_config(value, "scenarios", f"{path}: scenario")
    except ConfigError as err:
        raise ConfigError(f"{err} (or a file relative to the spec)") from err
    return found, value


def _controllers(value: object, where: str) -> tuple[str, ...]:
    from quadii.cli import CONTROLLER_PAIRS  # the pairs `quadii simulate --controller` flies

    expected = f"a list of position laws, each one of {', '.join(sorted(CONTROLLER_PAIRS))}"
    if value is None:
        raise ConfigError(f"{where}: missing key controllers: expected {expected}")
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: controllers = {value!r}: expected {expected} (not empty)")
    for law in value:
        if law not in CONTROLLER_PAIRS:
            raise ConfigError(f"{where}: controllers: unknown controller {law!r}: expected one of "
                              f"{', '.join(sorted(CONTROLLER_PAIRS))}")
    _no_duplicates(value, f"{where}: controllers")
    return tuple(value)


def _seeds(value: object, where: str) -> tuple[int, ...]:
    expected = "a count >= 1 or a list of distinct integers >= 0"
    if value is None:
        raise ConfigError(f"{where}: missing key seeds: expected {expected}")
    if _is_int(value):
        assert isinstance(value, int)
        if value < 1:
            raise ConfigError(f"{where}: seeds = {value}: expected {expected}")
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: seeds = {value!r}: expected {expected} (not empty)")
    for seed in value:
        if not _is_int(seed) or seed < 0:
            raise ConfigError(f"{where}: seeds: {seed!r}: expected integers >= 0")
    _no_duplicates(value, f"{where}: seeds")
    return tuple(value)


def _duration(value: object, where: str) -> float | None:
    if value is None:
        return None
    number = as_number(value)
    if number is None or number <= 0.0:
        raise ConfigError(f"{where}: duration_s = {value!r}: expected a finite number of seconds > 0")
    return number


def _vary(value: object, where: str) -> tuple[tuple[str, tuple[object, ...]], ...]:
    if value is None:
        return ()
    if not isinstance(value, Mapping) or not value:
        raise ConfigError(f"{where}: vary = {value!r}: expected a mapping of dotted scenario keys to "
                          "lists of values (or no vary key)")
    out = []
    for key, values in value.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}: vary: {key} = {values!r}: expected a list of at least one value")
        normal = tuple(_normal(v) for v in values)
        _no_duplicates(normal, f"{where}: vary: {key}")
        out.append((str(key), normal))
    return tuple(out)


def _sample(value: object, where: str) -> SampleSpec | None:
    if value is None:
        return None
    node = ConfigNode(value, where, "sample")
    count = node.integer("count", minimum=1)
    seed = node.integer("seed", minimum=0)
    ranges_node = node.child("ranges")
    node.finish()
    if not ranges_node.keys():
        raise ConfigError(f"{where}: sample.ranges: expected at least one key: [low, high]")
    ranges = []
    for key in ranges_node:
        bounds = ranges_node.vector(key, 2)      # two finite numbers, else the standard error
        low, high = bounds
        if low > high:
            raise ConfigError(f"{where}: sample.ranges.{key} = [{low!r}, {high!r}]: low > high: "
                              "expected [low, high] with low <= high")
        ranges.append((key, low, high))
    if count * len(ranges) > MAX_RUNS:
        raise ConfigError(f"{where}: sample.count = {count}: expected at most {MAX_RUNS // len(ranges)}")
    return SampleSpec(count=count, seed=seed, ranges=tuple(ranges))


def _check_keys(keys: Sequence[str], where: str) -> None:
    """Dotted keys: non-empty parts, not a reserved key, none the prefix of another."""
    for key in keys:
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"{where}: key {key!r}: expected dotted scenario keys such as sensing.delay_s")
        if key in _RESERVED:
            raise ConfigError(f"{where}: key {key!r}: set by the spec's {_RESERVED[key]}, not varied")
    for a in keys:
        for b in keys:
            if b.startswith(a + "."):
                raise ConfigError(f"{where}: keys {a} and {b} overlap: expected one key per setting")


def _normal(value: object) -> object:
    """A numeric string (YAML 1.1 reads ``1e-3`` as one) as the float the scenario loader makes of it."""
    if isinstance(value, str) and as_number(value) is not None:
        return float(value)
    return value


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _no_duplicates(values: Sequence[object], what: str) -> None:
    seen: list[object] = []
    for v in values:
        if v in seen:
            raise ConfigError(f"{what}: {v!r} appears twice: expected distinct values")
        seen.append(v)
