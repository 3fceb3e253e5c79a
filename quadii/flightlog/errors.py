"""The flight log's error type."""

from __future__ import annotations

from quadii.errors import QuadiiError

__all__ = ["LogError"]


class LogError(QuadiiError):
    """A flight log cannot be created or read.

    Raised before flight (the log file or its directory cannot be created, naming the path
    and the operating system's reason) and by the reader (the file is missing or is not an
    MCAP file). A write that fails *during* a flight never raises: the writer counts the
    messages as dropped and reports the error in :attr:`FlightLogWriter.stats`.
    """
