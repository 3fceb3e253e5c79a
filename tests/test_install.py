"""A wheel install flies from any folder: the shipped configs travel inside the wheel.

``pip install .`` (not ``-e``) must carry ``configs/`` (as ``quadii/configs/``) so that
``quadii fly --sim`` finds its default vehicle, controller, ground settings and scenario by name
with no checkout around. The wheel is built from this checkout, installed into a fresh venv that
sees this interpreter's site-packages (numpy & co. are not downloaded), and flown from an empty
folder; the installed ``quadii`` must be the venv's, not the checkout's.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: float, env: dict[str, str] | None = None
         ) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert done.returncode == 0, (f"{' '.join(cmd)} exited {done.returncode}:\n"
                                  f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done


def test_the_wheel_carries_the_configs_and_flies_from_an_empty_folder(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)], ROOT, 600)
    (wheel,) = wheels.glob("quadii-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
    for shipped in ("ground.yaml", "vehicles/paper-table1.yaml", "controllers/paper-section5.yaml",
                    "scenarios/paper-case1-realistic.yaml", "trajectories/paper_case1.yaml",
                    "sweeps/paper-robustness.yaml"):
        assert f"quadii/configs/{shipped}" in names, f"the wheel lacks configs/{shipped}"

    venv = tmp_path / "venv"
    # no pip of its own (ensurepip is most of a venv's creation time): this pip installs into it
    _run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], tmp_path, 300)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)],
         tmp_path, 300)
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}   # nothing may point at the checkout
    where = _run([str(python), "-c", "import quadii, quadii.shipped as s; print(quadii.__file__); "
                  "print(s.config_dir())"], empty, 60, env).stdout.split()
    assert where[0].startswith(str(venv)), f"quadii imported from {where[0]}, not the venv's install"
    assert where[1].startswith(str(venv)), f"configs read from {where[1]}, not the installed copy"

    flown = _run([str(venv / "bin" / "quadii"), "fly", "--sim", "--lockstep", "--duration", "3", "--no-log",
                  "--json"], empty, 400, env)
    assert '"outcome": "completed"' in flown.stdout
    assert list(empty.iterdir()) == [], "the flight left files in the folder it ran from"
