# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
ROS messages <-> numpy for the nodes: the plan's messages as generated rclpy classes.

Units and frames are :mod:`curved_deposition.geometry.frames`' (metres and radians, robot base
frame); the message layouts are :mod:`curved_deposition.outputs.messages`', bound here to the
generated classes. Nothing here imports rclpy itself: messages are plain Python objects.
"""

from functools import lru_cache, partial
from importlib import import_module
from typing import Any, Optional, Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose
from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from curved_deposition.geometry.frames import (
    part_axes_in_base, part_points_in_base, quaternion_matrix, quaternion_z_axes)
from curved_deposition.outputs import messages
from curved_deposition.outputs.messages import NS_PER_S


@lru_cache(maxsize=None)
def _message_class(type_name: str) -> type:
    """Return the generated class of a ROS type name such as 'nav_msgs/msg/Path'."""
    package, kind, name = type_name.split('/')
    return getattr(import_module(f'{package}.{kind}'), name)


def ros_make(type_name: str, **fields: Any) -> Any:
    """Build a generated rclpy message of a ROS type name (unset fields keep ROS defaults)."""
    return _message_class(type_name)(**fields)


path_message = partial(messages.path_message, ros_make)
joint_trajectory = partial(messages.joint_trajectory, ros_make)
extrusion_trajectory = partial(messages.extrusion_trajectory, ros_make)
layer_markers = partial(messages.layer_markers, ros_make)
seconds_to_duration = partial(messages.duration, ros_make)


def make_header(frame_id: str, stamp: Optional[Time] = None) -> Header:
    """Return a std_msgs/Header with the given frame and stamp (zero stamp when None)."""
    return messages.header(ros_make, frame_id, stamp)


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """Return the homogeneous transform (4, 4), metres, of a geometry_msgs/Pose."""
    o = pose.orientation
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_matrix(o.x, o.y, o.z, o.w)
    matrix[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return matrix


def duration_to_seconds(duration: Duration) -> float:
    """Return the seconds of a builtin_interfaces/Duration."""
    return duration.sec + duration.nanosec / NS_PER_S


def toolpath_to_path(points_mm: np.ndarray, axes: np.ndarray, part_pose: np.ndarray,
                     header: Header) -> Path:
    """
    Build a nav_msgs/Path in metres, base frame, from a part-frame toolpath in mm.

    points_mm : (n, 3) float, mm, part frame
    axes : (n, 3) float, unit nozzle axes, part frame
    part_pose : (4, 4) float, part frame in the base frame, translation in metres
    """
    return path_message(part_points_in_base(points_mm, part_pose),
                        part_axes_in_base(axes, part_pose), header)


def path_arrays(path: Path) -> tuple:
    """Return the points (n, 3) m and unit z axes (n, 3) of the poses of a nav_msgs/Path."""
    poses = [p.pose for p in path.poses]
    points = np.array([[p.position.x, p.position.y, p.position.z] for p in poses]).reshape(-1, 3)
    quaternions = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                            for p in poses]).reshape(-1, 4)
    return points, quaternion_z_axes(quaternions)


def trajectory_arrays(trajectory: JointTrajectory) -> tuple:
    """
    Return times (k,), positions (k, j) and velocities (k, j) of a JointTrajectory.

    Velocities are zeros when the message carries none.
    """
    times, positions, velocities, _ = trajectory_points(trajectory)
    return times, positions, np.zeros_like(positions) if velocities is None else velocities


def trajectory_points(trajectory: JointTrajectory) -> tuple:
    """
    Return times (k,), positions (k, j), velocities and accelerations (k, j) or None.

    Velocities (accelerations) are None unless every point carries them, as a controller reads
    a trajectory: then it interpolates with cubics (straight lines) instead of quintics.
    """
    points = trajectory.points
    j = len(trajectory.joint_names)
    times = np.array([duration_to_seconds(p.time_from_start) for p in points])
    columns = [np.array([getattr(p, name) for p in points], dtype=float).reshape(-1, j)
               if all(len(getattr(p, name)) == j for p in points) else None
               for name in ('positions', 'velocities', 'accelerations')]
    if columns[0] is None:
        raise ValueError(f'a trajectory point lacks the positions of its {j} joints')
    if columns[1] is None:
        columns[2] = None
    return (times, *columns)


def joint_state(names: Sequence[str], positions: np.ndarray, velocities: np.ndarray,
                header: Header) -> JointState:
    """Build the sensor_msgs/JointState of one sampled state."""
    return JointState(header=header, name=list(names), position=np.asarray(positions, float),
                      velocity=np.asarray(velocities, float))
