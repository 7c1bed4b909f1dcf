# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
6-DOF nozzle poses along the toolpath: position + quaternion, part frame and robot base frame.

Each pose's z axis is the nozzle axis. The rotation about that axis is free for deposition; the
pose uses the shortest-arc rotation from +Z to the axis (no twist), which is smooth along the
path for every axis short of straight down. Quaternions are (x, y, z, w), as in ROS messages.
"""

import logging
from pathlib import Path
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from curved_deposition.errors import PlanError
from curved_deposition.path import Toolpath

LOG = logging.getLogger(__name__)

PART_COLUMNS = ('x_mm', 'y_mm', 'z_mm', 'qx', 'qy', 'qz', 'qw')
BASE_COLUMNS = tuple('base_' + name for name in PART_COLUMNS)


def nozzle_quaternions(axes: np.ndarray) -> np.ndarray:
    """
    Return quaternions whose rotation takes +Z to each nozzle axis by the shortest arc.

    axes : (n, 3) float, nozzle axes (normalised here)
    returns : (n, 4) float, unit quaternions (x, y, z, w)
    """
    axes = np.asarray(axes, dtype=float)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    # q = (z x n, 1 + z . n) normalised; z x n = (-n_y, n_x, 0)
    quats = np.column_stack([-axes[:, 1], axes[:, 0], np.zeros(len(axes)), 1.0 + axes[:, 2]])
    down = quats[:, 3] < 1e-12
    quats[down] = (1.0, 0.0, 0.0, 0.0)  # straight down: half a turn about X
    return quats / np.linalg.norm(quats, axis=1, keepdims=True)


def check_placement(placement: np.ndarray) -> np.ndarray:
    """
    Return a part placement as a (4, 4) float array after checking it is a rigid transform.

    placement : (4, 4) float, pose of the part frame in the robot base frame, translation mm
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


def placed_poses(toolpath: Toolpath, placement: Optional[np.ndarray] = None) -> tuple:
    """
    Return nozzle poses in the part frame or, given a placement, in the robot base frame.

    placement : (4, 4) float or None, pose of the part frame in the base frame, translation mm
    returns : positions (n, 3) mm and quaternions (n, 4) (x, y, z, w)
    """
    positions = np.asarray(toolpath.points, dtype=float)
    quats = nozzle_quaternions(toolpath.axes)
    if placement is None:
        return positions, quats
    matrix = check_placement(placement)
    rotation = Rotation.from_matrix(matrix[:3, :3])
    moved = positions @ matrix[:3, :3].T + matrix[:3, 3]
    return moved, (rotation * Rotation.from_quat(quats)).as_quat()


def write_poses(toolpath: Toolpath, path: Path,
                placement: Optional[np.ndarray] = None) -> Path:
    """
    Write the pose list CSV: index, layer, extrude, part-frame pose, and base-frame pose if placed.

    Columns: ``index,layer,extrude,x_mm,y_mm,z_mm,qx,qy,qz,qw`` then, with a placement (4, 4,
    translation mm), the same pose in the robot base frame as ``base_x_mm … base_qw``.
    """
    positions, quats = placed_poses(toolpath)
    columns = [np.arange(len(positions)), toolpath.layer, toolpath.extrude.astype(int),
               positions, quats]
    header = ['index', 'layer', 'extrude', *PART_COLUMNS]
    if placement is not None:
        columns += list(placed_poses(toolpath, placement))
        header += BASE_COLUMNS
    table = np.column_stack(columns)
    formats = ['%d'] * 3 + ['%.6f'] * 3 + ['%.9f'] * 4
    if placement is not None:
        formats += ['%.6f'] * 3 + ['%.9f'] * 4
    np.savetxt(path, table, delimiter=',', header=','.join(header), comments='', fmt=formats)
    LOG.info('wrote %d poses to %s', len(table), path)
    return Path(path)
