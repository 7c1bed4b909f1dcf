# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The loopback executor node in its own process, fed trajectories by a real rclpy publisher."""

from nav_msgs.msg import Path
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from curved_deposition.robot.registry import load_robot
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.loopback import Polyline
from curved_deposition.ros.node_support import LATCHED
from curved_deposition_interfaces.msg import ExecutionStatus

EXECUTOR = 'curved_deposition.ros.executor_node'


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
