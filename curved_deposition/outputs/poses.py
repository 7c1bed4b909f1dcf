# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
6-DOF nozzle poses along the toolpath: position + quaternion, part frame and robot base frame.

Each pose's z axis is the nozzle axis. The rotation about that axis is free for deposition; the
pose uses the shortest-arc rotation from +Z to the axis (no twist), which is smooth along the
path for every axis short of straight down: the same quaternions as the ROS ``/deposition_path``
(``geometry.frames.axis_quaternions``). Quaternions are (x, y, z, w). The part placement is the
pose of the part frame in the robot base frame with its translation in metres, as for the robot
and ROS side; part-frame columns are in mm, base-frame columns in m (the names say which).
"""

import logging
from pathlib import Path
from typing import Optional

import numpy as np

from curved_deposition.geometry.frames import (
    axis_quaternions, check_placement, part_axes_in_base, part_points_in_base)
from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.csv_table import write_csv

LOG = logging.getLogger(__name__)

PART_COLUMNS = ('x_mm', 'y_mm', 'z_mm', 'qx', 'qy', 'qz', 'qw')
BASE_COLUMNS = ('base_x_m', 'base_y_m', 'base_z_m', 'base_qx', 'base_qy', 'base_qz', 'base_qw')


def placed_poses(toolpath: Toolpath, placement: Optional[np.ndarray] = None) -> tuple:
    """
    Return nozzle poses in the part frame (mm) or, given a placement, the robot base frame (m).

    placement : (4, 4) float or None, pose of the part frame in the base frame, translation m
    returns : positions (n, 3) mm or m, and quaternions (n, 4) (x, y, z, w)
    """
    if placement is None:
        return np.asarray(toolpath.points, dtype=float), axis_quaternions(toolpath.axes)
    matrix = check_placement(placement)
    return (part_points_in_base(toolpath.points, matrix),
            axis_quaternions(part_axes_in_base(toolpath.axes, matrix)))


def write_poses(toolpath: Toolpath, path: Path,
                placement: Optional[np.ndarray] = None) -> Path:
    """
    Write the pose list CSV: index, layer, extrude, part-frame pose, and base-frame pose if placed.

    Columns: ``index,layer,extrude,x_mm,y_mm,z_mm,qx,qy,qz,qw`` then, with a placement (4, 4,
    translation m), the same pose in the robot base frame as ``base_x_m … base_qw``.
    """
    positions, quats = placed_poses(toolpath)
    columns = [np.arange(len(positions)), toolpath.layer, toolpath.extrude.astype(int),
               *positions.T, *quats.T]
    header = ['index', 'layer', 'extrude', *PART_COLUMNS]
    decimals = [None] * 3 + [6] * 3 + [9] * 4
    if placement is not None:
        columns += [*np.column_stack(placed_poses(toolpath, placement)).T]
        header += BASE_COLUMNS
        decimals += [9] * 7
    write_csv(path, ','.join(header), columns, decimals)
    LOG.info('wrote %d poses to %s', len(positions), path)
    return Path(path)
