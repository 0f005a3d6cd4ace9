"""Identification (3.31)–(3.34) recovers χ from model-generated data with noise."""

from __future__ import annotations

import numpy as np
import pytest

from par4_driver.errors import Par4Error
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.identification import CHI_NAMES, filter_and_differentiate, identify


def exciting_motion(t: np.ndarray):
    """Quasi-random Cartesian excitation (§3.3.2): slow and fast sines on every axis."""
    amps = np.array([[0.1, 0.08, 0.1], [0.1, 0.1, 0.1], [0.05, 0.03, 0.02], [0.15, 0.1, 0.05]])
    freqs = 1.5 * np.array(
        [[0.11, 0.9, 2.3], [0.13, 1.1, 2.7], [0.17, 1.3, 3.1], [0.19, 1.0, 2.5]]
    )
    X = np.tile([0.0, 0.0, -0.625, 0.0], (t.size, 1))
    Xd, Xdd = np.zeros_like(X), np.zeros_like(X)
    for j in range(4):
        for a, f in zip(amps[j], freqs[j], strict=True):
            w, ph = 2 * np.pi * f, j + f
            X[:, j] += a * np.sin(w * t + ph)
            Xd[:, j] += a * w * np.cos(w * t + ph)
            Xdd[:, j] -= a * w * w * np.sin(w * t + ph)
    return X, Xd, Xdd


@pytest.mark.parametrize("plate", ["original", "symmetric"])
def test_identification_recovers_chi_within_2_percent(
    default_config: RobotConfig, plate: str
) -> None:
    cfg = default_config.with_plate(plate).with_payload(0.0, 0.0)
    dyn = Dynamics(cfg)
    t = np.arange(0.0, 30.0, 1e-3)
    X, Xd, Xdd = exciting_motion(t)
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    rng = np.random.default_rng(42)
    counts = 2 * np.pi / 2**20  # 20-bit encoder
    q_meas = np.round((q + rng.normal(0, 2e-6, q.shape)) / counts) * counts
    # Torque noise 0.1 N·m (≈ 0.15 % of the 71.4 N·m drive rating, current-sensing level): the
    # viscous term f_v q̇ is only ~0.2 N·m at 10 rad/s, so it is the hardest parameter to see.
    tau_meas = tau + rng.normal(0, 0.1, tau.shape)
    # The cut-off must sit above the motion's bandwidth (~5 Hz here): 20 Hz already biases i_act.
    res = identify(cfg, t, q_meas, tau_meas, cutoff_hz=40.0)
    err = np.abs(res.chi / cfg.dynamics.chi - 1) * 100
    report = {
        n: (round(e, 3), round(s, 3))
        for n, e, s in zip(CHI_NAMES, err, res.rel_std_percent, strict=True)
    }
    assert np.all(err < 2.0), report
    assert np.all(res.rel_std_percent < 2.0), report
    assert res.residual_rms < 0.2
    assert res.as_parameters().m2 == pytest.approx(res.chi[2])


def test_identification_with_known_payload(default_config: RobotConfig) -> None:
    cfg = default_config.with_payload(0.0, 0.0)
    load = Payload(1.5, 2e-3)
    dyn = Dynamics(cfg.with_payload(load.mass, load.inertia))
    t = np.arange(0.0, 20.0, 1e-3)
    X, Xd, Xdd = exciting_motion(t)
    q = dyn.kin.joints_from_pose(X)
    qd, qdd = dyn.kin.joint_acceleration(X, q, Xd, Xdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    with_load = identify(cfg, t, q, tau, payload=load, cutoff_hz=40.0)
    ignoring = identify(cfg, t, q, tau, cutoff_hz=40.0)
    assert abs(with_load.chi[1] / cfg.dynamics.m1 - 1) < 0.02
    assert abs(ignoring.chi[1] / cfg.dynamics.m1 - 1) > 0.5  # the payload lands in m'_1


def test_filter_rejects_bad_sampling() -> None:
    t = np.array([0.0, 0.001, 0.003, 0.004])
    with pytest.raises(Par4Error, match="uniformly"):
        filter_and_differentiate(t, np.zeros((4, 4)), 10.0)
    with pytest.raises(Par4Error, match="strictly increasing"):
        filter_and_differentiate(t[::-1], np.zeros((4, 4)), 10.0)
    with pytest.raises(Par4Error, match="cutoff"):
        filter_and_differentiate(np.arange(100) * 1e-3, np.zeros((100, 4)), 900.0)
