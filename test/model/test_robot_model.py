"""The robot-model interface: ``robot.type`` selects the models; the lumped dynamics written from
the interface alone is the Par4's own model sample for sample, and balances power."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from par4_driver.errors import ConfigError
from par4_driver.model.config import (
    RobotConfig,
    RobotType,
    default_config_path,
    load_robot_config,
)
from par4_driver.model.dynamics import Dynamics, PayloadRows
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.lumped import LumpedDynamics
from par4_driver.model.robot import DynamicModel, RobotModel, robot_dynamics, robot_kinematics
from par4_driver.model.workspace import random_workspace_poses


def _motion(config: RobotConfig, kin: RobotModel, n: int = 40, seed: int = 0):
    X = random_workspace_poses(config, n, seed=seed)
    q = kin.joints_from_pose(X)
    rng = np.random.default_rng(seed)
    qd = rng.normal(0.0, 5.0, (n, 4))
    qdd = rng.normal(0.0, 500.0, (n, 4))
    Xd, Xdd = kin.pose_acceleration(X, q, qd, qdd)
    return X, Xd, Xdd, q, qd, qdd


def test_par4_is_the_default_type_and_gets_its_own_models(default_config: RobotConfig) -> None:
    assert default_config.robot_type is RobotType.PAR4
    kin = robot_kinematics(default_config)
    assert type(kin) is Kinematics
    assert isinstance(kin, RobotModel)
    dyn = robot_dynamics(default_config, kin)
    assert type(dyn) is Dynamics
    assert dyn.kin is kin
    assert isinstance(dyn, DynamicModel)


def test_lumped_dynamics_is_the_par4_model(plate_config: RobotConfig) -> None:
    """Written from the interface (mass offsets, J_x, J_q, J̇q̇) it gives the Par4's (3.30)."""
    ref = Dynamics(plate_config)
    lumped = LumpedDynamics(plate_config, ref.kin)
    X, Xd, Xdd, q, qd, qdd = _motion(plate_config, ref.kin)
    scale = np.abs(ref.torques(X, Xd, Xdd, q, qd, qdd)).max()
    assert scale > 10.0  # a real motion, not zeros
    np.testing.assert_allclose(
        lumped.torques(X, Xd, Xdd, q, qd, qdd), ref.torques(X, Xd, Xdd, q, qd, qdd), atol=1e-9
    )
    np.testing.assert_allclose(
        lumped.regressor(X, Xd, Xdd, q, qd, qdd),
        ref.regressor(X, Xd, Xdd, q, qd, qdd),
        atol=1e-9,
    )
    rows = PayloadRows(np.linspace(0.0, 2.0, len(X)), np.linspace(0.0, 1e-3, len(X)))
    np.testing.assert_allclose(
        lumped.torques(X, Xd, Xdd, q, qd, qdd, payload=rows),
        ref.torques(X, Xd, Xdd, q, qd, qdd, payload=rows),
        atol=1e-9,
    )
    np.testing.assert_allclose(lumped.energy(X, Xd, q, qd), ref.energy(X, Xd, q, qd), atol=1e-9)
    np.testing.assert_allclose(lumped.gravity_torques(X, q), ref.gravity_torques(X, q), atol=1e-9)
    for k in range(3):
        A1, b1 = ref.joint_space_model(X[k], q[k], qd[k])
        A2, b2 = lumped.joint_space_model(X[k], q[k], qd[k])
        np.testing.assert_allclose(A2, A1, atol=1e-9)
        np.testing.assert_allclose(b2, b1, atol=1e-9)


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(default_config_path().read_text())
    mutate(data)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("mutate", "words"),
    [
        (lambda d: d.update(robot={"type": "delta3"}), ["robot.type", "delta3", "par4, heli4"]),
        (lambda d: d.update(robot={"type": 4}), ["robot.type", "must be a str"]),
        (lambda d: d.update(robot={"kind": "par4"}), ["robot.kind", "allowed here: type"]),
        (lambda d: d.update(heli4={"pitch": 0.05}), ["section 'heli4'", "robot.type = 'par4'"]),
        (lambda d: d.update(robot={"type": "par4"}, dual4=[1, 2]), ["dual4", "mapping"]),
    ],
)
def test_bad_robot_type_sections_are_named(tmp_path: Path, mutate, words: list[str]) -> None:
    with pytest.raises(ConfigError) as err:
        load_robot_config(_write(tmp_path, mutate))
    for word in words:
        assert word in str(err.value)


ROBOT_FILES = {"par4": "par4.yaml", "heli4": "heli4.yaml", "dual4": "dual4.yaml"}


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_each_shipped_robot_file_gets_the_models_of_its_type(kind: str) -> None:
    from par4_driver.model.dual4 import Dual4Kinematics
    from par4_driver.model.heli4 import Heli4Kinematics

    config = load_robot_config(default_config_path(ROBOT_FILES[kind]))
    assert config.robot_type is RobotType(kind)
    kin = robot_kinematics(config)
    expected = {"par4": Kinematics, "heli4": Heli4Kinematics, "dual4": Dual4Kinematics}[kind]
    assert type(kin) is expected
    assert isinstance(kin, RobotModel)
    dyn = robot_dynamics(config)
    assert isinstance(dyn, DynamicModel)
    assert type(dyn) is (Dynamics if kind == "par4" else LumpedDynamics)
    # the home pose is a pose of the robot: IGM, then DGM, round trip
    q = kin.joints_from_pose(kin.home_pose)
    np.testing.assert_allclose(
        kin.pose_from_joints(q, seed=kin.home_pose), kin.home_pose, atol=1e-9
    )


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_every_type_refuses_a_non_finite_seed_or_joint(kind: str) -> None:
    """The interface's one contract for bad input, whatever the model uses the seed for (the
    Par4 iterates from it, the Héli4 ignores it, the Dual4 reads its θ): a NaN or inf in any
    component is refused with a KinematicsError naming it, never a pose."""
    from par4_driver.errors import KinematicsError

    kin = robot_kinematics(load_robot_config(default_config_path(ROBOT_FILES[kind])))
    X = kin.home_pose
    q = kin.joints_from_pose(X)
    for k in range(4):
        for bad in (np.nan, np.inf, -np.inf):
            seed = X.copy()
            seed[k] = bad
            with pytest.raises(KinematicsError, match="non-finite"):
                kin.dgm_one(q, seed)
            with pytest.raises(KinematicsError, match="non-finite"):
                kin.pose_from_joints(q, seed)
            with pytest.raises(KinematicsError, match="non-finite"):
                kin.pose_from_joints(np.vstack([q, q]), np.vstack([X, seed]))
            qb = q.copy()
            qb[k] = bad
            with pytest.raises(KinematicsError, match=r"non-finite|outside"):
                kin.dgm_one(qb, X)
            with pytest.raises(KinematicsError, match=r"non-finite|outside"):
                kin.pose_from_joints(qb)
            for Xb, qb2 in ((seed, q), (X, qb)):  # the velocity model and the margins too
                with pytest.raises(KinematicsError, match="non-finite"):
                    kin.jacobians(Xb, qb2)
                with pytest.raises(KinematicsError, match="non-finite"):
                    kin.singularity_margins(Xb, qb2)
    # and the good input still gives the pose
    np.testing.assert_allclose(kin.dgm_one(q, X).pose, X, atol=1e-9)


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_the_igm_refuses_a_plate_angle_its_dgm_cannot_report(kind: str) -> None:
    """The IGM gives joints only for poses the DGM gives back: beyond ``theta_range`` the Par4's
    chains still close, but its DGM returned another pose for those joints (θ = 3 rad at the
    centre came back 8 cm lower at θ = 0.15, found by a hostile-input campaign); the Héli4's
    nut would leave its travel; the Dual4 turns without limit."""
    from par4_driver.errors import KinematicsError

    kin = robot_kinematics(load_robot_config(default_config_path(ROBOT_FILES[kind])))
    lo, hi = kin.theta_range
    X = kin.home_pose.copy()
    if not np.isfinite(hi):
        X[3] = 20.0
        np.testing.assert_allclose(kin.pose_from_joints(kin.joints_from_pose(X), X), X, atol=1e-9)
        return
    for th in (hi - 1e-3, lo + 1e-3):  # inside: the round trip holds
        X[3] = th
        np.testing.assert_allclose(kin.pose_from_joints(kin.joints_from_pose(X)), X, atol=1e-9)
    for th in (hi + 1e-3, lo - 1e-3, hi + 0.3, lo - 2.0, 20.0):
        X[3] = th
        with pytest.raises(KinematicsError, match=r"θ = .* outside|beyond"):
            kin.joints_from_pose(X)
        with pytest.raises(KinematicsError, match="sample 1"):
            kin.joints_from_pose(np.vstack([kin.home_pose, X]))
        assert not kin.igm_report(X).reachable.any()
        if kind == "par4":  # the planner's fused IGM and joint motion refuses it too
            with pytest.raises(KinematicsError, match="outside"):
                kin.resolve_motion(X[None], np.zeros((1, 4)), np.zeros((1, 4)))


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_every_type_refuses_what_is_not_real_numbers_of_the_right_shape(kind: str) -> None:
    """Strings, None, ragged lists, complex values (numpy would keep their real part, with a
    warning) and wrong shapes: a KinematicsError from every entry point, never a bare numpy
    ValueError or TypeError and never a result (a hostile-input campaign found all three)."""
    import warnings

    from par4_driver.errors import KinematicsError

    kin = robot_kinematics(load_robot_config(default_config_path(ROBOT_FILES[kind])))
    X = kin.home_pose
    q = kin.joints_from_pose(X)
    bad_values = [
        ["a", "b", "c", "d"],
        [0.1, None, 0.1, 0.1],
        [[0.1, 0.2], [0.3]],
        {"q": 1},
        q + 0.5j,
        list(q + 0.5j),
        q.reshape(4, 1),
        np.float64(0.1),
        "abcd",
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a ComplexWarning would mean a value was cut
        for bad in bad_values:
            for call in (
                lambda b: kin.joints_from_pose(b),
                lambda b: kin.pose_from_joints(b),
                lambda b: kin.pose_from_joints(q, seed=b),
                lambda b: kin.pose_from_joints(np.vstack([q, q]), seed=b),
                lambda b: kin.dgm_one(b, X),
                lambda b: kin.dgm_one(q, b),
            ):
                with pytest.raises(KinematicsError):
                    call(bad)
        with pytest.raises(KinematicsError):
            kin.dgm_one(q, None)
    # ints are real numbers: accepted as such
    np.testing.assert_allclose(kin.pose_from_joints(q, seed=[0, 0, round(X[2]), 0]), X, atol=1e-9)


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_every_types_dynamics_refuses_non_finite_motion(kind: str) -> None:
    """A NaN or inf in any argument is a KinematicsError naming it, not a NaN torque row (a
    hostile-input campaign found both models passing them through)."""
    from par4_driver.errors import KinematicsError

    config = load_robot_config(default_config_path(ROBOT_FILES[kind]))
    kin = robot_kinematics(config)
    dyn = robot_dynamics(config, kin)
    X, Xd, Xdd, q, qd, qdd = _motion(config, kin, n=3)
    args = [X, Xd, Xdd, q, qd, qdd]
    assert np.isfinite(dyn.torques(*args)).all()
    for k in range(6):
        for bad in (np.nan, np.inf):
            broken = [a.copy() for a in args]
            broken[k][1, 2] = bad
            with pytest.raises(
                KinematicsError, match=f"argument {k}: non-finite value .* sample 1"
            ):
                dyn.torques(*broken)
    with pytest.raises(KinematicsError, match="non-finite"):
        dyn.gravity_torques(X, np.where(np.arange(4) == 2, np.nan, q))
    with pytest.raises(KinematicsError, match="same number of samples"):
        dyn.torques(X, Xd, Xdd, q[:2], qd, qdd)


@pytest.mark.parametrize("kind", sorted(ROBOT_FILES))
def test_the_dynamics_of_every_type_balance_power(kind: str) -> None:
    """Without friction, τ·q̇ = dE/dt along a smooth motion (central differences of the energy
    on a 0.1 ms grid): the torques, the Jacobians and the mass offsets agree."""
    from dataclasses import replace

    config = load_robot_config(default_config_path(ROBOT_FILES[kind]))
    config = replace(config, dynamics=replace(config.dynamics, f_s=0.0, f_v=0.0))
    kin = robot_kinematics(config)
    dyn = robot_dynamics(config, kin)
    t = np.arange(0.0, 0.2, 1e-4)[:, None]
    w = np.array([7.0, 11.0, 13.0, 17.0])
    amp = np.array([0.05, -0.04, 0.01, 0.3])  # [m, m, m, rad] around the home pose
    X = kin.home_pose + amp * np.sin(w * t)
    Xd = amp * w * np.cos(w * t)
    Xdd = -amp * w * w * np.sin(w * t)
    q = kin.joints_from_pose(X)
    qd, qdd = kin.joint_acceleration(X, q, Xd, Xdd)
    power = np.einsum("ni,ni->n", dyn.torques(X, Xd, Xdd, q, qd, qdd), qd)
    E = dyn.energy(X, Xd, q, qd)
    dE = (E[2:] - E[:-2]) / (2e-4)
    scale = np.abs(power).max()
    assert scale > 1.0  # W: a motion that does work
    np.testing.assert_allclose(power[1:-1], dE, atol=2e-4 * scale)
