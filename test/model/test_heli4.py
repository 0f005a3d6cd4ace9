"""Héli4 model (thesis §2.3): reference values, round trips, derivatives, assembly modes, the
screw's reversibility (2.51), internal singularities (2.58), workspace, bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from par4_driver.errors import ConfigError, KinematicsError
from par4_driver.model.config import JointLimits, RobotConfig, Workspace
from par4_driver.model.heli4 import (
    Heli4Geometry,
    Heli4Kinematics,
    ThreadHand,
    heli4_workspace,
    heli4_workspace_map,
)
from par4_driver.model.workspace import nominal_workspace_samples, random_workspace_poses

# The cylinder heli4_workspace gives the default robot (test_default_workspace checks it).
HELI4_WORKSPACE = Workspace(1.0, -0.925, -0.575, -math.pi, math.pi)


@pytest.fixture(scope="module")
def cfg(default_config: RobotConfig) -> RobotConfig:
    """The default robot (Par4 arms, config/par4.yaml) with the Héli4's workspace."""
    return replace(default_config, workspace=HELI4_WORKSPACE)


@pytest.fixture(scope="module")
def kin(cfg: RobotConfig) -> Heli4Kinematics:
    return Heli4Kinematics(cfg)


@pytest.fixture(scope="module")
def poses(cfg: RobotConfig) -> np.ndarray:
    """Random interior poses plus the boundary grid of the workspace (five tool angles)."""
    return np.vstack(
        [random_workspace_poses(cfg, 2000, seed=0), nominal_workspace_samples(cfg, n_theta=5)]
    )


# ---- geometry and screw -------------------------------------------------------------------------


def test_geometry_defaults_and_lead() -> None:
    g = Heli4Geometry()
    assert g.pitch == 0.05  # §2.3.4
    assert g.chains_b == (1, 3)  # (2.59)
    assert g.lead == pytest.approx(-0.05 / (2 * math.pi))  # right-hand: +θ draws the nut down
    assert Heli4Geometry(thread="left").lead == pytest.approx(0.05 / (2 * math.pi))
    assert Heli4Geometry(thread="left").thread is ThreadHand.LEFT
    assert g.plate_gap(0.0) == pytest.approx(0.045)
    assert g.plate_gap(math.pi) == pytest.approx(0.045 - 0.025)  # half a pitch per π
    sym = Heli4Geometry(plate="symmetric", gap=0.08)
    assert sym.kappa == (-1.0, 1.0)
    assert sym.plate_gap(math.pi) == pytest.approx(0.08 - 0.05)  # two screws: twice the travel
    assert Heli4Geometry(chains_b=(3, 1)).chains_b == (1, 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pitch": -0.05}, r"heli4.pitch = -0.05: must be a finite number > 0"),
        ({"pitch": float("nan")}, r"heli4.pitch = nan"),
        ({"radius_a": 0.0}, r"heli4.radius_a = 0.0"),
        ({"gap": -0.01}, r"heli4.gap = -0.01: must be a finite number > 0"),
        ({"friction": -0.1}, r"heli4.friction = -0.1"),
        ({"thread_angle": 2.0}, r"heli4.thread_angle = 2.0: must be in \[0, pi/2\)"),
        ({"thread": "middle"}, r"heli4.thread = 'middle': must be one of 'right', 'left'"),
        ({"plate": "round"}, r"heli4.plate = 'round'"),
        ({"chains_b": (1, 2)}, r"heli4.chains_b = \(1, 2\): must be \(1, 3\) or \(2, 4\)"),
    ],
)
def test_geometry_rejects_bad_values(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Heli4Geometry(**kwargs)


def test_geometry_from_dict() -> None:
    g = Heli4Geometry.from_dict(
        {"pitch": 0.06, "thread": "left", "chains_b": [2, 4], "thread_angle_deg": 14.5}
    )
    assert (g.pitch, g.thread, g.chains_b) == (0.06, ThreadHand.LEFT, (2, 4))
    assert g.thread_angle == pytest.approx(math.radians(14.5))
    assert Heli4Geometry.from_dict({}) == Heli4Geometry()
    # too large for a float, or for the models' squares (a bare OverflowError before)
    with pytest.raises(ConfigError, match=r"heli4.pitch = 1000.*too large for a float"):
        Heli4Geometry.from_dict({"pitch": 10**400})
    with pytest.raises(ConfigError, match=r"heli4.gap = 1e\+300: beyond 1e\+09"):
        Heli4Geometry.from_dict({"gap": 1e300})
    with pytest.raises(ConfigError, match=r"unknown key 'heli4.pich' \(allowed here: chains_b, "):
        Heli4Geometry.from_dict({"pich": 0.05})
    with pytest.raises(ConfigError, match=r"heli4.gap = 'wide': must be a number"):
        Heli4Geometry.from_dict({"gap": "wide"})
    with pytest.raises(ConfigError, match=r"heli4.chains_b = \[1\]: must be two chain numbers"):
        Heli4Geometry.from_dict({"chains_b": [1]})


def test_screw_reversibility_2_51() -> None:
    """(2.46)–(2.51): the demonstrator's screw (p = 50 mm on a 10 mm screw) is reversible; a
    fine-pitch screw of the same size is not, and the check says with which numbers."""
    g = Heli4Geometry()
    assert math.tan(g.helix_angle) == pytest.approx(0.05 / (2 * math.pi * 0.0045))  # (2.46)
    assert math.tan(g.friction_angle) == pytest.approx(0.25 / math.cos(math.radians(15)))
    assert math.degrees(g.helix_angle) == pytest.approx(60.5, abs=0.1)
    assert g.reversible
    assert g.reverse_efficiency == pytest.approx(
        math.tan(1.0563 - 0.2533) / math.tan(1.0563), abs=1e-3
    )
    g.check_reversible()  # no error
    fine = Heli4Geometry(pitch=0.005, friction=0.3)
    assert not fine.reversible
    assert fine.reverse_efficiency < 0
    with pytest.raises(ConfigError, match=r"not reversible \(2.51\): pitch = 0.005 m") as err:
        fine.check_reversible()
    msg = str(err.value)
    assert "screw_mean_radius = 0.0045 m" in msg
    assert "friction = 0.3" in msg
    assert "tan α = p/(2π r_m) = 0.1768" in msg
    assert "tan γ = f/cos β = 0.3106" in msg
    with pytest.raises(ConfigError, match="not reversible"):
        Heli4Geometry.from_dict({"pitch": 0.005, "friction": 0.3})
    Heli4Geometry.from_dict({"pitch": 0.005, "friction": 0.3}, check_reversible=False)
    # the boundary: tan α = tan γ exactly is not reversible (2.51 is strict)
    edge = Heli4Geometry(friction=0.05 / (2 * math.pi * 0.0045) * math.cos(math.radians(15)))
    assert edge.helix_angle == pytest.approx(edge.friction_angle)


# ---- reference values ---------------------------------------------------------------------------


def test_reference_pose_by_hand(cfg: RobotConfig) -> None:
    """X = (0, 0, −0.75, π/2), default robot (R = 0.275, L = 0.375, l = 0.825 m; ρ = 0.05,
    H = 0.03, h_0 = 0.045 m, right-hand pitch 50 mm: λ = −0.05/(2π) m/rad).

    With x = y = 0 every chain is planar in its own (u_i, e_z) plane: B_i = ρ u_i + z_B e_z with
    (2.59) z_B = z + H = −0.72 on half-plate A (chains 2, 4) and z_B = z + H + h_0 + λθ
    = −0.72 + 0.045 − 0.0125 = −0.6875 on B (chains 1, 3). d = P_i − B_i = (R − ρ) u_i − z_B e_z,
    so (2.40) I = −2L d_z = 2L z_B, J = 2L (R − ρ) = 0.16875, K = (R − ρ)² + z_B² + L² − l²:
      A: I = −0.54,     K = 0.050625 + 0.5184   + 0.140625 − 0.680625 =  0.029025
      B: I = −0.515625, K = 0.050625 + 0.47265625 + 0.140625 − 0.680625 = −0.01671875
    Δ = I² + J² − K² (2.63): A 0.319234111875, B 0.2940661865234375;
    q = 2 atan((K + J)/(√Δ − I)) (the elbow-out root of (2.41)):
      A: 2 atan(0.197775/1.105008...) = 0.35421069918 rad (20.2948°)
      B: 2 atan(0.15203125/1.057902...) = 0.28546534168 rad (16.3560°)
    """
    kin = Heli4Kinematics(cfg)
    X = np.array([0.0, 0.0, -0.75, math.pi / 2])
    qA, qB = 0.3542106991822587, 0.2854653416811457
    np.testing.assert_allclose(kin.joints_from_pose(X), [qB, qA, qB, qA], atol=1e-12)
    np.testing.assert_allclose(kin.pose_from_joints(np.array([qB, qA, qB, qA])), X, atol=1e-12)
    B = kin.plate_points(X)
    np.testing.assert_allclose(B[:, 2], [-0.6875, -0.72, -0.6875, -0.72], atol=1e-15)
    np.testing.assert_allclose(np.hypot(B[:, 0], B[:, 1]), 0.05, atol=1e-15)
    # the thesis's (2.65) divides by the height difference of the arm tips of one half-plate:
    # here it is exactly 0 for both half-plates, and the closed form has no trouble with it
    A = kin.arm_points([qB, qA, qB, qA])
    assert A[0, 2] == A[2, 2]
    assert A[1, 2] == A[3, 2]


# ---- IGM / DGM ---------------------------------------------------------------------------------


def test_round_trips_and_closure(kin: Heli4Kinematics, poses: np.ndarray) -> None:
    q = kin.joints_from_pose(poses)
    assert q.shape == poses.shape
    assert np.max(kin.closure_residual(poses, q)) < 1e-12
    X = kin.pose_from_joints(q)  # DGM ∘ IGM
    assert np.max(np.abs(X - poses)) <= 1e-9
    assert np.max(kin.closure_residual(X, q)) <= kin.dgm_tolerance  # all four chains
    assert np.max(np.abs(kin.joints_from_pose(X) - q)) <= 1e-9  # IGM ∘ DGM
    # and the other way round, from joints drawn around the workspace's joint values
    rng = np.random.default_rng(2)
    # (1 mrad of joint moves a half-plate ~0.4 mm, i.e. the tool by ~0.05 rad: keep it small)
    inner = np.flatnonzero(np.abs(poses[:, 3]) < 2.5)
    q2 = q[rng.choice(inner, 300)] + rng.uniform(-0.003, 0.003, (300, 4))
    X2, ok = kin.assemble(q2)
    assert ok.all()
    np.testing.assert_allclose(kin.joints_from_pose(X2[ok], check_limits=False), q2[ok], atol=1e-9)


def test_batch_equals_loop_of_singles(kin: Heli4Kinematics, poses: np.ndarray) -> None:
    X = poses[::7]
    q = kin.joints_from_pose(X)
    batch = kin.pose_from_joints(q)
    singles = np.array([kin.pose_from_joints(qk) for qk in q])
    results = [kin.dgm_one(qk, Xk) for qk, Xk in zip(q, X, strict=True)]
    np.testing.assert_allclose(batch, singles, atol=1e-12)
    np.testing.assert_allclose(np.array([r.pose for r in results]), singles, atol=0)
    assert max(r.residual for r in results) <= kin.dgm_tolerance
    assert max(r.iterations for r in results) <= 6
    np.testing.assert_allclose(kin.dgm_cold(q[0]).pose, singles[0], atol=0)
    q1 = kin.joints_from_pose(X[:1])
    assert kin.pose_from_joints(q1).shape == (1, 4)
    assert kin.pose_from_joints(q[0], seed=X[0]).shape == (4,)
    assert kin.jacobian(X, q).shape == (X.shape[0], 4, 4)
    assert kin.jacobian(X[0], q[0]).shape == (4, 4)
    assert kin.plate_points(X[0]).shape == (4, 3)
    assert kin.arm_points(q).shape == (len(q), 4, 3)


def test_companion_matrix_path_agrees(
    kin: Heli4Kinematics, poses: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without the decoupled estimate every sample takes the fallback (all four roots from the
    companion matrix, the smallest real one): same poses."""
    X = poses[::5]
    q = kin.joints_from_pose(X)
    monkeypatch.setattr(
        Heli4Kinematics, "_guess", staticmethod(lambda T: np.full_like(T.ra, np.nan))
    )
    np.testing.assert_allclose(kin.pose_from_joints(q), X, atol=1e-9)
    monkeypatch.setattr(kin, "_dgm_fast", lambda qs: 3)  # single → fallback
    np.testing.assert_allclose(kin.dgm_one(q[3], X[3]).pose, X[3], atol=1e-9)


def test_quartic_roots_and_assembly_modes(kin: Heli4Kinematics, poses: np.ndarray) -> None:
    """The DGM's mode is the one the IGM started from: the smallest real root of the quartic,
    both half-plates low; the other modes turn the screw by tens of radians or lift a
    half-plate above its arm tips. np.roots on ``quartic`` finds the same roots."""
    X = poses[::11]
    q = kin.joints_from_pose(X)
    modes, real = kin.assembly_modes(q)
    assert real[:, 0].all()
    np.testing.assert_allclose(modes[:, 0], X, atol=1e-9)
    for k in range(1, 4):  # every other mode lifts a half-plate's forearms above its arms
        sel = real[:, k]
        up = kin.plate_points(modes[sel, k])[..., 2] > kin.arm_points(q[sel])[..., 2]
        assert np.all(np.any(up, axis=1))
    coeffs = kin.quartic(q)
    for k in range(0, len(q), 25):
        roots = np.roots(coeffs[k, ::-1])
        w_real = np.sort(roots[np.abs(roots.imag) < 1e-6].real)
        # w = v_A + v_B of the chosen pose: heights of the half-plates below their circles
        assert w_real[0] < -0.8
        assert w_real.size >= 2
        assert w_real[1] - w_real[0] > 0.5
        np.testing.assert_allclose(np.abs(np.polyval(coeffs[k, ::-1], w_real[0])), 0, atol=1e-12)


def test_lowest_z_does_not_pick_the_mode(kin: Heli4Kinematics) -> None:
    """The thesis keeps "the lowest z" (after (2.76)). The mode with half-plate B turned up has
    the same z at a symmetric pose and a lower z elsewhere, so z does not decide; and at the
    symmetric pose all four modes share x, y: (2.70)'s quartic in x has a quadruple root."""
    home = np.array([0.0, 0.0, -0.75, 0.0])
    modes, real = kin.assembly_modes(kin.joints_from_pose(home))
    assert real.all()
    np.testing.assert_allclose(modes[:, :2], 0.0, atol=1e-12)  # four modes, one (x, y)
    assert abs(modes[1, 2] - modes[0, 2]) < 1e-9 or abs(modes[2, 2] - modes[0, 2]) < 1e-9
    X = np.array([0.2, -0.1, -0.7, 0.3])
    modes, real = kin.assembly_modes(kin.joints_from_pose(X))
    np.testing.assert_allclose(modes[0], X, atol=1e-12)
    z_other = modes[1:][real[1:], 2]
    assert np.min(z_other) < X[2]  # "lowest z" would take a mode with θ ~ 100+ rad


def test_theta_is_not_wrapped(kin: Heli4Kinematics) -> None:
    """The screw's angle is physical: θ beyond π (within theta_margin) comes back as is."""
    X = np.array([0.05, 0.1, -0.7, math.pi + 0.3])
    q = kin.joints_from_pose(X)
    np.testing.assert_allclose(kin.pose_from_joints(q), X, atol=1e-12)
    X2 = X - np.r_[0, 0, 0, 2 * math.pi]  # the same tool yaw one turn back: other joints
    assert np.max(np.abs(kin.joints_from_pose(X2) - q)) > 0.05
    assert kin.tool_yaw(X[3]) == pytest.approx(X[3])
    assert kin.yaw_gain == 1.0
    assert kin.plate_angle(1.25) == pytest.approx(1.25)


# ---- velocity and acceleration models -----------------------------------------------------------


def _closure(kin: Heli4Kinematics, X: np.ndarray, q: np.ndarray) -> np.ndarray:
    d = kin.arm_points(q) - kin.plate_points(X)
    return np.einsum("ic,ic->i", d, d) - kin.l**2


def test_jacobians_match_finite_differences(kin: Heli4Kinematics, cfg: RobotConfig) -> None:
    """J_x Ẋ = J_q q̇ is the derivative of F = ‖A − B‖² − l² = 0: ∂F/∂X = −2 J_x and
    ∂F/∂q = 2 J_q; J = J_x⁻¹ J_q is the derivative of the DGM, J⁻¹ that of the IGM."""
    X = random_workspace_poses(cfg, 25, seed=5)
    q = kin.joints_from_pose(X)
    Jx, Jq = kin.jacobians(X, q)
    J = kin.jacobian(X, q)
    assert np.all(Jq[:, ~np.eye(4, dtype=bool)] == 0)
    eps = 1e-6
    for k in range(X.shape[0]):
        E = np.eye(4) * eps
        dFdX = np.column_stack(
            [
                (_closure(kin, X[k] + e, q[k]) - _closure(kin, X[k] - e, q[k])) / (2 * eps)
                for e in E
            ]
        )
        dFdq = np.column_stack(
            [
                (_closure(kin, X[k], q[k] + e) - _closure(kin, X[k], q[k] - e)) / (2 * eps)
                for e in E
            ]
        )
        np.testing.assert_allclose(-0.5 * dFdX, Jx[k], atol=1e-8)
        np.testing.assert_allclose(0.5 * dFdq, Jq[k], atol=1e-8)
        Jdgm = np.column_stack(
            [
                (kin.pose_from_joints(q[k] + e) - kin.pose_from_joints(q[k] - e)) / (2 * eps)
                for e in E
            ]
        )
        np.testing.assert_allclose(J[k], Jdgm, atol=1e-6)
        Jigm = np.column_stack(
            [
                (kin.joints_from_pose(X[k] + e) - kin.joints_from_pose(X[k] - e)) / (2 * eps)
                for e in E
            ]
        )
        np.testing.assert_allclose(np.linalg.inv(J[k]), Jigm, atol=1e-6)


def test_velocity_models_are_inverse(kin: Heli4Kinematics, cfg: RobotConfig) -> None:
    rng = np.random.default_rng(7)
    X = random_workspace_poses(cfg, 100, seed=7)
    q = kin.joints_from_pose(X)
    qd = rng.normal(0, 5, (100, 4))
    Xd = kin.pose_velocity(X, q, qd)
    np.testing.assert_allclose(kin.joint_velocity(X, q, Xd), qd, atol=1e-9)
    np.testing.assert_allclose(kin.pose_velocity(X[0], q[0], qd[0]), Xd[0], atol=1e-12)


def test_acceleration_along_a_smooth_path(kin: Heli4Kinematics) -> None:
    """q(t) = q0 + a sin(ωt) + b t²: Ẋ, Ẍ of the models equal the DGM's central differences,
    and joint_acceleration inverts pose_acceleration."""
    q0 = kin.joints_from_pose(np.array([0.15, -0.1, -0.72, 0.8]))
    # small joint motions: the tool angle moves ~50 times as much (1/λ ≈ 126 rad per m)
    a, b, om = np.array([0.01, -0.007, 0.005, 0.012]), np.array([0.03, 0.02, -0.04, 0.01]), 6.0

    def q_of(t: float) -> np.ndarray:
        return q0 + a * np.sin(om * t) + b * t * t

    h = 1e-4
    for t in (0.0, 0.11, 0.27):
        q = q_of(t)
        qd = a * om * np.cos(om * t) + 2 * b * t
        qdd = -a * om**2 * np.sin(om * t) + 2 * b
        Xm, X, Xp = (kin.pose_from_joints(q_of(t + s)) for s in (-h, 0.0, h))
        Xd, Xdd = kin.pose_acceleration(X, q, qd, qdd)
        np.testing.assert_allclose(Xd, (Xp - Xm) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(Xdd, (Xp - 2 * X + Xm) / h**2, atol=2e-4, rtol=1e-5)
        qd2, qdd2 = kin.joint_acceleration(X, q, Xd, Xdd)
        np.testing.assert_allclose(qd2, qd, atol=1e-9)
        np.testing.assert_allclose(qdd2, qdd, atol=1e-7)
        np.testing.assert_allclose(
            kin.jdot_qdot(X, q, qd), kin.pose_acceleration(X, q, qd, 0 * qd)[1], atol=0
        )
        _qd3, qdd3, _Jx, jq = kin.joint_motion(X[None], q[None], Xd[None], Xdd[None])
        np.testing.assert_allclose(qdd3[0], qdd, atol=1e-7)
        np.testing.assert_allclose(jq[0], np.diagonal(kin.jacobians(X, q)[1]), atol=0)


def test_static_force_map_is_jacobian_transpose(kin: Heli4Kinematics) -> None:
    X = np.array([0.1, -0.2, -0.7, 0.6])
    q = kin.joints_from_pose(X)
    f = np.array([3.0, -2.0, 10.0, 0.5])
    tau = kin.joint_torques_from_wrench(X, q, f)
    dq = np.array([1e-3, -2e-3, 0.5e-3, 1e-3])
    assert tau @ dq == pytest.approx(f @ (kin.jacobian(X, q) @ dq), rel=1e-12)


def test_half_plates_and_mass_offsets(kin: Heli4Kinematics) -> None:
    X = np.array([[0.1, 0.2, -0.7, 1.0], [0.0, 0.0, -0.6, -2.0]])
    C = kin.half_plate_centres(X)
    B = kin.plate_points(X)
    np.testing.assert_allclose(B - kin.e, C[:, kin.half], atol=1e-15)
    gap = C[:, 1, 2] - C[:, 0, 2]
    np.testing.assert_allclose(gap, kin.geometry.plate_gap(X[:, 3]), atol=1e-15)
    r, dr, ddr = kin.mass_offsets(X[:, 3])
    np.testing.assert_allclose(r, C - X[:, None, :3], atol=1e-15)
    h = 1e-6
    rp, rm = kin.mass_offsets(X[:, 3] + h)[0], kin.mass_offsets(X[:, 3] - h)[0]
    np.testing.assert_allclose(dr, (rp - rm) / (2 * h), atol=1e-9)
    assert np.all(ddr == 0)


# ---- singularities ------------------------------------------------------------------------------


def test_internal_singularity_2_58(kin: Heli4Kinematics, poses: np.ndarray) -> None:
    """det J_int is (2.58), and with opposite chains on each half-plate it factorises as
    |r_j × r_m| |r_j' × r_m'| (v_j × v_j')·e_z: far from 0 over the whole workspace."""
    X = poses[::3]
    q = kin.joints_from_pose(X)
    J = kin.internal_jacobian(X, q)
    det = np.linalg.det(J)
    lvec = kin.arm_points(q) - kin.plate_points(X)
    r = np.cross(kin.config.geometry.motor_axes, lvec / kin.l)
    (ja, ma), (jb, mb) = kin.pairs
    nA, nB = np.cross(r[:, ja], r[:, ma]), np.cross(r[:, jb], r[:, mb])
    expr = np.cross(nA, nB)[:, 2]  # (2.58) with the half-plates' chains
    np.testing.assert_allclose(np.abs(det), np.abs(expr), atol=1e-12)
    v = kin.config.geometry.motor_axes
    fact = np.linalg.norm(nA, axis=1) * np.linalg.norm(nB, axis=1) * np.cross(v[ja], v[jb])[2]
    np.testing.assert_allclose(np.abs(expr), np.abs(fact), atol=1e-12)
    m = kin.internal_margin(X, q)
    assert m.min() > 0.3
    assert m.max() <= 1.0
    assert kin.internal_margin(X[0], q[0]) == pytest.approx(m[0])


def test_adjacent_chains_would_be_singular(kin: Heli4Kinematics, cfg: RobotConfig) -> None:
    """Why (2.59)'s opposite pairs: the same plate with adjacent chains {1, 2}, {3, 4} on the
    half-plates (the numbering of (2.52)–(2.58)) crosses internal singularities (2.58) inside
    the workspace. Independent model: B_i = D + ρ u_i + height of its half-plate."""
    geo = cfg.geometry
    P, u, v = geo.motor_positions, geo.arm_directions, geo.motor_axes
    L, l = geo.arm_length, geo.forearm_length
    X = random_workspace_poses(cfg, 400, seed=9)
    values = []
    for x, y, z, t in X:
        B = np.array([x, y, 0.0]) + 0.05 * u
        B[:, 2] = z + 0.03 + np.array([1, 1, 0, 0]) * (0.045 + kin.lead * t)
        d = P - B
        I, J, K = (
            -2 * L * d[:, 2],
            2 * L * np.einsum("ic,ic->i", d, u),
            (d * d).sum(1) + L**2 - l**2,
        )
        qi = 2 * np.arctan((K + J) / (np.sqrt(I * I + J * J - K * K) - I))
        A = P + L * (np.cos(qi)[:, None] * u - np.sin(qi)[:, None] * [0, 0, 1])
        r = np.cross(v, (A - B) / l)
        values.append(np.cross(np.cross(r[0], r[1]), np.cross(r[2], r[3]))[2])
    values = np.array(values)
    assert np.all(np.isfinite(values))
    assert values.min() < 0 < values.max()  # changes sign: a singular surface in between
    assert np.min(np.abs(values)) < 0.05


def test_singularity_margins_over_the_workspace(kin: Heli4Kinematics, poses: np.ndarray) -> None:
    q = kin.joints_from_pose(poses)
    m = kin.singularity_margins(poses, q)
    assert m.internal.min() > 0.3
    assert m.parallel.min() > 0.1
    assert m.serial.min() > 0.1
    assert np.all(np.isfinite(m.condition))
    assert m.condition.max() < 20
    p = kin.parallel_margin(poses, q)
    assert p.min() > 0.1
    assert p.max() <= 1.0
    one = kin.singularity_margins(poses[0], q[0])
    assert one.internal == pytest.approx(m.internal[0])


def test_parallel_indicator_is_the_normalised_determinant(kin: Heli4Kinematics) -> None:
    """parallel_margin = |det Ĵ_x| / Π‖rows‖ (Hadamard ratio) with the θ column in metres of screw
    travel; it is 1 for orthogonal rows and falls to 0 as the rows become dependent."""
    X = np.array([0.2, -0.15, -0.8, -1.0])
    q = kin.joints_from_pose(X)
    Jx = kin.jacobians(X, q)[0] * [1, 1, 1, 1 / abs(kin.lead)]
    expected = abs(np.linalg.det(Jx)) / np.prod(np.linalg.norm(Jx, axis=1))
    assert kin.parallel_margin(X, q) == pytest.approx(expected, rel=1e-12)
    assert 0.1 < expected < 1.0


# ---- workspace ----------------------------------------------------------------------------------


def test_default_workspace(default_config: RobotConfig) -> None:
    """The Par4's nominal cylinder (z ∈ [−0.80, −0.45] m) is not all reachable with the tool
    turning ±π (the half-plates sit 3–10 cm above D and the forearms cannot fold more than
    l − L): heli4_workspace moves it 12.5 cm down, where all of it is, off every singularity."""
    nominal = replace(default_config.workspace, theta_min=-math.pi, theta_max=math.pi)
    kin = Heli4Kinematics(replace(default_config, workspace=nominal))
    X = nominal_workspace_samples(replace(default_config, workspace=nominal), n_theta=5)
    rep = kin.igm_report(X)
    assert 0.8 < rep.ok.mean() < 0.9
    assert rep.ok[X[:, 2] <= -0.59].all()
    assert rep.ok[X[:, 2] == -0.45].mean() < 0.3
    ws = heli4_workspace(default_config)
    assert ws == HELI4_WORKSPACE
    kin2 = Heli4Kinematics(replace(default_config, workspace=ws))
    X2 = nominal_workspace_samples(replace(default_config, workspace=ws), n_theta=5)
    rep2 = kin2.igm_report(X2)
    assert rep2.ok.all()
    assert math.degrees(rep2.q.min()) > -80
    assert math.degrees(rep2.q.max()) < 107
    with pytest.raises(ConfigError, match="half-plates meet"):
        heli4_workspace(default_config, Heli4Geometry(plate="symmetric"))  # gap 45 mm < 2 × 25
    small = heli4_workspace(default_config, theta_range=(-1.0, 1.0))
    assert small.diameter == 1.0
    assert small.theta_max == 1.0


def test_workspace_map(cfg: RobotConfig) -> None:
    """How much of the slice is reachable without internal/parallel singularity."""
    wmap = heli4_workspace_map(cfg, n=41)
    inside = np.hypot(*np.meshgrid(wmap.x, wmap.y)) <= wmap.nominal_radius
    assert wmap.reachable[inside].all()
    assert not wmap.reachable.all()  # the grid extends past the reachable region
    good = wmap.reachable & (wmap.internal > 0.05) & (wmap.parallel > 0.02)
    assert good[inside].all()
    assert 0.5 < good.mean() < 1.0
    assert np.nanmin(wmap.internal) > 0.3
    for theta in (-math.pi, math.pi):
        assert (
            heli4_workspace_map(cfg, theta=theta, z=cfg.workspace.z_max, n=21)
            .reachable[np.hypot(*np.meshgrid(*[np.linspace(-0.75, 0.75, 21)] * 2)) <= 0.5]
            .all()
        )


# ---- plate variants -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "geometry",
    [
        Heli4Geometry(plate="symmetric", gap=0.08),
        Heli4Geometry(thread="left"),
        Heli4Geometry(chains_b=(2, 4), radius_a=0.04, height=0.02),
    ],
    ids=["symmetric", "left-hand", "chains-2-4"],
)
def test_plate_variants_round_trip(cfg: RobotConfig, geometry: Heli4Geometry) -> None:
    kin = Heli4Kinematics(cfg, geometry)
    X = random_workspace_poses(cfg, 300, seed=4)
    X[:, 2] -= 0.03  # keep the variants' (higher) plates inside the reachable cylinder
    q = kin.joints_from_pose(X, check_limits=False)
    np.testing.assert_allclose(kin.pose_from_joints(q), X, atol=1e-9)
    np.testing.assert_allclose(kin.dgm_one(q[7], X[7]).pose, X[7], atol=1e-9)
    C = kin.half_plate_centres(X[:2] * [1, 1, 1, 0] + [0, 0, 0, 1.0])
    C0 = kin.half_plate_centres(X[:2] * [1, 1, 1, 0])
    moved = C[:, :, 2] - C0[:, :, 2]
    ka, kb = geometry.kappa
    np.testing.assert_allclose(
        moved, np.broadcast_to([ka, kb], (2, 2)) * geometry.lead, atol=1e-15
    )


# ---- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        ([0.0, 0.0, float("nan"), 0.0], "non-finite"),
        ([0.0, 0.0, -0.6], r"expected shape \(4,\) or \(n, 4\), got \(3,\)"),
        ([[0.0, 0.0, -0.6, 0.0, 1.0]], r"got \(1, 5\)"),
        ([1.5, 0.0, -0.7, 0.0], r"unreachable: chain \d cannot close"),
        ([0.0, 0.0, -1.3, 0.0], "unreachable: chain"),
        ([0.0, 0.0, -0.40, 3.0], r"unreachable: chain (1|3) cannot close"),  # B too high
    ],
)
def test_igm_rejects_bad_input(kin: Heli4Kinematics, pose: list, match: str) -> None:
    with pytest.raises(KinematicsError, match=match):
        kin.joints_from_pose(np.array(pose))


def test_igm_limits_and_report(cfg: RobotConfig) -> None:
    tight = replace(cfg, joint_limits=JointLimits(position_max=math.radians(60.0)))
    kin = Heli4Kinematics(tight)
    X = np.array([[0.0, 0.0, -1.15, 0.0], [0.0, 0.0, -0.7, 0.0], [0.6, 0.6, -0.55, 0.0]])
    rep = kin.igm_report(X)
    assert rep.reachable[:2].all()
    assert rep.ok.tolist() == [False, True, False]
    assert not rep.reachable[2].all()
    assert np.isnan(rep.q[2][~rep.reachable[2]]).all()
    with pytest.raises(
        KinematicsError, match=r"needs joint_1 = 65\.8\d+ deg, outside the limits \[-100.0, 60.0\]"
    ):
        kin.joints_from_pose(X[0])
    np.testing.assert_array_equal(kin.joints_from_pose(X[0], check_limits=False), rep.q[0])
    with pytest.raises(KinematicsError, match=r"sample 2\) is unreachable: chain"):
        kin.joints_from_pose(X)


def test_dgm_rejects_bad_input(kin: Heli4Kinematics) -> None:
    X = np.array([0.1, 0.05, -0.7, 0.2])
    q = kin.joints_from_pose(X)
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.pose_from_joints(np.array([0.1, np.nan, 0.1, 0.1]))
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.pose_from_joints(np.array([[0.1, 0.1, 0.1, 0.1], [0.1, np.inf, 0.1, 0.1]]))
    with pytest.raises(KinematicsError, match="non-finite"):
        kin.dgm_one([0.1, np.nan, 0.1, 0.1], X)
    with pytest.raises(KinematicsError, match="expected shape"):
        kin.pose_from_joints(np.zeros(3))
    with pytest.raises(KinematicsError, match="joints: expected 4 values"):
        kin.dgm_cold([0.1, 0.2])
    with pytest.raises(KinematicsError, match="seed"):
        kin.dgm_one(q, [0.0, 0.0, np.nan, 0.0])
    with pytest.raises(KinematicsError, match=r"seed: expected shape"):
        kin.pose_from_joints(q, seed=np.zeros(3))
    # arms folded up: the closure's only low solution is elbow-in
    with pytest.raises(KinematicsError, match=r"elbow-in \(J_q\[i, i\] > 0\)"):
        kin.pose_from_joints(np.full(4, -1.5))
    # one arm up, its opposite down: the plate closes only with B 33 cm above A (θ = 41 rad)
    far = np.array([-1.5, 0.2, 1.5, 0.2])
    with pytest.raises(KinematicsError, match=r"1 of 2 samples .*sample 0: .*θ = 41.28"):
        kin.pose_from_joints(np.vstack([far, q]))
    # long arms, short forearms: opposite arm tips can be more than 2 l apart
    g = replace(kin.config.geometry, arm_length=0.6, forearm_length=0.5)
    short = Heli4Kinematics(replace(kin.config, geometry=g))
    with pytest.raises(
        KinematicsError, match=r"chains 2 and 4 \(half-plate A\) cannot close: .* 1.6500 m apart"
    ):
        short.dgm_cold(np.zeros(4))
    # joints that close, but turn the screw beyond its travel
    Xt = np.array([0.0, 0.0, -0.7, kin.theta_range[1] + 0.3])
    with pytest.raises(KinematicsError, match=r"θ = 3\.79\d\d rad is beyond the screw's travel"):
        kin.joints_from_pose(Xt)  # the IGM refuses it too (test/peers/ISSUE13_CHECK.md, D3)
    wide = Heli4Kinematics(kin.config, kin.geometry, theta_margin=0.7)
    qt = wide.joints_from_pose(Xt)
    with pytest.raises(KinematicsError, match=r"θ = 3\.79\d\d rad, outside the screw's travel"):
        kin.dgm_cold(qt)
    X_ok, ok = kin.assemble(np.vstack([qt, q, [np.nan, 0, 0, 0], far]))
    assert ok.tolist() == [False, True, False, False]
    assert np.isnan(X_ok[~ok]).all()
    # joints outside their mechanical range are an error, never taken modulo 2π
    for bad in (q + np.r_[2 * math.pi, 0, 0, 0], q - 2 * math.pi):
        with pytest.raises(KinematicsError, match=r"joint_1 = .* outside its mechanical range"):
            kin.dgm_one(bad, X)
        with pytest.raises(KinematicsError, match="mechanical range"):
            kin.pose_from_joints(np.vstack([q, bad]))


def test_constructor_validation(cfg: RobotConfig) -> None:
    with pytest.raises(KinematicsError, match="theta_margin"):
        Heli4Kinematics(cfg, theta_margin=-0.1)
    with pytest.raises(KinematicsError, match="joint_margin"):
        Heli4Kinematics(cfg, joint_margin=4.0)
    with pytest.raises(ConfigError, match=r"heli4.gap = 0.01 m .* the half-plates meet"):
        Heli4Kinematics(cfg, Heli4Geometry(gap=0.01))
    kin = Heli4Kinematics(cfg, theta_margin=0.0)
    assert kin.theta_range == (-math.pi, math.pi)
    np.testing.assert_allclose(kin.home_pose, [0, 0, -0.75, 0])


def test_is_a_robot_model(kin: Heli4Kinematics) -> None:
    """The robot-model interface of ``model.robot`` (when present in this tree)."""
    robot = pytest.importorskip("par4_driver.model.robot")
    assert isinstance(kin, robot.RobotModel)
