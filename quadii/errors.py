"""The quadii error hierarchy.

Every error a user can cause (bad file, bad connection string, a vehicle that
refuses a command) derives from :class:`QuadiiError`, so the command line can
turn it into a one-line message and a documented exit code instead of a
traceback. The base and the errors the link raises are defined in
:mod:`link.errors` (the link package stands alone) and re-exported here.
"""

from __future__ import annotations

from link.errors import ConfigError, LinkError, ProtocolError, QuadiiError

__all__ = ["ConfigError", "ControlError", "LinkError", "ProtocolError", "QuadiiError"]


class ControlError(QuadiiError):
    """A controller was used outside its contract (e.g. time going backwards)."""
