"""The par4 stack on a full ROS 2 install: ``ros2 launch par4_driver par4.launch.py``.

The same nodes, executables and params file as the ``bringup`` executable (which is what the pip
install, without ``ros2 launch``, uses). Not exercised by the test suite here: the pip
environment has no ``launch`` / ``launch_ros``; the suite only checks that this file names the
executables bringup starts.

Arguments:
    params_file  ROS params file for every node (default: the installed config/nodes.yaml)
    planner      start the planner (default true)
    world        also start conveyor_sim, the synthetic belt and vision tracker (default false)

Unlike bringup, launch starts the nodes together instead of each after the previous one is
ready (the state node and the planner wait for the driver's topics anyway). The driver gets
``auto_start: true``, as from bringup: it configures and activates itself.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "par4_driver"  # the ament package that installs every par4 executable


def generate_launch_description() -> LaunchDescription:
    """Driver, state, planner (optional) and conveyor_sim (with ``world:=true``)."""
    params = LaunchConfiguration("params_file")

    def node(executable: str, **kwargs: object) -> Node:
        return Node(
            package=PACKAGE,
            executable=executable,
            output="screen",
            emulate_tty=True,
            **kwargs,
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value=PathJoinSubstitution(
                    [FindPackageShare(PACKAGE), "config", "nodes.yaml"]
                ),
                description="ROS params file for every par4 node",
            ),
            DeclareLaunchArgument(
                "planner", default_value="true", description="start the planner"
            ),
            DeclareLaunchArgument(
                "world",
                default_value="false",
                description="also start conveyor_sim (synthetic belt + vision tracker)",
            ),
            node("driver", parameters=[params, {"auto_start": True}]),
            node("state", parameters=[params]),
            node(
                "planner",
                parameters=[params],
                condition=IfCondition(LaunchConfiguration("planner")),
            ),
            node(
                "conveyor_sim",
                parameters=[params],
                condition=IfCondition(LaunchConfiguration("world")),
            ),
        ]
    )
