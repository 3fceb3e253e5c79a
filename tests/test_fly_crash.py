"""A bug inside quadii during a flight ends it with one line that says the vehicle's state."""

from __future__ import annotations

import argparse
import io

import pytest

from quadii.ground.fly_command import _run_guarded
from quadii.ground.status import StatusView

from .test_director import _director


class _BrokenRunner:
    def interrupt(self) -> None:  # the signal handler's target
        pass

    def run(self, max_wall_s: float | None = None) -> object:
        raise KeyError("a bug")


def test_an_internal_error_mid_flight_is_one_line_with_the_vehicle_state(capsys: pytest.CaptureFixture[str]) -> None:
    director = _director()
    view = StatusView(live=False, stream=io.StringIO())
    out = _run_guarded(_BrokenRunner(), director, view, argparse.Namespace(max_time=None))  # type: ignore[arg-type]
    assert out is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "internal error in phase connect: KeyError" in err[0]
    assert "the vehicle may be armed" in err[0] and "offboard-loss failsafe" in err[0], err
