"""The operator's view of a flight: a live table on a terminal, plain event lines otherwise."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import TextIO

from rich.console import Console
from rich.live import Live
from rich.table import Table

from link.statustext import printable
from quadii.ground.flight import FlightDirector, FlightEvent


def _v(values: tuple[float, ...] | None, scale: float = 1.0, fmt: str = "{:+.3f}") -> str:
    if values is None:
        return "-"
    return " ".join(fmt.format(scale * v) for v in values)


def _volts(v: float | None) -> str:
    return f"{v:.2f} V" if isinstance(v, float) and math.isfinite(v) else "-"


class StatusView:
    """Events as lines (always), and a live status table when the output is a terminal.

    Args:
        live: show the live table (a TTY, not --quiet, not --json).
        quiet: print only failsafes and errors.
        stream: where lines go (stderr by default, so --json stdout stays clean).
        link_stats: returns (rx frames, dropped, crc errors) of the ground codec.
        log_size: returns the flight log's size in bytes.
        refresh_hz: live table refresh rate.
    """

    def __init__(self, *, live: bool, quiet: bool = False, stream: TextIO | None = None,
                 link_stats: Callable[[], tuple[int, int, int]] | None = None,
                 log_size: Callable[[], int] | None = None, refresh_hz: float = 4.0) -> None:
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.console = Console(file=self.stream)
        self.link_stats = link_stats
        self.log_size = log_size
        self._period = 1.0 / refresh_hz
        self._next = 0.0
        self._live: Live | None = None
        if live:
            self._live = Live(Table(), console=self.console, refresh_per_second=refresh_hz, transient=False)
            self._live.start()

    def event(self, ev: FlightEvent) -> None:
        # the operator's own messages (what Ctrl-C did, how to kill) show even with --quiet
        if self.quiet and ev.kind not in ("failsafe", "error", "operator"):
            return
        tv = f"{ev.t_vehicle:8.2f}" if ev.t_vehicle is not None else "       -"
        style = {"failsafe": "bold yellow", "error": "bold red", "phase": "bold cyan",
                 "operator": "bold magenta"}.get(ev.kind, "")
        # an event's text may quote the vehicle (STATUSTEXT, reasons): never raw on the terminal
        # soft_wrap: one event, one line, also when stderr is a file or a pipe (rich would cut it at 80 columns)
        self.console.print(f"[{tv} s] {ev.kind:<10} {printable(ev.text)}", style=style, highlight=False,
                           markup=False, soft_wrap=True)

    def tick(self, d: FlightDirector) -> None:
        if self._live is None:
            return
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self._period
        self._live.update(self.table(d))

    def table(self, d: FlightDirector) -> Table:
        t = Table(title="quadii fly", show_header=False, expand=False)
        s, ref, sp = d.last_state, d.last_reference, d.last_setpoint
        err = None
        if s is not None and ref is not None:
            err = tuple(s.position[i] - ref.position[i] for i in range(3))
        rows = [
            ("phase", d.phase.value),
            ("vehicle mode / armed", f"{d.mode_name or '-'} / {d.armed if d.armed is not None else '-'}"),
            ("vehicle time", f"{s.t:.2f} s" if s else "-"),
            ("position (m, ENU)", _v(s.position if s else None)),
            ("error (cm)", _v(err, 100.0, "{:+6.2f}")),
            ("thrust (0..1)", f"{sp.thrust:.3f}" if sp else "-"),
            ("battery", _volts(d.battery_v)),
            ("m/b estimate", f"{d.last_command.mb_estimate:.4g}" if d.last_command else "-"),
            ("position law", d.law),
            ("link RTT", f"{1000 * d.rtt_s:.1f} ms" if d.rtt_s is not None else "-"),
        ]
        if self.link_stats is not None:
            rx, dropped, crc = self.link_stats()
            rows.append(("link rx / lost / CRC", f"{rx} / {dropped} / {crc}"))
        if self.log_size is not None:
            rows.append(("log size", f"{self.log_size() / 1024:.0f} KiB"))
        rows.append(("failsafes", ", ".join(k for k, _, _ in d.record.failsafes) or "none"))
        for k, v in rows:
            t.add_row(k, v)
        return t

    def close(self, d: FlightDirector | None = None) -> None:
        if self._live is not None:
            if d is not None:
                self._live.update(self.table(d))
            self._live.stop()
            self._live = None
