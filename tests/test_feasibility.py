"""Valid but unflyable gains and trajectories are refused before anything connects (issue #12, item 4)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from quadii.cli import check_scenario_feasible, main
from quadii.control.gains import load_controller_config
from quadii.errors import ConfigError
from quadii.ground import fly_command
from quadii.ground.feasibility import ThrustEnvelope, check_controller, check_trajectory, kind_hint
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario
from quadii.trajectory import NAMED_TRAJECTORIES, GoTo, StartFromState, load_trajectory, named_trajectory

from .conftest import CONFIGS, SCENARIOS

VEHICLE = load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml")
CONTROLLER = load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml")


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def test_a_huge_position_gain_is_refused_before_connecting(tmp_path: Path, no_link: None,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Was: armed, climbed at full thrust to 2.7 m, exit 1 mid take-off."""
    path = tmp_path / "gains.yaml"
    path.write_text("position:\n  k_p: [1e308, 4, 50]\n")
    code = main(["fly", "--sim", "--lockstep", "--controller-config", str(path), "--no-log"])
    err = _one_line(capsys)
    assert code == 2
    assert str(path) in err and "position.k_p" in err and "1e+308" in err and "expected" in err, err


def test_a_go_to_with_a_10_ms_ramp_is_refused_before_connecting(tmp_path: Path, no_link: None,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Was: flown, the estimate reached -6e9 and the vehicle left the fence."""
    path = tmp_path / "goto.yaml"
    path.write_text("kind: goto\nstart_m: [0, 0, 1]\ntarget_m: [1, 1, 1]\nramp_s: 0.01\n")
    code = main(["fly", "--connect", "udpin:127.0.0.1:14550", "--trajectory", str(path), "--no-log"])
    err = _one_line(capsys)
    assert code == 2
    assert str(path) in err and "ramp_s" in err and "m/s^3" in err, err


def test_simulate_refuses_a_scenario_with_an_unflyable_gain(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    gains = tmp_path / "gains.yaml"
    gains.write_text("position:\n  k_d: [4, 4, 1e6]\n")
    text = (SCENARIOS / "paper-case1.yaml").read_text().replace("../vehicles/", f"{CONFIGS}/vehicles/")
    text = text.replace("controller: ../controllers/paper-section5.yaml", f"controller: {gains}")
    assert str(gains) in text
    scenario = tmp_path / "s.yaml"
    scenario.write_text(text)
    code = main(["simulate", str(scenario)])
    err = _one_line(capsys)
    assert code == 2 and str(scenario) in err and str(gains) in err and "position.k_d" in err, err


def test_simulate_refuses_a_scenario_with_an_unflyable_trajectory(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    text = (SCENARIOS / "paper-case2.yaml").read_text().replace("../vehicles/", f"{CONFIGS}/vehicles/")
    text = text.replace("../controllers/", f"{CONFIGS}/controllers/").replace("ramp_s: 5.0", "ramp_s: 0.3")
    scenario = tmp_path / "s.yaml"
    scenario.write_text(text)
    code = main(["simulate", str(scenario), "--duration", "20"])
    err = _one_line(capsys)
    assert code == 2 and str(scenario) in err and "trajectory" in err and "ramp_s" in err, err


@pytest.mark.parametrize("scenario", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_is_flyable(scenario: Path) -> None:
    check_scenario_feasible(load_scenario(scenario))       # raises ConfigError if not


SHIPPED_TRAJECTORIES = sorted((CONFIGS / "trajectories").glob("*.yaml"))


@pytest.mark.parametrize("spec", [*NAMED_TRAJECTORIES, *(str(p) for p in SHIPPED_TRAJECTORIES)])
def test_every_shipped_trajectory_is_flyable_as_the_director_flies_it(spec: str) -> None:
    trajectory = named_trajectory(spec) if spec in NAMED_TRAJECTORIES else load_trajectory(spec)
    env = check_controller(CONTROLLER, VEHICLE, 100.0, "paper-section5.yaml", attitude_hz=1000.0)
    plan = StartFromState(trajectory, trajectory.sample(0.0).position, (0.0, 0.0, 0.0), None, 3.0)
    duration = trajectory.duration if math.isfinite(trajectory.duration) else 30.0
    check_trajectory(plan, max(duration, 3.0), env, spec)


def _envelope() -> ThrustEnvelope:
    return ThrustEnvelope.of(VEHICLE, CONTROLLER.setpoint, CONTROLLER.attitude)


def test_the_envelope_of_the_paper_vehicle() -> None:
    env = _envelope()
    # b f / m at thrust_max 0.95 of 4 w_max^2: 2.0 g; at thrust_min 0.05: 0.1 g
    assert env.a_full == pytest.approx(0.95 * 4 * 833.33**2 * 2.5e-7 / 0.0337, rel=1e-6)
    assert env.a_lo == pytest.approx(env.a_full * 0.05 / 0.95)
    assert env.g < env.a_max < env.a_full and 0.0 < env.a_min_z < env.g
    assert env.tilt_rad == pytest.approx(0.8 * math.radians(35.0))


@pytest.mark.parametrize("ramp_s,shape,flyable", [
    (5.0, "smooth", True), (2.0, "smooth", True), (1.0, "smooth", False), (0.01, "smooth", False),
    (5.0, "linear", True), (0.01, "linear", False),
])
def test_go_to_ramps(ramp_s: float, shape: str, flyable: bool) -> None:
    goto = GoTo((0.0, 0.0, 1.0), (1.0, 1.0, 1.5), ramp_s, shape="linear" if shape == "linear" else "smooth")
    plan = StartFromState(goto, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), None, 3.0)
    if flyable:
        check_trajectory(plan, 10.0, _envelope(), "goto")
    else:
        with pytest.raises(ConfigError, match="goto asks for"):
            check_trajectory(plan, 10.0, _envelope(), "goto", kind_hint(goto))


def test_a_position_step_between_pieces_is_refused() -> None:
    from quadii.trajectory import Concat, Hover

    jump = Concat([GoTo((0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 2.0), Hover((2.0, 0.0, 1.0))])   # no blend: 2 m jump
    with pytest.raises(ConfigError, match="step of"):
        check_trajectory(jump, 5.0, _envelope(), "sequence")


@pytest.mark.parametrize("key,edit", [
    ("position.k_i", "position:\n  k_i: [2, 2, 1e9]\n"),
    ("position.gamma_2", "position:\n  gamma_2: 1e7\n"),
    ("position.gamma_1", "position:\n  gamma_1: 1e4\n"),
    ("position.sigma_2", "position:\n  sigma_2: 10\n"),
    ("position.theta_hat_2_initial", "position:\n  theta_hat_2_initial: 1.155\n"),
    ("attitude.k_s", "attitude:\n  k_s: 1e5\n"),
])
def test_other_absurd_gains_name_their_key(tmp_path: Path, key: str, edit: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(edit)
    with pytest.raises(ConfigError) as info:
        check_controller(load_controller_config(path), VEHICLE, 100.0, str(path), attitude_hz=1000.0)
    assert key in str(info.value) and str(path) in str(info.value) and "expected" in str(info.value)


def test_the_shipped_controller_passes_at_the_shipped_rates() -> None:
    check_controller(CONTROLLER, VEHICLE, 100.0, "paper-section5.yaml", attitude_hz=1000.0)
    with pytest.raises(ConfigError, match=r"position\.k_d"):
        check_controller(CONTROLLER, VEHICLE, 20.0, "paper-section5.yaml")   # k_D = 20 > 12.6 rad/s at 20 Hz


def test_a_non_finite_flight_duration_is_refused() -> None:
    with pytest.raises(ConfigError, match="finite"):
        check_trajectory(named_trajectory("hover"), math.inf, _envelope(), "hover")


def test_a_take_off_too_steep_for_the_vehicle_names_takeoff_speed_mps(tmp_path: Path, no_link: None,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    ground = tmp_path / "ground.yaml"
    ground.write_text("takeoff_speed_mps: 5.0\n")
    high = tmp_path / "high.yaml"
    high.write_text("kind: hover\nposition_m: [0, 0, 2.5]\n")
    code = main(["fly", "--sim", "--config", str(ground), "--trajectory", str(high), "--no-log"])
    err = _one_line(capsys)
    assert code == 2 and str(ground) in err and "takeoff_speed_mps = 5" in err, err


@pytest.mark.parametrize("spec", [*NAMED_TRAJECTORIES, *(p.stem for p in SHIPPED_TRAJECTORIES)])
def test_fly_accepts_every_shipped_trajectory_with_the_shipped_configs(spec: str) -> None:
    import argparse

    from quadii.ground.fly_command import add_fly_parser

    parser = argparse.ArgumentParser()
    add_fly_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["fly", "--sim", "--trajectory", spec])
    config, _nominal, _controller, trajectory = fly_command._load(args)     # runs check_feasible
    assert trajectory.duration > 0 and config.takeoff_speed_mps > 0
