# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 7: plan_joints on synthetic and planned parts, checked independently of the planner.

Acceptance (issue 3), for the UR5 and the hexapod on the sphere, the domed star and the dome
shell: forward kinematics of every IK solution within 0.01 mm and 0.1 deg of its path point;
the trajectory, sampled at >= 250 Hz, within every joint position, velocity, acceleration and
jerk limit (finite differences); the nozzle within the path tolerance at every sample of the
path (distance to the path polyline, not to the planner's own chords); at rest at both ends
(at home: the trajectory now comes from home and returns there, issue 22) and on the path's.
"""

import numpy as np
import pytest
from robot_paths import cap_spiral

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import UnreachableError
from curved_deposition.geometry import parts
from curved_deposition.geometry.frames import part_axes_in_base, part_points_in_base
from curved_deposition.outputs.plan_folder import write_trajectory_csv
from curved_deposition.pipeline import plan_mesh
from curved_deposition.robot.joints import plan_joints, search_offsets
from curved_deposition.robot.registry import load_robot
from curved_deposition.ros.loopback import Polyline

ROBOTS = ('ur5', 'hexapod')
# Small parts and, for the dome, coarse layers keep the suite fast (issue 3 allows it).
PARTS = {
    'sphere': (parts.sphere, {}),
    'domed_star': (parts.domed_star, {}),
    'dome_shell': (lambda: parts.dome_shell(diameter=10.0, thickness=1.6, edge_mm=0.5),
                   {'layer_height_mm': 0.8, 'spacing_mm': 0.8}),
}
MARGIN = 1e-6          # relative slack on the limits for finite-difference round-off


@pytest.fixture(scope='module', params=ROBOTS)
def robot(request):
    """Return each robot once per module."""
    return load_robot(request.param)


@pytest.fixture(scope='module')
def spiral():
    """Return the 2.6k-point cap spiral, axes tilted up to 45 deg."""
    return cap_spiral()


@pytest.fixture(scope='module')
def spiral_plan(robot, spiral):
    """Return the joint plan of the cap spiral for each robot."""
    return plan_joints(spiral, robot)


@pytest.fixture(scope='module', params=sorted(PARTS))
def planned_part(request):
    """Return (name, toolpath) of each planned sample part."""
    make, overrides = PARTS[request.param]
    return request.param, plan_mesh(make(), PlannerConfig.load(**overrides)).toolpath


def assert_acceptable(robot, toolpath, plan) -> None:
    """Check a joint plan against the acceptance criteria, independently of plan_joints."""
    c = robot.config
    points = part_points_in_base(toolpath.points, plan.part_pose)
    axes = part_axes_in_base(toolpath.axes, plan.part_pose)
    # forward kinematics of every IK solution (leg lengths for the hexapod)
    tips, fk_axes = robot.nozzle(plan.path_positions)
    assert np.linalg.norm(tips - points, axis=1).max() * 1e3 < 0.01
    cosine = np.clip(np.einsum('ni,ni->n', fk_axes, axes), -1.0, 1.0)
    assert np.degrees(np.arccos(cosine)).max() < 0.1
    # joint limits at >= 250 Hz by finite differences
    dt = np.diff(plan.times)
    assert dt.max() <= 1.0 / 250.0 + 1e-12 and np.allclose(dt, dt[0])
    limits = robot.limits
    assert np.all(plan.positions >= limits.lower - MARGIN)
    assert np.all(plan.positions <= limits.upper + MARGIN)
    derivative = plan.positions
    for bound in (limits.velocity, limits.acceleration, limits.jerk):
        derivative = np.diff(derivative, axis=0) / dt[0]
        assert np.all(np.abs(derivative) <= bound * (1 + MARGIN))
    # the nozzle stays within the tolerance of the path polyline at every sample on the path
    # (before it the approach from home, after it the retreat: test_approach.py)
    sampled, _ = robot.nozzle(plan.positions[plan.on_path])
    distance = Polyline(points, neighbours=32).distances(sampled) * 1e3
    assert distance.max() <= c.timing_path_tolerance_mm
    # at rest at both ends, at home; at rest at both ends of the path, on its first and last
    # points
    first, last = plan.path_span
    for array in (plan.velocities, plan.accelerations):
        np.testing.assert_allclose(array[[0, first, last, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.positions[[0, -1]], [robot.home_joints] * 2, atol=1e-12)
    ik_tolerance_m = c.ik_position_tolerance_mm * 1e-3
    np.testing.assert_allclose(sampled[[0, -1]], points[[0, -1]], rtol=0, atol=ik_tolerance_m)


def test_spiral_plan_is_acceptable(robot, spiral, spiral_plan):
    assert_acceptable(robot, spiral, spiral_plan)
    summary = spiral_plan.summary()
    for key in ('name', 'joints', 'duration_s', 'ik_seconds', 'ik_max_position_error_mm',
                'ik_max_axis_error_deg', 'max_joint_step_rad', 'max_path_deviation_mm',
                'limits_ok', 'unreachable'):
        assert key in summary
    assert summary['name'] == robot.name and summary['joints'] == list(robot.joint_names)
    assert summary['limits_ok'] and summary['unreachable'] == []
    assert summary['max_path_deviation_mm'] <= 0.1
    assert spiral_plan.path_positions.shape == (len(spiral.points), 6)
    assert summary['duration_s'] == pytest.approx(spiral_plan.times[-1])


def test_tool_speed_follows_the_print_speed_where_the_limits_allow(robot):
    gentle = cap_spiral(radius=80.0, max_tilt_deg=10.0, spacing=2.0)   # wide, slowly turning
    plan = plan_joints(gentle, robot)
    tips, _ = robot.nozzle(plan.positions[plan.on_path])     # the approach moves faster
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) * 1e3 * 250.0
    print_speed = robot.config.print_speed_mm_s
    assert speed.max() <= print_speed * 1.05      # the cap is per knot segment's chord
    assert np.mean(speed > 0.95 * print_speed) > 0.5
    assert plan.summary()['bead_share_at_print_speed'] > 0.5


def test_trajectory_csv_has_time_then_the_joints(spiral_plan, tmp_path):
    path = write_trajectory_csv(spiral_plan, tmp_path / 'trajectory.csv')
    header = path.read_text().splitlines()[0]
    assert header == ','.join(['t', *spiral_plan.joint_names, 'bead_mm'])
    table = np.loadtxt(path, delimiter=',', skiprows=1)
    assert table.shape == (len(spiral_plan.times), 8)
    np.testing.assert_allclose(table[:, 0], spiral_plan.times, atol=1e-6)
    np.testing.assert_allclose(table[:, 1:7], spiral_plan.positions, atol=1e-9)
    np.testing.assert_allclose(table[:, 7], spiral_plan.bead_mm, atol=1e-6)


def test_out_of_reach_placement_names_the_first_points(spiral):
    far = np.eye(4)
    far[:3, 3] = [1.6, 0.0, 0.0]                    # twice the UR5's reach
    with pytest.raises(UnreachableError) as caught:
        plan_joints(spiral, 'ur5', part_pose=far)
    message = str(caught.value)
    assert f'of {len(spiral.points)} path points' in message
    assert '#0 at (' in message and 'no IK solution' in message
    assert [p['index'] for p in caught.value.points] == [0, 1, 2, 3, 4]


def test_hexapod_out_of_stroke_names_the_leg(spiral):
    high = np.eye(4)
    high[:3, 3] = [0.0, 0.0, -0.42]                 # the platform would have to rise 0.15 m
    with pytest.raises(UnreachableError, match=r'leg\d = 0\.\d+ outside \[0\.4500, 0\.7200\]'):
        plan_joints(spiral, 'hexapod', part_pose=high)


def test_placement_search_finds_a_reachable_pose(spiral):
    robot = load_robot('ur5', placement_xyz_m=[0.95, 0.11, 0.0], placement_search=True,
                       placement_search_radius_m=0.3, placement_search_step_m=0.15)
    with pytest.raises(UnreachableError):
        plan_joints(spiral, load_robot('ur5', placement_xyz_m=[0.95, 0.11, 0.0]))
    plan = plan_joints(spiral, robot)
    moved = plan.part_pose[:3, 3] - [0.95, 0.11, 0.0]
    assert 0.0 < np.linalg.norm(moved) <= 0.3 + 1e-9
    assert plan.summary()['limits_ok']


def test_search_offsets_are_nearest_first():
    offsets = search_offsets(0.2, 0.1)
    norms = np.linalg.norm(offsets, axis=1)
    assert np.all(np.diff(norms) >= 0.0) and norms[0] == pytest.approx(0.1)
    assert norms.max() <= 0.2 + 1e-9 and len(offsets) == 32


@pytest.mark.parametrize('name', ROBOTS)
def test_planned_parts_are_acceptable(name, planned_part):
    robot = load_robot(name)
    _, toolpath = planned_part
    plan = plan_joints(toolpath, robot)
    assert_acceptable(robot, toolpath, plan)
