"""MAVLink 2 message signing: the secret key, who may send unsigned, and the counters.

The key is 32 bytes shared by the ground and the vehicle. It comes from a file that
holds it raw (exactly 32 bytes) or as 64 hexadecimal characters (surrounding
whitespace allowed), or from a passphrase turned into the key by SHA-256 of its UTF-8
bytes, as MAVProxy's ``signing setup PASSPHRASE`` does (MAVProxy encodes as ASCII; the
same key for every ASCII passphrase).

Policy (decided here, applied by :class:`link.codec.MavlinkCodec`):

* both sides sign everything they send;
* the **vehicle** accepts unsigned HEARTBEAT and RADIO_STATUS only, as PX4 does with
  signing on (a ground station without the key stays visible, a SiK radio's own
  RADIO_STATUS is never signed), and rejects every other unsigned frame, every badly
  signed frame and every replayed one (timestamp not newer than the last accepted from
  the same (link id, system id, component id) stream; a new stream at most a minute
  behind our own timestamp);
* the **ground** accepts unsigned RADIO_STATUS only: an unsigned HEARTBEAT could fake the
  vehicle's arm state and mode, which the ground confirms its commands from;
* timestamps start from the wall clock when signing is set up and follow it (never going
  backwards), so a restart of either side does not make its frames look replayed;
* with a key file, the timestamps of the streams accepted and our own are kept across
  restarts in a state file beside it (:mod:`link.signing_state`), so a restart does not
  reopen the replay window: a frame captured before it is refused after it, by the codec
  and by the ``udpin`` peer check. With a passphrase (no file to keep them beside) a
  restart accepts again a frame captured in the minute before: use a key file.

:class:`SignedPeerCheck` guards a ``udpin`` transport: only a datagram carrying a frame
signed with the key (and newer than any seen) may make its sender the peer that the
transport answers, so an unsigned or wrongly keyed sender cannot redirect telemetry
(or setpoints) to itself.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import stat
import string
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from link.catalogue import MsgId
from link.codec import CodecCounters, MavlinkCodec, signing_timestamp, whole_v2_frames
from link.errors import ConfigError
from link.signing_state import (
    RESTART_MARGIN_S,
    UNITS_PER_S,
    SigningState,
    StatePersister,
    read_state,
    state_path_for,
)
from link.wire import NEW_STREAM_WINDOW

__all__ = [
    "GROUND_UNSIGNED_OK",
    "KEY_BYTES",
    "VEHICLE_UNSIGNED_OK",
    "SignedPeerCheck",
    "SigningConfig",
    "add_signing_args",
    "describe_rejections",
    "enable_signing",
    "key_from_passphrase",
    "load_key_file",
    "rejection_counts",
    "signing_config_from_args",
]

log = logging.getLogger(__name__)

#: Length of a MAVLink 2 signing key, bytes.
KEY_BYTES = 32
#: Message ids the vehicle accepts unsigned when signing is on (PX4's list).
VEHICLE_UNSIGNED_OK: frozenset[int] = frozenset({MsgId.HEARTBEAT, MsgId.RADIO_STATUS})
#: Message ids the ground accepts unsigned when signing is on.
GROUND_UNSIGNED_OK: frozenset[int] = frozenset({MsgId.RADIO_STATUS})
_HEX = frozenset(string.hexdigits)


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """A signing setup: the 32-byte key (never printed), our link id (0..255), and where the
    timestamps are kept across restarts (None: nowhere, see the module docstring)."""

    key: bytes = field(repr=False)
    link_id: int = 0
    source: str = "key"
    state_path: Path | None = None

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise ConfigError(f"signing key ({self.source}) is {len(self.key)} bytes: expected {KEY_BYTES}")
        if not 0 <= self.link_id <= 255:
            raise ConfigError(f"signing link id {self.link_id}: expected 0..255")


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: SHA-256 of its UTF-8 bytes (MAVProxy's rule)."""
    if not passphrase:
        raise ConfigError("signing passphrase is empty: expected at least one character")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


#: a key file is 32 raw bytes or 64 hex digits with white space around them: never more than this, bytes
_KEY_FILE_MAX = 4096


def load_key_file(path: str | Path) -> bytes:
    """Read a signing key file: exactly 32 raw bytes, or 64 hex characters (whitespace around
    them allowed). Raises :class:`ConfigError` naming the file and what was wrong."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            data = f.read(_KEY_FILE_MAX + 1)     # bounded: a path like /dev/zero must not read forever
        mode = p.stat().st_mode
    except OSError as err:
        raise ConfigError(f"signing key file {p}: cannot read it: {err.strerror or err}") from err
    key = _parse_key(p, data)
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("signing key file %s can be read by other users (mode %o): chmod 600 it", p, mode & 0o777)
    return key


def _parse_key(p: Path, data: bytes) -> bytes:
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if text and all(chr(b) in _HEX for b in text):
        if len(text) != 2 * KEY_BYTES:
            raise ConfigError(f"signing key file {p}: {len(text)} hex characters: expected {2 * KEY_BYTES} "
                              f"(a {KEY_BYTES}-byte key)")
        return bytes.fromhex(text.decode("ascii"))
    if not data:
        raise ConfigError(f"signing key file {p} is empty: expected {KEY_BYTES} raw bytes or "
                          f"{2 * KEY_BYTES} hex characters")
    raise ConfigError(f"signing key file {p}: {len(data)} bytes that are not hex: expected exactly "
                      f"{KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex characters")


def signing_config_from_args(key_file: str | None, passphrase: str | None,
                             link_id: int = 0) -> SigningConfig | None:
    """The signing setup of ``--signing-key FILE`` / ``--signing-passphrase TEXT`` (None: off)."""
    if key_file is not None and passphrase is not None:
        raise ConfigError("--signing-key and --signing-passphrase: give one of them, not both")
    if key_file is not None:
        return SigningConfig(load_key_file(key_file), link_id, source=f"file {key_file}",
                             state_path=state_path_for(key_file))
    if passphrase is not None:
        log.warning("signing with a passphrase keeps no timestamps across restarts: after one, a frame "
                    "captured in the minute before is accepted again; use --signing-key FILE")
        return SigningConfig(key_from_passphrase(passphrase), link_id, source="passphrase")
    return None


def add_signing_args(parser: argparse.ArgumentParser) -> None:
    """``--signing-key FILE`` / ``--signing-passphrase TEXT`` of ``quadii sim`` and ``quadii fly``."""
    key = parser.add_mutually_exclusive_group()
    key.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing: the 32-byte secret key, raw or as 64 hex characters; sign every "
                          "frame sent, reject unsigned (but HEARTBEAT/RADIO_STATUS on the vehicle, RADIO_STATUS "
                          "on the ground), wrongly signed and replayed frames")
    key.add_argument("--signing-passphrase", metavar="TEXT",
                     help="as --signing-key, with the key SHA-256(TEXT) as MAVProxy's 'signing setup' makes it "
                          "(visible to other users in the process list: prefer a key file)")


def enable_signing(codec: MavlinkCodec, config: SigningConfig, unsigned_ok: frozenset[int],
                   clock: Callable[[], float] = time.time) -> StatePersister | None:
    """Sign everything ``codec`` sends and require signatures on what it receives, except the
    unsigned message ids in ``unsigned_ok``. Timestamps start from and follow ``clock``
    (Unix s).

    With ``config.state_path``: the timestamps kept there (raised by
    :data:`~link.signing_state.RESTART_MARGIN_S`) are restored first, and the codec's
    state is written back at most once a second from inside its clock readings (the
    codec reads its clock for every frame it sends) and at interpreter exit. Returns the
    persister (``close()`` it to write the last state at once), None without a state path.
    """
    own = f"{codec.system_id}/{codec.component_id}"
    initial = signing_timestamp(clock())
    persister: StatePersister | None = None
    if config.state_path is not None:
        saved = restart_floors(read_state(config.state_path))
        initial = max(initial, saved.tx.get(own, 0))
        persister = StatePersister(config.state_path, own,
                                   lambda: (codec.signing_timestamp, codec.stream_timestamps),
                                   stream_count=lambda: codec.stream_count)
        codec_clock = _persisting_clock(clock, persister)
    else:
        saved, codec_clock = SigningState(), clock
    codec.setup_signing(config.key, link_id=config.link_id, initial_timestamp=initial,
                        allow_unsigned=unsigned_ok.__contains__, clock=codec_clock)
    codec.restore_stream_timestamps(saved.streams)
    return persister


def restart_floors(state: SigningState | None) -> SigningState:
    """The timestamps of a state file as a restarted process must take them: each raised by
    :data:`~link.signing_state.RESTART_MARGIN_S` (what an unclean stop may not have written)."""
    if state is None:
        return SigningState()
    margin = int(RESTART_MARGIN_S * UNITS_PER_S)
    return SigningState({k: v + margin for k, v in state.tx.items()},
                        {s: v + margin for s, v in state.streams.items()})


def _persisting_clock(clock: Callable[[], float], persister: StatePersister) -> Callable[[], float]:
    def reading() -> float:
        now = clock()
        persister.tick(now)
        return now

    reading.persister = persister  # type: ignore[attr-defined]  # lives as long as the codec
    return reading


def rejection_counts(counters: CodecCounters) -> dict[str, int]:
    """A codec's signing rejections by reason: unsigned, bad_signature, replayed."""
    return {"unsigned": counters.unsigned_rejected, "bad_signature": counters.signature_errors,
            "replayed": counters.replayed}


def describe_rejections(counts: Mapping[str, int]) -> str:
    """One line, e.g. ``"12 (unsigned 5, bad_signature 4, replayed 3)"``."""
    total = sum(counts.values())
    return f"{total} (" + ", ".join(f"{k} {v}" for k, v in counts.items()) + ")"


class SignedPeerCheck:
    """Does a datagram prove its sender holds the key? (for ``UdpIn.accept_peer``)

    True when the datagram holds at least one MAVLink 2 frame, from its first byte on,
    whose signature is good and whose timestamp is newer than any this check has accepted
    from the same (link id, sysid, compid) stream, or, for a stream not seen, than the
    timestamp kept for it in the state file (a :class:`SigningConfig` with a
    ``state_path``, read once here) and at most a minute behind ``clock`` (Unix s). Only
    whole frames back to back are looked at (a sender that signs writes whole frames per
    datagram). Sees every datagram, so a replayed one can never win the peer, also after
    a restart.

    Args:
        key: the key, or the signing setup (then its state file is read too).
        clock: Unix wall clock, s.
    """

    def __init__(self, key: bytes | SigningConfig, clock: Callable[[], float] = time.time) -> None:
        config = key if isinstance(key, SigningConfig) else None
        raw = config.key if config is not None else key
        assert isinstance(raw, bytes)
        if len(raw) != KEY_BYTES:
            raise ConfigError(f"signing key is {len(raw)} bytes: expected {KEY_BYTES}")
        self._key = bytes(raw)
        self._clock = clock
        self._last: dict[tuple[int, int, int], int] = {}
        if config is not None and config.state_path is not None:
            self._last.update(restart_floors(read_state(config.state_path)).streams)

    def __call__(self, data: bytes) -> bool:
        ok = False
        for frame in whole_v2_frames(data):
            if not frame[2] & 0x01:
                continue
            if hashlib.sha256(self._key + frame[:-6]).digest()[:6] != frame[-6:]:
                continue
            stream = (frame[-13], frame[5], frame[6])
            ts = int.from_bytes(frame[-12:-6], "little")
            last = self._last.get(stream)
            if last is None:
                last = signing_timestamp(self._clock()) - NEW_STREAM_WINDOW - 1
            if ts > last:
                self._last[stream] = ts
                ok = True
        return ok
