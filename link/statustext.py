"""STATUSTEXT surfaced as log lines and events (with chunk reassembly).

A vehicle's STATUSTEXT is often the only explanation of a refusal ("Arming denied:
offboard signal lost"), so it must reach the user: :class:`StatusTextAssembler` turns
frames into :class:`StatusTextEvent`\\ s with a severity name and a ``logging`` level.

Texts longer than 50 bytes are split over several STATUSTEXTs with the same non-zero
``id`` and increasing ``chunk_seq``; the last chunk is shorter than 50 bytes (it carries
the terminating NUL). :func:`statustext_chunks` does the splitting for the sender.
"""

from __future__ import annotations

import logging
import unicodedata
from dataclasses import dataclass

from link.messages import MavSeverity, Received, StatusText

__all__ = [
    "StatusTextAssembler",
    "StatusTextEvent",
    "log_statustext",
    "printable",
    "severity_level",
    "statustext_chunks",
]

logger = logging.getLogger(__name__)

_CHUNK = 50
_MAX_CHUNKS = 20  # a text of ~1 kB is plenty; bounds memory for a broken sender

_LEVELS = {
    MavSeverity.EMERGENCY: logging.CRITICAL,
    MavSeverity.ALERT: logging.CRITICAL,
    MavSeverity.CRITICAL: logging.CRITICAL,
    MavSeverity.ERROR: logging.ERROR,
    MavSeverity.WARNING: logging.WARNING,
    MavSeverity.NOTICE: logging.INFO,
    MavSeverity.INFO: logging.INFO,
    MavSeverity.DEBUG: logging.DEBUG,
}


def severity_level(severity: int) -> int:
    """``logging`` level of a MAV_SEVERITY (unknown values log as WARNING)."""
    try:
        return _LEVELS[MavSeverity(severity)]
    except ValueError:
        return logging.WARNING


@dataclass(frozen=True, slots=True)
class StatusTextEvent:
    """A complete status text from the vehicle.

    Attributes:
        sysid, compid: sender.
        severity: MAV_SEVERITY value.
        severity_name: e.g. ``"WARNING"``.
        level: the matching ``logging`` level.
        text: the whole text (chunks joined).
        incomplete: True when chunks were missing (a gap, or a new text started).
    """

    sysid: int
    compid: int
    severity: int
    severity_name: str
    level: int
    text: str
    incomplete: bool = False

    @property
    def line(self) -> str:
        """One log line, e.g. ``"[1/1 WARNING] Preflight Fail: ..."``."""
        mark = " [incomplete]" if self.incomplete else ""
        return f"[{self.sysid}/{self.compid} {self.severity_name}] {self.text}{mark}"


def printable(text: str) -> str:
    """``text`` safe for a terminal: printable Unicode kept, every other character shown escaped.

    A vehicle's text is untrusted: an ESC (``ESC[2J`` clears the operator's screen, ``ESC]0;``
    retitles the window), a carriage return, a backspace or a bidirectional override could hide
    or fake what is displayed. Characters of the Unicode categories C* (control, format,
    surrogate, private use, unassigned) become visible escapes (``\\x1b``, ``\\u202e``); a tab
    becomes a space; letters, marks, symbols, punctuation and spaces of any script stay.
    """
    if text.isprintable():          # the common case: nothing to do (str.isprintable: no C* / Z* but space)
        return text
    out = []
    for ch in text:
        if ch == "\t":
            out.append(" ")
        elif ch.isprintable() or unicodedata.category(ch) == "Zs":
            out.append(ch)
        else:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
    return "".join(out)


def _event(rx: Received, st: StatusText, text: str, incomplete: bool = False) -> StatusTextEvent:
    text = printable(text)      # untrusted: never raw on the operator's terminal or in the log's events
    return StatusTextEvent(
        sysid=rx.sysid,
        compid=rx.compid,
        severity=st.severity,
        severity_name=st.severity_name,
        level=severity_level(st.severity),
        text=text,
        incomplete=incomplete,
    )


@dataclass(slots=True)
class _Partial:
    first: Received
    status: StatusText
    parts: list[str]
    next_seq: int
    incomplete: bool


class StatusTextAssembler:
    """Joins chunked STATUSTEXTs; single-frame texts pass straight through."""

    def __init__(self) -> None:
        self._partial: dict[tuple[int, int], _Partial] = {}

    def on_message(self, rx: Received) -> list[StatusTextEvent]:
        """Feed every received frame; returns finished texts (usually 0 or 1)."""
        st = rx.message
        if not isinstance(st, StatusText):
            return []
        out: list[StatusTextEvent] = []
        key = (rx.sysid, rx.compid)
        partial = self._partial.get(key)
        if partial is not None and st.id != partial.status.id:
            # A new text began before the previous one finished: flush what we have.
            del self._partial[key]
            out.append(_event(partial.first, partial.status, "".join(partial.parts), True))
            partial = None
        last_chunk = len(st.text.encode("utf-8")) < _CHUNK
        if st.id == 0:
            out.append(_event(rx, st, st.text))
            return out
        if partial is None:
            partial = _Partial(rx, st, [], 0, incomplete=False)
            self._partial[key] = partial
        if st.chunk_seq != partial.next_seq:
            partial.incomplete = True
        partial.parts.append(st.text)
        partial.next_seq = st.chunk_seq + 1
        if last_chunk or len(partial.parts) >= _MAX_CHUNKS:
            del self._partial[key]
            out.append(
                _event(partial.first, partial.status, "".join(partial.parts), partial.incomplete)
            )
        return out


def log_statustext(event: StatusTextEvent, log: logging.Logger | None = None) -> None:
    """Log a status text at its severity's level."""
    (log or logger).log(event.level, "%s", event.line)


def statustext_chunks(severity: int, text: str, text_id: int = 1) -> list[StatusText]:
    """STATUSTEXTs carrying ``text``: one with id 0 if it fits in 50 bytes,
    otherwise chunks sharing ``text_id`` (1..65535).

    Every chunk but the last must be exactly 50 bytes (a shorter one means "end"), yet
    the typed :class:`StatusText` holds ``str``, which cannot end inside a UTF-8
    character. So chunks are cut between characters and a chunk left short by a
    multi-byte character is padded with spaces: a cosmetic blank in rare non-ASCII
    texts instead of a text cut in two. An empty final chunk marks the end when the
    text is an exact multiple of 50 bytes.
    """
    raw = text.encode("utf-8")
    if len(raw) <= _CHUNK:
        return [StatusText(severity=severity, text=text)]
    if not 1 <= text_id <= 0xFFFF:
        raise ValueError(f"text_id = {text_id}: expected 1..65535 for a chunked text")
    chunks: list[str] = []
    current = ""
    size = 0
    for ch in text:
        n = len(ch.encode("utf-8"))
        if size + n > _CHUNK:
            chunks.append(current + " " * (_CHUNK - size))
            current, size = "", 0
        current += ch
        size += n
    chunks.append(current)
    if size == _CHUNK:
        chunks.append("")
    return [
        StatusText(severity=severity, text=c, id=text_id, chunk_seq=i) for i, c in enumerate(chunks)
    ]
