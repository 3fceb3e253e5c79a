"""The flight log's file: what the writer needs of it, how it is created, how it is synced.

:func:`open_log_file` creates the file (and its directory) or raises a one-line
:class:`~quadii.flightlog.errors.LogError` naming the path and the operating system's reason.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from quadii.flightlog.errors import LogError

__all__ = ["BinarySink", "Opener", "fsync_sink", "open_log_file"]


class BinarySink(Protocol):
    """What the writer needs of its file (a binary file object has it; tests inject others).

    ``fileno()`` is optional: without it there is no ``os.fsync``.
    """

    def write(self, data: bytes, /) -> int: ...

    def flush(self) -> None: ...

    def tell(self) -> int: ...

    def close(self) -> None: ...


#: ``path -> binary file``: creates the log file (tests inject files that block or fail).
Opener = Callable[[Path], BinarySink]


def open_log_file(path: Path, create_dirs: bool, overwrite: bool, opener: Opener | None) -> BinarySink:
    """Create the log file ``path`` (its directory too with ``create_dirs``).

    Without ``opener`` it is ``open(path, "xb")`` (``"wb"`` with ``overwrite``).

    Raises:
        LogError: the directory is missing (without ``create_dirs``) or cannot be created,
            the parent is not a directory, the file exists (without ``overwrite``) or cannot
            be created.
    """
    parent = path.parent
    if not parent.is_dir():
        if parent.exists():
            raise LogError(f"cannot create the flight log {path}: {parent} is not a directory")
        if not create_dirs:
            raise LogError(f"cannot create the flight log {path}: directory {parent} does not exist")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise LogError(f"cannot create the log directory {parent}: {err.strerror or err}") from err
    try:
        if opener is not None:
            return opener(path)
        return open(path, "wb" if overwrite else "xb")
    except FileExistsError as err:
        raise LogError(f"cannot create the flight log {path}: the file exists "
                       "(refusing to overwrite a log)") from err
    except OSError as err:
        raise LogError(f"cannot create the flight log {path}: {err.strerror or err}") from err


def fsync_sink(stream: BinarySink) -> None:
    """``os.fsync`` the file if it has a real file descriptor; nothing otherwise.

    Raises:
        OSError: the fsync itself failed (e.g. an I/O error).
    """
    fileno = getattr(stream, "fileno", None)
    if fileno is None:
        return
    try:
        fd = fileno()
    except (OSError, ValueError):  # not a real file
        return
    os.fsync(fd)
