# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The knots a controller is sent, and the simulated FollowJointTrajectory controller (issue 22).

The knots' quintic, as joint_trajectory_controller interpolates it, is checked independently of
knot_rows: forward kinematics at 1 kHz against the path polyline, finite differences at the
plan's sample rate and the quintic's own velocities and accelerations against the limits.
"""

import numpy as np
import pytest
from robot_paths import cap_spiral

from curved_deposition.geometry.frames import m_to_mm, part_points_in_base
from curved_deposition.robot.controller import follow_run, GoalError, knot_rows
from curved_deposition.robot.controller import Settings, SimulatedJoints, tolerances
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.quintic import through_points
from curved_deposition.robot.registry import load_robot
from curved_deposition.robot.timing import finite_difference_check
from curved_deposition.ros.loopback import Polyline

SETTINGS = Settings(start_tolerance=0.01, path_tolerance=0.0, goal_tolerance=0.0,
                    stopped_velocity_tolerance=0.01, goal_time_s=0.0, control_rate_hz=250.0)


@pytest.fixture(scope='module', params=('ur5', 'hexapod'))
def planned(request):
    """Return (robot, toolpath, joint plan) of a tilted cap spiral the timing was not tuned on."""
    robot = load_robot(request.param)
    toolpath = cap_spiral(radius=12.0, max_tilt_deg=35.0, step=0.3)
    return robot, toolpath, plan_joints(toolpath, robot)


def test_the_knots_quintic_keeps_the_nozzle_on_the_path_and_the_joints_in_limits(planned):
    robot, toolpath, plan = planned
    rows = knot_rows(plan.times, plan.positions, plan.velocities, plan.accelerations,
                     robot.limits)
    assert rows[0] == 0 and rows[-1] == len(plan.times) - 1
    assert len(rows) < len(plan.times) / 3          # knots, not the 250 Hz samples
    samples = (plan.times, plan.positions, plan.velocities, plan.accelerations)
    spline = through_points(*(a[rows] for a in samples))
    fine = np.arange(0.0, plan.times[-1], 1e-3)
    first, last = plan.times[plan.path_span[0]], plan.times[plan.path_span[1]]
    tips, _ = robot.nozzle(spline(fine[(fine >= first) & (fine <= last)]))   # the approach and
    path = Polyline(part_points_in_base(toolpath.points, plan.part_pose))  # retreat leave it
    tolerance = robot.config.timing_path_tolerance_mm
    assert m_to_mm(path.distances(tips)).max() <= tolerance
    check = finite_difference_check(plan.times, spline(plan.times), robot.limits)
    assert check['ok'], check
    unscaled = robot.config.limits_safety_scaling
    assert np.all(np.abs(spline(fine, 1)) <= robot.limits.velocity / unscaled)
    assert np.all(np.abs(spline(fine, 2)) <= robot.limits.acceleration / unscaled)
    assert np.all((spline(fine) >= robot.limits.lower) & (spline(fine) <= robot.limits.upper))


def wave(start: np.ndarray, duration: float, points: int = 50) -> tuple:
    """Return times, positions, velocities, accelerations of a motion at rest at its ends."""
    t = np.linspace(0.0, duration, points)
    phase = 2 * np.pi * t / duration
    amplitude = np.linspace(0.2, -0.3, len(start))
    q = start + amplitude * (1 - np.cos(phase))[:, None] / 2
    v = amplitude * (np.pi / duration) * np.sin(phase)[:, None]
    a = amplitude * (2 * np.pi ** 2 / duration ** 2) * np.cos(phase)[:, None]
    return t, q, v, a


def run(names, joints, points, goal_names=None, path=0.0, settings=SETTINGS, until=60.0):
    """Run a goal to its end on the joints; return (code, message, the run)."""
    unchecked = tolerances(names, [], 0.0, 0.0)
    path_tolerance = tolerances(names, [(names[0], path, 0.0)] if path else [], 0.0, 0.0)
    follow = follow_run(names, goal_names or names, points, joints, path_tolerance, unchecked,
                        settings)
    code, message = follow.advance(joints, until)
    return code, message, follow


def test_a_goal_runs_to_its_end_and_a_bad_one_is_refused():
    names = [f'j{k}' for k in range(6)]
    home = np.linspace(-1.0, 1.0, 6)
    joints = SimulatedJoints(home, np.full(6, 3.0))
    t, q, v, a = wave(home, 2.0)
    code, message, follow = run(names, joints, (t, q, v, a))
    assert code == 'SUCCESSFUL', message
    assert joints.positions == pytest.approx(q[-1], abs=1e-12)
    assert len(follow.visited) == pytest.approx(2.0 * 250, abs=2)
    # the columns are matched by name
    code, _, _ = run(names, SimulatedJoints(home, np.full(6, 3.0)),
                     (t, q[:, ::-1], v[:, ::-1], a[:, ::-1]), goal_names=names[::-1])
    assert code == 'SUCCESSFUL'
    with pytest.raises(GoalError) as refused:
        run(names, joints, (t, q, v, a), goal_names=names[:5] + ['elbow'])
    assert refused.value.code == 'INVALID_JOINTS' and 'elbow' in str(refused.value)
    far = SimulatedJoints(home + 0.05, np.full(6, 3.0))
    with pytest.raises(GoalError) as refused:
        run(names, far, (t, q, v, a))
    assert refused.value.code == 'INVALID_GOAL' and 'start tolerance' in str(refused.value)


def test_a_first_point_later_than_zero_is_reached_from_the_current_state():
    names = ['a', 'b']
    joints = SimulatedJoints(np.array([0.5, -0.5]), np.full(2, 3.0))
    code, message, _ = run(names, joints, (np.array([1.0]), np.array([[1.0, 1.0]]), None, None))
    assert code == 'SUCCESSFUL', message
    assert joints.positions == pytest.approx([1.0, 1.0])


def test_a_too_fast_goal_breaks_its_path_tolerance_or_its_goal_time():
    names = [f'j{k}' for k in range(6)]
    home = np.zeros(6)
    t, q, v, a = wave(home, 0.3)                  # peaks near 3.1 rad/s, joints limited to 1
    code, message, follow = run(names, SimulatedJoints(home, np.ones(6)), (t, q, v, a),
                                path=0.01)
    assert code == 'PATH_TOLERANCE_VIOLATED', message
    assert follow.time < 0.3
    late = Settings(**dict(vars(SETTINGS), goal_tolerance=1e-3, goal_time_s=0.05))
    t, q, v, a = wave(home, 0.3)
    q[-1] += 0.5                                   # the last point is far: arrival is late
    joints = SimulatedJoints(home, np.ones(6))
    names_goal = tolerances(names, [], late.goal_tolerance, 0.0)
    follow = follow_run(names, names, (t, q, v, a), joints, tolerances(names, [], 0.0, 0.0),
                        names_goal, late)
    code, message = follow.advance(joints, 5.0)
    assert code == 'GOAL_TOLERANCE_VIOLATED', message
    assert 0.3 + 0.05 < follow.time < 0.3 + 0.06


def test_tolerances_follow_joint_tolerance_semantics():
    names = ['a', 'b', 'c']
    bounds = tolerances(names, [('a', 0.5, 0.0), ('b', -1.0, 2.0)], 0.1, 0.0)
    assert bounds.position.tolist() == [0.5, np.inf, 0.1]
    assert bounds.velocity.tolist() == [np.inf, 2.0, np.inf]
    with pytest.raises(GoalError, match='unknown joint'):
        tolerances(names, [('z', 1.0, 0.0)], 0.0, 0.0)
