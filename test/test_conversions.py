# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Numpy <-> ROS message conversions: units, frames, nozzle axes, layer markers."""

from geometry_msgs.msg import Pose, Quaternion
import numpy as np
import pytest
from visualization_msgs.msg import Marker

from curved_deposition.geometry.frames import axis_quaternions
from curved_deposition.ros import conversions as cv


def test_pose_to_matrix_rotates_like_the_quaternion():
    axis = np.array([[0.3, -0.2, 0.9]]) / np.linalg.norm([0.3, -0.2, 0.9])
    x, y, z, w = axis_quaternions(axis)[0]
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = 0.5, -0.1, 0.2
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w
    matrix = cv.pose_to_matrix(pose)
    assert np.allclose(matrix[:3, 2], axis[0])
    assert np.allclose(matrix[:3, :3] @ matrix[:3, :3].T, np.eye(3))
    assert np.allclose(matrix[:3, 3], [0.5, -0.1, 0.2])


def test_zero_quaternion_is_refused():
    with pytest.raises(ValueError, match='zero quaternion'):
        cv.pose_to_matrix(Pose(orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)))


def test_toolpath_to_path_converts_mm_to_m_and_applies_the_part_pose():
    points_mm = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 20.0, 5.0]])
    axes = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    pose = np.eye(4)
    pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    pose[:3, 3] = [0.4, 0.1, 0.05]
    path = cv.toolpath_to_path(points_mm, axes, pose, cv.make_header('base_link'))
    points_m, z_axes = cv.path_arrays(path)
    assert path.header.frame_id == 'base_link'
    assert all(p.header.frame_id == 'base_link' for p in path.poses)
    assert np.allclose(points_m, [[0.4, 0.1, 0.05], [0.4, 0.11, 0.05], [0.38, 0.11, 0.055]])
    assert np.allclose(z_axes, [[0, 0, 1], [0, 1, 0], [-0.6, 0, 0.8]])


def test_duration_round_trip_keeps_nanoseconds():
    for seconds in (0.0, 1e-9, 0.5, 12.345678901, 3600.25):
        duration = cv.seconds_to_duration(seconds)
        assert 0 <= duration.nanosec < cv.NS_PER_S
        assert cv.duration_to_seconds(duration) == pytest.approx(seconds, abs=1e-9)


def test_joint_trajectory_round_trip():
    times = np.linspace(0.0, 2.0, 5)
    q = np.random.default_rng(2).uniform(-3, 3, size=(5, 6))
    v = np.gradient(q, times, axis=0)
    a = np.gradient(v, times, axis=0)
    names = [f'joint_{i}' for i in range(6)]
    msg = cv.joint_trajectory(names, times, q, v, a, cv.make_header('base_link'))
    assert msg.joint_names == names
    assert list(msg.points[2].accelerations) == pytest.approx(a[2])
    t2, q2, v2 = cv.trajectory_arrays(msg)
    assert np.allclose(t2, times) and np.allclose(q2, q) and np.allclose(v2, v)


def test_layer_markers_one_coloured_strip_per_layer():
    points = np.arange(30, dtype=float).reshape(10, 3) * 1e-3
    layer = np.array([0, 0, 0, 1, 1, 1, 1, 4, 4, 4])
    markers = cv.layer_markers(points, layer, cv.make_header('base_link'), 0.0004).markers
    assert markers[0].action == Marker.DELETEALL
    strips = markers[1:]
    assert [len(m.points) for m in strips] == [3, 4, 3]
    assert {m.type for m in strips} == {Marker.LINE_STRIP}
    colours = [(m.color.r, m.color.g, m.color.b) for m in strips]
    assert len(set(colours)) == 3
    assert colours[0] == pytest.approx((0.0, 0.0, 1.0)) and colours[-1] == pytest.approx((1, 0, 0))
    assert strips[1].points[0].x == pytest.approx(points[3, 0])
