"""The operator's Ctrl-C through the ground runner, on an injected clock (no sockets, no sleep).

First press: the flight lands and the operator is told a second press kills the motors. A second
press within 0.5 s of the first is ignored (and said so); a later one is the kill switch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import pytest

from link.transport import Transport
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, FlightEvent
from quadii.ground.interrupts import KILL_GUARD_S, InterruptPolicy, Press
from quadii.ground.phases import Phase
from quadii.ground.runner import POLL_S, GroundRunner


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@dataclass
class StubDirector:
    """What the runner asks of a director, flying until ``end_at`` (wall s) of the clock."""

    clock: Clock
    end_at: float
    phase: Phase = Phase.TRAJECTORY
    config: GroundConfig = field(default_factory=GroundConfig)
    calls: list[tuple[str, float]] = field(default_factory=list)
    events: list[FlightEvent] = field(default_factory=list)
    vehicle: tuple[int, int] | None = (1, 1)
    vehicle_time: float | None = 12.0
    outcome: Any = None

    @property
    def finished(self) -> bool:
        return self.phase is Phase.DONE or self.clock.t >= self.end_at

    def poll(self, now: float) -> list[Any]:
        return []

    def take_events(self) -> list[FlightEvent]:
        out, self.events = self.events, []
        return out

    def abort(self, now: float, why: str = "") -> None:
        self.calls.append(("abort", now))
        self.events.append(FlightEvent(now, 12.0, "failsafe", f"abort: {why} -> land and disarm"))
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self.phase = Phase.DONE

    def kill(self, now: float) -> None:
        self.calls.append(("kill", now))


class ScriptedTransport(Transport):
    """Nothing ever arrives; each receive advances the clock and presses Ctrl-C at the scripted times."""

    def __init__(self, clock: Clock, presses: list[float], runner_box: list[GroundRunner]) -> None:
        super().__init__("scripted")
        self.clock, self.presses, self.box = clock, sorted(presses), runner_box

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        return True

    def _recv(self, timeout: float) -> bytes:
        self.clock.t += timeout
        while self.presses and self.presses[0] <= self.clock.t:
            self.presses.pop(0)
            self.box[0].interrupt()
        return b""

    def _close(self) -> None:
        pass


def fly(presses: list[float], phase: Phase = Phase.TRAJECTORY) -> tuple[StubDirector, list[FlightEvent]]:
    clock = Clock()
    director = StubDirector(clock, end_at=clock.t + 5.0, phase=phase)
    box: list[GroundRunner] = []
    seen: list[FlightEvent] = []
    runner = GroundRunner(ScriptedTransport(clock, [clock.t + p for p in presses], box),
                          cast(FlightDirector, director), on_event=seen.append, clock=clock)
    box.append(runner)
    runner.run()
    return director, seen


def texts(events: list[FlightEvent]) -> list[str]:
    return [e.text for e in events]


def test_the_first_press_lands_and_says_how_to_kill() -> None:
    director, seen = fly([1.0])
    assert [c for c, _ in director.calls] == ["abort"]
    said = [e.text for e in seen if e.kind == "operator"]
    assert said == ["Ctrl-C: landing; press Ctrl-C again to kill the motors"]
    # after the director's own abort event, so the screen reads in order
    assert texts(seen).index(said[0]) > next(i for i, t in enumerate(texts(seen)) if t.startswith("abort"))


def test_two_presses_0_3_s_apart_do_not_kill() -> None:
    director, seen = fly([1.0, 1.3])
    assert [c for c, _ in director.calls] == ["abort"]        # no kill
    assert any("ignored" in t and "once more" in t for t in texts(seen))


def test_a_deliberate_second_press_kills() -> None:
    director, _ = fly([1.0, 1.3, 2.0])
    assert [c for c, _ in director.calls] == ["abort", "kill"]
    assert director.calls[1][1] == pytest.approx(100.0 + 2.0, abs=2 * POLL_S)


def test_a_second_press_just_after_the_guard_kills() -> None:
    director, _ = fly([1.0, 1.0 + KILL_GUARD_S + 0.02])
    assert [c for c, _ in director.calls] == ["abort", "kill"]


def test_before_arming_no_landing_is_announced() -> None:
    director, seen = fly([0.5], phase=Phase.CONNECT)
    assert [c for c, _ in director.calls] == ["abort"]
    assert not [t for t in texts(seen) if "landing" in t]


def test_the_policy_times_presses_from_the_first() -> None:
    policy = InterruptPolicy(guard_s=0.5)
    assert [policy.press(t) for t in (10.0, 10.2, 10.49, 10.5, 11.0)] == [
        Press.ABORT, Press.IGNORED, Press.IGNORED, Press.KILL, Press.KILL]


def test_the_announcements_show_with_quiet(capsys: pytest.CaptureFixture[str]) -> None:
    from quadii.ground.status import StatusView

    view = StatusView(live=False, quiet=True)
    _, seen = fly([1.0, 1.2])
    for ev in [*seen, FlightEvent(2.0, 12.0, "info", "an info line --quiet hides")]:
        view.event(ev)
    err = capsys.readouterr().err
    assert "press Ctrl-C again to kill the motors" in err and "ignored" in err
    assert "--quiet hides" not in err
