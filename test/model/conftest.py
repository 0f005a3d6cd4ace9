"""Shared model fixtures: the default robot with either plate, and random workspace poses."""

from __future__ import annotations

import numpy as np
import pytest
from model_helpers import random_poses

from par4_driver.model.config import RobotConfig, load_robot_config
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.workspace import nominal_workspace_samples


@pytest.fixture(scope="session")
def default_config() -> RobotConfig:
    return load_robot_config()


@pytest.fixture(scope="session", params=["original", "symmetric"])
def plate_config(request: pytest.FixtureRequest, default_config: RobotConfig) -> RobotConfig:
    return default_config.with_plate(request.param)


@pytest.fixture(scope="session")
def kin(plate_config: RobotConfig) -> Kinematics:
    return Kinematics(plate_config)


@pytest.fixture(scope="session")
def workspace_poses(plate_config: RobotConfig) -> np.ndarray:
    """Random interior poses plus the boundary grid of the nominal workspace."""
    return np.vstack([random_poses(plate_config, 3000), nominal_workspace_samples(plate_config)])
