"""A sweep's runs and their scenarios, built by setting dotted keys in the base scenario's mapping.

A :class:`Run` is one position in the spec's nesting (grid points x sample draws) x controllers x
seeds; its index is that position. Its scenario is the base scenario file's YAML mapping with each
varied key set (``true_vehicle.mass_kg.scale`` sets ``scale`` under ``mass_kg`` under
``true_vehicle``, creating the mappings on the way; a numeric part indexes an existing list), then
validated by the scenario loader and checked feasible as ``quadii simulate`` checks it. So
``quadii simulate FILE --controller LAW --seed SEED --duration D --set KEY=VALUE ...`` flies the
very scenario a run flew (:func:`reproduce_command`).

Values are written as text by :func:`format_value` (floats by ``repr``: exact round trip) and read
back by :func:`parse_value`, for the table, the reproduce command and ``--set``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import pickle
import shlex
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from quadii.configio import as_number
from quadii.errors import ConfigError
from quadii.sim.scenario import Scenario, load_scenario_mapping, scenario_from_mapping
from quadii.sweep.spec import SweepSpec

Values = tuple[tuple[str, object], ...]


@dataclass(frozen=True, slots=True)
class Run:
    """One run: ``index`` in the spec's run order, its grid/sample point (``point``: its index,
    ``values``: dotted key -> value in the spec's key order), position ``law`` and ``seed``."""

    index: int
    point: int
    law: str
    seed: int
    values: Values

    def describe(self) -> str:
        """``run 12 (law ii, seed 1, sensing.delay_s=0.03)``: for errors."""
        settings = "".join(f", {k}={format_value(v)}" for k, v in self.values)
        return f"run {self.index} (law {self.law}, seed {self.seed}{settings})"


def expand_runs(spec: SweepSpec) -> list[Run]:
    """Every run of the spec, in run order: points x controllers x seeds."""
    runs: list[Run] = []
    for p, point in enumerate(spec.points()):
        values = tuple(point.items())
        for law in spec.controllers:
            for seed in spec.seeds:
                runs.append(Run(len(runs), p, law, seed, values))
    return runs


class ScenarioBuilder:
    """Builds the runs' scenarios from the spec's base scenario file (read once).

    ``duration_s`` is the runs' duration: the spec's, else the base scenario's. Every scenario
    built is checked feasible (``quadii simulate``'s check, memoised on what it reads) and must
    score something (its duration after ``score_after_s``). Errors are one line: the spec file,
    what was being set, then the loader's message.
    """

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        self._base = load_scenario_mapping(spec.scenario_path)
        self._feasible: set[bytes] = set()
        base = self._build((), seed=None, what="scenario", law=spec.controllers[0])
        self.duration_s = base.duration_s
        #: the base scenario as loaded, vehicle, gains and trajectory included (not where it was
        #: read from): what a resume must find unchanged
        self.scenario_key = hashlib.sha256(repr(replace(base, source="")).encode()).hexdigest()

    def check_values(self) -> None:
        """Each varied value on its own over the base scenario (sample ranges: both ends), so
        that a bad key or value is named alone rather than inside some run's combination."""
        checks: list[tuple[str, object]] = [(k, v) for k, values in self.spec.vary for v in values]
        if self.spec.sample is not None:
            checks += [(k, b) for k, low, high in self.spec.sample.ranges for b in (low, high)]
        for key, value in checks:
            for law in self.spec.controllers:
                self._build(((key, value),), seed=None, what=f"{key}={format_value(value)}", law=law)

    def scenarios(self, runs: Sequence[Run]) -> Iterator[Scenario]:
        """The scenario of each run, in order (one mapping load per point and seed)."""
        cache: dict[tuple[int, int], Scenario] = {}
        for run in runs:
            key = (run.point, run.seed)
            if key not in cache:
                if len(cache) > 64:        # runs come point by point: old points are not asked again
                    cache.clear()
                cache[key] = self._build(run.values, seed=run.seed, what=run.describe(), law=None)
            yield self._with_law(cache[key], run.law, run.describe())

    def _build(self, values: Values, *, seed: int | None, what: str, law: str | None) -> Scenario:
        data = copy.deepcopy(self._base)
        try:
            for key, value in values:
                set_dotted(data, key, value)
            scenario = scenario_from_mapping(data, self.spec.scenario_path, seed=seed,
                                             duration_s=self.spec.duration_s)
        except ConfigError as err:
            raise ConfigError(f"{self.spec.path}: {what}: {err}") from err
        if scenario.duration_s <= scenario.score_after_s:
            raise ConfigError(f"{self.spec.path}: {what}: duration {scenario.duration_s:g} s ends before scoring "
                              f"starts (score_after_s {scenario.score_after_s:g} s): expected a longer duration_s")
        return self._with_law(scenario, law, what) if law is not None else scenario

    def _with_law(self, scenario: Scenario, law: str, what: str) -> Scenario:
        from quadii.cli import CONTROLLER_PAIRS, check_scenario_feasible

        scenario = scenario.with_laws(*CONTROLLER_PAIRS[law])
        # what the check reads; equal pickles are equal inputs (a miss only checks again)
        key = pickle.dumps((scenario.controller, scenario.nominal, scenario.rates, scenario.trajectory,
                            scenario.duration_s))
        if key not in self._feasible:
            try:
                check_scenario_feasible(scenario)
            except ConfigError as err:
                raise ConfigError(f"{self.spec.path}: {what}: {err}") from err
            self._feasible.add(key)
        return scenario


def set_dotted(data: dict[str, Any], key: str, value: object) -> None:
    """Set ``key`` (dotted) in the nested mapping ``data`` in place, creating mappings on the way.

    A part that is an integer indexes an existing list. A part that meets a scalar (``mass_kg:
    0.05`` when setting ``mass_kg.scale``) is an error: the scenario says something else there.
    """
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts):
        here = ".".join(parts[:i + 1])
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(f"{key}: {here}: expected an index below {len(node)} into the scenario's list")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"{key}: {'.'.join(parts[:i])} is {node!r} in the scenario, not a mapping: "
                              f"expected a key whose parents are mappings")
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]


def format_value(value: object) -> str:
    """A value as table and command-line text: floats by repr, bools true/false, lists as JSON;
    a string that YAML would read as something else is quoted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        try:
            plain = yaml.safe_load(value) == value
        except yaml.YAMLError:
            plain = False
        return value if plain else json.dumps(value)
    return json.dumps(value, separators=(", ", ": "))


def parse_value(text: str) -> object:
    """The value :func:`format_value` wrote (YAML flow syntax; a numeric string as a float)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"value {text!r}: not valid YAML: {err}") from err
    if isinstance(value, str) and as_number(value) is not None:
        return float(value)
    return value


def parse_set_options(items: Sequence[str]) -> Values:
    """``--set KEY=VALUE`` options (repeatable) as (key, value) pairs, in order."""
    out: list[tuple[str, object]] = []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key or not all(key.split(".")):
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE with a dotted scenario key, "
                              "e.g. --set sensing.delay_s=0.03")
        if key in ("seed", "duration_s"):
            raise ConfigError(f"--set {item!r}: use --{key.removesuffix('_s')} for the {key}")
        out.append((key, parse_value(text)))
    return tuple(out)


def scenario_with_values(path: str | Path, values: Values, *, seed: int | None,
                         duration_s: float | None) -> Scenario:
    """``quadii simulate FILE --set ...``: the scenario file with the values set, validated."""
    data = load_scenario_mapping(path)
    what = " ".join(f"--set {k}={format_value(v)}" for k, v in values)
    try:
        for key, value in values:
            set_dotted(data, key, value)
        return scenario_from_mapping(data, path, seed=seed, duration_s=duration_s)
    except ConfigError as err:
        raise ConfigError(f"{what}: {err}") from err


def reproduce_command(spec: SweepSpec, run: Run, duration_s: float) -> str:
    """The shell command that flies ``run`` alone, from the directory the sweep ran in."""
    argv = ["quadii", "simulate", spec.scenario_arg, "--controller", run.law, "--seed", str(run.seed),
            "--duration", repr(duration_s)]
    for key, value in run.values:
        argv += ["--set", f"{key}={format_value(value)}"]
    return shlex.join(argv)
