"""The robot model (ROS-free): configuration, kinematics (IGM, DGM), dynamics, singularities,
workspace maps, dynamic identification and the joint limits motions are held to. Imports nothing
from control, loop, hardware or ros."""

from par4_driver.model.config import JOINT_NAMES, RobotConfig, load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.limits import JointLimitSet

__all__ = [
    "JOINT_NAMES",
    "Dynamics",
    "JointLimitSet",
    "Kinematics",
    "RobotConfig",
    "load_robot_config",
]
