# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 22: the planner node approaches from the request's start_state or the last /joint_states.

A real planner node in its own process and ROS domain (conftest.py); a 3-4 mm sphere keeps the
three plans short. A bad start state is INVALID_REQUEST in one line and the node keeps serving.
"""

import json
import time

import numpy as np
from sensor_msgs.msg import JointState
from test_ros_planner import call, PLANNER, planner_args

from curved_deposition.geometry import parts
from curved_deposition.robot.registry import load_robot
from curved_deposition.ros import conversions as cv
from curved_deposition_interfaces.srv import PlanDeposition

AWAY = np.array([0.4, -0.3, 0.25, 0.2, -0.35, 0.6])   # rad from the UR5's home
SETTLE_S = 1.0                                         # /joint_states publishing before a call


def state(names, positions) -> JointState:
    """Return a JointState of the given joints (rad)."""
    return JointState(name=list(names), position=[float(v) for v in positions])


def test_planner_approaches_from_the_start_state_or_the_last_joint_states(
        start_node, ros_client, tmp_path):
    part = tmp_path / 'box.stl'        # a small curved part puts the holder into the table
    parts.box(4.0, 4.0, 2.0).export(part)
    planner = start_node(PLANNER, *planner_args(tmp_path, tmp_path))
    ur5 = load_robot('ur5')
    names = list(ur5.joint_names)[::-1]                 # by name: any order will do
    start = ur5.home_joints + AWAY

    def plan(**fields):
        request = PlanDeposition.Request(part_path=str(part), return_trajectory=True, **fields)
        return call(ros_client, request, 120, planner)

    def first_and_last(response):
        times, positions, _ = cv.trajectory_arrays(response.trajectory)
        order = [list(response.trajectory.joint_names).index(n) for n in ur5.joint_names]
        robot = json.loads(response.summary.summary_json)['robot']
        return positions[0, order], positions[-1, order], robot['approach']['from']

    bad = plan(use_start_state=True, start_state=state(names[1:], start[::-1][1:]))
    assert not bad.success and bad.error_code == bad.INVALID_REQUEST
    assert bad.message.startswith('start_state: joints') and '\n' not in bad.message
    outside = plan(use_start_state=True, start_state=state(names, (start + 9.0)[::-1]))
    assert outside.error_code == outside.INVALID_REQUEST and 'outside' in outside.message

    given = plan(use_start_state=True, start_state=state(names, start[::-1]))
    assert given.success, given.message
    first, last, source = first_and_last(given)
    np.testing.assert_allclose(first, start, atol=1e-6)
    np.testing.assert_allclose(last, ur5.home_joints, atol=1e-6)
    assert source == 'start_state'

    # Without use_start_state, the last /joint_states the node received (the executor's).
    publisher = ros_client.node.create_publisher(JointState, '/joint_states', 10)
    current = ur5.home_joints - 0.5 * AWAY
    ros_client.spin_until(lambda: publisher.get_subscription_count() > 0, 20,
                          'the planner subscribing /joint_states', planner)
    settled = time.monotonic() + SETTLE_S

    def published():
        publisher.publish(state(names, current[::-1]))
        return time.monotonic() > settled
    ros_client.spin_until(published, 20, '/joint_states published', planner)
    latest = plan()
    assert latest.success, latest.message
    first, last, source = first_and_last(latest)
    np.testing.assert_allclose(first, current, atol=1e-6)
    np.testing.assert_allclose(last, ur5.home_joints, atol=1e-6)
    assert source == 'joint_states'
