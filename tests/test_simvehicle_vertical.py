"""The simulated vehicle's onboard vertical loops against a point mass (an oracle written here).

Point mass in z: z'' = g * (thrust * cos(tilt) / hover_true - 1), hover_true the thrust that holds
the true vehicle; the loop is told the nominal hover thrust (they differ by the mass error).
"""

from __future__ import annotations

import pytest

from quadii.simvehicle.vertical import THRUST_MAX, THRUST_MIN, AltitudeController, AltitudeGains, DescentLoop

G = 9.81
DT = 0.01


def fly(ctl: AltitudeController, climb: float, seconds: float, z: float = 1.0, vz: float = 0.0,
        hover_true: float = 0.5) -> tuple[float, float]:
    for _ in range(round(seconds / DT)):
        thrust = ctl.update(climb, z, vz, 1.0, DT)
        assert THRUST_MIN <= thrust <= THRUST_MAX
        vz += G * (thrust / hover_true - 1.0) * DT
        z += vz * DT
    return z, vz


@pytest.mark.parametrize("hover_true", [0.5, 0.73])      # nominal, and case 1 realistic's heavier vehicle
def test_climb_rate_is_followed_and_bounded(hover_true: float) -> None:
    ctl = AltitudeController(0.5, G, AltitudeGains(speed_up=2.5, speed_down=1.5))
    ctl.reset(1.0)
    _, vz = fly(ctl, 1.25, 6.0, hover_true=hover_true)
    assert vz == pytest.approx(1.25, abs=0.05)
    _, vz = fly(ctl, 10.0, 6.0, hover_true=hover_true)      # asked for more than WPNAV_SPEED_UP
    assert vz == pytest.approx(2.5, abs=0.1)


def test_zero_climb_holds_the_altitude_it_was_reset_at() -> None:
    ctl = AltitudeController(0.5, G)
    ctl.reset(1.0, 0.5)
    z, vz = fly(ctl, 0.0, 10.0, hover_true=0.6)             # 20 % heavier than nominal
    assert z == pytest.approx(1.0, abs=0.02) and abs(vz) < 0.01


def test_reset_is_bumpless_from_the_thrust_flown() -> None:
    ctl = AltitudeController(0.5, G)
    ctl.reset(2.0, 0.62)
    assert ctl.update(0.0, 2.0, 0.0, 1.0, DT) == pytest.approx(0.62, abs=1e-9)


def test_descent_loop_descends_at_the_speed_asked() -> None:
    loop = DescentLoop()
    loop.seed(0.5)
    vz, z = 0.0, 2.0
    for _ in range(600):
        thrust = loop.update(0.4, vz, DT)
        vz += G * (thrust / 0.5 - 1.0) * DT
        z += vz * DT
    assert vz == pytest.approx(-0.4, abs=0.02)


def test_a_hover_thrust_outside_0_1_is_refused() -> None:
    with pytest.raises(ValueError, match="hover_thrust"):
        AltitudeController(1.2, G)
