# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Launch the planner, the loopback executor and robot_state_publisher (ROS 2 Jazzy install).

    ros2 launch curved_deposition deposition.launch.py robot:=ur5 params_file:=/path/planner.yaml

Both nodes read their parameters from one params file (default: the installed
config/planner.yaml); robot_state_publisher gets the URDF of the robot's config/<robot>.yaml, the
same file the planner solves the joints with, and turns the executor's /joint_states into TF
(``use_robot_state_publisher:=false`` leaves it out, e.g. where it is not installed).
robot_state_publisher is resolved first, so a launch that cannot start it starts nothing; when
the planner or the executor exits, the launch stops the rest instead of leaving it running.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from curved_deposition.robot.model import resolve_urdf, RobotConfig


def robot_state_publisher(context) -> list:
    """Return robot_state_publisher with the URDF text of the chosen robot."""
    robot = LaunchConfiguration('robot').perform(context)
    urdf = resolve_urdf(RobotConfig.load(robot).urdf).read_text(encoding='utf-8')
    return [Node(package='robot_state_publisher', executable='robot_state_publisher',
                 parameters=[{'robot_description': urdf}], output='screen')]


def stop_all_when_it_exits(node: Node, name: str) -> RegisterEventHandler:
    """Shut the whole launch down when node's process exits, for whatever reason."""
    return RegisterEventHandler(OnProcessExit(target_action=node, on_exit=[
        LogInfo(msg=f'{name} exited: stopping the launch'),
        EmitEvent(event=Shutdown(reason=f'{name} exited'))]))


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments, robot_state_publisher and the two nodes."""
    share = Path(get_package_share_directory('curved_deposition'))
    params = LaunchConfiguration('params_file')
    robot = LaunchConfiguration('robot')
    nodes = {name: Node(package='curved_deposition', executable=name, name=name,
                        parameters=[params, {'robot': robot}], output='screen')
             for name in ('planner', 'executor')}
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=str(share / 'config' / 'planner.yaml'),
                              description='ROS params file with planner and executor sections'),
        DeclareLaunchArgument('robot', default_value='ur5',
                              description='robot of config/<robot>.yaml: ur5, ur10 or hexapod'),
        DeclareLaunchArgument('use_robot_state_publisher', default_value='true',
                              description='start robot_state_publisher (TF from /joint_states)'),
        OpaqueFunction(function=robot_state_publisher,
                       condition=IfCondition(LaunchConfiguration('use_robot_state_publisher'))),
        *nodes.values(),
        *[stop_all_when_it_exits(node, name) for name, node in nodes.items()],
    ])
