# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""What both ROS nodes share: parameters from config/planner.yaml, latched QoS, spinning."""

import logging
from typing import Callable, Optional

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from curved_deposition.config import config_dir, read_ros_parameters

# control_msgs has no PyPI wheel: a wheel venv has it only when built from its vendored sources.
NO_CONTROL_MSGS = ('control_msgs is not installed: no FollowJointTrajectory action (on a Jazzy '
                   'install: apt ros-jazzy-control-msgs; in the venv: make setup with '
                   '../shared/vendor/control-msgs-jazzy present)')

# Plans are published once and kept for late subscribers; big messages need RELIABLE.
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def declare_yaml_parameters(node: Node, section: str) -> dict:
    """Declare every parameter of ``section`` in config/planner.yaml with its default there.

    A --params-file or -p override given to the node replaces the default as usual. Returns the
    parameters' current values by name.
    """
    defaults = read_ros_parameters(config_dir() / 'planner.yaml', section)
    for name, value in defaults.items():
        kind = Parameter.Type.STRING_ARRAY if isinstance(value, list) else \
            Parameter.Type.from_parameter_value(value)
        node.declare_parameter(name, value, ParameterDescriptor(name=name, type=kind.value))
    return parameter_values(node, defaults)


def parameter_values(node: Node, names) -> dict:
    """Return the current values of the named parameters."""
    return {name: node.get_parameter(name).value for name in names}


def spin(make_node: Callable[[], Node], args: Optional[list] = None, threads: int = 4) -> None:
    """Init rclpy, spin the node on a MultiThreadedExecutor until shutdown, clean up."""
    logging.basicConfig(level=logging.INFO, format='[%(levelname)s] [%(name)s]: %(message)s')
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def follow_joint_trajectory() -> Optional[type]:
    """Return control_msgs' FollowJointTrajectory action type, None without control_msgs."""
    try:
        from control_msgs.action import FollowJointTrajectory
    except ImportError:
        return None
    return FollowJointTrajectory
