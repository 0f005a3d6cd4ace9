"""Inverse dynamics: statics = Jᵀ of the weights, power balance, regressor = model, plates."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from model_helpers import random_poses

from par4_driver.errors import KinematicsError
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.dynamics import Dynamics


def _frictionless(config: RobotConfig, payload: float = 2.0) -> RobotConfig:
    return replace(config, dynamics=replace(config.dynamics, f_s=0.0, f_v=0.0)).with_payload(
        payload, 5e-3
    )


def smooth_motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An analytic pose trajectory inside the workspace with its exact derivatives."""
    a = np.array([0.2, 0.15, 0.08, 0.4])
    w = np.array([2 * np.pi, 3.0, 5.0, 4.0])
    base = np.array([0.0, 0.0, -0.62, 0.0])
    ph = np.array([0.0, 1.0, 0.3, 0.7])
    arg = w * t[:, None] + ph
    return base + a * np.sin(arg), a * w * np.cos(arg), -a * w**2 * np.sin(arg)


def test_static_torques_are_jacobian_transpose_of_weights(plate_config: RobotConfig) -> None:
    cfg = _frictionless(plate_config)
    dyn = Dynamics(cfg)
    kin = dyn.kin
    X = random_poses(cfg, 50, seed=2)
    q = kin.joints_from_pose(X)
    p, g = cfg.dynamics, cfg.dynamics.g
    tau = dyn.gravity_torques(X, q)
    kA, kB = cfg.geometry.half_plate_shift
    h = cfg.geometry.plate_h
    for k in range(50):
        # Weights of the three point masses, as wrenches on X = (x, y, z, θ): force +m g up
        # (what the arms must push), moment from the lever κ h n'(θ) of each half-plate.
        th = X[k, 3]
        dn = np.array([-np.cos(th), -np.sin(th), 0.0])
        f = np.zeros(4)
        for kappa, m in ((kA, p.m1), (kB, p.m2), (0.0, cfg.payload.mass)):
            F = np.array([0.0, 0.0, m * g])
            f[:3] += F
            f[3] += kappa * h * dn @ F
        expected = kin.joint_torques_from_wrench(X[k], q[k], f) - np.cos(q[k]) * p.gravity_moment
        np.testing.assert_allclose(tau[k], expected, atol=1e-10)
    # At the centre the arms push up: with q > 0 down, holding needs negative (upward) torque.
    centre = np.array([0.0, 0.0, -0.62, 0.0])
    assert np.all(dyn.gravity_torques(centre, kin.joints_from_pose(centre)) < 0)


def test_power_balance_frictionless(plate_config: RobotConfig) -> None:
    cfg = _frictionless(plate_config)
    dyn = Dynamics(cfg)
    t = np.linspace(0.0, 1.0, 4001)
    X, Xd, Xdd = smooth_motion(t)
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    power = np.sum(tau * qd, axis=1)
    dE = np.gradient(dyn.energy(X, Xd, q, qd), t)
    err = np.abs(power - dE)[2:-2]
    assert np.max(np.abs(power)) > 20  # a real motion, not a trivial one
    assert err.max() < 1e-4 * np.max(np.abs(power))


def test_regressor_reproduces_model(plate_config: RobotConfig) -> None:
    cfg = plate_config.with_payload(0.0, 0.0)
    dyn = Dynamics(cfg)
    t = np.linspace(0.0, 1.0, 200)
    X, Xd, Xdd = smooth_motion(t)
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    W = dyn.regressor(X, Xd, Xdd, q, qd, qdd)
    assert W.shape == (200, 4, 6)
    np.testing.assert_allclose(
        W @ cfg.dynamics.chi, dyn.torques(X, Xd, Xdd, q, qd, qdd), atol=1e-10
    )


def test_joint_space_entry_point_matches(plate_config: RobotConfig) -> None:
    dyn = Dynamics(plate_config)
    t = np.linspace(0.0, 0.5, 50)
    X, Xd, Xdd = smooth_motion(t)
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    np.testing.assert_allclose(
        dyn.torques_from_joint_motion(q, qd, qdd), dyn.torques(X, Xd, Xdd, q, qd, qdd), atol=1e-8
    )


def test_symmetric_plate_matches_thesis_lumped_model_without_rotation(
    default_config: RobotConfig,
) -> None:
    """With θ̇ = θ̈ = 0 the two half-plate points sum to JᵀM(ẍ − g) of (3.49)/(3.53)."""
    cfg = default_config.with_plate("symmetric").with_payload(2.0, 0.0)
    dyn = Dynamics(cfg)
    X = random_poses(cfg, 20, seed=4)
    q = dyn.kin.joints_from_pose(X)
    rng = np.random.default_rng(4)
    Xd = np.column_stack([rng.normal(0, 2, (20, 3)), np.zeros(20)])
    Xdd = np.column_stack([rng.normal(0, 100, (20, 3)), np.zeros(20)])
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    p = cfg.dynamics
    M = p.m1 + p.m2 + 2.0
    f = M * (Xdd + np.array([0.0, 0.0, p.g, 0.0]))
    f[:, 3] = 0.0
    # (3.49) holds when m'_1 = m'_2 (the θ-moments of the two halves cancel); with the
    # identified m'_1 ≠ m'_2 a residual moment (m'_2 − m'_1) h/2 n'·(ẍ − g) remains.
    dn = np.column_stack([-np.cos(X[:, 3]), -np.sin(X[:, 3])])
    acc = Xdd[:, :3] + np.array([0.0, 0.0, p.g])
    f[:, 3] = (p.m2 - p.m1) * 0.5 * cfg.geometry.plate_h * np.einsum("nc,nc->n", dn, acc[:, :2])
    expected = np.array([dyn.kin.joint_torques_from_wrench(X[k], q[k], f[k]) for k in range(20)])
    expected += p.i_act * qdd - np.cos(q) * p.gravity_moment + p.f_s * np.sign(qd) + p.f_v * qd
    np.testing.assert_allclose(tau, expected, atol=1e-9)


def test_payload_and_friction_terms(default_config: RobotConfig) -> None:
    dyn = Dynamics(default_config)
    X = np.array([0.1, 0.0, -0.6, 0.0])
    q = dyn.kin.joints_from_pose(X)
    zero = np.zeros(4)
    light = dyn.gravity_torques(X, q, payload=Payload(0.0, 0.0))
    heavy = dyn.gravity_torques(X, q, payload=Payload(2.0, 0.0))
    assert np.all(heavy < light)  # more weight -> more upward torque
    np.testing.assert_allclose(
        heavy - light,
        dyn.payload_torques(X, zero, zero, q, Payload(2.0, 0.0)),
        atol=1e-12,
    )
    qd = np.array([1.0, -1.0, 2.0, 0.0])
    Xd = dyn.kin.pose_velocity(X, q, qd)
    _, Xdd = dyn.kin.pose_acceleration(X, q, qd, zero)
    p = default_config.dynamics
    moving = dyn.torques(X, Xd, Xdd, q, qd, zero)
    frictionless = Dynamics(
        replace(default_config, dynamics=replace(p, f_s=0.0, f_v=0.0))
    ).torques(X, Xd, Xdd, q, qd, zero)
    np.testing.assert_allclose(moving - frictionless, p.f_s * np.sign(qd) + p.f_v * qd)


def test_shape_mismatch_is_rejected(default_config: RobotConfig) -> None:
    dyn = Dynamics(default_config)
    with pytest.raises(KinematicsError, match="same number of samples"):
        dyn.torques(
            np.zeros((3, 4)),
            np.zeros((3, 4)),
            np.zeros((3, 4)),
            np.zeros((2, 4)),
            np.zeros((2, 4)),
            np.zeros((2, 4)),
        )


# ---- fused resolve and shared-pose torques -----------------------------------------------------


def _scaled_close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-12) -> None:
    """Equal up to rounding, relative to the array's own scale."""
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) <= rtol * max(float(np.max(np.abs(a))), 1e-300)


@pytest.mark.parametrize("plate", ["original", "symmetric"])
def test_resolve_equals_the_separate_models(default_config: RobotConfig, plate: str) -> None:
    from par4_driver.model.dynamics import PayloadRows

    dyn = Dynamics(default_config.with_plate(plate).with_payload(0.4, 2e-3))
    X = random_poses(dyn.config, 500, seed=3)
    rng = np.random.default_rng(4)
    Xd, Xdd = rng.uniform(-3, 3, X.shape), rng.uniform(-150, 150, X.shape)
    kin = dyn.kin
    rows = PayloadRows(rng.uniform(0, 1, 500), rng.uniform(0, 1e-3, 500))
    for payload in (None, Payload(1.5, 1e-3), rows):
        q0 = kin.joints_from_pose(X, check_limits=False)
        qd0, qdd0, Jx, jq = kin.joint_motion(X, q0, Xd, Xdd)
        tau0 = dyn.torques(X, Xd, Xdd, q0, qd0, qdd0, payload=payload, jacobians=(Jx, jq))
        q, qd, qdd, tau = dyn.resolve(X, Xd, Xdd, payload=payload)
        assert np.array_equal(q, q0)
        for a, b in ((qd0, qd), (qdd0, qdd), (tau0, tau)):
            _scaled_close(a, b)
        assert np.max(np.abs(tau - tau0)) < 1e-9  # [N m]


def test_torques_at_poses_equal_torques_per_motion(default_config: RobotConfig) -> None:
    dyn = Dynamics(default_config)
    X = random_poses(default_config, 200, seed=5)
    rng = np.random.default_rng(6)
    Xd, Xdd = rng.uniform(-3, 3, (3, 200, 4)), rng.uniform(-150, 150, (3, 200, 4))
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = rng.uniform(-20, 20, (3, 200, 4)), rng.uniform(-900, 900, (3, 200, 4))
    Jx, Jq = dyn.kin.jacobians(X, q)
    jac = (Jx, np.diagonal(Jq, axis1=1, axis2=2))
    pay = Payload(0.7, 1e-3)
    got = dyn.torques_at_poses(X, q, Xd, Xdd, qd, qdd, payload=pay, jacobians=jac)
    for k in range(3):
        want = dyn.torques(X, Xd[k], Xdd[k], q, qd[k], qdd[k], payload=pay, jacobians=jac)
        _scaled_close(want, got[k])
