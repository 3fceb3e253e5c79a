"""The degradation matrix: short flights over a faulty link, ground and vehicle as two processes.

Every row is one flight of ``quadii fly --connect udpout:...`` (the CLI as users run it) against
the simulated vehicle (:mod:`tests.fault_vehicle`, the objects of ``quadii sim``), 0.3 m
sinusoids at 0.5 m for 8 s (:mod:`tests.degradation_harness`). Faults are injected on the
vehicle's socket on **both directions** unless the row says ``up`` (ground -> vehicle only) or
``down`` (vehicle -> ground only), from 4 simulated s after arming (about 0.2 s into the
trajectory phase; the preflight checks see a clean link, except in the ``from start`` rows); cut
times count from that onset. Latency is per direction (both: the round trip grows by twice it).

Pacing: **real time** for every fault except the lockstep rows. Latency, jitter, reordering and
cuts are times on the vehicle's simulated clock, which lockstep holds still while it waits for
the ground's answer; and every lost or corrupted exchange costs lockstep a 0.1 s wall timeout. So
the rows are compared with the real-time baseline of the same run; the lockstep rows (baseline,
duplication) with the lockstep baseline.

Per row: neither side printed a traceback, the vehicle process exited 0, the ground exited
with the expected code, nothing stalled, the log is clean with nothing dropped, the vehicle ends
disarmed on the ground; small faults complete without any failsafe and with bounded extra RMS;
large ones end in a failsafe landing by the expected side within its timeout.

Thresholds, from the runs measured while writing this (2-core machine, load average 7-14 from
other jobs; RMS = 3-D position error in the trajectory phase from 3 s on):
real-time baseline 1.56-2.03 cm; loss 5 %/20 %, 20 ms latency, corruption, reordering,
duplication 1.44-1.76 cm (at most +0.2 cm over their baseline) -> bound: +1.0 cm; loss 50 %
3.87 cm (+2.0 cm) -> bound +5 cm. Latency (issue #11, with the state predictor, docs/latency.md;
2026-12-18, load average 3-9, one flight at a time): baseline 1.68-2.12 cm; 30 ms +- 5 2.20,
50 ms +- 10 3.04, 80 ms up / 10 ms down 2.28, 50 ms +- 10 with 5 % loss 3.33 -> bound +1.5 cm (the
issue's); 100 ms +- 10 each way -> RMS <= 5 cm; 100 ms +- 20: the jitter reorders more than 30 %
of the 100 Hz samples and the position gate lands blind (``telemetry_untrusted``); 200 ms: the
round trip goes over ``max_rtt_s`` 350 ms -> the ``latency`` failsafe first, within 1.5 s of the
onset; 200 ms from the start: the preflight refuses to arm (the round trip is named).
Failsafe timing: the ground's stale telemetry fired after 0.306-0.329 s of silence (setting
0.3 s) -> [0.3, 0.45] s; the vehicle's offboard loss exactly 0.50 simulated s after the cut began
(COM_OF_LOSS_T 0.5 s) -> [0.5, 0.6] s.

The flights run 4 at a time (starts 0.7 s apart; six at once missed the bounds in one clean-clone
run of two on a quiet machine), with no other test running beside them when the
suite runs on several xdist workers (:func:`tests.machine_share.alone`).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from .degradation_harness import FaultCase, FlightResult, fly_all
from .machine_share import alone

CUT_AT_S = 2.0                 # s after the fault onset
STALE_S = (0.3, 0.45)          # ground telemetry_stale_s = 0.3 s wall, + poll and scheduling slack
#: vehicle COM_OF_LOSS_T = 0.5 simulated s after the last setpoint, checked at 100 Hz; the last
#: setpoint before the cut may be older than the cut itself: one 100 Hz period, and in real time
#: on a loaded machine a ground tick or two more (seen: 0.483 s with three jobs on the 2 cpus)
VEHICLE_LOSS_S = (0.45, 0.6)
SMALL_EXTRA_CM = 1.0
LOSS50_EXTRA_CM = 5.0
#: issue #11: latency up to 50 ms each way (with its jitter, loss or asymmetry) flies through with
#: at most this much extra RMS; 100 ms each way completes within LATENCY100_RMS_CM
LATENCY_EXTRA_CM = 1.5
LATENCY100_RMS_CM = 5.0

CUT1 = ("cut_at_s=2", "cut_for_s=1")
CASES: list[FaultCase] = [
    FaultCase("none", "0"),
    FaultCase("loss", "5 %", ("loss=0.05",)),
    FaultCase("loss", "20 %", ("loss=0.2",)),
    FaultCase("loss", "50 %", ("loss=0.5",)),
    FaultCase("latency", "20 ms +- 5", ("delay_s=0.02", "jitter_s=0.005")),
    FaultCase("latency", "30 ms +- 5", ("delay_s=0.03", "jitter_s=0.005")),
    FaultCase("latency", "50 ms +- 10", ("delay_s=0.05", "jitter_s=0.01")),
    FaultCase("latency", "100 ms +- 10", ("delay_s=0.1", "jitter_s=0.01")),
    FaultCase("latency", "100 ms +- 20", ("delay_s=0.1", "jitter_s=0.02"), expect="failsafe_landed",
              expect_side="ground"),
    FaultCase("latency", "80 ms up, 10 ms down", ("delay_s=0.01", "jitter_s=0.005"), faults_up=("delay_s=0.08",)),
    FaultCase("latency", "50 ms +- 10, 5 % loss", ("delay_s=0.05", "jitter_s=0.01", "loss=0.05")),
    FaultCase("latency", "200 ms +- 10", ("delay_s=0.2", "jitter_s=0.01"), expect="failsafe_landed",
              expect_side="ground"),
    FaultCase("latency", "200 ms from start", ("delay_s=0.2", "jitter_s=0.01"), fault_after_arm_s=None,
              expect="preflight_failed"),
    FaultCase("corrupt", "1e-4", ("corrupt_per_byte=1e-4",)),
    FaultCase("corrupt", "1e-3", ("corrupt_per_byte=1e-3",)),
    FaultCase("reorder", "5 %", ("reorder=0.05",)),
    FaultCase("duplicate", "5 %", ("duplicate=0.05",)),
    FaultCase("cut", "1 s", CUT1, expect="failsafe_landed", expect_side="both"),
    FaultCase("cut", "5 s", ("cut_at_s=2", "cut_for_s=5"), expect="failsafe_landed", expect_side="both"),
    FaultCase("cut", "1 s", CUT1, direction="up", expect="failsafe_landed", expect_side="vehicle"),
    FaultCase("cut", "1 s", CUT1, direction="down", expect="failsafe_landed", expect_side="ground"),
    FaultCase("loss", "50 % from start", ("loss=0.5",), fault_after_arm_s=None, expect="preflight_failed"),
    FaultCase("none", "0", lockstep=True),
    FaultCase("duplicate", "5 %", ("duplicate=0.05",), lockstep=True),
]
BY_NAME = {c.name: c for c in CASES}
EXIT_CODES = {"completed": 0, "failsafe_landed": 7, "preflight_failed": 5}
LOCKSTEP_DUPLICATE = "duplicate-5-lockstep"
UP_CUT = "cut-1_s-up-realtime"
#: the latency failsafe: after the onset within this, vehicle s (3 TIMESYNC exchanges 0.25 s apart, + margin)
LATENCY_FAILSAFE_S = 1.5


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FlightResult]:
    # four real-time flights at a time take the two cores: no other test's processes beside them (xdist)
    with alone():
        return fly_all(CASES, tmp_path_factory.mktemp("degradation"), max_parallel=4, stagger_s=0.7)


def _baseline(matrix: dict[str, FlightResult], case: FaultCase) -> FlightResult:
    return matrix["none-0-lockstep" if case.lockstep else "none-0-realtime"]


def _describe(r: FlightResult) -> str:
    return (f"{r.case.name}: ground exit {r.ground_code}, outcome {r.outcome}, RMS {r.rms_cm:.2f} cm, "
            f"ground failsafes {r.ground_failsafes}, vehicle failsafes {r.vehicle_failsafes}, "
            f"phases {r.phases}, largest horizon {r.max_horizon_s:.3f} s, vehicle clock slipped "
            f"{r.vehicle.get('runner', {}).get('behind_s')} s"
            f"\nground stderr: {r.ground_stderr[-1500:]}\nvehicle stderr: "
            f"{r.vehicle_stderr[-1500:]}")


def _check_common(r: FlightResult) -> None:
    why = _describe(r)
    assert not r.stalled, why
    assert not r.ground_traceback and not r.vehicle_traceback, why
    assert r.vehicle_code == 0, why
    assert r.vehicle, why                                      # it reported at exit
    assert r.ground_code == EXIT_CODES[r.case.expect], why
    assert r.outcome == r.case.expect, why
    assert r.vehicle_disarmed_on_ground, why
    assert r.log_clean and r.log_dropped == 0, why


def _cut_start(r: FlightResult) -> float:
    onset = r.vehicle.get("fault_onset_s")
    assert isinstance(onset, float), _describe(r)
    return onset + CUT_AT_S


@pytest.mark.integration
@pytest.mark.parametrize("name", [c.name for c in CASES if c.name != LOCKSTEP_DUPLICATE])
def test_degradation_row(matrix: dict[str, FlightResult], name: str) -> None:
    r = matrix[name]
    case = BY_NAME[name]
    _check_common(r)
    why = _describe(r)
    kinds = [k for k, _, _ in r.ground_failsafes]
    if case.expect == "completed":
        base = _baseline(matrix, case)
        assert base.outcome == "completed" and base.rms_cm < 3.0, _describe(base)
        assert kinds == [] and r.vehicle_failsafes == [], why
        bound = LOSS50_EXTRA_CM if name == "loss-50-realtime" else SMALL_EXTRA_CM
        if case.fault == "latency":
            bound = LATENCY_EXTRA_CM
        assert r.scored_samples > 100 and math.isfinite(r.rms_cm), why
        if case.level.startswith("100 ms"):
            assert r.rms_cm <= LATENCY100_RMS_CM, why
        else:
            assert r.rms_cm - base.rms_cm <= bound, f"extra RMS over {base.rms_cm:.2f} cm: {why}"
    elif case.expect == "preflight_failed":
        assert not any("Armed" in text for _, text in r.vehicle.get("events", [])), why
        assert r.phases[-1][0] == "failed" and "arm" not in [p for p, _ in r.phases], why
        if case.fault == "latency":
            assert "link round trip" in r.ground_stderr and "max_rtt_s" in r.ground_stderr, why
    elif case.fault == "latency":
        # 200 ms: the round trip grows by 400 ms, above max_rtt_s: the ground lands (docs/latency.md);
        # the landing may still switch to the nominal law. 100 ms +- 20: the jitter reorders more
        # than max_rejected_fraction of the 100 Hz samples: the stream is untrusted, a blind landing
        onset = r.vehicle.get("fault_onset_s")
        assert isinstance(onset, float), why
        first = "telemetry_untrusted" if case.level == "100 ms +- 20" else "latency"
        assert kinds and kinds[0] == first, why
        assert set(kinds) <= {first, "controller", "blind_descent", "telemetry_untrusted"}, why
        t_fs = r.ground_failsafes[0][1]
        assert t_fs is not None and 0.0 < t_fs - onset <= LATENCY_FAILSAFE_S, why
        assert r.vehicle_failsafes == [], why
    else:
        _check_cut(r, kinds)


def _check_cut(r: FlightResult, kinds: list[str]) -> None:
    why = _describe(r)
    side = r.case.expect_side
    cut = _cut_start(r)
    stale = [silence for k, _, silence in r.ground_failsafes if k == "telemetry_stale"]
    if side in ("both", "ground"):
        # telemetry stopped: the ground's stale-telemetry failsafe, 0.3 s (wall) after the last sample
        assert len(stale) == 1 and STALE_S[0] <= stale[0] <= STALE_S[1], why
    else:
        assert stale == [], why                                 # telemetry kept coming
    if side in ("both", "vehicle"):
        # setpoints stopped: the vehicle's own offboard-loss failsafe, COM_OF_LOSS_T after the last one
        assert len(r.vehicle_failsafes) == 1, why
        delay = r.vehicle_failsafes[0][0] - cut
        assert VEHICLE_LOSS_S[0] <= delay <= VEHICLE_LOSS_S[1], why
    else:
        # the ground's descent setpoints kept reaching the vehicle: it stayed in OFFBOARD
        assert r.vehicle_failsafes == [], why
    if r.case.level == "5 s":
        # the vehicle landed and disarmed itself before the link came back
        disarm = [t for t, text in r.vehicle.get("events", []) if "Landing detected, disarmed" in text]
        assert disarm and disarm[0] < cut + 5.0, why


@pytest.mark.integration
def test_lockstep_duplication_flies_through(matrix: dict[str, FlightResult]) -> None:
    """A duplicated setpoint must not answer the next telemetry frame in lockstep (the vehicle
    matches answers by their time stamp): otherwise each duplicate leaves it one more step behind
    the ground (5 % duplication: +50 ms of lag per second) until the I&I law fails safe."""
    r = matrix[LOCKSTEP_DUPLICATE]
    base = _baseline(matrix, r.case)
    assert not r.ground_traceback and not r.vehicle_traceback and r.vehicle_code == 0, _describe(r)
    assert r.outcome == "completed" and r.rms_cm - base.rms_cm <= SMALL_EXTRA_CM, _describe(r)


@pytest.mark.integration
def test_ground_leaves_the_trajectory_when_the_vehicle_fails_safe(matrix: dict[str, FlightResult]) -> None:
    """After an uplink-only cut the vehicle's own failsafe lands it (AUTO.LAND in its HEARTBEAT); the
    ground must see the mode change ('mode' failsafe) and leave the trajectory, not fly on to the end."""
    r = matrix[UP_CUT]
    assert len(r.vehicle_failsafes) == 1, _describe(r)
    t_fs = r.vehicle_failsafes[0][0]
    left = next((t for p, t in r.phases if p in ("land", "disarm", "done", "failed") and t is not None), math.inf)
    assert left - t_fs <= 2.0, _describe(r)          # HEARTBEAT at 1 Hz, plus margin
    assert "controller" not in [k for k, _, _ in r.ground_failsafes], _describe(r)


def test_matrix_covers_the_issue_levels() -> None:
    """The levels of issue #6 are all here (a guard against editing a row away)."""
    levels = {(c.fault, c.level) for c in CASES}
    for want in [("loss", "5 %"), ("loss", "20 %"), ("loss", "50 %"), ("latency", "20 ms +- 5"),
                 ("latency", "50 ms +- 10"), ("latency", "100 ms +- 20"), ("corrupt", "1e-4"),
                 ("corrupt", "1e-3"), ("duplicate", "5 %"), ("reorder", "5 %"), ("cut", "1 s"), ("cut", "5 s")]:
        assert want in levels, want
    assert len({c.name for c in CASES}) == len(CASES)
    assert Path(__file__).with_name("fault_vehicle.py").exists()
