# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 22: the approach from home (or a given start state) and the retreat, timed by ruckig.

Checked on the samples, independently of the planner: every joint limit by finite differences
of the 250 Hz samples over the approach and the retreat; at rest at home (or at the given start
state) at the first sample and at home at the last; the nozzle on the line along the first
(last) point's nozzle axis, within the path tolerance, for the line's samples, and at rest at
approach.distance_mm above the point at its top; bead_mm flat outside the path.
"""

import numpy as np
import pytest
from robot_paths import cap_spiral

from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import part_axes_in_base, part_points_in_base
from curved_deposition.geometry.meshtools import segment_distances
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

ROBOTS = ('ur5', 'hexapod')
RATE = 250.0
MARGIN = 1e-6          # relative slack on the limits for finite-difference round-off
AWAY = np.array([0.4, -0.3, 0.25, 0.2, -0.35, 0.6])   # a start state away from the UR5's home


@pytest.fixture(scope='module')
def spiral():
    """Return a small cap spiral whose last point tilts the nozzle 30 deg."""
    return cap_spiral(radius=5.0, max_tilt_deg=30.0, spacing=1.0, step=0.5)


@pytest.fixture(scope='module', params=ROBOTS)
def planned(request, spiral):
    """Return (robot, plan) of the spiral from home for each robot."""
    robot = load_robot(request.param)
    return robot, plan_joints(spiral, robot)


def assert_within_limits(robot, positions):
    """Assert positions (k, j) at 250 Hz within every joint limit by finite differences."""
    limits = robot.limits
    assert np.all(positions >= limits.lower - MARGIN)
    assert np.all(positions <= limits.upper + MARGIN)
    derivative = positions
    for bound in (limits.velocity, limits.acceleration, limits.jerk):
        derivative = np.diff(derivative, axis=0) * RATE
        assert np.all(np.abs(derivative) <= bound * (1 + MARGIN))


def assert_at_rest(plan, sample, positions):
    """Assert the plan at rest at sample, at positions (j,), by its states and its samples."""
    np.testing.assert_allclose(plan.positions[sample], positions, atol=1e-12)
    np.testing.assert_allclose(plan.velocities[sample], 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.accelerations[sample], 0.0, atol=1e-12)
    k = sample % len(plan.positions)
    near = plan.positions[max(k - 1, 0):k + 2]
    assert np.abs(np.diff(near, axis=0)).max() * RATE < 0.01     # barely moving, rad/s


def line_samples(plan, kind):
    """Return the sample indices of the approach line (down) or the retreat line (up)."""
    count = int(round(plan.report[kind]['line_s'] * RATE))
    first, last = plan.path_span
    return np.arange(first - count, first + 1) if kind == 'approach' else \
        np.arange(last, last + count + 1)


def assert_on_axis_line(robot, plan, spiral, kind):
    """Assert the line's samples on the point's nozzle axis line, the top at the distance."""
    c = robot.config
    i = 0 if kind == 'approach' else -1
    point = part_points_in_base(spiral.points[[i]], plan.part_pose)[0]
    axis = part_axes_in_base(spiral.axes[[i]], plan.part_pose)[0]
    axis /= np.linalg.norm(axis)
    top = point + c.approach_distance_mm * 1e-3 * axis
    rows = line_samples(plan, kind)
    tips, axes = robot.nozzle(plan.positions[rows])
    distance = segment_distances(tips, np.repeat(point[None], len(tips), 0),
                                 np.repeat(top[None], len(tips), 0)) * 1e3
    assert distance.max() <= c.timing_path_tolerance_mm
    turned = np.degrees(np.arccos(np.clip(axes @ axis, -1.0, 1.0)))
    assert turned.max() <= c.timing_axis_tolerance_deg
    far = 0 if kind == 'approach' else -1                 # the line's top, at rest
    tolerance = c.ik_position_tolerance_mm * 1e-3
    np.testing.assert_allclose(tips[far], top, atol=tolerance)
    assert_at_rest(plan, int(rows[far]), plan.positions[rows[far]])
    height = (tips - point) @ axis
    assert np.all(np.diff(height) <= 1e-9) if kind == 'approach' else \
        np.all(np.diff(height) >= -1e-9)                  # straight down, straight up


def test_approach_and_retreat_keep_the_limits_and_start_and_end_at_home(planned):
    robot, plan = planned
    first, last = plan.path_span
    assert 0 < first < last < len(plan.times) - 1
    assert_within_limits(robot, plan.positions[:first + 1])
    assert_within_limits(robot, plan.positions[last:])
    assert_within_limits(robot, plan.positions)            # and across the joins
    assert_at_rest(plan, 0, robot.home_joints)
    assert_at_rest(plan, -1, robot.home_joints)
    report = plan.summary()
    assert report['approach']['from'] == 'home' and report['retreat']['to'] == 'home'
    for kind, rows in (('approach', slice(0, first + 1)), ('retreat', slice(last, None))):
        seconds = (len(plan.times[rows]) - 1) / RATE
        assert report[kind]['duration_s'] == pytest.approx(seconds)
        assert report[kind]['duration_s'] == pytest.approx(
            report[kind]['joint_move_s'] + report[kind]['line_s'])
        assert max(report[kind]['limit_usage'].values()) <= 1.0
    assert report['duration_s'] == pytest.approx(plan.times[-1])
    assert report['path_duration_s'] == pytest.approx(plan.times[last] - plan.times[first])


@pytest.mark.parametrize('kind', ('approach', 'retreat'))
def test_nozzle_comes_down_and_rises_along_the_axis(planned, spiral, kind):
    robot, plan = planned
    assert_on_axis_line(robot, plan, spiral, kind)


def test_bead_is_flat_outside_the_path(planned, spiral):
    _, plan = planned
    first, last = plan.path_span
    assert np.all(plan.bead_mm[:first + 1] == 0.0)
    assert np.all(plan.bead_mm[last:] == plan.bead_mm[-1])
    assert plan.bead_mm[-1] == pytest.approx(spiral.length_mm, rel=5e-3)
    assert plan.path_times[0] == pytest.approx(plan.times[first], abs=1.0 / RATE)


def test_a_given_start_state_is_honoured(spiral):
    robot = load_robot('ur5')
    start = robot.home_joints + AWAY
    plan = plan_joints(spiral, robot, start=start, start_name='start_state')
    assert_at_rest(plan, 0, start)
    assert_at_rest(plan, -1, robot.home_joints)
    assert_within_limits(robot, plan.positions)
    assert plan.report['approach']['from'] == 'start_state'
    assert_on_axis_line(robot, plan, spiral, 'approach')
    home = plan_joints(spiral, robot)
    assert plan.report['approach']['joint_move_s'] != home.report['approach']['joint_move_s']
    np.testing.assert_allclose(plan.positions[plan.on_path], home.positions[home.on_path])


def test_without_return_home_it_stays_above_the_last_point(spiral):
    robot = load_robot('ur5', approach_return_home=False)
    plan = plan_joints(spiral, robot)
    assert plan.report['retreat']['to'] == 'above the last point'
    assert plan.report['retreat']['joint_move_s'] == 0.0
    assert_on_axis_line(robot, plan, spiral, 'retreat')     # it ends at the line's top


@pytest.mark.parametrize('start, message', [
    (np.zeros(5), 'the start state has 5 joint values; ur5 has 6'),
    (np.array([0.0, 0.0, 4.0, 0.0, 0.0, 0.0]), 'elbow_joint = 4.0000 outside'),
    (np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]), 'not a finite number'),
])
def test_a_bad_start_state_is_refused_in_one_line(spiral, start, message):
    with pytest.raises(PlanError, match=message) as caught:
        plan_joints(spiral, 'ur5', start=start)
    assert '\n' not in str(caught.value)
