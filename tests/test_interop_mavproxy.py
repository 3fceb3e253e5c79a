"""MAVProxy connects to ``quadii sim`` and shows its mode and arm state.

MAVProxy runs as a child process with its command line on a pipe (no terminal, no GUI
modules, no logs or state written: ``--no-state``, ``HOME`` in a temporary directory) and
only the ``arm``, ``mode`` and ``cmdlong`` modules. It must decode the sim's PX4 HEARTBEAT
(autopilot 12, ``custom_mode = main << 16 | sub << 24``) into ``Mode POSCTL``, print ``ARMED``
after its own ``arm throttle`` and ``DISARMED`` after ``disarm``, and follow a mode change.

The mode change goes through ``long DO_SET_MODE 1 2 0`` (ALTCTL): MAVProxy's ``mode NAME``
cannot command a PX4 vehicle with pymavlink 2.4.50 (it passes the (base, main, sub) tuple of
pymavlink's PX4 map as one float and fails with "required argument is not a float" before
anything is sent), which is MAVProxy's problem, not the sim's.

Against ``quadii sim --autopilot ardupilot`` MAVProxy must show ArduPilot Copter's mode
names (STABILIZE at power-up, GUIDED_NOGPS after its own ``mode GUIDED_NOGPS``, LAND) and
the sim's ArduPilot texts.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from .interop_helpers import LOOPBACK, OutputWatcher, child, free_port, require_module, sim_argv, sim_env

pytestmark = pytest.mark.integration

#: MAVProxy prints ``ARMED`` / ``DISARMED`` on lines of their own, maybe after a ``MODE> `` prompt.
ARMED = r"(^|> )ARMED$"
DISARMED = r"(^|> )DISARMED$"


def send(proc: subprocess.Popen[str], line: str) -> None:
    assert proc.stdin is not None
    proc.stdin.write(line + "\n")
    proc.stdin.flush()


def _mavproxy(tmp_path: Path) -> tuple[int, list[str], dict[str, str]]:
    """(port, argv, env) of a MAVProxy listening on a free loopback port, writing nothing."""
    require_module("MAVProxy.mavproxy", "MAVProxy is a test dependency")
    port = free_port(socket.SOCK_DGRAM)
    env = dict(os.environ, HOME=str(tmp_path), PYTHONUNBUFFERED="1")   # no ~/.mavinit.scr, no ~/.mavproxy
    env.pop("DISPLAY", None)
    argv = [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:{LOOPBACK}:{port}", "--no-state",
            "--default-modules=arm,mode,cmdlong", "--source-system=255"]
    return port, argv, env


def _with_output(err: Exception, mp_out: object, sim_out: object) -> AssertionError:
    """The failure with the tail of what MAVProxy and the simulated vehicle printed."""
    details = ""
    for name, out in (("mavproxy", mp_out), ("quadii sim", sim_out)):
        if out is not None:
            details += f"\n--- {name}:\n" + out.text[-3000:]  # type: ignore[attr-defined]
    return AssertionError(f"{err}{details}")


def test_mavproxy_shows_the_sims_mode_and_arm_state(tmp_path: Path) -> None:
    port, argv, env = _mavproxy(tmp_path)
    mp_out: OutputWatcher | None = None
    sim_out: OutputWatcher | None = None
    try:
        with child(argv, "mavproxy", cwd=tmp_path, env=env, stdin=True, interrupt=False) as (mp, mp_out):
            mp_out.wait_for(rf"Connect udpin:{LOOPBACK}:{port}", 20.0)     # listening
            with child(sim_argv(f"udpout:{LOOPBACK}:{port}", speed=1.0), "quadii sim",
                       env=sim_env()) as (sim, sim_out):
                mp_out.wait_for(r"Detected vehicle 1:1", 15.0)
                mp_out.wait_for(r"Mode POSCTL$", 10.0)

                mark = mp_out.mark()
                send(mp, "arm throttle")
                mp_out.wait_for(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10.0, after=mark)
                mp_out.wait_for(ARMED, 10.0, after=mark)

                mark = mp_out.mark()
                send(mp, "long DO_SET_MODE 1 2 0")                           # custom mode ALTCTL
                mp_out.wait_for(r"COMMAND_ACK: DO_SET_MODE: ACCEPTED", 10.0, after=mark)
                mp_out.wait_for(r"Mode ALTCTL$", 10.0, after=mark)           # read back from HEARTBEAT

                mark = mp_out.mark()
                send(mp, "disarm")
                mp_out.wait_for(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10.0, after=mark)
                mp_out.wait_for(DISARMED, 10.0, after=mark)
                assert sim.poll() is None, "the sim kept running"
            assert mp.stdin is not None
            mp.stdin.close()                                                 # EOF: MAVProxy exits by itself
            mp.wait(10.0)
    except Exception as err:
        raise _with_output(err, mp_out, sim_out) from err
    assert sim_out is not None
    assert "Armed by external command" in sim_out.text
    assert "Disarmed by external command" in sim_out.text
    assert list(tmp_path.glob("*.tlog")) == [], "--no-state: MAVProxy wrote no telemetry log"


def test_mavproxy_shows_ardupilot_mode_names(tmp_path: Path) -> None:
    port, argv, env = _mavproxy(tmp_path)
    mp_out: OutputWatcher | None = None
    sim_out: OutputWatcher | None = None
    try:
        with child(argv, "mavproxy", cwd=tmp_path, env=env, stdin=True, interrupt=False) as (mp, mp_out):
            mp_out.wait_for(rf"Connect udpin:{LOOPBACK}:{port}", 20.0)
            sim = sim_argv(f"udpout:{LOOPBACK}:{port}", speed=1.0, extra=["--autopilot", "ardupilot"])
            with child(sim, "quadii sim", env=sim_env()) as (sim_proc, sim_out):
                mp_out.wait_for(r"Detected vehicle 1:1", 15.0)
                mp_out.wait_for(r"Mode STABILIZE$", 10.0)

                mark = mp_out.mark()
                send(mp, "mode GUIDED_NOGPS")
                mp_out.wait_for(r"Mode GUIDED_NOGPS$", 10.0, after=mark)     # read back from HEARTBEAT

                mark = mp_out.mark()
                send(mp, "arm throttle")
                mp_out.wait_for(ARMED, 10.0, after=mark)
                mp_out.wait_for(r"Arming motors", 10.0, after=mark)

                mark = mp_out.mark()
                send(mp, "mode LAND")
                mp_out.wait_for(r"Mode LAND$", 10.0, after=mark)
                mp_out.wait_for(DISARMED, 10.0, after=mark)                  # LAND on the ground disarms
                assert sim_proc.poll() is None, "the sim kept running"
            assert mp.stdin is not None
            mp.stdin.close()
            mp.wait(10.0)
    except Exception as err:
        raise _with_output(err, mp_out, sim_out) from err
    assert sim_out is not None and "autopilot ardupilot" in sim_out.text
