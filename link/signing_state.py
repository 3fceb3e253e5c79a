"""MAVLink 2 signing timestamps that survive a restart: a state file beside the key.

A signed frame is accepted once per (link id, system id, component id) stream: its
timestamp must be newer than the last accepted from that stream. Kept only in memory,
that record is lost when a process restarts, and a frame captured up to a minute before
(the new-stream window of the signing spec) is accepted again: a replayed ARM arms a
restarted vehicle. The spec advises persisting the timestamps; this module does, as JSON
in ``<key file>.state``::

    {"format": "quadii-signing-state", "version": 1,
     "tx": {"1/1": 123456789},                    # our last signing timestamp, per own sysid/compid
     "streams": [[0, 255, 190, 123456700], ...]}  # link id, sysid, compid, last accepted

Timestamps are in the signing unit (10 us since 2015-01-01 UTC). The file is rewritten
atomically (a temporary file in the same directory, fsync, rename) at most once per
``period_s`` of the clock the codec is given, and at close; several processes with one key
(a ground and a vehicle on one machine) share it: each write merges (largest timestamp
per stream) under an exclusive lock where the platform has ``fcntl``. After an unclean
stop (SIGKILL, power loss) the last ``period_s`` were not written: the timestamps read are
raised by :data:`RESTART_MARGIN_S`, so that a frame accepted after the last write is still
refused when replayed (a genuine peer, whose timestamps follow its clock, is refused for
at most that long after a quick restart).

A missing file (first use) starts from nothing: the new-stream rule of the spec (at most
a minute behind our own, wall-clock timestamp) applies. An unreadable or corrupt file
gives one warning naming it, and the same start; it is rewritten at the next save.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import logging
import os
import tempfile
import threading
import weakref
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

log = logging.getLogger(__name__)

try:  # POSIX: serialize the read-merge-write of processes sharing the file
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock (one process per key file)
    fcntl = None  # type: ignore[assignment]

FORMAT = "quadii-signing-state"
VERSION = 1
#: The file is rewritten at most this often, s of the codec's clock.
SAVE_PERIOD_S = 1.0
#: Timestamps read from the file are raised by this much (s): what an unclean stop may
#: not have written (one save period) with a margin.
RESTART_MARGIN_S = 2.0 * SAVE_PERIOD_S
#: Largest state file read, bytes (a bad path must not read without bound).
MAX_STATE_BYTES = 1 << 20
#: Signing timestamp units per second.
UNITS_PER_S = 100_000
_TS_MAX = (1 << 48) - 1

Stream = tuple[int, int, int]


def state_path_for(key_file: str | os.PathLike[str]) -> Path:
    """Where the signing state of a key file lives: beside it, ``<key file>.state``."""
    p = Path(key_file)
    return p.with_name(p.name + ".state")


@dataclass(slots=True)
class SigningState:
    """Timestamps read from (or to be written to) a state file.

    Attributes:
        tx: our own last signing timestamp, per ``"sysid/compid"``.
        streams: last accepted timestamp per (link id, sysid, compid) stream.
    """

    tx: dict[str, int] = field(default_factory=dict)
    streams: dict[Stream, int] = field(default_factory=dict)

    def merge(self, other: SigningState) -> None:
        """Keep the larger timestamp of each entry."""
        for k, v in other.tx.items():
            self.tx[k] = max(v, self.tx.get(k, 0))
        for s, v in other.streams.items():
            self.streams[s] = max(v, self.streams.get(s, 0))

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, "version": VERSION, "tx": self.tx,
                           "streams": [[*s, v] for s, v in sorted(self.streams.items())]})


def parse_state(text: str) -> SigningState:
    """A state file's content; raises ValueError naming what is wrong."""
    data = json.loads(text)
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") != VERSION:
        raise ValueError(f"not a {FORMAT} version {VERSION} file")
    tx, streams = data.get("tx"), data.get("streams")
    if not isinstance(tx, dict) or not isinstance(streams, list):
        raise ValueError("expected 'tx' (an object) and 'streams' (a list)")
    state = SigningState()
    for k, v in tx.items():
        state.tx[str(k)] = _timestamp(v, f"tx[{k!r}]")
    for item in streams:
        if not (isinstance(item, list) and len(item) == 4
                and all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 255 for x in item[:3])):
            raise ValueError(f"stream entry {item!r}: expected [link id, sysid, compid, timestamp]")
        state.streams[(item[0], item[1], item[2])] = _timestamp(item[3], f"stream {item[:3]}")
    return state


def _timestamp(v: Any, what: str) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= _TS_MAX:
        raise ValueError(f"{what} = {v!r}: expected a signing timestamp 0..2^48-1")
    return v


def read_state(path: Path) -> SigningState | None:
    """The state in ``path``; None (after a warning) if it is missing, unreadable or corrupt."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_STATE_BYTES + 1)
    except FileNotFoundError:
        log.info("signing state %s does not exist yet: starting from the wall clock", path)
        return None
    except OSError as err:
        log.warning("signing state %s cannot be read (%s): starting from the wall clock; a frame "
                    "captured within the last minute could be replayed once", path, err.strerror or err)
        return None
    try:
        if len(raw) > MAX_STATE_BYTES:
            raise ValueError(f"larger than {MAX_STATE_BYTES} bytes")
        return parse_state(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        log.warning("signing state %s is corrupt (%s): starting from the wall clock; a frame captured "
                    "within the last minute could be replayed once; the file is rewritten", path, err)
        return None


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    if fcntl is None:
        yield
        return
    lock_path = path.with_name(path.name + ".lock")
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def write_state(path: Path, state: SigningState) -> None:
    """Merge ``state`` into the file (largest timestamps win) and replace it atomically.
    Raises OSError."""
    with _locked(path):
        merged = SigningState()
        with contextlib.suppress(OSError, ValueError, UnicodeDecodeError):
            with open(path, "rb") as f:
                raw = f.read(MAX_STATE_BYTES + 1)
            if len(raw) <= MAX_STATE_BYTES:
                merged = parse_state(raw.decode("utf-8"))
        merged.merge(state)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                _write_synced(f, merged.to_json())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise


def _write_synced(f: IO[str], text: str) -> None:
    f.write(text)
    f.flush()
    os.fsync(f.fileno())


class StatePersister:
    """Keeps one codec's signing timestamps in a state file.

    Args:
        path: the state file.
        own: our ``"sysid/compid"`` (the key of our transmit timestamp).
        snapshot: returns (our signing timestamp, the stream timestamps) now.
        period_s: rewrite at most this often, s of the clock given to :meth:`tick`.
        stream_count: returns the number of streams now; a new stream is written at the
            next tick, not a period later (a stream never written has no floor after a
            restart).

    :meth:`tick` is called with the codec's clock readings (see
    :func:`link.signing.enable_signing`) from the codec's thread: it only takes a snapshot;
    a writer thread does the file work (an fsync must not stall a control loop).
    :meth:`close` (also run at interpreter exit) writes the last state and waits for it.
    """

    def __init__(self, path: Path, own: str, snapshot: Callable[[], tuple[int, Mapping[Stream, int]]],
                 period_s: float = SAVE_PERIOD_S, stream_count: Callable[[], int] = lambda: 0) -> None:
        self.path = path
        self._stream_count = stream_count
        self._streams_written = -1
        self.own = own
        self._snapshot = snapshot
        self.period_s = period_s
        self._next = -float("inf")
        self._closed = False
        self._failed = False
        self.saves = 0
        self._pending: SigningState | None = None
        self._wake = threading.Condition()
        self._writer = threading.Thread(target=self._write_loop, name="signing-state", daemon=True)
        self._writer.start()
        ref = weakref.ref(self)
        self._atexit = lambda: (lambda p: p.close() if p is not None else None)(ref())
        atexit.register(self._atexit)

    def tick(self, now: float) -> None:
        """Hand the state to the writer if ``period_s`` has passed since the last time, or a
        stream was added."""
        if self._closed:
            return
        count = self._stream_count()
        if now >= self._next or count != self._streams_written:
            self._next = now + self.period_s
            self._streams_written = count
            self._hand_over()

    def _hand_over(self) -> None:
        tx, streams = self._snapshot()
        with self._wake:
            self._pending = SigningState({self.own: tx}, dict(streams))
            self._wake.notify()

    def _write_loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                state, self._pending = self._pending, None
                if state is None:
                    return
            self._write(state)

    def _write(self, state: SigningState) -> None:
        """A failure is logged once and never raised (the link goes on; a restart then falls
        back as for a corrupt file)."""
        try:
            write_state(self.path, state)
        except OSError as err:
            if not self._failed:
                self._failed = True
                log.warning("signing state %s cannot be written (%s): after a restart, a frame captured "
                            "within the last minute could be replayed once", self.path, err.strerror or err)
            return
        self.saves += 1

    def close(self, timeout_s: float = 5.0) -> None:
        """Write the last state, wait for the writer (at most ``timeout_s``) and stop."""
        if self._closed:
            return
        atexit.unregister(self._atexit)
        self._hand_over()
        with self._wake:
            self._closed = True
            self._wake.notify()
        self._writer.join(timeout_s)
