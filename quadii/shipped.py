"""Where the shipped configs (vehicles, controllers, scenarios, trajectories, ground.yaml) are.

The repository keeps them in its top-level ``configs/`` folder, where they are edited. A wheel
(``pip install .``, ``pipx install``) carries a copy of that folder as package data,
``quadii/configs/`` (``setup.py`` copies it at build time). :func:`config_dir` returns the
installed copy when there is one, else the checkout's folder: an editable install
(``pip install -e .``) and a plain checkout read and edit ``configs/`` itself.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def config_dir() -> Path:
    """The shipped configs folder (it holds ``ground.yaml``); the checkout's if nothing is installed.

    The installed copy wins: a site-packages folder may hold an unrelated top-level ``configs/``
    of another distribution, never ``quadii/configs/``.
    """
    installed = _PACKAGE / "configs"
    if (installed / "ground.yaml").is_file():
        return installed
    return _PACKAGE.parent / "configs"
