# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Frames and units without ROS: the one place where millimetres become metres.

The geometry core works in millimetres in the part frame; the robot and every ROS message work in
metres and radians in the robot base frame. Quaternions are (x, y, z, w), as in ROS.
"""

import colorsys
from typing import Tuple

import numpy as np
from scipy.spatial.transform import Rotation

from curved_deposition.errors import PlanError

M_PER_MM = 1e-3


def mm_to_m(values) -> np.ndarray:
    """Convert lengths from millimetres to metres."""
    return np.asarray(values, dtype=float) * M_PER_MM


def m_to_mm(values) -> np.ndarray:
    """Convert lengths from metres to millimetres."""
    return np.asarray(values, dtype=float) / M_PER_MM


def part_points_in_base(points_mm: np.ndarray, part_pose: np.ndarray) -> np.ndarray:
    """
    Map part-frame points to the robot base frame.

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
    """
    Return quaternions (n, 4) x, y, z, w whose rotated z axis is each unit axis (n, 3).

    The rotation is the shortest arc from +Z, so the x axis stays as close to the base x axis as
    the tilt allows; an axis pointing straight down turns half a revolution about x.
    """
    a = np.asarray(axes, dtype=float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    q = np.column_stack([-a[:, 1], a[:, 0], np.zeros(len(a)), 1.0 + a[:, 2]])
    q[q[:, 3] < 1e-9] = [1.0, 0.0, 0.0, 0.0]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quaternion_z_axes(quaternions: np.ndarray) -> np.ndarray:
    """Return the z axis (n, 3) of each quaternion's rotation (n, 4) x, y, z, w."""
    quaternions = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    return Rotation.from_quat(quaternions).as_matrix()[:, :, 2]


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Return the rotation matrix (3, 3) of a quaternion (normalised first)."""
    if np.linalg.norm([x, y, z, w]) < 1e-12:
        raise ValueError('part_pose orientation is a zero quaternion')
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def layer_colour(layer: int, layers: int) -> Tuple[float, float, float, float]:
    """Colour a layer (r, g, b, a): blue for the first through green to red for the last."""
    hue = 2.0 / 3.0 * (1.0 - layer / max(layers - 1, 1))
    return (*colorsys.hsv_to_rgb(hue, 1.0, 1.0), 1.0)


def check_placement(placement: np.ndarray) -> np.ndarray:
    """
    Return a part placement as a (4, 4) float array after checking it is a rigid transform.

    placement : (4, 4) float, pose of the part frame in the robot base frame, translation m
    """
    matrix = np.asarray(placement, dtype=float)
    if matrix.shape != (4, 4) or not np.isfinite(matrix).all():
        raise PlanError(f'part placement must be a finite 4x4 matrix, got shape {matrix.shape}')
    rotation = matrix[:3, :3]
    if (not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0))
            or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
            or np.linalg.det(rotation) <= 0.0):
        raise PlanError('part placement must be a rigid transform: orthonormal rotation with '
                        'determinant +1 and last row [0, 0, 0, 1]')
    return matrix
