# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Numpy arrays <-> ROS messages: the one place where millimetres become metres.

The core works in millimetres in the part frame; every ROS message is in metres and radians in
the robot base frame. Nothing here imports rclpy: messages are plain Python objects.
"""

import colorsys
import json
from typing import Optional, Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

M_PER_MM = 1e-3
NS_PER_S = 1_000_000_000


def mm_to_m(values: np.ndarray) -> np.ndarray:
    """Convert lengths from millimetres to metres."""
    return np.asarray(values, dtype=float) * M_PER_MM


def m_to_mm(values: np.ndarray) -> np.ndarray:
    """Convert lengths from metres to millimetres."""
    return np.asarray(values, dtype=float) / M_PER_MM


def part_points_in_base(points_mm: np.ndarray, part_pose: np.ndarray) -> np.ndarray:
    """Map part-frame points to the robot base frame.

    points_mm : (n, 3) float, mm, part frame
    part_pose : (4, 4) float, part frame in the base frame, translation in metres
    returns : (n, 3) float, m, base frame
    """
    pose = np.asarray(part_pose, dtype=float)
    return mm_to_m(points_mm) @ pose[:3, :3].T + pose[:3, 3]


def part_axes_in_base(axes: np.ndarray, part_pose: np.ndarray) -> np.ndarray:
    """Rotate part-frame unit nozzle axes (n, 3) into the base frame."""
    return np.asarray(axes, dtype=float) @ np.asarray(part_pose, dtype=float)[:3, :3].T


def axis_quaternions(axes: np.ndarray) -> np.ndarray:
    """Return quaternions (n, 4) x, y, z, w whose rotated z axis is each unit axis (n, 3).

    The rotation is the shortest arc from +Z, so the x axis stays as close to the base x axis as
    the tilt allows; an axis pointing straight down turns half a revolution about x.
    """
    a = np.asarray(axes, dtype=float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    q = np.column_stack([-a[:, 1], a[:, 0], np.zeros(len(a)), 1.0 + a[:, 2]])
    down = q[:, 3] < 1e-9
    q[down] = [1.0, 0.0, 0.0, 0.0]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quaternion_z_axes(quaternions: np.ndarray) -> np.ndarray:
    """Return the z axis (n, 3) of each quaternion's rotation (n, 4) x, y, z, w."""
    x, y, z, w = np.asarray(quaternions, dtype=float).T
    return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Return the rotation matrix (3, 3) of a quaternion (normalised first)."""
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if n < 1e-12:
        raise ValueError('part_pose orientation is a zero quaternion')
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """Return the homogeneous transform (4, 4), metres, of a geometry_msgs/Pose."""
    o = pose.orientation
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_matrix(o.x, o.y, o.z, o.w)
    matrix[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return matrix


def seconds_to_duration(seconds: float) -> Duration:
    """Return the builtin_interfaces/Duration of a non-negative time in seconds."""
    ns = int(round(seconds * NS_PER_S))
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def duration_to_seconds(duration: Duration) -> float:
    """Return the seconds of a builtin_interfaces/Duration."""
    return duration.sec + duration.nanosec / NS_PER_S


def make_header(frame_id: str, stamp: Optional[Time] = None) -> Header:
    """Return a std_msgs/Header with the given frame and stamp (zero stamp when None)."""
    return Header(frame_id=frame_id, stamp=stamp or Time())


def path_message(points_m: np.ndarray, axes: np.ndarray, header: Header) -> Path:
    """Build a nav_msgs/Path from base-frame points (n, 3) m and unit nozzle axes (n, 3).

    Each pose's z axis points along the nozzle axis (see :func:`axis_quaternions`).
    """
    quaternions = axis_quaternions(axes).tolist()
    poses = []
    for (px, py, pz), (qx, qy, qz, qw) in zip(np.asarray(points_m, dtype=float).tolist(),
                                              quaternions):
        poses.append(PoseStamped(header=header, pose=Pose(
            position=Point(x=px, y=py, z=pz),
            orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))))
    return Path(header=header, poses=poses)


def toolpath_to_path(points_mm: np.ndarray, axes: np.ndarray, part_pose: np.ndarray,
                     header: Header) -> Path:
    """Build a nav_msgs/Path in metres, base frame, from a part-frame toolpath in mm.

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


def joint_trajectory(joint_names: Sequence[str], times: np.ndarray, positions: np.ndarray,
                     velocities: np.ndarray, accelerations: np.ndarray,
                     header: Header) -> JointTrajectory:
    """Build a trajectory_msgs/JointTrajectory from sampled joint states.

    times : (k,) float, s from the start
    positions, velocities, accelerations : (k, j) float, rad (m if prismatic), per s, per s²
    """
    points = [JointTrajectoryPoint(positions=q, velocities=v, accelerations=a,
                                   time_from_start=seconds_to_duration(t))
              for t, q, v, a in zip(np.asarray(times, dtype=float).tolist(),
                                    np.asarray(positions, dtype=float),
                                    np.asarray(velocities, dtype=float),
                                    np.asarray(accelerations, dtype=float))]
    return JointTrajectory(header=header, joint_names=list(joint_names), points=points)


def trajectory_arrays(trajectory: JointTrajectory) -> tuple:
    """Return times (k,), positions (k, j) and velocities (k, j) of a JointTrajectory.

    Velocities are zeros when the message carries none.
    """
    points = trajectory.points
    j = len(trajectory.joint_names)
    times = np.array([duration_to_seconds(p.time_from_start) for p in points])
    positions = np.array([p.positions for p in points], dtype=float).reshape(-1, j)
    if all(len(p.velocities) == j for p in points):
        velocities = np.array([p.velocities for p in points], dtype=float).reshape(-1, j)
    else:
        velocities = np.zeros_like(positions)
    return times, positions, velocities


def joint_state(names: Sequence[str], positions: np.ndarray, velocities: np.ndarray,
                header: Header) -> JointState:
    """Build the sensor_msgs/JointState of one sampled state."""
    return JointState(header=header, name=list(names), position=np.asarray(positions, float),
                      velocity=np.asarray(velocities, float))


def layer_colour(layer: int, layers: int) -> ColorRGBA:
    """Colour a layer: blue for the first through green to red for the last, opaque."""
    hue = 2.0 / 3.0 * (1.0 - layer / max(layers - 1, 1))
    r, g, b = colorsys.hsv_to_rgb(hue, 1.0, 1.0)
    return ColorRGBA(r=r, g=g, b=b, a=1.0)


def layer_markers(points_m: np.ndarray, layer: np.ndarray, header: Header,
                  width_m: float) -> MarkerArray:
    """Build a MarkerArray: the path as one LINE_STRIP per layer, coloured by layer.

    points_m : (n, 3) float, m, base frame, execution order
    layer : (n,) int, layer index of each point
    The first marker deletes the markers of an earlier plan.
    """
    points_m = np.asarray(points_m, dtype=float)
    layer = np.asarray(layer)
    markers = [Marker(header=header, ns='deposition', action=Marker.DELETEALL)]
    values = np.unique(layer)
    for rank, value in enumerate(values.tolist()):
        rows = np.flatnonzero(layer == value)
        marker = Marker(header=header, ns='deposition', id=rank, type=Marker.LINE_STRIP,
                        action=Marker.ADD, color=layer_colour(rank, len(values)))
        marker.pose.orientation.w = 1.0
        marker.scale.x = width_m
        marker.points = [Point(x=x, y=y, z=z) for x, y, z in points_m[rows].tolist()]
        markers.append(marker)
    return MarkerArray(markers=markers)


def summary_json(summary: dict) -> str:
    """Return the summary as JSON text (numpy scalars and arrays converted)."""
    return json.dumps(summary, default=_json_default, sort_keys=True)


def _json_default(value):
    """Turn numpy values into plain JSON values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')
