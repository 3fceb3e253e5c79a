"""The Ray backend: the same scores as run_batch in-process, and one line without Ray.

The integration test has the backend start one local Ray (2 CPUs): Ray's start-up is most of
its time. Its workers must import this checkout's quadii (not another install): the backend's
runtime_env and code fingerprint see to that, and the equality of the scores checks it.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import sys
from pathlib import Path
from typing import Any

import pytest

from quadii.cli import CONTROLLER_PAIRS
from quadii.errors import ConfigError
from quadii.sim.scenario import Scenario, load_scenario
from quadii.sweep import ray_backend
from quadii.sweep.engine import RunScore, run_batch

#: the sweep's compiled loop is built before these tests (conftest's sweep_compiled)
pytestmark = pytest.mark.usefixtures("sweep_compiled")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "configs" / "scenarios" / "paper-case2-realistic.yaml"


def _runs() -> list[Scenario]:
    """2 mass scales x 2 laws x 2 seeds of 3 s, scored from 1 s: a small sweep, in the spec's nesting."""
    out = []
    for mass_scale in (1.0, 1.5):
        for law in ("ii", "nominal"):
            for seed in (0, 1):
                sc = load_scenario(SCENARIO, seed=seed, duration_s=3.0).with_laws(*CONTROLLER_PAIRS[law])
                true = dataclasses.replace(sc.true, mass_kg=sc.nominal.mass_kg * mass_scale)
                out.append(dataclasses.replace(sc, true=true, score_after_s=1.0))
    return out


#: RunScore's fields that tell the machine's time, not the run
MACHINE_FIELDS = {"wall_seconds", "started_s", "ended_s"}


def _comparable(s: RunScore) -> tuple[Any, ...]:
    """Every field but the machine's times, as exact values (NaN compared by its repr)."""
    return tuple(repr(getattr(s, f.name)) for f in dataclasses.fields(s) if f.name not in MACHINE_FIELDS)


def test_without_ray_the_backend_is_one_line_saying_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)         # import ray -> ImportError
    with pytest.raises(ConfigError) as err:
        ray_backend.run_batches([_runs()[:1]], None, lambda i, s: None)
    assert str(err.value) == "--backend ray needs Ray: pip install 'quadii[ray]'"


def test_a_worker_with_other_code_fails_in_one_line() -> None:
    with pytest.raises(ConfigError) as err:
        ray_backend.run_checked(_runs()[:1], "0" * 16)
    text = str(err.value)
    assert "\n" not in text and "other quadii code" in text and ray_backend.code_fingerprint() in text


def test_the_fingerprint_is_stable_and_covers_the_source() -> None:
    fp = ray_backend.code_fingerprint()
    assert len(fp) == 16 and fp == ray_backend.code_fingerprint.__wrapped__()


def test_a_worker_that_cannot_import_the_task_is_one_line() -> None:
    class _Exceptions:
        class RayTaskError(Exception):
            pass

    class _Ray:
        exceptions = _Exceptions

    ray_said = RuntimeError("The remote function failed to import on the worker. This may be because ...\n...")
    err = ray_backend._unwrap(_Ray, ray_said)
    assert isinstance(err, ConfigError) and "\n" not in str(err) and "same quadii" in str(err)
    other = RuntimeError("something else")
    assert ray_backend._unwrap(_Ray, other) is other


def test_cluster_addresses_are_parsed_for_the_reachability_check() -> None:
    assert ray_backend._host_port("head.example:6379") == ("head.example", 6379)
    assert ray_backend._host_port("ray://10.1.2.3:10001") == ("10.1.2.3", 10001)
    assert ray_backend._host_port("[::1]:6379") == ("::1", 6379)
    assert ray_backend._host_port("auto") is None and ray_backend._host_port("head:") is None


@pytest.mark.integration
def test_an_address_nothing_listens_at_is_one_line_at_once() -> None:
    with socket.socket() as s:            # a loopback port that was free a moment ago
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConfigError) as err:
        ray_backend.run_batches([_runs()[:1]], f"127.0.0.1:{port}", lambda i, s: None)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"--ray-address 127.0.0.1:{port}: cannot reach"), text


@pytest.mark.integration
def test_ray_scores_equal_run_batch_in_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The module's one Ray session: started by the backend (2 CPUs), shut down by it.

    It starts in an empty folder: Ray's workers put the folder of ``ray.init`` on their
    ``sys.path``, and from the checkout they would import its quadii whatever the backend does;
    from elsewhere a worker left alone imports whichever quadii is installed.
    """
    import ray  # a test dependency (the test extra): missing, the test fails rather than skips

    monkeypatch.chdir(tmp_path)
    runs = _runs()
    batches = [runs[0:3], runs[3:4], runs[4:8]]            # uneven batches: the grouping must not matter
    got: dict[int, list[RunScore]] = {}

    def on_done(i: int, scores: list[RunScore]) -> None:
        assert i not in got, f"batch {i} reported twice"
        got[i] = scores

    ray_backend.run_batches(batches, None, on_done, num_cpus=2)
    assert not ray.is_initialized(), "the backend left its Ray running"
    assert sorted(got) == [0, 1, 2]
    ray_scores = [s for i in range(3) for s in got[i]]
    local_scores = run_batch(runs)
    assert [_comparable(s) for s in ray_scores] == [_comparable(s) for s in local_scores]
    rms = [s.rms_xy_m for s in local_scores]
    assert all(math.isfinite(r) and r > 0.0 for r in rms), rms          # scored, not NaN
    assert len(set(rms)) == len(runs)                                   # the runs do differ
