"""Robot configuration: frozen, validated dataclasses loaded from ``config/par4*.yaml``.

Units are SI (m, rad, s, kg, N·m) except keys ending in ``_deg`` (degrees). Every error names the
key, the value received and the rule it breaks (``ConfigError``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from par4_driver.errors import ConfigError, KinematicsError

__all__ = [
    "Amplifier",
    "Drives",
    "DynamicParameters",
    "Geometry",
    "JointLimits",
    "Payload",
    "PlateVariant",
    "RobotConfig",
    "RobotType",
    "Workspace",
    "default_config_path",
    "load_robot_config",
    "robot_config_from_dict",
]

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


# ROS joint names, chain i <-> joint_i (ROBOT_MODEL.md): the one definition every layer uses.
JOINT_NAMES: tuple[str, str, str, str] = ("joint_1", "joint_2", "joint_3", "joint_4")


class PlateVariant(str, Enum):
    """Travelling-plate variant (ROBOT_MODEL.md): tool on half-plate A, or in the middle (§3.4)."""

    ORIGINAL = "original"
    SYMMETRIC = "symmetric"


class RobotType(str, Enum):
    """Which robot of the thesis the config describes (``robot.type``): the Par4 (§2.2), the
    Héli4 (§2.3, a screw instead of the Π joint) or the Dual4 (§2.4, two SCARA-like levels).
    ``par4_driver.model.robot`` builds the matching kinematic and dynamic models."""

    PAR4 = "par4"
    HELI4 = "heli4"
    DUAL4 = "dual4"


#: no value of a robot file is larger (in SI units: 1e9 m, rad/s, N m): squares and products of
#: values beyond it overflow in the models (1e300 m arms did, as a bare OverflowError)
MAX_MAGNITUDE = 1e9


#: the workspace's plate-angle range stays within this many turns each way (the Dual4, whose tool
#: turns without limit, samples ±2 turns; beyond a few, angles lose precision modulo 2π)
MAX_TURNS = 10


def _magnitude(key: str, value: float) -> None:
    """A number of a robot file: finite (NaN and inf are checked where the rule is stated)
    magnitudes up to ``MAX_MAGNITUDE``; integers too large for a float are refused here."""
    try:
        v = float(value)
    except OverflowError as err:
        raise ConfigError(f"{key} = {value!r:.40}: too large for a float") from err
    if math.isfinite(v) and abs(v) > MAX_MAGNITUDE:
        raise ConfigError(f"{key} = {value!r}: beyond {MAX_MAGNITUDE:g} (in SI units)")


def _positive(key: str, value: float, *, allow_zero: bool = False) -> None:
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        rule = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ConfigError(f"{key} = {value!r}: must be {rule}")
    _magnitude(key, value)


@dataclass(frozen=True, slots=True)
class Geometry:
    """Par4 geometry (ROBOT_MODEL.md conventions, thesis (2.32)–(2.38)).

    Attributes:
        arm_length: L [m].
        forearm_length: l [m], length of the equivalent forearm bar.
        base_radius: R [m], radius of the circle the four motors stand on.
        motor_angles: α_i [rad], polar angles of the motors P_i = R (cos α_i, sin α_i, 0).
        arm_angles: β_i [rad], horizontal direction w_i of arm i at q_i = 0 (default α_i: radial,
            the Par4 design); the motor axis is v_i = e_z × w_i.
        plate_a, plate_b: attachment offsets of the forearms on the half-plates [m].
        plate_h: h [m], radius of the Π joint between the half-plates.
        forearm_spacing: s [m], distance between the two ball joints of a forearm.
        plate: plate variant.
    """

    arm_length: float = 0.375
    forearm_length: float = 0.825
    base_radius: float = 0.275
    motor_angles: tuple[float, float, float, float] = tuple(  # type: ignore[assignment]
        math.radians(a) for a in (45.0, 135.0, 225.0, 315.0)
    )
    arm_angles: tuple[float, float, float, float] | None = None
    plate_a: float = 0.05
    plate_b: float = 0.0
    plate_h: float = 0.10
    forearm_spacing: float = 0.06
    plate: PlateVariant = PlateVariant.SYMMETRIC

    def __post_init__(self) -> None:
        _positive("geometry.arm_length", self.arm_length)
        _positive("geometry.forearm_length", self.forearm_length)
        _positive("geometry.base_radius", self.base_radius, allow_zero=True)
        _positive("geometry.plate.h", self.plate_h)
        _positive("geometry.forearm_spacing", self.forearm_spacing)
        for key, value in (("geometry.plate.a", self.plate_a), ("geometry.plate.b", self.plate_b)):
            if not math.isfinite(value):
                raise ConfigError(f"{key} = {value!r}: must be a finite number")
        for key, angles in (("motor_angles", self.motor_angles), ("arm_angles", self.arm_angles)):
            if angles is None:
                continue
            if len(angles) != 4 or not all(math.isfinite(a) for a in angles):
                raise ConfigError(f"geometry.{key} = {angles!r}: must be 4 finite angles")
        if self.arm_angles is None:
            object.__setattr__(self, "arm_angles", tuple(self.motor_angles))
        pts = self.motor_positions[:, :2]
        if np.min(np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(4)) < 1e-6:
            raise ConfigError(
                f"geometry.motor_angles = {self.motor_angles!r}: two motors at the same place"
            )

    @property
    def motor_positions(self) -> np.ndarray:
        """P_i, shape (4, 3) [m], base frame."""
        a = np.asarray(self.motor_angles)
        return np.stack([self.base_radius * np.cos(a), self.base_radius * np.sin(a), 0 * a], 1)

    @property
    def arm_directions(self) -> np.ndarray:
        """w_i, shape (4, 3): horizontal direction of arm i at q_i = 0 (radial u_i by default)."""
        b = np.asarray(self.arm_angles)
        return np.stack([np.cos(b), np.sin(b), 0 * b], 1)

    @property
    def motor_axes(self) -> np.ndarray:
        """v_i = e_z × w_i, shape (4, 3): motor axes, also the direction of the forearm spacing."""
        w = self.arm_directions
        return np.stack([-w[:, 1], w[:, 0], 0 * w[:, 0]], 1)

    @property
    def plate_offsets(self) -> np.ndarray:
        """e_i, shape (4, 3) [m]: forearm midpoint B_i minus its half-plate centre."""
        a, b = self.plate_a, self.plate_b
        return np.array([[a, b, 0.0], [-a, b, 0.0], [-a, -b, 0.0], [a, -b, 0.0]])

    @property
    def plate_shift(self) -> np.ndarray:
        """k_i, shape (4,): half-plate centre of chain i = D + k_i h n(θ).

        Original plate: chains 1, 2 on B (k = 1), chains 3, 4 on A (k = 0, the tool point D);
        symmetric plate: ±1/2.
        """
        if self.plate is PlateVariant.ORIGINAL:
            return np.array([1.0, 1.0, 0.0, 0.0])
        return np.array([0.5, 0.5, -0.5, -0.5])

    @property
    def half_plate_shift(self) -> tuple[float, float]:
        """(k_A, k_B): centres of half-plates A and B as D + k h n(θ)."""
        return (0.0, 1.0) if self.plate is PlateVariant.ORIGINAL else (-0.5, 0.5)


@dataclass(frozen=True, slots=True)
class Amplifier:
    """Rotation amplifier of the plate (2.6): ρ = r + (−1)^α, tool yaw = (−1)^α ρ θ.

    ``contact = "external"`` (α = 1, pulleys with crossed contact): ρ = r − 1, yaw = −ρθ;
    ``"internal"`` (α = 0, e.g. gears): ρ = r + 1, yaw = +ρθ.
    """

    ratio: float = 5.0
    contact: str = "external"

    def __post_init__(self) -> None:
        _positive("amplifier.ratio", self.ratio)
        if self.contact not in ("external", "internal"):
            raise ConfigError(
                f"amplifier.contact = {self.contact!r}: must be 'external' or 'internal'"
            )
        if self.rho <= 0:
            raise ConfigError(f"amplifier.ratio = {self.ratio!r}: gives ρ = {self.rho} <= 0")

    @property
    def alpha(self) -> int:
        """α of (2.6): 1 for external contact, 0 for internal."""
        return 1 if self.contact == "external" else 0

    @property
    def rho(self) -> float:
        """ρ = r + (−1)^α (2.6) [-]."""
        return self.ratio + (-1.0) ** self.alpha

    @property
    def yaw_gain(self) -> float:
        """Signed gain: tool yaw = yaw_gain · θ [-]."""
        return (-1.0) ** self.alpha * self.rho


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Joint limits (same for the four joints): position [rad], speed [rad/s], accel [rad/s²]."""

    position_min: float = math.radians(-100.0)
    position_max: float = math.radians(110.0)
    velocity_max: float = 54.9
    acceleration_max: float = 3000.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.position_min) and math.isfinite(self.position_max)):
            raise ConfigError(
                f"joint_limits.position = [{self.position_min}, {self.position_max}]: not finite"
            )
        if self.position_min >= self.position_max:
            raise ConfigError(
                f"joint_limits.position_min_deg = {math.degrees(self.position_min):.3f} must be < "
                f"position_max_deg = {math.degrees(self.position_max):.3f}"
            )
        _positive("joint_limits.velocity_max", self.velocity_max)
        _positive("joint_limits.acceleration_max", self.acceleration_max)


@dataclass(frozen=True, slots=True)
class Workspace:
    """Nominal workspace: vertical cylinder centred on the base axis, plus a plate-angle range."""

    diameter: float = 1.0
    z_min: float = -0.80
    z_max: float = -0.45
    theta_min: float = -math.pi / 4
    theta_max: float = math.pi / 4

    def __post_init__(self) -> None:
        _positive("workspace.diameter", self.diameter)
        for key, value in (("z_min", self.z_min), ("z_max", self.z_max)):
            if not math.isfinite(value):
                raise ConfigError(f"workspace.{key} = {value!r}: must be a finite number [m]")
            _magnitude(f"workspace.{key}", value)
        for key, value in (("theta_min_deg", self.theta_min), ("theta_max_deg", self.theta_max)):
            if not (math.isfinite(value) and abs(value) <= MAX_TURNS * 2 * math.pi):
                raise ConfigError(
                    f"workspace.{key} = {math.degrees(value)!r}: must be a finite angle within "
                    f"±{MAX_TURNS * 360} deg (the plate angle θ)"
                )
        if not (self.z_min < self.z_max <= 0.0):
            raise ConfigError(
                f"workspace.z = [{self.z_min}, {self.z_max}]: need z_min < z_max <= 0 (below the "
                "motor plane)"
            )
        if not (self.theta_min < self.theta_max):
            raise ConfigError(
                f"workspace.theta = [{self.theta_min}, {self.theta_max}]: need min < max"
            )


@dataclass(frozen=True, slots=True)
class Drives:
    """Drive limits at the arm (after the gear): torque [N·m], speed [rad/s] (§2.2.5)."""

    torque_nominal: float = 71.4
    torque_peak: float = 214.2
    speed_max: float = 54.9

    def __post_init__(self) -> None:
        _positive("drives.torque_nominal", self.torque_nominal)
        _positive("drives.torque_peak", self.torque_peak)
        _positive("drives.speed_max", self.speed_max)
        if self.torque_peak < self.torque_nominal:
            raise ConfigError(
                f"drives.torque_peak = {self.torque_peak}: must be >= torque_nominal "
                f"= {self.torque_nominal}"
            )


@dataclass(frozen=True, slots=True)
class DynamicParameters:
    """Simplified dynamic model parameters, per chain, output side (Table 3.1, χ of (3.33)).

    Attributes:
        i_act: actuated inertia (motor + gear + arm + forearm share) [kg·m²].
        m1: m'_1, point mass of half-plate A (at D for the original plate) [kg].
        m2: m'_2, point mass of half-plate B [kg].
        gravity_moment: g (L_G m4 + L m5) [N·m].
        f_s: dry (Coulomb) friction [N·m].
        f_v: viscous friction [N·m·s/rad] (Table 3.1 prints 20.4, implausible: see config comment).
        g: gravity acceleration [m/s²].
    """

    i_act: float = 0.113
    m1: float = 0.8043
    m2: float = 0.8594
    gravity_moment: float = 1.33
    f_s: float = 2.43
    f_v: float = 0.0204
    g: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            _positive(f"dynamics.{f.name}", getattr(self, f.name), allow_zero=f.name != "i_act")

    @property
    def chi(self) -> np.ndarray:
        """χ of (3.33), shape (6,): (i_act, m'_1, m'_2, g(L_G m4 + L m5), f_s, f_v)."""
        return np.array([self.i_act, self.m1, self.m2, self.gravity_moment, self.f_s, self.f_v])


@dataclass(frozen=True, slots=True)
class Payload:
    """Payload carried by the tool: mass [kg] at the tool point, yaw inertia [kg·m²]."""

    mass: float = 0.1
    inertia: float = 1e-4

    def __post_init__(self) -> None:
        _positive("payload.mass", self.mass, allow_zero=True)
        _positive("payload.inertia", self.inertia, allow_zero=True)


@dataclass(frozen=True, slots=True)
class RobotConfig:
    """Everything the model needs about one robot."""

    name: str = "par4"
    geometry: Geometry = field(default_factory=Geometry)
    amplifier: Amplifier = field(default_factory=Amplifier)
    joint_limits: JointLimits = field(default_factory=JointLimits)
    workspace: Workspace = field(default_factory=Workspace)
    drives: Drives = field(default_factory=Drives)
    dynamics: DynamicParameters = field(default_factory=DynamicParameters)
    payload: Payload = field(default_factory=Payload)
    robot_type: RobotType = RobotType.PAR4
    # The type's own parameters (the YAML section named after it, e.g. ``heli4:``), as sorted
    # (key, value) pairs (lists as tuples): the model validates them (``model.robot``).
    model_parameters: tuple[tuple[str, Any], ...] = ()

    def with_payload(self, mass: float, inertia: float | None = None) -> RobotConfig:
        """Return a copy with another payload (mass [kg], inertia [kg·m²])."""
        return replace(
            self,
            payload=Payload(mass, self.payload.inertia if inertia is None else inertia),
        )

    def with_plate(self, plate: PlateVariant | str) -> RobotConfig:
        """Return a copy with the other plate variant."""
        return replace(self, geometry=replace(self.geometry, plate=PlateVariant(plate)))


# ---- YAML -------------------------------------------------------------------------------------

_SCHEMA: dict[str, Any] = {
    "name": str,
    "robot": {"type": str},
    # the robot type's own section: any mapping here, checked key by key by its model
    "heli4": Mapping,
    "dual4": Mapping,
    "geometry": {
        "arm_length": float,
        "forearm_length": float,
        "base_radius": float,
        "motor_angles_deg": list,
        "motor_positions": list,
        "arm_angles_deg": list,
        "forearm_spacing": float,
        "plate": {"variant": str, "a": float, "b": float, "h": float},
    },
    "amplifier": {"ratio": float, "contact": str},
    "joint_limits": {
        "position_min_deg": float,
        "position_max_deg": float,
        "velocity_max": float,
        "acceleration_max": float,
    },
    "workspace": {
        "diameter": float,
        "z_min": float,
        "z_max": float,
        "theta_min_deg": float,
        "theta_max_deg": float,
    },
    "drives": {"torque_nominal": float, "torque_peak": float, "speed_max": float},
    "dynamics": {
        "i_act": float,
        "m1": float,
        "m2": float,
        "gravity_moment": float,
        "f_s": float,
        "f_v": float,
        "g": float,
    },
    "payload": {"mass": float, "inertia": float},
}


def _check_schema(data: Mapping[str, Any], schema: Mapping[str, Any], prefix: str = "") -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix or 'file'} = {data!r}: must be a mapping")
    for key, value in data.items():
        path = f"{prefix}{key}"
        if key not in schema:
            raise ConfigError(f"unknown key '{path}' (allowed here: {', '.join(sorted(schema))})")
        kind = schema[key]
        if kind is Mapping:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{path} = {value!r}: must be a mapping")
        elif isinstance(kind, dict):
            _check_schema(value, kind, f"{path}.")
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{path} = {value!r}: must be a number")
            _magnitude(path, value)
        elif not isinstance(value, kind):
            raise ConfigError(f"{path} = {value!r}: must be a {kind.__name__}")


def _angles(key: str, value: list) -> tuple[float, ...]:
    if len(value) != 4 or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise ConfigError(f"{key} = {value!r}: must be a list of 4 numbers")
    return tuple(math.radians(float(v)) for v in value)


def _motor_angles_from_positions(value: list) -> tuple[tuple[float, ...], float]:
    key = "geometry.motor_positions"
    try:
        pts = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{key} = {value!r}: must be 4 [x, y] pairs of numbers") from err
    if pts.shape != (4, 2) or not np.all(np.isfinite(pts)):
        raise ConfigError(f"{key} = {value!r}: must be 4 [x, y] pairs of finite numbers")
    radii = np.hypot(pts[:, 0], pts[:, 1])
    if np.ptp(radii) > 1e-6:
        raise ConfigError(
            f"{key} = {value!r}: motors not on a circle centred on the base axis "
            f"(radii {np.round(radii, 6).tolist()} m differ by more than 1 µm)"
        )
    return tuple(float(a) for a in np.arctan2(pts[:, 1], pts[:, 0])), float(radii.mean())


def robot_config_from_dict(data: Mapping[str, Any]) -> RobotConfig:
    """Build and validate a ``RobotConfig`` from a parsed YAML mapping (``config/par4.yaml``).

    Raises:
        ConfigError: unknown key, wrong type, or a value that breaks a rule (message names it).
    """
    _check_schema(data, _SCHEMA)
    g = dict(data.get("geometry", {}))
    kwargs: dict[str, Any] = {}
    for key in ("arm_length", "forearm_length", "base_radius", "forearm_spacing"):
        if key in g:
            kwargs[key] = float(g[key])
    if "motor_positions" in g:
        if "motor_angles_deg" in g or "base_radius" in g:
            raise ConfigError(
                "geometry.motor_positions: give either motor_positions or "
                "base_radius + motor_angles_deg, not both"
            )
        kwargs["motor_angles"], kwargs["base_radius"] = _motor_angles_from_positions(
            g["motor_positions"]
        )
    if "motor_angles_deg" in g:
        kwargs["motor_angles"] = _angles("geometry.motor_angles_deg", g["motor_angles_deg"])
    if "arm_angles_deg" in g:
        kwargs["arm_angles"] = _angles("geometry.arm_angles_deg", g["arm_angles_deg"])
    plate = g.get("plate", {})
    for key in ("a", "b", "h"):
        if key in plate:
            kwargs[f"plate_{key}"] = float(plate[key])
    if "variant" in plate:
        try:
            kwargs["plate"] = PlateVariant(plate["variant"])
        except ValueError as err:
            raise ConfigError(
                f"geometry.plate.variant = {plate['variant']!r}: must be 'original' or 'symmetric'"
            ) from err

    def section(name: str, cls: type, deg_keys: Mapping[str, str] = {}) -> Any:
        raw = dict(data.get(name, {}))
        out = {}
        for key, value in raw.items():
            if key in deg_keys:
                out[deg_keys[key]] = math.radians(float(value))
            else:
                out[key] = value if isinstance(value, str) else float(value)
        return cls(**out)

    kind = data.get("robot", {}).get("type", RobotType.PAR4.value)
    try:
        robot_type = RobotType(kind)
    except ValueError as err:
        allowed = ", ".join(t.value for t in RobotType)
        raise ConfigError(f"robot.type = {kind!r}: must be one of {allowed}") from err
    for other in RobotType:
        if other is not robot_type and other.value in data:
            raise ConfigError(
                f"section '{other.value}' given for robot.type = {robot_type.value!r}: remove it "
                f"or set robot.type: {other.value}"
            )
    model_parameters = tuple(
        sorted(
            (str(k), tuple(v) if isinstance(v, list) else v)
            for k, v in dict(data.get(robot_type.value, {})).items()
        )
    )

    config = RobotConfig(
        name=str(data.get("name", robot_type.value)),
        geometry=Geometry(**kwargs),
        amplifier=section("amplifier", Amplifier),
        joint_limits=section(
            "joint_limits",
            JointLimits,
            {"position_min_deg": "position_min", "position_max_deg": "position_max"},
        ),
        workspace=section(
            "workspace", Workspace, {"theta_min_deg": "theta_min", "theta_max_deg": "theta_max"}
        ),
        drives=section("drives", Drives),
        dynamics=section("dynamics", DynamicParameters),
        payload=section("payload", Payload),
        robot_type=robot_type,
        model_parameters=model_parameters,
    )
    if robot_type is not RobotType.PAR4:
        from par4_driver.model.robot import check_model_parameters

        check_model_parameters(config)  # the type's section, key by key
    return config


def default_config_path(name: str = "par4.yaml") -> Path:
    """Path of a robot file shipped in ``config/`` (source tree or installed share directory)."""
    path = CONFIG_DIR / name
    if path.exists():
        return path
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("par4_driver")) / "config" / name
    except Exception as err:
        raise ConfigError(f"robot config '{name}' not found in {CONFIG_DIR}") from err


def load_robot_config(path: str | Path | None = None, *, check_reach: bool = True) -> RobotConfig:
    """Load a robot YAML file (default ``config/par4.yaml``) into a validated ``RobotConfig``.

    Args:
        path: the YAML file.
        check_reach: also verify that the whole nominal workspace is reachable within the joint
            limits (catches a forearm too short for the workspace, a workspace too large).

    Raises:
        ConfigError: unreadable or malformed file, or a value that breaks a rule.
    """
    path = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"cannot read robot config {path}: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: malformed YAML: {err}") from err
    if data is None:
        raise ConfigError(f"{path}: empty file")
    try:
        config = robot_config_from_dict(data)
        if check_reach:
            from par4_driver.model.workspace import check_workspace_reachable

            check_workspace_reachable(config)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err
    except KinematicsError as err:  # a rule above let through what the models cannot evaluate
        raise ConfigError(f"{path}: the workspace cannot be evaluated: {err}") from err
    return config
