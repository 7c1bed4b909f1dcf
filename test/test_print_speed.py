# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 9 acceptance: the domed star and the 20 mm flat-top dome deposit at print speed.

For the UR5 and the hexapod, measured here from the trajectory itself, not from the report:
bead length / time on the path >= 0.8 x the print speed (the approach from home and the
retreat, issue 22, lay no bead: flat there); every 250 Hz sample within the position,
velocity, acceleration and jerk limits (finite differences); the nozzle within 0.1 mm of the
path; the nozzle axis within the cone of the layer normal and within max_tilt_deg of +Z;
``bead_mm`` non-decreasing, ending within 0.5 % of the depositing path length, its rate within
5 % of the nozzle speed from forward kinematics wherever the nozzle deposits; the G-code feed
rates take the robot's timing. The 3-4 mm analogs (sphere, icosahedron, spinning top, queen)
run slower, but their nozzle too stays on the path with its axis in the cone at every sample
(between joint knots the UR5's axis once leaned 2.4 deg past its planned field, out of it).
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.axis import CONE_MARGIN_DEG
from curved_deposition.geometry.meshtools import segment_distances
from curved_deposition.outputs.gcode import MachineConfig, read_gcode, write_gcode
from curved_deposition.pipeline import plan_mesh
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.model import robot_names, RobotConfig
from curved_deposition.robot.registry import load_robot

ROBOTS = ('ur5', 'hexapod')
PARTS = {'domed_star': parts.domed_star, 'flat_top_dome': parts.flat_top_dome}
SMALL_PARTS = {'sphere': parts.sphere, 'icosahedron': parts.icosahedron,
               'spinning_top': parts.spinning_top, 'queen': parts.queen}
NEIGHBOURS = 8           # path points whose segments are searched for each sample
AXIS_SLACK_DEG = 0.5     # path points by time, not by the plan's path parameter


@pytest.fixture(scope='module', params=sorted(PARTS))
def part(request):
    """Return (name, toolpath, planner config) of each part."""
    config = PlannerConfig.load()
    return request.param, plan_mesh(PARTS[request.param](), config).toolpath, config


@pytest.fixture(scope='module', params=ROBOTS)
def planned(request, part):
    """Return (robot, toolpath, config, joint plan) for each part and robot."""
    name, toolpath, config = part
    robot = load_robot(request.param)
    return robot, toolpath, config, plan_joints(toolpath, robot)


@pytest.fixture(scope='module', params=sorted(SMALL_PARTS))
def small_part(request):
    """Return (toolpath, planner config) of each 3-4 mm analog."""
    config = PlannerConfig.load()
    return plan_mesh(SMALL_PARTS[request.param](), config).toolpath, config


@pytest.fixture(scope='module', params=ROBOTS)
def small_planned(request, small_part):
    """Return (robot, toolpath, config, joint plan) for each small analog and robot."""
    toolpath, config = small_part
    robot = load_robot(request.param)
    return robot, toolpath, config, plan_joints(toolpath, robot)


def nozzle_in_part(robot, plan):
    """Tips (k, 3) mm and unit axes (k, 3), part frame, of the samples on the path (FK)."""
    tips, axes = robot.nozzle(plan.positions[plan.on_path])
    rotation, origin = plan.part_pose[:3, :3], plan.part_pose[:3, 3]
    return (tips - origin) @ rotation * 1e3, axes @ rotation


def nearest_segments(toolpath, tips):
    """Return the distance (k,) mm from each tip to the path polyline."""
    points = toolpath.points
    _, near = cKDTree(points).query(tips, k=NEIGHBOURS)
    start = np.clip(np.concatenate([near - 1, near], axis=1), 0, len(points) - 2)
    distance = segment_distances(tips[:, None, :], points[start], points[start + 1])
    return distance.min(axis=1)


def normals_at_sample_times(toolpath, plan):
    """Return the unit layer normals (k, 3) where the plan puts each sample on the path.

    From the times the nozzle passes each path point, linear between two points. The normal
    at the nearest point in space will not do: where a ring turns tightly (an icosahedron's
    apex) the normal turns 20 deg within the 0.1 mm the nozzle may cut the corner by.
    """
    position = np.interp(plan.times[plan.on_path], plan.path_times,
                         np.arange(len(toolpath.points)))
    point = np.clip(np.floor(position).astype(int), 0, len(toolpath.points) - 2)
    fraction = (position - point)[:, None]
    normals = toolpath.layer_normals
    between = (1.0 - fraction) * normals[point] + fraction * normals[point + 1]
    return between / np.linalg.norm(between, axis=1, keepdims=True)


def test_bead_is_laid_at_print_speed(planned):
    robot, toolpath, _, plan = planned
    first, last = plan.path_span                  # the approach and retreat lay no bead
    ratio = plan.bead_mm[-1] / (plan.times[last] - plan.times[first]) / \
        robot.config.print_speed_mm_s
    assert ratio >= 0.8, plan.summary()['binding']
    assert plan.summary()['print_speed_ratio'] == pytest.approx(ratio)


def test_every_sample_is_within_the_joint_limits(planned):
    robot, _, _, plan = planned
    dt = np.diff(plan.times)
    assert np.allclose(dt, 1.0 / 250.0)
    limits = robot.limits
    assert np.all(plan.positions >= limits.lower) and np.all(plan.positions <= limits.upper)
    derivative = plan.positions
    for bound in (limits.velocity, limits.acceleration, limits.jerk):
        derivative = np.diff(derivative, axis=0) / dt[0]
        assert np.abs(derivative / bound).max() <= 1.0 + 1e-6


def test_nozzle_follows_the_path_with_its_axis_in_the_cone(planned):
    assert_on_path_in_cone(*planned)


def test_small_parts_keep_the_axis_in_the_cone(small_planned):
    assert_on_path_in_cone(*small_planned)
    robot, _, _, plan = small_planned
    assert plan.summary()['max_planned_axis_error_deg'] <= robot.config.timing_axis_tolerance_deg


def test_robots_follow_the_axis_within_the_field_margin():
    # the field keeps CONE_MARGIN_DEG inside the cone; a robot may lean at most that far off it
    for name in robot_names():
        assert RobotConfig.load(name).timing_axis_tolerance_deg <= CONE_MARGIN_DEG


def assert_on_path_in_cone(robot, toolpath, config, plan):
    """Assert every sample's nozzle within 0.1 mm of the path, its axis in the cone and tilt."""
    tips, axes = nozzle_in_part(robot, plan)
    assert nearest_segments(toolpath, tips).max() <= 0.1
    normals = normals_at_sample_times(toolpath, plan)
    off = np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', axes, normals), -1.0, 1.0)))
    assert off.max() <= config.axis_tolerance_deg + AXIS_SLACK_DEG
    tilt = np.degrees(np.arccos(np.clip(axes[:, 2], -1.0, 1.0)))
    assert tilt.max() <= config.max_tilt_deg + 1e-6
    summary = plan.summary()
    assert summary['axis_deviation_p95_deg'] <= summary['axis_deviation_max_deg'] <= \
        config.axis_tolerance_deg


def test_bead_follows_the_nozzle(planned):
    robot, toolpath, _, plan = planned
    first, last = plan.path_span
    assert np.all(plan.bead_mm[:first + 1] == 0.0)           # flat during the approach ...
    assert np.all(plan.bead_mm[last:] == plan.bead_mm[-1])    # ... and the retreat
    bead = plan.bead_mm[plan.on_path]
    assert bead[0] == 0.0 and np.all(np.diff(bead) >= 0.0)
    assert abs(bead[-1] / toolpath.length_mm - 1.0) <= 0.005
    tips, _ = nozzle_in_part(robot, plan)
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) * 250.0
    rate = np.diff(bead) * 250.0
    moving = speed > 1.0                 # every move of these parts deposits
    assert np.abs(rate[moving] / speed[moving] - 1.0).max() <= 0.05


def test_gcode_feeds_follow_the_robot(planned, tmp_path):
    robot, toolpath, config, plan = planned
    machine = MachineConfig.load(max_rotary_speed_deg_s=1e6, max_rotary_accel_deg_s2=1e9)
    moving = np.diff(plan.path_times)
    assert np.all(moving >= 0.0) and plan.path_times[-1] <= plan.times[-1]
    write_gcode(toolpath, tmp_path / 'part.gcode', machine, config, move_times=moving)
    feeds = read_gcode(tmp_path / 'part.gcode').f[1:]
    assert (60.0 / feeds).sum() == pytest.approx(plan.path_times[-1] - plan.path_times[0],
                                                 rel=1e-3)
