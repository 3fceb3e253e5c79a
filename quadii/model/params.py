"""Vehicle parameters (Table 1 of the paper) as frozen dataclasses with units.

One parameter set feeds everything derived from the airframe: the mixer, the
rigid-body model and the attitude controller's input matrix ``B`` / ``B_N``
(erratum 2 of the paper: eq. (7) is X-configured with a sqrt(2)/2 factor while
eq. (28) prints ``B = b l / J``; here both come from :attr:`roll_pitch_torque_factor`).

The simulated world uses the *true* parameters; the controllers are built with
the *nominal* ones (the paper's subscript N). :func:`apply_overrides` derives a
true set from a nominal one for parametric-uncertainty scenarios.

Rotor layout (X configuration, body FLU, heading between rotors 1 and 4), chosen
so that eq. (7) holds as printed:

====== ============= ====================== ===============================
rotor  position      spin (seen from above)  reaction yaw torque on the body
====== ============= ====================== ===============================
1      front-right   clockwise               +c_d w1^2
2      rear-right    counter-clockwise       -c_d w2^2
3      rear-left     clockwise               +c_d w3^2
4      front-left    counter-clockwise       -c_d w4^2
====== ============= ====================== ===============================
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from quadii.configio import ConfigNode
from quadii.errors import ConfigError
from quadii.types import Vec3

#: Spin direction of each rotor about body +z (+1 counter-clockwise seen from above).
ROTOR_SPIN: tuple[float, float, float, float] = (-1.0, 1.0, -1.0, 1.0)


@dataclass(frozen=True, slots=True)
class MotorParams:
    """First-order motor model: ``omega_dot = (omega_cmd - omega) / time_constant_s``.

    Attributes:
        time_constant_s: motor time constant, s (0 = ideal, rotor speed follows the command).
        omega_min_radps: lowest rotor speed while armed, rad/s.
        omega_max_radps: rated rotor speed, rad/s (the paper's 50000 rad/min = 833.3 rad/s).
    """

    time_constant_s: float = 0.0
    omega_min_radps: float = 0.0
    omega_max_radps: float = 50000.0 / 60.0


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical parameters of the quadrotor (Table 1), SI units.

    Attributes:
        name: a label for logs.
        mass_kg: m, kg.
        arm_length_m: l, rotor to centre of mass, m.
        gravity_mps2: g, m/s^2.
        inertia_kgm2: (J_x, J_y, J_z), kg m^2.
        rotor_inertia_kgm2: J_r, kg m^2.
        thrust_coefficient: b, N s^2/rad^2 (rotor thrust b w^2).
        drag_coefficient: c_d, N m s^2/rad^2 (rotor drag torque c_d w^2).
        translational_damping: K_xi (K_x, K_y, K_z), N s/m, acting on world velocity (eq. 10).
        rotational_damping: K_Theta, N m s/rad, on body rates.
        motor: the motor model and rotor-speed limits.
    """

    name: str
    mass_kg: float
    arm_length_m: float
    gravity_mps2: float
    inertia_kgm2: Vec3
    rotor_inertia_kgm2: float
    thrust_coefficient: float
    drag_coefficient: float
    translational_damping: Vec3 = (0.0, 0.0, 0.0)
    rotational_damping: Vec3 = (0.0, 0.0, 0.0)
    motor: MotorParams = MotorParams()

    # -- derived quantities -------------------------------------------------------------
    @property
    def roll_pitch_torque_factor(self) -> float:
        """sqrt(2)/2 * b * l, N m s^2/rad^2: roll/pitch torque per unit of tau_bar_1,2 (eq. 7)."""
        return math.sqrt(0.5) * self.thrust_coefficient * self.arm_length_m

    @property
    def input_matrix_B(self) -> Vec3:
        """Diagonal of B in eq. (28), derived from eq. (7): rad/s^2 per rad^2/s^2."""
        k = self.roll_pitch_torque_factor
        jx, jy, jz = self.inertia_kgm2
        return (k / jx, k / jy, self.drag_coefficient / jz)

    @property
    def mass_over_thrust(self) -> float:
        """m/b, kg rad^2/(N s^2): the parameter theta_bar_2 the I&I law estimates (eq. 15)."""
        return self.mass_kg / self.thrust_coefficient

    @property
    def hover_collective(self) -> float:
        """f_bar = m g / b at hover, rad^2/s^2."""
        return self.mass_kg * self.gravity_mps2 / self.thrust_coefficient

    @property
    def max_collective(self) -> float:
        """4 omega_max^2, rad^2/s^2: the collective at full throttle."""
        return 4.0 * self.motor.omega_max_radps**2

    def thrust_to_normalized(self, collective: float) -> float:
        """Normalized thrust 0..1 on the wire for a collective f_bar (erratum 7): f_bar / (4 w_max^2)."""
        return collective / self.max_collective

    def normalized_to_collective(self, thrust: float) -> float:
        """Inverse of :meth:`thrust_to_normalized`, rad^2/s^2."""
        return thrust * self.max_collective


_TOP_KEYS = (
    "name", "mass_kg", "arm_length_m", "gravity_mps2", "inertia_kgm2", "rotor_inertia_kgm2",
    "thrust_coefficient", "drag_coefficient", "translational_damping_nspm",
    "rotational_damping_nmsprad", "motor", "configuration",
)


def vehicle_from_config(node: ConfigNode) -> VehicleParams:
    """Validate a vehicle mapping (see ``configs/vehicles/paper-table1.yaml``) into VehicleParams."""
    node.string("configuration", "x", choices=("x",))
    motor_node = node.child("motor", default_empty=True)
    motor = MotorParams(
        time_constant_s=motor_node.number("time_constant_s", 0.0, minimum=0.0, unit="s"),
        omega_min_radps=motor_node.number("omega_min_radps", 0.0, minimum=0.0, unit="rad/s"),
        omega_max_radps=motor_node.number(
            "omega_max_radps", 50000.0 / 60.0, minimum=0.0, exclusive_min=True, unit="rad/s"),
    )
    motor_node.finish()
    if motor.omega_min_radps >= motor.omega_max_radps:
        raise motor_node.error("omega_min_radps", motor.omega_min_radps,
                               f"a speed below omega_max_radps = {motor.omega_max_radps:g} rad/s")
    params = VehicleParams(
        name=node.string("name", "quadrotor"),
        mass_kg=node.number("mass_kg", minimum=0.0, exclusive_min=True, unit="kg", required=True),
        arm_length_m=node.number("arm_length_m", minimum=0.0, exclusive_min=True, unit="m",
                                 required=True),
        gravity_mps2=node.number("gravity_mps2", 9.81, minimum=0.0, exclusive_min=True,
                                 unit="m/s^2"),
        inertia_kgm2=_vec3(node.vector("inertia_kgm2", 3, minimum=0.0, exclusive_min=True,
                                       unit="kg m^2")),
        rotor_inertia_kgm2=node.number("rotor_inertia_kgm2", 0.0, minimum=0.0, unit="kg m^2"),
        thrust_coefficient=node.number("thrust_coefficient", minimum=0.0, exclusive_min=True,
                                       unit="N s^2/rad^2", required=True),
        drag_coefficient=node.number("drag_coefficient", minimum=0.0, exclusive_min=True,
                                     unit="N m s^2/rad^2", required=True),
        translational_damping=_vec3(node.vector("translational_damping_nspm", 3, (0.0, 0.0, 0.0),
                                                minimum=0.0, unit="N s/m", allow_scalar=True)),
        rotational_damping=_vec3(node.vector("rotational_damping_nmsprad", 3, (0.0, 0.0, 0.0),
                                             minimum=0.0, unit="N m s/rad", allow_scalar=True)),
        motor=motor,
    )
    node.finish()
    return params


def load_vehicle(path: str | Path) -> VehicleParams:
    """Load and validate a vehicle YAML file."""
    return vehicle_from_config(ConfigNode.load(path))


def load_vehicle_mapping(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a vehicle file, for applying overrides before validation."""
    node = ConfigNode.load(path)
    return {k: node.raw(k) for k in node}


def apply_overrides(base: dict[str, Any], overrides: ConfigNode) -> dict[str, Any]:
    """Merge scenario overrides into a raw vehicle mapping.

    A value is either absolute (``mass_kg: 0.0438``) or relative
    (``mass_kg: {scale: 1.3}``); ``motor:`` takes a nested mapping of the same form.
    Keys must exist in the vehicle schema, so a typo is an error, not a no-op.
    """
    merged = copy.deepcopy(base)
    for key in overrides:
        if key not in _TOP_KEYS:
            raise ConfigError(f"{overrides.source}: unknown key {overrides.key_path(key)}: "
                              f"expected one of {', '.join(_TOP_KEYS)}")
        if key == "motor":
            motor_base = dict(merged.get("motor") or {})
            merged["motor"] = apply_overrides_flat(motor_base, overrides.child("motor"))
            continue
        merged[key] = _override_value(merged.get(key), overrides, key)
    return merged


def apply_overrides_flat(base: dict[str, Any], overrides: ConfigNode) -> dict[str, Any]:
    out = dict(base)
    for key in overrides:
        out[key] = _override_value(out.get(key), overrides, key)
    return out


def _override_value(current: Any, overrides: ConfigNode, key: str) -> Any:
    value = overrides.raw(key)
    if isinstance(value, dict):
        scale_node = overrides.child(key)
        scale = scale_node.number("scale", minimum=0.0, exclusive_min=True, required=True)
        scale_node.finish()
        if current is None:
            raise overrides.error(key, value, "an absolute value (the base file has no such key)")
        if isinstance(current, list):
            return [float(v) * scale for v in current]
        try:
            return float(current) * scale
        except (TypeError, ValueError) as err:
            raise overrides.error(key, value, "a key with a numeric base value") from err
    return value


def _vec3(values: tuple[float, ...]) -> Vec3:
    return (values[0], values[1], values[2])


def dump_vehicle(params: VehicleParams) -> str:
    """The YAML text of a parameter set (for log metadata)."""
    data = {
        "name": params.name, "mass_kg": params.mass_kg, "arm_length_m": params.arm_length_m,
        "gravity_mps2": params.gravity_mps2, "inertia_kgm2": list(params.inertia_kgm2),
        "rotor_inertia_kgm2": params.rotor_inertia_kgm2,
        "thrust_coefficient": params.thrust_coefficient,
        "drag_coefficient": params.drag_coefficient,
        "translational_damping_nspm": list(params.translational_damping),
        "rotational_damping_nmsprad": list(params.rotational_damping),
        "motor": {"time_constant_s": params.motor.time_constant_s,
                  "omega_min_radps": params.motor.omega_min_radps,
                  "omega_max_radps": params.motor.omega_max_radps},
    }
    return yaml.safe_dump(data, sort_keys=False)
