# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Pose list: quaternion z axis = nozzle axis, smooth along the path, base frame = placement."""

from dome_plan import dome_toolpath
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from curved_deposition.errors import PlanError
from curved_deposition.outputs.poses import placed_poses, write_poses

PLACEMENT = np.eye(4)
PLACEMENT[:3, :3] = Rotation.from_euler('zyx', [30.0, 10.0, -5.0], degrees=True).as_matrix()
PLACEMENT[:3, 3] = [0.4, -0.12, 0.15]  # metres


@pytest.fixture(scope='module')
def toolpath():
    """Plan a 4-layer spiral on stacked caps, nozzle axes tilted up to 40 deg."""
    return dome_toolpath()


def _z_axes(quats):
    """Z axis of each quaternion's rotation."""
    return Rotation.from_quat(quats).apply([0.0, 0.0, 1.0])


def test_pose_z_axis_is_the_nozzle_axis_and_smooth(toolpath):
    positions, quats = placed_poses(toolpath)
    assert np.array_equal(positions, toolpath.points)
    assert np.allclose(np.linalg.norm(quats, axis=1), 1.0)
    assert np.abs(_z_axes(quats) - toolpath.axes).max() < 1e-12
    turn = (Rotation.from_quat(quats[:-1]).inv() * Rotation.from_quat(quats[1:])).magnitude()
    axis_turn = np.arccos(np.clip((toolpath.axes[:-1] * toolpath.axes[1:]).sum(1), -1.0, 1.0))
    assert turn[toolpath.extrude[1:]].max() < np.radians(10.0)
    assert np.all(turn <= 1.5 * axis_turn + 1e-9), 'no twist beyond the axis change'


def test_base_frame_applies_the_placement(toolpath):
    positions, quats = placed_poses(toolpath, PLACEMENT)
    expected = toolpath.points * 1e-3 @ PLACEMENT[:3, :3].T + PLACEMENT[:3, 3]
    assert np.abs(positions - expected).max() < 1e-12
    assert np.abs(_z_axes(quats) - toolpath.axes @ PLACEMENT[:3, :3].T).max() < 1e-12


def test_csv_holds_both_frames(toolpath, tmp_path):
    path = write_poses(toolpath, tmp_path / 'poses.csv', PLACEMENT)
    header = path.read_text().split('\n', 1)[0].split(',')
    assert header[:10] == ['index', 'layer', 'extrude', 'x_mm', 'y_mm', 'z_mm',
                           'qx', 'qy', 'qz', 'qw']
    assert header[10:] == ['base_x_m', 'base_y_m', 'base_z_m',
                           'base_qx', 'base_qy', 'base_qz', 'base_qw']
    table = np.loadtxt(path, delimiter=',', skiprows=1)
    assert len(table) == len(toolpath.points)
    assert np.array_equal(table[:, 1], toolpath.layer)
    assert np.array_equal(table[:, 2].astype(bool), toolpath.extrude)
    assert np.abs(table[:, 3:6] - toolpath.points).max() < 1e-6
    assert np.abs(_z_axes(table[:, 6:10]) - toolpath.axes).max() < 1e-7
    base = toolpath.points * 1e-3 @ PLACEMENT[:3, :3].T + PLACEMENT[:3, 3]
    assert np.abs(table[:, 10:13] - base).max() < 1e-9
    assert np.abs(_z_axes(table[:, 13:17]) - toolpath.axes @ PLACEMENT[:3, :3].T).max() < 1e-7
    part_only = write_poses(toolpath, tmp_path / 'part.csv')
    assert part_only.read_text().split('\n', 1)[0] == ','.join(header[:10])


def test_placement_must_be_rigid(toolpath, tmp_path):
    sheared = PLACEMENT.copy()
    sheared[0, 1] += 0.1
    with pytest.raises(PlanError, match='rigid transform'):
        write_poses(toolpath, tmp_path / 'poses.csv', sheared)
    with pytest.raises(PlanError, match='4x4'):
        write_poses(toolpath, tmp_path / 'poses.csv', np.eye(3))
