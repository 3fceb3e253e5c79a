"""Build hook: the wheel carries the top-level ``configs/`` folder as ``quadii/configs/``.

Everything else is in pyproject.toml. The configs stay where they are edited (``configs/`` in the
checkout); :func:`quadii.shipped.config_dir` finds the copy in an installed wheel.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithConfigs(build_py):
    """build_py, then copy configs/ into the built package (not for editable installs: they read
    the checkout's configs/ directly)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "quadii" / "configs"
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(ROOT / "configs", target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithConfigs})
