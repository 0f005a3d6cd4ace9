"""Motion fixtures: the default robot, its dynamics, random pick/place pairs (fixed seed)."""

from __future__ import annotations

import numpy as np
import pytest

from par4_driver.config import RobotConfig, load_robot_config
from par4_driver.dynamics import Dynamics

ADEPT = (np.array([-0.1525, 0.0, -0.7, 0.0]), np.array([0.1525, 0.0, -0.7, 0.0]))


@pytest.fixture(scope="session")
def config() -> RobotConfig:
    return load_robot_config()


@pytest.fixture(scope="session")
def dyn(config: RobotConfig) -> Dynamics:
    return Dynamics(config)


def random_pairs(
    config: RobotConfig, n: int, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pick/place poses (x, y, z, tool yaw) inside the nominal workspace, any direction/height."""
    rng = np.random.default_rng(seed)
    ws = config.workspace
    out = []
    while len(out) < n:
        r = 0.8 * ws.diameter / 2 * np.sqrt(rng.uniform(0, 1, 2))
        phi = rng.uniform(0, 2 * np.pi, 2)
        z = rng.uniform(ws.z_min, ws.z_max - 0.06, 2)
        yaw = rng.uniform(-np.pi, np.pi, 2)
        a = np.array([r[0] * np.cos(phi[0]), r[0] * np.sin(phi[0]), z[0], yaw[0]])
        b = np.array([r[1] * np.cos(phi[1]), r[1] * np.sin(phi[1]), z[1], yaw[1]])
        if np.linalg.norm(a[:2] - b[:2]) > 0.05:
            out.append((a, b))
    return out
