"""Robot configuration files load into validated dataclasses; bad files say what is wrong."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from par4_driver.errors import ConfigError
from par4_driver.model.config import PlateVariant, load_robot_config, robot_config_from_dict

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def _base() -> dict:
    return yaml.safe_load((CONFIG / "par4.yaml").read_text())


def test_default_file_is_the_optimised_design() -> None:
    cfg = load_robot_config(CONFIG / "par4.yaml")
    g = cfg.geometry
    assert (g.arm_length, g.forearm_length, g.base_radius) == (0.375, 0.825, 0.275)
    assert g.plate is PlateVariant.SYMMETRIC
    assert (g.plate_a, g.plate_b, g.plate_h, g.forearm_spacing) == (0.05, 0.0, 0.10, 0.06)
    assert [round(math.degrees(a)) for a in g.motor_angles] == [45, 135, 225, 315]
    assert cfg.amplifier.rho == 4.0
    assert cfg.amplifier.yaw_gain == -4.0
    assert cfg.dynamics.f_v == pytest.approx(0.0204)
    assert cfg.drives.torque_nominal == pytest.approx(71.4)
    assert cfg.workspace.theta_max == pytest.approx(math.pi / 4)


def test_prototype_file() -> None:
    cfg = load_robot_config(CONFIG / "par4_prototype.yaml")
    assert (cfg.geometry.arm_length, cfg.geometry.forearm_length) == (0.35, 0.80)
    assert cfg.workspace.diameter == pytest.approx(0.95)
    assert cfg.workspace.z_max - cfg.workspace.z_min == pytest.approx(0.35)
    assert cfg.geometry.plate is PlateVariant.ORIGINAL


def test_internal_contact_gears_turn_the_tool_positively() -> None:
    data = _base()
    data["amplifier"] = {"ratio": 3, "contact": "internal"}
    cfg = robot_config_from_dict(data)
    assert cfg.amplifier.rho == 4.0
    assert cfg.amplifier.yaw_gain == 4.0


def test_config_is_frozen() -> None:
    cfg = load_robot_config(CONFIG / "par4.yaml")
    with pytest.raises(AttributeError):
        cfg.geometry.arm_length = 1.0  # type: ignore[misc]


def _off_circle(d: dict) -> None:
    g = d["geometry"]
    del g["base_radius"], g["motor_angles_deg"]
    g["motor_positions"] = [[0.275, 0], [0, 0.275], [-0.3, 0], [0, -0.275]]


@pytest.mark.parametrize(
    ("mutate", "words"),
    [
        (lambda d: d["geometry"].update(arm_lenght=0.3), ["unknown key", "geometry.arm_lenght"]),
        (lambda d: d.update(colour="red"), ["unknown key", "colour"]),
        (
            lambda d: d["geometry"].update(arm_length=-0.375),
            ["geometry.arm_length", "-0.375", "> 0"],
        ),
        (lambda d: d["geometry"].update(forearm_length="long"), ["forearm_length", "number"]),
        (
            lambda d: d["geometry"].update(forearm_length=0.45),
            ["geometry.forearm_length = 0.45", "too short", "chain"],
        ),
        (_off_circle, ["motor_positions", "not on a circle", "0.3"]),
        (lambda d: d["geometry"].update(motor_angles_deg=[0, 90, 180]), ["motor_angles_deg", "4"]),
        (lambda d: d["geometry"]["plate"].update(variant="round"), ["variant", "'round'"]),
        (lambda d: d["amplifier"].update(contact="sideways"), ["amplifier.contact", "sideways"]),
        (
            lambda d: d["joint_limits"].update(position_min_deg=50, position_max_deg=40),
            ["position_min_deg", "must be <"],
        ),
        (
            lambda d: d["joint_limits"].update(position_max_deg=80),
            ["joint_limits", "needs joint_"],
        ),
        (
            lambda d: d["workspace"].update(z_min=-0.4, z_max=-0.5),
            ["workspace.z", "z_min < z_max"],
        ),
        (lambda d: d["drives"].update(torque_peak=10.0), ["drives.torque_peak", "torque_nominal"]),
        (lambda d: d["dynamics"].update(f_v=float("nan")), ["dynamics.f_v", "nan"]),
        (lambda d: d["payload"].update(mass=-2), ["payload.mass", "-2"]),
        # found by a hostile-input campaign: each was a bare OverflowError or a KinematicsError
        # from the reach check naming no key, or loaded and gave wrong poses
        (lambda d: d["geometry"].update(arm_length=10**400), ["geometry.arm_length", "too large"]),
        (
            lambda d: d["geometry"].update(arm_length=1e300),
            ["geometry.arm_length", "beyond 1e+09"],
        ),
        (lambda d: d["workspace"].update(z_min=-1e300), ["workspace.z_min", "beyond"]),
        (lambda d: d["workspace"].update(z_min=float("-inf")), ["workspace.z_min", "finite"]),
        (
            lambda d: d["workspace"].update(theta_min_deg=float("-inf")),
            ["workspace.theta_min_deg", "-inf", "finite angle"],
        ),
        (
            lambda d: d["workspace"].update(theta_max_deg=1e5),
            ["workspace.theta_max_deg", "100000", "3600 deg"],
        ),
    ],
)
def test_bad_files_name_key_value_and_rule(tmp_path: Path, mutate, words: list[str]) -> None:
    data = _base()
    mutate(data)
    with pytest.raises(ConfigError) as err:
        load_robot_config(_write(tmp_path, data))
    for word in words:
        assert word in str(err.value), f"{word!r} not in: {err.value}"


def test_motor_positions_on_a_circle_are_accepted(tmp_path: Path) -> None:
    data = _base()
    del data["geometry"]["base_radius"], data["geometry"]["motor_angles_deg"]
    r = 0.275 / math.sqrt(2)
    data["geometry"]["motor_positions"] = [[r, r], [-r, r], [-r, -r], [r, -r]]
    cfg = load_robot_config(_write(tmp_path, data))
    assert cfg.geometry.base_radius == pytest.approx(0.275)
    assert math.degrees(cfg.geometry.motor_angles[1]) == pytest.approx(135.0)


def test_malformed_yaml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_robot_config(_write(tmp_path, "geometry: {arm_length: [0.3\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_robot_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="empty file"):
        load_robot_config(_write(tmp_path, ""))
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_robot_config(latin1)
