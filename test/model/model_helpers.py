"""Helpers shared by the model tests (fixtures are in conftest.py)."""

from __future__ import annotations

import numpy as np

from par4_driver.model.config import RobotConfig
from par4_driver.model.workspace import random_workspace_poses


def random_poses(config: RobotConfig, n: int, seed: int = 0) -> np.ndarray:
    """n poses uniformly in the nominal cylinder (θ in its range), fixed seed."""
    return random_workspace_poses(config, n, seed)
