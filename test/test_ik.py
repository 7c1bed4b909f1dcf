# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""IK: damped least squares on nozzle position + axis, warm-started along a path."""

from dataclasses import replace
import math

import numpy as np
import pinocchio as pin
import pytest
from robot_paths import cap_spiral

from curved_deposition.geometry.frames import part_axes_in_base, part_points_in_base
from curved_deposition.robot.ik import anchor_indices, blend, IKSettings, Solver
from curved_deposition.robot.registry import load_robot


@pytest.fixture(scope='module', params=['ur5', 'hexapod'])
def solver(request):
    """Return an IK solver of each robot kind."""
    return Solver(load_robot(request.param))


def targets(robot, toolpath):
    """Return world tips (n, 3) m and nozzle z axes of a toolpath at the default placement."""
    pose = robot.config.placement
    return robot.base_to_world(part_points_in_base(toolpath.points, pose),
                               -part_axes_in_base(toolpath.axes, pose))


def test_solve_reaches_random_targets_near_the_seed(solver):
    rng = np.random.default_rng(7)
    robot, s = solver.robot, solver.settings
    reached = rng.uniform(-0.15, 0.15, (30, robot.model.nq)) + robot.seed
    rotations, tips = robot.nozzle_frames(reached)
    for rotation, tip in zip(rotations, tips):
        q, ok = solver.solve(robot.seed, tip, rotation[:, 2])
        assert ok
        (fk_rotation,), (fk_tip,) = robot.nozzle_frames(q)
        assert np.linalg.norm(fk_tip - tip) < s.position_tolerance
        assert math.acos(min(1.0, fk_rotation[:, 2] @ rotation[:, 2])) < s.axis_tolerance
        assert np.all(q >= robot.ik_lower) and np.all(q <= robot.ik_upper)


def test_rotation_about_the_nozzle_axis_is_free(solver):
    robot = solver.robot
    (rotation,), (tip,) = robot.nozzle_frames(robot.seed)
    spun = rotation @ pin.rpy.rpyToMatrix(0.0, 0.0, 0.6)   # same axis, turned 0.6 rad about it
    assert np.allclose(spun[:, 2], rotation[:, 2])
    q, ok = solver.solve(robot.seed, tip, spun[:, 2])
    assert ok
    np.testing.assert_array_equal(q, robot.seed)           # nothing to do: no iteration moved it


def test_path_is_solved_without_branch_flips(solver):
    robot = solver.robot
    positions, directions = targets(robot, cap_spiral())
    q0, ok = solver.approach(positions[0], directions[0])
    assert ok
    ik = solver.solve_path(positions, directions, q0)
    assert ik.converged.all()
    assert ik.position_error.max() < solver.settings.position_tolerance
    assert ik.axis_error.max() < solver.settings.axis_tolerance
    assert ik.anchors < len(positions) / 4
    steps = np.abs(np.diff(ik.q, axis=0)).max(axis=0)
    assert np.all(steps < 0.1)                # 0.4 mm and < 2 deg per point: small joint steps
    assert robot.limit_problems(ik.q) == []


def test_strided_batch_matches_point_by_point_tracking():
    robot = load_robot('ur5')
    positions, directions = targets(robot, cap_spiral(max_tilt_deg=30.0))
    positions, directions = positions[:600], directions[:600]
    strided = Solver(robot)
    single = Solver(robot, replace(IKSettings.of(robot), stride=1))
    q0, _ = strided.approach(positions[0], directions[0])
    a = strided.solve_path(positions, directions, q0)
    b = single.solve_path(positions, directions, q0)
    assert a.converged.all() and b.converged.all()
    assert b.anchors == len(positions) and a.anchors < len(positions) / 4
    assert np.abs(a.q - b.q).max() < 1e-3     # the same branch and nearly the same free turn


def test_unreachable_target_is_reported_not_clipped():
    solver = Solver(load_robot('ur5'))
    q, ok = solver.solve(solver.robot.seed, np.array([2.0, 0.0, 0.3]), np.array([0, 0, -1.0]))
    assert not ok
    (_, ), (tip, ) = solver.robot.nozzle_frames(q)
    assert np.linalg.norm(tip - [2.0, 0.0, 0.3]) > 0.5


def test_joint_limits_bind_the_solution():
    lower = [-6.2831, -6.2831, -3.1415, -6.2831, -1.7, -6.2831]    # wrist 2 above -1.7 rad
    robot = load_robot('ur5', limits_position_lower=lower)
    solver = Solver(robot)
    (rotation,), (tip,) = robot.nozzle_frames(robot.seed + [0, 0, 0, 0, -0.4, 0])
    q, ok = solver.solve(robot.seed, tip, rotation[:, 2])
    assert q[4] >= -1.7 - 1e-12                 # the YAML limit, tighter than the URDF's
    assert robot.ik_lower[4] == -1.7


def test_anchors_follow_the_stride_travel_and_turns():
    n = 100
    fine = np.column_stack([np.arange(n) * 1e-4, np.zeros(n), np.zeros(n)])   # 0.1 mm steps
    down = np.tile([0.0, 0.0, -1.0], (n, 1))
    assert anchor_indices(fine, down, 32).tolist() == [0, 32, 64, 96, 99]
    coarse = fine * 4.0                                                       # 0.4 mm steps
    assert np.diff(anchor_indices(coarse, down, 32)).max() <= 30              # every 12 mm
    turning = down.copy()
    turning[50:] = [math.sin(0.3), 0.0, -math.cos(0.3)]                       # 17 deg kink
    assert 50 in anchor_indices(fine, turning, 32)


def test_blend_slerps_the_axis():
    a = (np.zeros(3), np.array([0.0, 0.0, 1.0]))
    b = (np.ones(3), np.array([1.0, 0.0, 0.0]))
    position, direction = blend(a, b, 0.5)
    np.testing.assert_allclose(position, 0.5)
    np.testing.assert_allclose(direction, [math.sqrt(0.5), 0.0, math.sqrt(0.5)])
