# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The executor node in its own process: the latched-topic loopback and FollowJointTrajectory.

Trajectories come from a real rclpy publisher, goals from a real action client; the goal from
a plan is the planner's knots (:func:`curved_deposition.robot.controller.plan_knots`).
"""

import time

from action_msgs.msg import GoalStatus
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.action import ActionClient
from robot_paths import cap_spiral
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from curved_deposition.robot.controller import plan_knots
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.loopback import Polyline
from curved_deposition.ros.node_support import follow_joint_trajectory, LATCHED
from curved_deposition.ros.node_support import NO_CONTROL_MSGS
from curved_deposition_interfaces.msg import ExecutionStatus

EXECUTOR = 'curved_deposition.ros.executor_node'
FOLLOW = '/executor/follow_joint_trajectory'


@pytest.fixture(scope='module')
def ur5():
    """Return the UR5 model the executor uses."""
    return load_robot('ur5')


def wave(robot, duration: float, points: int) -> tuple:
    """Return times (k,), positions and velocities (k, 6) of a smooth motion from the seed."""
    t = np.linspace(0.0, duration, points)
    phase = 2 * np.pi * t / duration
    amplitude = np.array([0.3, 0.2, -0.2, 0.3, 0.2, 0.5])
    q = robot.seed + amplitude * (1 - np.cos(phase))[:, None] / 2
    v = amplitude * (np.pi / duration) * np.sin(phase)[:, None]
    return t, q, v


def trajectory_message(robot, t, q, v) -> JointTrajectory:
    """Return a JointTrajectory with the joints in reversed order (the executor must reorder)."""
    names = list(robot.joint_names)[::-1]
    return cv.joint_trajectory(names, t, q[:, ::-1], v[:, ::-1], np.zeros_like(q),
                               cv.make_header(robot.base_frame))


def test_executor_tracks_a_trajectory_and_is_preempted(start_node, ros_client, ur5):
    executor = start_node(EXECUTOR, '-p', 'time_scale:=1.0', '-p', 'publish_rate_hz:=50.0')
    node = ros_client.node
    statuses, states = [], []
    node.create_subscription(ExecutionStatus, '/deposition_execution', statuses.append, LATCHED)
    node.create_subscription(JointState, '/joint_states', states.append, 10)
    path_pub = node.create_publisher(Path, '/deposition_path', LATCHED)
    trajectory_pub = node.create_publisher(JointTrajectory, '/deposition_trajectory', LATCHED)

    # A long run first: it must be pre-empted by the next trajectory.
    t, q, v = wave(ur5, 60.0, 200)
    ros_client.spin_until(lambda: statuses, 20, 'IDLE status', executor)
    assert statuses[0].state == ExecutionStatus.IDLE
    trajectory_pub.publish(trajectory_message(ur5, t, q, v))
    ros_client.spin_until(lambda: any(s.state == ExecutionStatus.RUNNING for s in statuses), 20,
                          'RUNNING status', executor)
    ros_client.spin_until(lambda: len(states) >= 5, 10, '/joint_states', executor)
    assert list(states[-1].name) == list(ur5.joint_names)

    # The planned path: forward kinematics of a dense sampling of the short motion.
    t, q, v = wave(ur5, 2.0, 400)
    positions, axes = ur5.nozzle(q)
    path_pub.publish(cv.path_message(positions, axes, cv.make_header(ur5.base_frame)))
    trajectory_pub.publish(trajectory_message(ur5, t, q, v))

    def done():
        return any(s.state == ExecutionStatus.DONE for s in statuses)
    ros_client.spin_until(done, 30, 'DONE status', executor)
    states_seen = [s.state for s in statuses]
    assert ExecutionStatus.PREEMPTED in states_seen
    assert states_seen.index(ExecutionStatus.PREEMPTED) < states_seen.index(ExecutionStatus.DONE)
    final = statuses[-1]
    assert final.state == ExecutionStatus.DONE and final.trajectory_points == 400
    assert final.progress == pytest.approx(1.0)
    assert final.duration_s == pytest.approx(2.0)
    assert 0.0 <= final.max_tracking_error_m < 1e-5, final.message   # 0.01 mm
    assert final.executed_points >= 400

    # /joint_states and the status are separate topics: the last state may land after DONE
    def at_the_end():
        return np.allclose(states[-1].position, q[-1], atol=1e-9)
    ros_client.spin_until(at_the_end, 10, 'final joint state', executor)

    # The executed nozzle path follows the planned one.
    executed = []
    node.create_subscription(Path, '/deposition_executed_path', executed.append, LATCHED)
    ros_client.spin_until(lambda: executed, 20, 'executed path', executor)
    points, z_axes = cv.path_arrays(executed[-1])
    assert 50 <= len(points) <= 150     # one pose per 50 Hz sample over 2 s
    assert Polyline(positions).distances(points).max() < 1e-5
    assert np.allclose(points[-1], positions[-1], atol=1e-9)
    assert np.allclose(z_axes[-1], axes[-1], atol=1e-6)


def test_executor_ignores_a_trajectory_for_other_joints(start_node, ros_client, ur5):
    executor = start_node(EXECUTOR)
    node = ros_client.node
    statuses = []
    node.create_subscription(ExecutionStatus, '/deposition_execution', statuses.append, LATCHED)
    trajectory_pub = node.create_publisher(JointTrajectory, '/deposition_trajectory', LATCHED)
    ros_client.spin_until(lambda: statuses, 20, 'IDLE status', executor)
    t, q, v = wave(ur5, 1.0, 10)
    wrong = cv.joint_trajectory([f'leg{i}' for i in range(1, 7)], t, q, v, np.zeros_like(q),
                                cv.make_header(ur5.base_frame))
    trajectory_pub.publish(wrong)
    ros_client.spin_until(lambda: 'ignored a /deposition_trajectory' in executor.output(), 20,
                          'the refusal in the log', executor)
    assert executor.alive()
    assert all(s.state == ExecutionStatus.IDLE for s in statuses)


def follow_action():
    """Return control_msgs' FollowJointTrajectory, skipping the test without control_msgs."""
    action = follow_joint_trajectory()
    if action is None:
        pytest.skip(NO_CONTROL_MSGS)
    return action


def follow_client(ros_client, action, executor):
    """Return an action client of the executor's FollowJointTrajectory server, connected."""
    client = ActionClient(ros_client.node, action, FOLLOW)
    ros_client.spin_until(lambda: client.server_is_ready(), 30, 'the action server', executor)
    return client


def send(ros_client, client, goal, executor, timeout: float = 60.0, feedback=None):
    """Send a goal; return (goal handle, result) once it is done."""
    handle = ros_client.wait_for(client.send_goal_async(goal, feedback_callback=feedback), 20,
                                 'goal response', executor)
    assert handle.accepted
    return handle, ros_client.wait_for(handle.get_result_async(), timeout, 'result',
                                       executor).result


def goal_of(action, names, t, q, v=None, a=None):
    """Return a FollowJointTrajectory goal of the given points (header stamp 0: start now)."""
    return action.Goal(trajectory=cv.joint_trajectory(
        list(names), t, q, np.zeros_like(q) if v is None else v,
        np.zeros_like(q) if a is None else a, cv.make_header('')))


def test_a_follow_joint_trajectory_goal_from_a_plan_tracks_the_path(start_node, ros_client, ur5):
    action = follow_action()
    toolpath = cap_spiral(radius=8.0, max_tilt_deg=30.0, step=0.3)
    plan = plan_joints(toolpath, ur5)
    rows = plan_knots(plan)
    executor = start_node(EXECUTOR, '-p', 'time_scale:=10.0')
    node = ros_client.node
    statuses, feedback = [], []
    node.create_subscription(ExecutionStatus, '/deposition_execution', statuses.append, LATCHED)
    client = follow_client(ros_client, action, executor)
    knots = [a[rows] for a in (plan.times, plan.positions, plan.velocities, plan.accelerations)]
    names = list(ur5.joint_names)

    _, result = send(ros_client, client, goal_of(action, names[:5] + ['elbow'], *knots),
                     executor)
    assert result.error_code == result.INVALID_JOINTS, result.error_string
    samples = (plan.times - plan.times[plan.path_span[0]], plan.positions, plan.velocities,
               plan.accelerations)
    on_path = [a[plan.path_span[0]:] for a in samples]
    _, result = send(ros_client, client, goal_of(action, names, *on_path), executor)
    assert result.error_code == result.INVALID_GOAL, result.error_string
    assert 'start tolerance' in result.error_string   # the path starts far from home

    path = cv.part_points_in_base(toolpath.points, plan.part_pose)
    header = cv.make_header(ur5.base_frame)
    node.create_publisher(Path, '/deposition_path', LATCHED).publish(
        cv.path_message(path, cv.part_axes_in_base(toolpath.axes, plan.part_pose), header))
    node.create_publisher(JointTrajectory, '/deposition_extrusion', LATCHED).publish(
        cv.extrusion_trajectory(plan.times, plan.bead_mm, header))   # the depositing span
    time.sleep(1.0)                                   # the executor keeps the latched topics
    start = time.monotonic()
    _, result = send(ros_client, client, goal_of(action, names, *knots), executor,
                     feedback=feedback.append)         # from home, as the plan starts
    assert result.error_code == result.SUCCESSFUL, result.error_string
    assert time.monotonic() - start >= plan.times[-1] / 10.0 - 0.1   # at the simulated rate
    final = statuses[-1]
    assert final.state == ExecutionStatus.DONE and 'SUCCESSFUL' in final.message
    on_path_s = plan.times[plan.path_span[1]] - plan.times[plan.path_span[0]]
    assert final.executed_points >= 250 * on_path_s * 0.99     # every control step on the path
    assert 0.0 <= final.max_tracking_error_m <= 1e-4, final.message  # 0.1 mm
    last = feedback[-1].feedback
    assert list(last.joint_names) == names
    assert np.abs(np.asarray(last.error.positions)).max() < 1e-9     # loopback
    assert np.allclose(last.actual.positions, plan.positions[-1], atol=1e-6)


def test_a_goal_is_preempted_by_a_newer_one_and_stops_within_1_s_when_cancelled(
        start_node, ros_client, ur5):
    action = follow_action()
    executor = start_node(EXECUTOR, '-p', 'publish_rate_hz:=50.0')
    states = []
    ros_client.node.create_subscription(JointState, '/joint_states', states.append, 10)
    client = follow_client(ros_client, action, executor)
    names = list(ur5.joint_names)
    t, q, v = wave(ur5, 30.0, 300)
    first = ros_client.wait_for(client.send_goal_async(goal_of(action, names, t, q, v)), 20,
                                'goal response', executor)
    ros_client.spin_until(lambda: len(states) > 20, 10, '/joint_states', executor)
    later = goal_of(action, names, t + 0.5, q, v)      # starts from where the first one is
    second = ros_client.wait_for(client.send_goal_async(later), 20, 'goal response', executor)
    result = ros_client.wait_for(first.get_result_async(), 10, 'pre-empted result', executor)
    assert result.status == GoalStatus.STATUS_ABORTED
    assert 'pre-empted' in result.result.error_string
    ros_client.spin_until(lambda: len(states) > 60, 10, 'more /joint_states', executor)
    moving = np.abs(np.asarray(states[-1].velocity)).max()
    assert moving > 1e-3
    asked = time.monotonic()
    ros_client.wait_for(second.cancel_goal_async(), 10, 'cancel response', executor)
    result = ros_client.wait_for(second.get_result_async(), 10, 'cancelled result', executor)
    assert result.status == GoalStatus.STATUS_CANCELED
    assert time.monotonic() - asked < 1.0
    count = len(states)
    ros_client.spin_until(lambda: len(states) > count + 10, 10, 'held /joint_states', executor)
    held = np.array([s.position for s in states[count:]])
    assert np.abs(held - held[0]).max() < 1e-12
