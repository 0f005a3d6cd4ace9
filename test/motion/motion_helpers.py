"""Helpers shared by the motion tests (fixtures are in conftest.py)."""

from __future__ import annotations

import numpy as np

from par4_driver.model.config import RobotConfig

ADEPT = (np.array([-0.1525, 0.0, -0.7, 0.0]), np.array([0.1525, 0.0, -0.7, 0.0]))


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
