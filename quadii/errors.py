"""The quadii error hierarchy.

Every error a user can cause (bad file, bad connection string, a vehicle that
refuses a command) derives from :class:`QuadiiError`, so the command line can
turn it into a one-line message and a documented exit code instead of a
traceback.
"""

from __future__ import annotations


class QuadiiError(Exception):
    """Base class of every error quadii raises on purpose."""


class ConfigError(QuadiiError):
    """A configuration or scenario file is malformed.

    The message names the file, the key path, the value found and what was
    expected, e.g. ``vehicle.yaml: mass_kg = -1.0: expected a number > 0 (kg)``.
    """


class LinkError(QuadiiError):
    """A transport cannot be opened, or failed while in use."""


class ProtocolError(QuadiiError):
    """The peer broke the MAVLink protocol, or refused what was asked."""


class ControlError(QuadiiError):
    """A controller was used outside its contract (e.g. time going backwards)."""
