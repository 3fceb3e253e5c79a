"""The link package's error hierarchy (quadii re-exports it from :mod:`quadii.errors`).

Every error a user can cause through the link (a bad connection string, a bad setting, a
transport that dies, a peer that refuses) derives from :class:`QuadiiError`, so that a
command line can turn it into a one-line message and an exit code instead of a traceback.
The base keeps quadii's name so that ``except quadii.errors.QuadiiError`` catches the
link's errors as before; the link does not import quadii.
"""

from __future__ import annotations

__all__ = ["ConfigError", "LinkError", "ProtocolError", "QuadiiError"]


class QuadiiError(Exception):
    """Base class of every error quadii (and its link package) raises on purpose."""


class ConfigError(QuadiiError):
    """A configuration or scenario file (or a setting given in code) is malformed.

    The message names the file, the key path, the value found and what was
    expected, e.g. ``vehicle.yaml: mass_kg = -1.0: expected a number > 0 (kg)``.
    """


class LinkError(QuadiiError):
    """A transport cannot be opened, or failed while in use."""


class ProtocolError(QuadiiError):
    """The peer broke the MAVLink protocol, or refused what was asked."""
