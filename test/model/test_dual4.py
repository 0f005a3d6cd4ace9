"""Dual4 kinematics (thesis §2.4): reference pose, round trips, derivatives, errors, workspace."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from par4_driver.errors import ConfigError, KinematicsError
from par4_driver.model.config import RobotConfig, default_config_path, load_robot_config
from par4_driver.model.dual4 import (
    Dual4Geometry,
    Dual4Kinematics,
    dual4_config,
    dual4_joint_limits,
    dual4_workspace,
)
from par4_driver.model.kinematics import DgmResult, IgmReport
from par4_driver.model.robot import RobotModel, robot_kinematics
from par4_driver.model.singularity import SingularityMargins
from par4_driver.model.workspace import (
    nominal_workspace_samples,
    random_workspace_poses,
    workspace_map,
)

TWO_PI = 2.0 * math.pi


@pytest.fixture(scope="module")
def config() -> RobotConfig:
    return dual4_config()


@pytest.fixture(scope="module")
def kin(config: RobotConfig) -> Dual4Kinematics:
    return Dual4Kinematics(config)


@pytest.fixture(scope="module")
def poses(config: RobotConfig) -> np.ndarray:
    """Random poses in the nominal workspace (θ in ±4π: many with |θ| > 2π) and its boundary."""
    return np.vstack([random_workspace_poses(config, 3000, 0), nominal_workspace_samples(config)])


def wrap(theta: np.ndarray) -> np.ndarray:
    return np.mod(theta + math.pi, TWO_PI) - math.pi


# ---- reference pose, by hand -------------------------------------------------------------------

# Default geometry: column at (−0.42, 0), L = l = 0.40 (level I), 0.35 (level II), λ = 0.16,
# z_P = (0, 0, −0.15, −0.15), δ_B1C1 = δ_B2C2 = 0.03, δ_B2D = 0.10.
# Pose X = (0.108, 0, −0.256, 0):
#   B_2 = (x, y, z + δ_B2D) = (0.108, 0, −0.156)                                  (2.83)
#   g = z_P1 − δ_B1C1 − (z + δ_B2D + δ_B2C2) = −0.03 − (−0.126) = 0.096
#   α = √(λ² − g²) = √(0.0256 − 0.009216) = 0.128  (a 3-4-5 triangle: λ (0.6, 0.8))  (2.86)
#   B_1 = (x − α cos θ, y − α sin θ, z_P1) = (−0.02, 0, 0)                         (2.89)
# Level I (2.90), planar, P − B_1 = (−0.40, 0): I = 2L (P − B)_y = 0, J = 2L (P − B)_x = −0.32,
#   K = ‖P − B‖² + L² − l² = 0.16, Δ = I² + J² − K² = 0.0768,
#   q = 2 atan((−I ± √Δ)/(K − J)) = 2 atan(±0.27713/0.48) = 2 atan(±1/√3) = ±π/3.
# Level II (2.84)–(2.85), P − B_2 = (−0.528, 0, 0.006): I = 0, J = 2·0.35·(−0.528) = −0.3696,
#   K = 0.528² + 0.006² + 0.35² − 0.35² = 0.27882, Δ = 0.3696² − 0.27882² = 0.0588635676,
#   q = 2 atan(±0.2426181/0.64842) = ±0.716082463747 rad (41.03°).
# Working mode: the odd arm of each level leads counter-clockwise (+), the even one trails (−).
REFERENCE_POSE = (0.108, 0.0, -0.256, 0.0)
REFERENCE_JOINTS = (math.pi / 3, -math.pi / 3, 0.716082463747, -0.716082463747)


def test_reference_pose_by_hand(kin: Dual4Kinematics) -> None:
    X = np.array(REFERENCE_POSE)
    np.testing.assert_allclose(kin.joints_from_pose(X), REFERENCE_JOINTS, atol=1e-12)
    np.testing.assert_allclose(kin.pose_from_joints(np.array(REFERENCE_JOINTS)), X, atol=1e-12)
    pts = kin.linkage_points(X)  # B_1, C_1, C_2, B_2, D
    np.testing.assert_allclose(
        pts,
        [[-0.02, 0, 0], [-0.02, 0, -0.03], [0.108, 0, -0.126], [0.108, 0, -0.156], X[:3]],
        atol=1e-15,
    )
    # the arm tips: P + L (cos q, sin q, 0)
    A = kin.arm_points(np.array(REFERENCE_JOINTS))
    np.testing.assert_allclose(A[0], [-0.42 + 0.2, 0.4 * math.sin(math.pi / 3), 0.0], atol=1e-15)
    assert np.max(kin.closure_residual(X, np.array(REFERENCE_JOINTS))) < 1e-12


def test_working_mode_signs(kin: Dual4Kinematics, poses) -> None:
    """sign J_q[i, i] = BRANCH_i everywhere (the IGM branch), q1 > q2 and q3 > q4."""
    q = kin.joints_from_pose(poses)
    _, Jq = kin.jacobians(poses, q)
    signs = np.sign(np.diagonal(Jq, axis1=1, axis2=2))
    assert np.all(signs == np.array(kin.BRANCH))
    assert np.all(q[:, 0] > q[:, 1])
    assert np.all(q[:, 2] > q[:, 3])


# ---- round trips -------------------------------------------------------------------------------


def test_igm_closes_every_chain_and_the_leg(kin: Dual4Kinematics, poses) -> None:
    q = kin.joints_from_pose(poses)
    assert q.shape == poses.shape
    assert np.max(kin.closure_residual(poses, q)) < 1e-12
    pts = kin.linkage_points(poses)
    leg = np.linalg.norm(pts[:, 2] - pts[:, 1], axis=-1)
    np.testing.assert_allclose(leg, kin.lam, atol=1e-14)
    # θ is the azimuth of C_1 → C_2 (2.88), unwrapped: compare modulo 2π
    az = np.arctan2(pts[:, 2, 1] - pts[:, 1, 1], pts[:, 2, 0] - pts[:, 1, 0])
    np.testing.assert_allclose(wrap(az - poses[:, 3]), 0.0, atol=1e-12)


def test_igm_dgm_round_trip(kin: Dual4Kinematics, poses) -> None:
    assert np.mean(np.abs(poses[:, 3]) > TWO_PI) > 0.4  # many poses beyond a full turn
    q = kin.joints_from_pose(poses)
    X = kin.pose_from_joints(q, poses)  # batch, seeds give the turn count
    assert np.max(np.abs(X - poses)) <= 1e-9
    np.testing.assert_allclose(kin.joints_from_pose(X), q, atol=1e-9)
    cold = kin.pose_from_joints(q)  # no seed: θ in (−π, π] around the workspace's centre 0
    assert np.all(np.abs(cold[:, 3]) <= math.pi)
    assert np.max(np.abs(cold[:, :3] - poses[:, :3])) <= 1e-9
    assert np.max(np.abs(wrap(cold[:, 3] - poses[:, 3]))) <= 1e-9


def test_dgm_igm_round_trip_on_random_joints(kin: Dual4Kinematics, poses) -> None:
    """Joints not built by the IGM: perturbed workspace joints, kept where the DGM assembles."""
    rng = np.random.default_rng(3)
    q0 = kin.joints_from_pose(poses[:2000])
    q = q0 + rng.normal(0.0, 0.05, q0.shape)
    X, ok = kin.assemble(q)
    assert ok.mean() > 0.5  # most nearby joint vectors are configurations
    np.testing.assert_allclose(kin.joints_from_pose(X[ok], check_limits=False), q[ok], atol=1e-9)
    assert np.max(kin.closure_residual(X[ok], q[ok])) < 1e-12
    assert np.all(np.isnan(X[~ok]))


def test_turn_count_comes_from_the_seed(kin: Dual4Kinematics) -> None:
    X = np.array([0.05, -0.08, -0.285, 0.7])
    q = kin.joints_from_pose(X)
    for turns in (-3, -2, -1, 0, 1, 2, 5):
        for off in (-3.0, -0.5, 0.0, 0.5, 3.0):  # anything within ±π of the true angle
            seed = X + np.r_[0.01, -0.02, 0.003, turns * TWO_PI + off]
            res = kin.dgm_one(q, seed)
            np.testing.assert_allclose(res.pose, X + np.r_[0, 0, 0, turns * TWO_PI], atol=1e-12)
    assert kin.dgm_cold(q).pose[3] == pytest.approx(0.7, abs=1e-12)
    assert kin.theta_range == (-math.inf, math.inf)


def test_tracking_a_spinning_tool_unwraps_theta(kin: Dual4Kinematics) -> None:
    """Five turns of the tool along a small circle: each DGM seeded by the last pose."""
    t = np.linspace(0.0, 1.0, 400)
    X = np.column_stack(
        [
            0.1 * np.cos(TWO_PI * t),
            0.1 * np.sin(TWO_PI * t),
            -0.28 + 0.015 * np.sin(4 * math.pi * t),
            -1.0 + 5 * TWO_PI * t,
        ]
    )
    q = kin.joints_from_pose(X)
    assert np.ptp(q, axis=0).max() < math.radians(120)  # the joints do not wind
    pose = kin.dgm_cold(q[0]).pose
    for k in range(1, t.size):
        pose = kin.dgm_one(q[k], pose).pose
        np.testing.assert_allclose(pose, X[k], atol=1e-9)
    assert pose[3] > 30.0


def test_batch_equals_loop_of_singles(kin: Dual4Kinematics, config: RobotConfig) -> None:
    X = random_workspace_poses(config, 60, seed=9)
    q = kin.joints_from_pose(X)
    seeds = X + np.c_[np.zeros((60, 3)), np.linspace(-2.5, 2.5, 60)]
    batch = kin.pose_from_joints(q, seeds)
    cold = kin.pose_from_joints(q)
    Jx, Jq = kin.jacobians(X, q)
    J = kin.jacobian(X, q)
    m = kin.level_margins(X, q)
    rep = kin.igm_report(X)
    for k in range(60):
        np.testing.assert_array_equal(kin.joints_from_pose(X[k]), q[k])
        np.testing.assert_array_equal(rep.q[k], kin.igm_report(X[k]).q[0])
        np.testing.assert_allclose(kin.pose_from_joints(q[k], seeds[k]), batch[k], atol=1e-15)
        np.testing.assert_allclose(kin.dgm_one(q[k], seeds[k]).pose, batch[k], atol=1e-15)
        np.testing.assert_allclose(kin.dgm_cold(q[k]).pose, cold[k], atol=1e-15)
        jx, jq = kin.jacobians(X[k], q[k])
        np.testing.assert_allclose(jx, Jx[k], atol=1e-15)
        np.testing.assert_allclose(jq, Jq[k], atol=1e-15)
        np.testing.assert_allclose(kin.jacobian(X[k], q[k]), J[k], rtol=1e-12, atol=1e-12)
        mk = kin.level_margins(X[k], q[k])
        assert mk.parallel_2 == pytest.approx(m.parallel_2[k], rel=1e-12)
        assert mk.serial_1 == pytest.approx(m.serial_1[k], rel=1e-12)


def test_single_and_batch_shapes(kin: Dual4Kinematics) -> None:
    X = np.array([0.1, 0.05, -0.28, 7.0])
    q = kin.joints_from_pose(X)
    assert q.shape == (4,)
    assert kin.joints_from_pose(X[None]).shape == (1, 4)
    assert kin.pose_from_joints(q).shape == (4,)
    assert kin.pose_from_joints(q[None]).shape == (1, 4)
    assert kin.pose_from_joints(list(q), list(X)).shape == (4,)
    assert kin.jacobian(X, q).shape == (4, 4)
    assert kin.jacobian(np.tile(X, (3, 1)), np.tile(q, (3, 1))).shape == (3, 4, 4)
    assert kin.plate_points(X).shape == (4, 3)
    assert kin.arm_points(np.tile(q, (2, 1))).shape == (2, 4, 3)
    assert kin.linkage_points(X).shape == (5, 3)
    assert isinstance(kin.igm_report(X), IgmReport)
    assert isinstance(kin.dgm_one(q, X), DgmResult)
    Xd, Xdd = kin.pose_acceleration(X, q, np.ones(4), np.ones(4))
    assert Xd.shape == Xdd.shape == (4,)
    assert kin.closure_residual(X, q).shape == ()


def test_model_satisfies_the_robot_model_interface(kin: Dual4Kinematics, config) -> None:
    assert isinstance(kin, RobotModel)
    built = robot_kinematics(config)  # what the driver, state node and planner call
    assert isinstance(built, Dual4Kinematics)
    assert built.geometry == kin.geometry
    X = np.array([0.1, -0.05, -0.28, 9.0])
    np.testing.assert_array_equal(built.joints_from_pose(X), kin.joints_from_pose(X))


def test_stack_margins_and_workspace_map(kin: Dual4Kinematics, config) -> None:
    X = random_workspace_poses(config, 200, 8)
    q = kin.joints_from_pose(X)
    m, lv = kin.singularity_margins(X, q), kin.level_margins(X, q)
    assert isinstance(m, SingularityMargins)
    np.testing.assert_array_equal(m.serial, np.minimum(lv.serial_1, lv.serial_2))
    np.testing.assert_array_equal(m.parallel, lv.parallel)
    np.testing.assert_array_equal(m.internal, 1.0)
    assert np.all(m.condition >= 1.0)
    assert np.all(np.isfinite(m.condition))
    one = kin.singularity_margins(X[0], q[0])
    assert one.condition == pytest.approx(m.condition[0], rel=1e-12)
    wmap = workspace_map(config, theta=7.0, n=21)  # model.workspace, through robot_kinematics
    inside = np.hypot(*np.meshgrid(wmap.x, wmap.y)) <= config.workspace.diameter / 2
    assert wmap.reachable[inside].all()
    assert np.nanmin(wmap.serial[inside]) > 0.2


# ---- velocity and acceleration models ----------------------------------------------------------


def closure(kin: Dual4Kinematics, X: np.ndarray, q: np.ndarray) -> np.ndarray:
    """F_i = (‖A_i − B_i‖² − l_i²)/2 (2.79): J_q = ∂F/∂q, J_x = −∂F/∂X."""
    d = kin.arm_points(q) - kin.plate_points(X)
    return 0.5 * (np.einsum("...c,...c->...", d, d) - kin.l**2)


def test_jx_and_jq_match_finite_differences(kin: Dual4Kinematics, config: RobotConfig) -> None:
    X = random_workspace_poses(config, 30, seed=5)
    q = kin.joints_from_pose(X)
    Jx, Jq = kin.jacobians(X, q)
    eps = 1e-6
    for k in range(30):
        fx = np.column_stack(
            [
                (closure(kin, X[k] + eps * e, q[k]) - closure(kin, X[k] - eps * e, q[k]))
                / (2 * eps)
                for e in np.eye(4)
            ]
        )
        fq = np.column_stack(
            [
                (closure(kin, X[k], q[k] + eps * e) - closure(kin, X[k], q[k] - eps * e))
                / (2 * eps)
                for e in np.eye(4)
            ]
        )
        np.testing.assert_allclose(Jx[k], -fx, atol=1e-9)
        np.testing.assert_allclose(Jq[k], fq, atol=1e-9)
        assert np.count_nonzero(Jq[k] - np.diag(np.diagonal(Jq[k]))) == 0


def test_jacobian_matches_finite_differences_of_dgm(kin: Dual4Kinematics, config) -> None:
    X = random_workspace_poses(config, 30, seed=6)
    q = kin.joints_from_pose(X)
    J = kin.jacobian(X, q)
    eps = 1e-6
    for k in range(30):
        Jfd = np.column_stack(
            [
                (
                    kin.pose_from_joints(q[k] + eps * e, X[k])
                    - kin.pose_from_joints(q[k] - eps * e, X[k])
                )
                / (2 * eps)
                for e in np.eye(4)
            ]
        )
        np.testing.assert_allclose(J[k], Jfd, rtol=1e-6, atol=1e-6)


def test_velocity_models_are_inverse(kin: Dual4Kinematics, config) -> None:
    rng = np.random.default_rng(7)
    X = random_workspace_poses(config, 100, seed=7)
    q = kin.joints_from_pose(X)
    qd = rng.normal(0, 3, (100, 4))
    Xd = kin.pose_velocity(X, q, qd)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", kin.jacobian(X, q), qd), Xd, atol=1e-9)
    np.testing.assert_allclose(kin.joint_velocity(X, q, Xd), qd, atol=1e-9)


def test_acceleration_model_along_a_smooth_path(kin: Dual4Kinematics) -> None:
    """X(t) smooth in the workspace (θ over two turns); q(t) by the IGM; q̇, q̈ by Richardson-
    extrapolated central differences against ``joint_acceleration`` and ``pose_acceleration``."""

    def path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = np.array([3.0, 2.0, 5.0, 4.0])
        a = np.array([0.15, 0.12, 0.018, 2.0])
        b = np.array([0.0, 0.02, -0.28, 3.0])
        tt = np.asarray(t)[:, None]
        return b + a * np.sin(w * tt), a * w * np.cos(w * tt), -a * w * w * np.sin(w * tt)

    t = np.linspace(0.0, 2.0, 25)
    X, Xd, Xdd = path(t)
    q = kin.joints_from_pose(X)

    def diffs(h: float) -> tuple[np.ndarray, np.ndarray]:
        qp, qm = kin.joints_from_pose(path(t + h)[0]), kin.joints_from_pose(path(t - h)[0])
        return (qp - qm) / (2 * h), (qp - 2 * q + qm) / h**2

    (v1, a1), (v2, a2) = diffs(1e-4), diffs(2e-4)
    qd_fd, qdd_fd = (4 * v1 - v2) / 3, (4 * a1 - a2) / 3
    qd, qdd = kin.joint_acceleration(X, q, Xd, Xdd)
    np.testing.assert_allclose(qd, qd_fd, atol=1e-7)
    np.testing.assert_allclose(qdd, qdd_fd, atol=2e-4, rtol=1e-5)
    Xd2, Xdd2 = kin.pose_acceleration(X, q, qd, qdd)
    np.testing.assert_allclose(Xd2, Xd, atol=1e-10)
    np.testing.assert_allclose(Xdd2, Xdd, atol=1e-8)
    qd3, qdd3, Jx, jq = kin.joint_motion(X, q, Xd, Xdd)
    np.testing.assert_allclose(qd3, qd, atol=1e-12)
    np.testing.assert_allclose(qdd3, qdd, atol=1e-12)
    np.testing.assert_allclose(Jx, kin.jacobians(X, q)[0])
    np.testing.assert_allclose(jq, np.diagonal(kin.jacobians(X, q)[1], axis1=1, axis2=2))


def test_jdot_qdot_matches_finite_differences_of_dgm(kin: Dual4Kinematics, config) -> None:
    """Along q(t) = q0 + q̇ t (q̈ = 0), Ẍ = J̇ q̇ equals the second difference of the DGM."""
    rng = np.random.default_rng(11)
    X0 = random_workspace_poses(config, 20, seed=11)
    q0 = kin.joints_from_pose(X0)
    qd = rng.normal(0, 2, (20, 4))

    def second_difference(k: int, h: float) -> np.ndarray:
        xp = kin.pose_from_joints(q0[k] + qd[k] * h, X0[k])
        xm = kin.pose_from_joints(q0[k] - qd[k] * h, X0[k])
        return (xp - 2 * X0[k] + xm) / h**2

    for k in range(20):
        fd = (4 * second_difference(k, 1e-4) - second_difference(k, 2e-4)) / 3
        np.testing.assert_allclose(kin.jdot_qdot(X0[k], q0[k], qd[k]), fd, atol=2e-4, rtol=1e-5)


def test_static_force_map_is_jacobian_transpose(kin: Dual4Kinematics) -> None:
    X = np.array([0.1, -0.12, -0.27, 2.5])
    q = kin.joints_from_pose(X)
    f = np.array([3.0, -2.0, 10.0, 0.5])
    tau = kin.joint_torques_from_wrench(X, q, f)
    dq = np.array([1e-3, -2e-3, 0.5e-3, 1e-3])
    assert tau @ dq == pytest.approx(f @ (kin.jacobian(X, q) @ dq), rel=1e-12)


def test_tool_yaw_is_theta(kin: Dual4Kinematics) -> None:
    assert kin.yaw_gain == 1.0
    assert kin.tool_yaw(7.5) == pytest.approx(7.5)
    assert kin.plate_angle(kin.tool_yaw(-13.0)) == pytest.approx(-13.0)


def test_mass_offsets_derivatives(kin: Dual4Kinematics) -> None:
    th = np.array([-7.0, 0.0, 1.3])
    r, r1, r2 = kin.mass_offsets(th)
    assert r.shape == r1.shape == r2.shape == (3, 2, 3)
    h = 1e-5
    rp, rm = kin.mass_offsets(th + h)[0], kin.mass_offsets(th - h)[0]
    np.testing.assert_allclose(r1, (rp - rm) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(r2, (rp - 2 * r + rm) / h**2, atol=1e-5)
    np.testing.assert_allclose(r[:, 0], [[0.0, 0.0, kin.geometry.delta_b2d]] * 3)


# ---- singularities -----------------------------------------------------------------------------


def test_det_jx_factorises_into_the_level_determinants(kin: Dual4Kinematics, poses) -> None:
    """det J_x = −det_I · det_II: J_x is singular exactly at a level's parallel singularity."""
    X, q = poses[:500], kin.joints_from_pose(poses[:500])
    Jx, _ = kin.jacobians(X, q)
    m = kin.level_margins(X, q)
    l, lam = kin.l, kin.lam
    prod = m.parallel_1 * (l[0] * l[1]) * m.parallel_2 * (l[2] * l[3] * lam)
    np.testing.assert_allclose(np.abs(np.linalg.det(Jx)), prod, rtol=1e-9)


def test_margins_vanish_at_the_singularities(kin: Dual4Kinematics) -> None:
    """Level I stretched toward L_1 + l_1 = 0.8 m from the column: serial_1 and parallel_1 → 0;
    the leg toward vertical (z → h_0 − λ): leg → 0."""
    col = kin.geometry.column_position[0]
    # B_1 at radius r from the column on its x axis, θ = π (B_1 beyond B_2): x = col + r − α
    z = -0.28
    alpha = math.sqrt(kin.lam**2 - (kin.geometry.tool_depth - z) ** 2)
    prev = 1.0
    for r in (0.70, 0.76, 0.79, 0.799, 0.79999):
        X = np.array([col + r - alpha, 0.0, z, math.pi])
        q = kin.joints_from_pose(X, check_limits=False)
        m = kin.level_margins(X, q)
        assert m.serial_1 < prev
        assert m.parallel_1 == pytest.approx(m.serial_1, rel=1e-6)  # L = l: both are sin 2β
        prev = m.serial_1
    assert prev < 0.01
    z_low = kin.geometry.tool_depth - kin.lam
    legs = []
    for dz in (1e-2, 1e-4, 1e-6):
        X = np.array([0.0, 0.0, z_low + dz, 0.3])
        legs.append(kin.level_margins(X, kin.joints_from_pose(X, check_limits=False)).leg)
    assert legs[0] > legs[1] > legs[2]
    assert legs[2] < 5e-3  # α ≈ √(2λ Δz)


def test_workspace_map_away_from_singularities(kin: Dual4Kinematics, config) -> None:
    """The nominal workspace: all of it reachable within limits with every margin >= 0.2.
    The demonstrator's wider annulus around the column (B_2 from 0.05 to 0.75 m all around, every
    θ, the leg's z range down to 5 cm below the horizontal leg): 85 % of it closes, 43 % within
    the ±140° joint limits (the "fraction of a cylinder" of Fig. 2.25), 38 % with every margin
    >= 0.2."""
    X = np.vstack(
        [nominal_workspace_samples(config, n_theta=13), random_workspace_poses(config, 5000, 1)]
    )
    rep = kin.igm_report(X)
    assert rep.ok.all()
    m = kin.level_margins(X, rep.q)
    assert m.overall.min() >= 0.2, m.overall.min()

    rng = np.random.default_rng(2)
    n = 20000
    col = np.array(kin.geometry.column_position)
    r, phi = np.sqrt(rng.uniform(0.05**2, 0.75**2, n)), rng.uniform(-math.pi, math.pi, n)
    h0 = kin.geometry.tool_depth
    W = np.column_stack(
        [
            col[0] + r * np.cos(phi),
            col[1] + r * np.sin(phi),
            rng.uniform(h0 - kin.lam, h0 - 0.05, n),
            rng.uniform(-math.pi, math.pi, n),
        ]
    )
    rep = kin.igm_report(W)
    ok = rep.ok
    margins = kin.level_margins(W[ok], rep.q[ok]).overall
    closes, within = rep.reachable.all(axis=1).mean(), ok.mean()
    good = np.count_nonzero(margins >= 0.2) / n
    assert closes == pytest.approx(0.85, abs=0.01)
    assert within == pytest.approx(0.43, abs=0.01)
    assert good == pytest.approx(0.38, abs=0.01)


# ---- Adept cycle -------------------------------------------------------------------------------


@pytest.mark.parametrize("heading_deg", [0, 45, 90, 135, 180, 225, 270, 315])
def test_adept_cycle_fits_the_default_workspace(kin: Dual4Kinematics, heading_deg) -> None:
    """305 mm across and 25 mm up, centred, in every direction, at several tool angles (also
    beyond a turn): the corners lie in the workspace; the whole path is reachable within the
    joint limits, away from singularities."""
    ws = kin.config.workspace
    u = np.array([math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))])
    z0 = ws.z_min + 0.005
    p0, p1 = -0.1525 * u, 0.1525 * u
    s = np.linspace(0.0, 1.0, 21)[:, None]
    up0 = np.column_stack([np.tile(p0, (21, 1)), z0 + 0.025 * s])
    across = np.column_stack([p0 + (p1 - p0) * s, np.full(21, z0 + 0.025)])
    down1 = np.column_stack([np.tile(p1, (21, 1)), z0 + 0.025 * (1 - s)])
    path = np.vstack([up0, across, down1])
    corners = np.array([[*p0, z0], [*p0, z0 + 0.025], [*p1, z0 + 0.025], [*p1, z0]])
    assert np.all(np.hypot(corners[:, 0], corners[:, 1]) <= ws.diameter / 2)
    assert np.all((corners[:, 2] >= ws.z_min) & (corners[:, 2] <= ws.z_max))
    for theta in (-3 * math.pi, -1.0, 0.0, 0.5 * math.pi, 2.0, math.pi, 2 * math.pi + 0.5):
        X = np.column_stack([path, np.full(len(path), theta)])
        q = kin.joints_from_pose(X)  # raises if a pose is unreachable or outside the limits
        assert kin.level_margins(X, q).overall.min() > 0.2
        np.testing.assert_allclose(kin.pose_from_joints(q, X), X, atol=1e-9)


def test_default_limits_and_workspace() -> None:
    lim, ws = dual4_joint_limits(), dual4_workspace()
    assert lim.position_min == pytest.approx(math.radians(-140))
    assert lim.position_max == pytest.approx(math.radians(140))
    assert ws.diameter >= 0.305
    assert ws.z_max - ws.z_min >= 0.025
    assert ws.theta_max - ws.theta_min > 2 * TWO_PI


def test_nominal_workspace_needs_the_joint_range_claimed(kin: Dual4Kinematics, config) -> None:
    q = kin.joints_from_pose(nominal_workspace_samples(config, n_theta=25))
    assert math.degrees(np.max(np.abs(q))) < 125.0  # ±140° leaves 15° of margin


# ---- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        ([0.0, 0.0, float("nan"), 0.0], "non-finite"),
        ([0.0, 0.0, -0.28], r"expected shape \(4,\) or \(n, 4\), got \(3,\)"),
        ([[0.0, 0.0, -0.28, 0.0, 1.0]], r"got \(1, 5\)"),
        ([0.0, 0.0, -0.40, 0.0], r"the leg C1C2 .* cannot span the gap g = 0\.2400 m"),
        ([0.0, 0.0, 0.05, 0.0], r"the leg C1C2 .* cannot span"),
        # B_2 0.68 m from the column, B_1 beyond it at 0.805 m > L_1 + l_1 = 0.8 m
        ([0.26, 0.0, -0.26, math.pi], r"chain 1 \(level I\) cannot close: B_1 is out of reach"),
        # B_2 0.72 m from the column, beyond L_3 + l_3 = 0.7 m; B_1 within reach
        ([0.30, 0.0, -0.28, 0.0], r"chain 3 \(level II\) cannot close: B_2 is out of reach"),
    ],
)
def test_igm_rejects_bad_input(kin: Dual4Kinematics, pose, match) -> None:
    with pytest.raises(KinematicsError, match=match):
        kin.joints_from_pose(np.array(pose))


def test_igm_report_per_chain_and_limits(kin: Dual4Kinematics, config) -> None:
    X = np.array([[0.0, 0.0, -0.28, 0.0], [0.26, 0.0, -0.26, math.pi], [0.30, 0.0, -0.28, 0.0]])
    rep = kin.igm_report(X)
    assert rep.ok.tolist() == [True, False, False]
    assert rep.reachable[1].tolist() == [False, False, True, True]  # level I only
    assert rep.reachable[2].tolist() == [True, True, False, False]  # level II only
    assert np.isnan(rep.q[1, :2]).all()
    assert np.isfinite(rep.q[1, 2:]).all()
    assert np.all(rep.discriminant[0] > 0)
    assert np.all(rep.discriminant[1, :2] < 0)
    with pytest.raises(KinematicsError, match=r"sample 1\) is unreachable: chain 1"):
        kin.joints_from_pose(X)
    limits = replace(dual4_joint_limits(), position_max=1.2)
    tight = Dual4Kinematics(replace(config, joint_limits=limits))
    inner = np.array(REFERENCE_POSE) - [0.12, 0.0, 0.0, 0.0]  # B_1 0.28 m from the column
    with pytest.raises(KinematicsError, match=r"needs joint_1 = 69\.51\d+ deg, outside the lim"):
        tight.joints_from_pose(inner)
    q = tight.joints_from_pose(inner, check_limits=False)
    np.testing.assert_array_equal(q, kin.joints_from_pose(inner))


def test_the_other_assembly_is_refused(kin: Dual4Kinematics, config) -> None:
    """For the same joints, B_2 mirrored across the plane (A_3, A_4, B_1') is the closure's other
    solution (2.97). The IGM refuses it (beyond level II's parallel singularity), the DGM never
    returns it, and the thesis's rule (2.98), "the lower one", would pick it at a few poses."""
    X = random_workspace_poses(config, 5000, 3)
    q = kin.joints_from_pose(X)
    A, pts = kin.arm_points(q), kin.linkage_points(X)
    B1, B2 = pts[:, 0], pts[:, 3]
    B1s = B1 - [0.0, 0.0, kin.geometry.delta_b1c1 + kin.geometry.delta_b2c2]  # sphere S_II
    n = np.cross(A[:, 3] - A[:, 2], B1s - A[:, 2])
    n /= np.linalg.norm(n, axis=1)[:, None]
    B2m = B2 - 2 * np.einsum("nc,nc->n", B2 - A[:, 2], n)[:, None] * n
    theta = X[:, 3] + wrap(np.arctan2(B2m[:, 1] - B1[:, 1], B2m[:, 0] - B1[:, 0]) - X[:, 3])
    Xm = np.column_stack([B2m[:, :2], B2m[:, 2] - kin.geometry.delta_b2d, theta])
    assert np.max(kin.closure_residual(Xm, q)) < 1e-12  # the same joints close it
    np.testing.assert_allclose(np.linalg.norm(B2m - B1s, axis=1), kin.lam, atol=1e-12)
    rep = kin.igm_report(Xm)
    assert not rep.reachable[:, 2:].any()
    assert rep.reachable[:, :2].all()
    with pytest.raises(KinematicsError, match=r"level II would be in another assembly, beyond"):
        kin.joints_from_pose(Xm[0])
    np.testing.assert_allclose(kin.pose_from_joints(q, X), X, atol=1e-9)
    lower = Xm[:, 2] < X[:, 2]
    assert 0 < np.count_nonzero(lower) < 50, np.count_nonzero(lower)


@pytest.mark.parametrize(
    ("joints", "match"),
    [
        ([0.5, 0.5, 0.6, -0.6], "level I does not close"),  # arms 1, 2 on top of each other
        ([1.0, -1.0, 1.9, -1.9], "level II and the leg do not close"),  # A_3 A_4 0.66 apart
        ([1.0, -1.0, 2.4, 1.6], "level II and the leg do not close"),  # B_2's circle far away
        ([-1.0, 1.0, 0.7, -0.7], "level I is not in the working mode"),  # arms 1, 2 swapped
        ([1.0, -1.0, -0.7, 0.7], "level II is not in the working mode"),  # arms 3, 4 swapped
    ],
)
def test_dgm_says_which_level_and_why(kin: Dual4Kinematics, joints, match) -> None:
    q = np.array(joints)
    with pytest.raises(KinematicsError, match=match):
        kin.pose_from_joints(q)
    with pytest.raises(KinematicsError, match=match):
        kin.dgm_one(q, kin.home_pose)
    with pytest.raises(KinematicsError, match=match):
        kin.pose_from_joints(np.vstack([kin.joints_from_pose(kin.home_pose), q]))
    X, ok = kin.assemble(np.vstack([q, kin.joints_from_pose(kin.home_pose)]))
    assert ok.tolist() == [False, True]
    assert np.isnan(X[0]).all()


def test_dgm_rejects_bad_input(kin: Dual4Kinematics) -> None:
    q = kin.joints_from_pose(kin.home_pose)
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.pose_from_joints(np.array([0.1, np.nan, 0.1, 0.1]))
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.pose_from_joints(np.vstack([q, [0.1, np.inf, 0.1, 0.1]]))
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.dgm_one([0.1, np.nan, 0.1, 0.1], kin.home_pose)
    with pytest.raises(KinematicsError, match=r"seed \[0.0, 0.0, 0.0, nan\]: non-finite"):
        kin.pose_from_joints(q, np.array([0.0, 0.0, 0.0, np.nan]))
    with pytest.raises(KinematicsError, match=r"seed .*: non-finite"):
        kin.dgm_one(q, [0.0, 0.0, 0.0, np.inf])
    with pytest.raises(
        KinematicsError, match=r"seed: non-finite value nan at sample 1, component 3"
    ):
        kin.pose_from_joints(np.vstack([q, q]), np.array([[0, 0, 0, 0], [0, 0, 0, np.nan]]))
    # only the seed's θ is read (the DGM does not iterate from it), but a corrupt seed is
    # refused in full, as by the Par4's and the Héli4's DGM: it is a caller's bug
    np.testing.assert_array_equal(
        kin.pose_from_joints(q, [9.0, 5.0, -1.0, 0.0]), kin.pose_from_joints(q)
    )
    for bad in ([np.nan, 0.0, 0.0, 0.0], [0.0, np.inf, 0.0, 0.0], [0.0, 0.0, -np.inf, 0.0]):
        with pytest.raises(KinematicsError, match=r"seed .*: non-finite value"):
            kin.pose_from_joints(q, np.array(bad))
        with pytest.raises(KinematicsError, match=r"seed .*: non-finite value"):
            kin.dgm_one(q, bad)
    with pytest.raises(
        KinematicsError, match=r"seed: non-finite value nan at sample 0, component 0"
    ):
        kin.pose_from_joints(np.vstack([q, q]), np.array([[np.nan, 0, 0, 0], [0, 0, 0, 0]]))
    with pytest.raises(KinematicsError, match="expected shape"):
        kin.pose_from_joints(np.zeros(3))
    with pytest.raises(KinematicsError, match=r"seed: expected 4 values"):
        kin.pose_from_joints(q, np.zeros(3))
    with pytest.raises(KinematicsError, match=r"joints: expected 4 values"):
        kin.dgm_one(np.zeros(5), kin.home_pose)
    for bad in (q + np.r_[TWO_PI, 0, 0, 0], np.r_[1e6, q[1:]], q - TWO_PI):
        with pytest.raises(KinematicsError, match="outside its mechanical range"):
            kin.dgm_one(bad, kin.home_pose)
        with pytest.raises(KinematicsError, match="outside its mechanical range"):
            kin.dgm_cold(bad)
        with pytest.raises(KinematicsError, match="mechanical range"):
            kin.pose_from_joints(np.vstack([q, bad]))
    _, ok = kin.assemble(np.array([[np.nan, 0, 0, 0], q]))
    assert ok.tolist() == [False, True]
    with pytest.raises(KinematicsError, match="joint_margin"):
        Dual4Kinematics(kin.config, joint_margin=-0.1)
    with pytest.raises(KinematicsError, match="differ"):
        kin.jacobians(np.zeros((2, 4)), np.zeros((3, 4)))


# ---- geometry and configuration ----------------------------------------------------------------


def test_geometry_from_dict_and_validation() -> None:
    g = Dual4Geometry.from_dict({"leg_length": 0.2, "arm_lengths": [0.4, 0.4, 0.3, 0.3]})
    assert g.leg_length == 0.2
    assert g.arm_lengths == (0.4, 0.4, 0.3, 0.3)
    assert Dual4Geometry.from_dict(dict(dual4_config().model_parameters)) == Dual4Geometry()
    with pytest.raises(ConfigError, match=r"unknown key 'dual4.leg_lenght' \(allowed here: .*"):
        Dual4Geometry.from_dict({"leg_lenght": 0.2})
    with pytest.raises(ConfigError, match="allowed here: arm_lengths, column_position"):
        Dual4Geometry.from_dict({"plate": 1})
    cases = [
        ({"leg_length": -0.1}, r"dual4.leg_length = -0.1: must be a finite number > 0"),
        ({"leg_length": "long"}, r"dual4.leg_length = 'long': must be a number"),
        ({"delta_b2d": float("nan")}, r"dual4.delta_b2d = nan"),
        ({"arm_lengths": (0.4, 0.4, 0.3)}, r"dual4.arm_lengths = \(0.4, 0.4, 0.3\): must be 4"),
        ({"forearm_lengths": (0.4, 0.4, 0.0, 0.3)}, r"dual4.forearm_lengths .* > 0"),
        ({"motor_heights": (0, 0, "x", 0)}, r"dual4.motor_heights"),
        ({"column_position": (0.1,)}, r"dual4.column_position = \(0.1,\): must be 2 finite"),
        # a string's characters passed for digits, quoted numbers for numbers, huge values
        # overflowed (a hostile-input campaign)
        ({"motor_heights": "0000"}, r"dual4.motor_heights = '0000': must be 4 finite"),
        ({"column_position": "00"}, r"dual4.column_position = '00': must be 2 finite"),
        ({"arm_lengths": ["0.4", "0.4", "0.35", "0.35"]}, r"dual4.arm_lengths = .*must be 4"),
        ({"leg_length": 10**400}, r"dual4.leg_length = 1000.*too large"),
        ({"leg_length": 1e300}, r"dual4.leg_length = 1e\+300: beyond"),
        ({"arm_lengths": (0.4, 0.4, 0.35, 1e300)}, r"dual4.arm_lengths = 1e\+300: beyond"),
        (
            {"arm_lengths": (0.1, 0.9, 0.35, 0.35), "forearm_lengths": (0.1, 0.1, 0.35, 0.35)},
            r"level I arms/forearms",
        ),
    ]
    for kwargs, match in cases:
        with pytest.raises(ConfigError, match=match):
            Dual4Geometry.from_dict(kwargs)
    with pytest.raises(ConfigError, match="must be a mapping"):
        Dual4Geometry.from_dict([("leg_length", 0.2)])  # type: ignore[arg-type]


def test_a_workspace_out_of_reach_is_named_in_the_dual4s_terms(tmp_path) -> None:
    """Not the Par4's geometry.forearm_length, which a Dual4 file does not have."""
    import yaml

    data = yaml.safe_load(default_config_path("dual4.yaml").read_text())
    data["workspace"]["diameter"] = 0.9
    path = tmp_path / "wide.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_robot_config(path)
    assert "dual4: the legs and arms do not reach the nominal workspace" in str(err.value)
    assert "forearm_length" not in str(err.value)
    assert "workspace diameter 0.9 m" in str(err.value)


def test_a_par4_config_is_refused_with_a_hint() -> None:
    with pytest.raises(ConfigError, match=r"not reachable by this Dual4 .*dual4_config"):
        Dual4Kinematics(load_robot_config())


def test_geometry_variants_keep_the_round_trip() -> None:
    """Unequal lengths, stacked level-II motors at different heights, another column place."""
    g = Dual4Geometry(
        arm_lengths=(0.38, 0.42, 0.33, 0.36),
        forearm_lengths=(0.41, 0.39, 0.36, 0.34),
        motor_heights=(0.0, 0.02, -0.15, -0.17),
        leg_length=0.17,
        column_position=(-0.45, 0.05),
    )
    cfg = dual4_config(geometry=g)
    ws = cfg.workspace
    kin = Dual4Kinematics(replace(cfg, workspace=replace(ws, z_min=-0.30, z_max=-0.27)), g)
    X = random_workspace_poses(kin.config, 1000, 4)
    rep = kin.igm_report(X)
    assert rep.ok.all()
    q = rep.q[rep.ok]
    np.testing.assert_allclose(kin.pose_from_joints(q, X[rep.ok]), X[rep.ok], atol=1e-9)
    np.testing.assert_allclose(kin.closure_residual(X[rep.ok], q), 0.0, atol=1e-12)


def test_swapped_or_folded_joints_are_refused_not_folded_onto_the_column() -> None:
    """The peer check (test/peers/ISSUE13_CHECK.md, D1/D2): with arms as long as their forearms
    the folded five-bar (B on the column) closes the chains of joints in the other working mode,
    with the elbow sign 0 up to rounding; the DGM returned that pose without error. Now refused."""
    from par4_driver.errors import KinematicsError
    from par4_driver.model.dual4 import Dual4Kinematics, dual4_config

    kin = Dual4Kinematics(dual4_config())
    q = kin.joints_from_pose(np.array([0.0, 0.0, -0.28, 0.0]))
    for bad in (q[[1, 0, 2, 3]], np.array([1.4046738520838655, -1.4046738520838655, -0.3, 1.2])):
        with pytest.raises(KinematicsError, match="working mode"):
            kin.pose_from_joints(bad)
        with pytest.raises(KinematicsError, match="working mode"):
            kin.pose_from_joints(np.vstack([q, bad]))
        _, ok = kin.assemble(np.vstack([q, bad]))
        assert ok.tolist() == [True, False]
