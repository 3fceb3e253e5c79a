"""``quadii plot``: the section V figures of real flight logs (one and overlaid), bad input.

The flight logs are made by the real code path: ``quadii fly --sim --lockstep`` (I&I and
nominal), once per session, run in parallel (about 6 s). A synthetic log written with the
FlightLogWriter adds what those flights lack: a failsafe, a law switch, fan windows, an
extra topic outside the catalogue, malformed values.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from quadii.flightlog import TOPICS, FlightLogWriter, LogError, TopicSpec, read_log, with_topics
from quadii.flightlog import payloads as pl
from quadii.flightlog.topics import message_schema, number
from quadii.tools import plot_command
from quadii.tools.plot_command import FIGURES, add_plot_parser, default_out_dir, plot_flights, plot_logs, run_plot
from quadii.tools.plot_data import PlotInputError, Series, decimate, load_flight, match_exact

from .conftest import ROOT

ALL = list(FIGURES)


def _fly(path: Path, controller: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--duration", "12",
         "--controller", controller, "--log", str(path), "--quiet"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="session")
def flight_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two real 12 s flights of paper case 1: ``ii`` and ``nominal`` (flown in parallel)."""
    d = tmp_path_factory.mktemp("plot_logs")
    logs = {law: d / f"case1-{law}.mcap" for law in ("ii", "nominal")}
    procs = {law: _fly(path, law) for law, path in logs.items()}
    for law, proc in procs.items():
        out, _ = proc.communicate(timeout=180)
        assert proc.returncode == 0, f"quadii fly --controller {law} failed:\n{out}"
        assert logs[law].stat().st_size > 0
    return logs


def _check_png(path: Path) -> None:
    img = imread(path)
    h, w = img.shape[:2]
    assert 600 <= w <= 2500 and 500 <= h <= 2500, (path.name, img.shape)
    assert img.shape[2] in (3, 4)
    assert float(np.std(img[..., :3])) > 0.02, f"{path.name} looks blank"


def _check_svg(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert "<svg" in text[:2000] and text.rstrip().endswith("</svg>"), path.name
    assert path.stat().st_size > 20_000, path.name


# ------------------------------------------------------------------------------ real flights


@pytest.mark.integration
def test_command_line_plots_one_log_as_png(flight_logs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "figs"
    res = subprocess.run([sys.executable, "-m", "quadii.cli", "plot", str(flight_logs["ii"]), "-o", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    printed = [Path(line) for line in res.stdout.splitlines()]
    assert printed == [out / f"{name}.png" for name in ALL]
    for path in printed:
        _check_png(path)
    assert "tau_bar" in res.stderr  # what no figure shows is said
    assert "Traceback" not in res.stderr


@pytest.mark.integration
def test_one_log_as_svg_in_the_default_directory(flight_logs: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    log.write_bytes(flight_logs["ii"].read_bytes())
    files = plot_logs([log], None, "svg")
    assert files == [tmp_path / "plots" / "flight" / f"{name}.svg" for name in ALL]
    for path in files:
        _check_svg(path)


@pytest.mark.integration
@pytest.mark.parametrize("fmt", ["png", "svg"])
def test_two_logs_are_overlaid(flight_logs: dict[str, Path], tmp_path: Path, fmt: str) -> None:
    logs = [flight_logs["ii"], flight_logs["nominal"]]
    files = plot_logs(logs, tmp_path / fmt, fmt)
    assert [p.name for p in files] == [f"{name}.{fmt}" for name in ALL]
    for path in files:
        (_check_png if fmt == "png" else _check_svg)(path)
    assert default_out_dir(logs) == logs[0].parent / "plots" / "case1-ii_vs_case1-nominal"


@pytest.mark.integration
def test_loaded_flight_matches_the_log(flight_logs: dict[str, Path]) -> None:
    f = load_flight(flight_logs["ii"])
    log = read_log(flight_logs["ii"])
    assert f.law == "ii" and f.t0_source == "take-off"
    assert f.t0 == next(p["t_s"] for p in log.payloads("/ground/phase") if p["phase"] == "takeoff")
    assert f.mb_true is not None and f.mb_true > 0 and f.mb_nominal == pytest.approx(0.0337 / 2.5e-7)
    assert len(f.position) == len(log.payloads("/vehicle/local_position"))
    # position error = measured - reference on exactly equal t_s
    t, p, r = match_exact(f.position, f.reference)
    ref = {q["t_s"]: q["position_m"] for q in log.payloads("/ground/reference")}
    pos = {q["t_s"]: q["position_m"] for q in log.payloads("/vehicle/local_position")}
    assert len(t) == len(set(ref) & set(pos)) > 500
    i = len(t) // 2
    assert list(p[i] - r[i]) == [a - b for a, b in zip(pos[t[i]], ref[t[i]], strict=True)]
    # the trajectory phase tracks within a few cm
    assert float(np.nanmax(np.abs(p - r)[t > f.t0 + 3.0])) < 0.2
    assert load_flight(flight_logs["nominal"]).law == "nominal"


@pytest.mark.integration
def test_a_log_cut_short_is_plotted_with_a_note(flight_logs: dict[str, Path], tmp_path: Path) -> None:
    data = flight_logs["ii"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    f = load_flight(cut)
    assert f.truncated
    result = plot_flights([f], tmp_path / "out", "png")
    assert len(result.files) == len(ALL)
    assert any("cut short" in n for n in result.notes)


# ------------------------------------------------------------------------------ synthetic log

_EXTRA = TopicSpec("/test/unknown", message_schema("test.Unknown", "a topic plot does not know",
                                                    {"x_m": number("x, m")}), "10 Hz", 10.0, "x")


def _synthetic_log(path: Path, *, fly: bool = True, with_phases: bool = True, n: int = 3000) -> Path:
    """A 30 s flight at 100 Hz: circle, a failsafe at 20 s that switches to the nominal law, fan 8-14 s."""
    meta = {"quadii": {"controller_law": "ii", "attitude_law": "do"},
            "simulation": {"mb_true": "200000.0", "fan_windows_s": "[(8.0, 14.0)]"}}
    with FlightLogWriter(path, metadata=meta, topics=with_topics(TOPICS, _EXTRA), stats_interval_s=None,
                         queue_size=100_000) as w:
        if with_phases:
            w.write("/ground/phase", pl.phase(None, "connect", ""))
            w.write("/ground/phase", pl.phase(1.0, "takeoff", "offboard", "climbing"))
            w.write("/ground/phase", pl.phase(3.0, "trajectory", "takeoff"))
        for i in range(n):
            t = 1.0 + 0.01 * i
            a = 0.5 * t
            z = min(1.0, max(0.0, t - 1.0)) if fly else 0.0
            pos = (0.5 * math.cos(a), 0.5 * math.sin(a), z) if fly else (0.0, 0.0, 0.0)
            w.write("/vehicle/local_position", pl.local_position(t, pos, (0.0, 0.0, 0.0)))
            if i == 1500:  # a telemetry gap and a malformed sample
                w.write("/vehicle/local_position", {"t_s": t + 0.001, "position_m": "bad", "velocity_mps": None})
                continue
            w.write("/ground/reference", {"t_s": t, "position_m": [pos[0] + 0.01, pos[1], pos[2]]})
            w.write("/vehicle/attitude", {"t_s": t, "euler_rad": [0.01 * math.sin(t), -0.02, 3.1 if i % 2 else -3.1]})
            w.write("/ground/setpoint", {"t_s": t, "euler_rad": [0.0, -0.02, 3.13], "thrust": 0.47,
                                         "collective_rad2ps2": 1.3e6})
            law = "ii" if t < 20.0 else "nominal"
            w.write("/ground/controller", {"t_s": t, "law": law, "mb_estimate": 1.5e5 + 1e3 * t,
                                           "u": [1e3, -1e3, 1.3e6]})
            w.write("/vehicle/onboard_estimates", {"t_s": t, "d_hat": [1.0 if 8 < t < 14 else 0.0, 0.0, 0.0],
                                                   "eta_hat": None if i == 0 else [0.1, 0.1, 0.0]})
            if i % 100 == 0:
                w.write("/test/unknown", {"x_m": 1.0})
        if with_phases:
            w.write("/ground/failsafe", pl.failsafe(20.0, "estimator_fault", "m/b at its bound", "nominal law"))
            w.write("/ground/phase", pl.phase(25.0, "land", "trajectory", "failsafe"))
    return path


@pytest.mark.integration
def test_synthetic_log_with_failsafe_fan_and_an_unknown_topic(tmp_path: Path) -> None:
    log = _synthetic_log(tmp_path / "synthetic.mcap")
    f = load_flight(log)
    assert f.t0 == 1.0 and f.fan_windows == [(8.0, 14.0)] and f.mb_true == 200000.0
    assert [e.name for e in f.failsafes] == ["estimator_fault"]
    assert [e.name for e in f.law_changes] == ["nominal"] and f.law_changes[0].t == pytest.approx(20.0)
    assert np.isnan(f.position.v).any()  # the malformed sample is NaN, not an error
    files = plot_logs([log], tmp_path / "out", "pdf", time_origin="vehicle")
    assert [p.name for p in files] == [f"{name}.pdf" for name in ALL]
    for path in files:
        assert path.read_bytes()[:5] == b"%PDF-" and path.stat().st_size > 10_000


def test_missing_topics_skip_their_figures_with_a_note(tmp_path: Path) -> None:
    log = tmp_path / "position-only.mcap"
    with FlightLogWriter(log, stats_interval_s=None) as w:
        w.write("/ground/phase", pl.phase(0.0, "takeoff", "offboard"))
        for i in range(300):
            w.write("/vehicle/local_position", pl.local_position(0.01 * i, (0.0, 0.0, 0.003 * i), (0.0, 0.0, 0.3)))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "do_estimates.png").write_bytes(b"an earlier run's figure")
    result = plot_flights([load_flight(log)], tmp_path / "out")
    assert [p.stem for p in result.files] == ["position", "path_xy"]
    skipped = {n.split(":")[0] for n in result.notes if "skipped" in n}
    assert skipped == set(ALL) - {"position", "path_xy"}
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["path_xy.png", "position.png"]


# ------------------------------------------------------------------------------ bad input


def _bad_inputs(tmp: Path) -> dict[str, tuple[Path, str]]:
    text = tmp / "notes.txt"
    text.write_text("this is not a flight log\n")
    empty = tmp / "empty.mcap"
    empty.write_bytes(b"")
    hb = tmp / "heartbeat-only.mcap"
    with FlightLogWriter(hb, stats_interval_s=None) as w:
        w.write("/vehicle/heartbeat", {"sysid": 1, "compid": 1, "type": 2, "autopilot": 12, "base_mode": 0,
                                       "custom_mode": 0, "system_status": 3, "mavlink_version": 3,
                                       "armed": False, "mode": "MANUAL"})
    grounded = _synthetic_log(tmp / "grounded.mcap", fly=False, with_phases=False, n=200)
    junk = tmp / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00garbage" * 10)
    return {
        "text file": (text, "not an MCAP file"),
        "empty file": (empty, "empty file"),
        "missing file": (tmp / "nope.mcap", "no such file"),
        "directory": (tmp, "is a directory"),
        "heartbeat only": (hb, "no /vehicle/local_position"),
        "never left the ground": (grounded, "never left the ground"),
        "MCAP magic then garbage": (junk, "no MCAP header record after the magic"),
    }


BAD = ["text file", "empty file", "missing file", "directory", "heartbeat only", "never left the ground",
       "MCAP magic then garbage"]


@pytest.mark.parametrize("case", BAD)
def test_bad_input_is_one_line_and_exit_code_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, what = _bad_inputs(tmp_path)[case]
    with pytest.raises(LogError, match=re.escape(what)):  # the lead's cli turns LogError into one line, exit 2
        plot_logs([path], tmp_path / "out")
    assert plot_command.main([str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("quadii: log error: "), err
    assert path.name in err and what in err


@pytest.mark.integration
def test_bad_input_from_the_command_line_has_no_traceback(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    res = subprocess.run([sys.executable, "-m", "quadii.tools.plot_command", str(text), str(tmp_path / "x.mcap")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "not an MCAP file" in res.stderr and "Traceback" not in res.stderr


def test_run_plot_raises_the_error_for_the_cli_to_report(tmp_path: Path) -> None:
    import argparse

    parser = argparse.ArgumentParser()
    add_plot_parser(parser.add_subparsers())
    args = parser.parse_args(["plot", str(tmp_path / "missing.mcap"), "--format", "svg"])
    assert args.func is run_plot
    with pytest.raises(PlotInputError, match=r"missing\.mcap: no such file"):
        args.func(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["plot", "x.mcap", "--format", "jpg"])


# ------------------------------------------------------------------------------ helpers


def test_decimate_keeps_the_envelope_and_at_most_max_points() -> None:
    t = np.arange(600_000, dtype=np.float64) * 0.001
    y = np.sin(t).astype(np.float64)
    y[123_457] = 50.0  # a spike
    y[400_000] = -7.0
    y[200_000:200_010] = np.nan
    td, yd = decimate(t, y, 5000)
    assert len(td) <= 5002 and np.all(np.diff(td) > 0)
    assert np.nanmax(yd) == 50.0 and np.nanmin(yd) == -7.0
    assert td[0] == t[0] and td[-1] == t[-1]
    short_t, short_y = decimate(t[:100], y[:100], 5000)
    assert len(short_t) == 100 and np.array_equal(short_y, y[:100])


def test_match_exact_pairs_equal_times_only() -> None:
    a = Series(np.array([0.0, 0.01, 0.02, 0.03]), np.arange(4.0).reshape(4, 1))
    b = Series(np.array([0.01, 0.025, 0.03]), np.array([[10.0], [20.0], [30.0]]))
    t, va, vb = match_exact(a, b)
    assert list(t) == [0.01, 0.03] and list(va[:, 0]) == [1.0, 3.0] and list(vb[:, 0]) == [10.0, 30.0]


@pytest.mark.integration
def test_the_command_line_does_not_load_matplotlib_until_a_plot_is_drawn() -> None:
    """Every quadii process (a flight, the simulated vehicle) builds the parser that registers
    ``plot``; importing matplotlib there cost each of them ~0.8 s of start-up."""
    code = ("import sys\nfrom quadii.cli import build_parser\nbuild_parser().parse_args(['fly', '--sim'])\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", res.stdout
