# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The planner and executor nodes as separate processes, driven by a real rclpy client.

Each test has its own ROS domain (see conftest.py). Parts are planned with coarse layers and
spacing so the module stays around a minute.
"""

import json
from pathlib import Path
import struct
import time
import weakref

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import numpy as np
import pytest
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import trimesh
from visualization_msgs.msg import MarkerArray

from curved_deposition.geometry import parts
from curved_deposition.outputs.plan_folder import read_plan_folder
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.node_support import follow_joint_trajectory, LATCHED
from curved_deposition.ros.node_support import NO_CONTROL_MSGS
from curved_deposition_interfaces.action import PlanDeposition as PlanAction
from curved_deposition_interfaces.msg import ExecutionStatus
from curved_deposition_interfaces.srv import PlanDeposition

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / 'samples' / 'domed_star.stl'
COARSE = {'layer_height_m': 0.0008, 'spacing_m': 0.0008}
PLANNER = 'curved_deposition.ros.planner_node'
DISCOVERY_SETTLE_S = 1.0  # s for a server to match a new client's readers
SERVICE_CLIENTS = weakref.WeakKeyDictionary()  # test node -> its plan_deposition client
EXECUTOR = 'curved_deposition.ros.executor_node'
FOLLOW = '/executor/follow_joint_trajectory'


def bundled_part(tmp_path: Path) -> Path:
    """Return the bundled sample part, or the same part generated when samples/ lacks it."""
    if SAMPLE.is_file():
        return SAMPLE
    path = tmp_path / 'parts' / 'domed_star.stl'
    path.parent.mkdir(exist_ok=True)
    parts.domed_star().export(path)
    return path


def planner_args(tmp_path: Path, *allowed: Path, extra: tuple = ()) -> list:
    """Return the --ros-args of a planner writing into tmp_path/out."""
    folders = ', '.join(f'"{folder}"' for folder in allowed)
    return ['-p', f'allowed_directories:=[{folders}]', '-p', f'output_directory:={tmp_path}/out',
            *extra]


def call(client, request, timeout: float, *nodes):
    """Call the plan_deposition service and return the response.

    One service client per test node, given time after discovery to be matched both ways.
    """
    service = SERVICE_CLIENTS.get(client.node)
    if service is None:
        service = client.node.create_client(PlanDeposition, 'plan_deposition')
        assert service.wait_for_service(timeout_sec=30.0), '\n'.join(n.tail() for n in nodes)
        settled = time.monotonic() + DISCOVERY_SETTLE_S
        client.spin_until(lambda: time.monotonic() > settled, 10, 'discovery', *nodes)
        SERVICE_CLIENTS[client.node] = service
    return client.wait_for(service.call_async(request), timeout, 'service reply', *nodes)


def test_service_plans_publishes_latched_and_executor_tracks(start_node, ros_client, tmp_path):
    part = bundled_part(tmp_path)
    planner = start_node(PLANNER, *planner_args(tmp_path, part.parent))
    executor = start_node(EXECUTOR, '-p', 'max_run_s:=3.0', '-p', 'publish_rate_hz:=50.0')
    states, statuses = [], []
    ros_client.node.create_subscription(JointState, '/joint_states', states.append, 10)
    ros_client.node.create_subscription(ExecutionStatus, '/deposition_execution',
                                        statuses.append, LATCHED)
    response = call(ros_client, PlanDeposition.Request(part_path=str(part), return_trajectory=True,
                                                       **COARSE), 120, planner)
    assert response.success and response.error_code == response.SUCCESS, response.message
    summary = response.summary
    assert sorted(Path(f).name for f in response.output_files) == [
        'summary.json', 'toolpath.csv', 'trajectory.csv']
    assert all(Path(f).parent == Path(summary.output_directory) for f in response.output_files)
    folder = read_plan_folder(Path(summary.output_directory))
    placement = np.asarray(json.loads(summary.summary_json)['robot']['part_pose'])

    # The Path is the planned toolpath in metres in the robot base frame, z axis on the nozzle.
    points, axes = cv.path_arrays(response.path)
    assert len(points) == summary.path_points == len(folder.toolpath.points)
    expected = cv.part_points_in_base(folder.toolpath.points, placement)
    assert np.abs(points - expected).max() < 2e-9       # toolpath.csv keeps 1 nm
    expected_axes = cv.part_axes_in_base(folder.toolpath.axes, placement)
    assert np.abs(axes - expected_axes).max() < 1e-5
    assert response.path.header.frame_id == 'base_link'
    assert summary.path_length_m == pytest.approx(folder.toolpath.length_mm * 1e-3)
    assert summary.travel_moves == 0

    trajectory = response.trajectory
    assert list(trajectory.joint_names) == list(folder.joints.joint_names)
    assert len(trajectory.points) == summary.trajectory_points > 1
    times, positions, _ = cv.trajectory_arrays(trajectory)
    assert times[-1] == pytest.approx(summary.duration_s)
    assert np.allclose(positions, folder.joints.positions, atol=1e-6)

    # A subscriber that joins after the call still gets the latched path and trajectory.
    late = []
    ros_client.node.create_subscription(PathMsg, '/deposition_path', late.append, LATCHED)
    late_trajectory = []
    ros_client.node.create_subscription(JointTrajectory, '/deposition_trajectory',
                                        late_trajectory.append, LATCHED)
    markers = []
    ros_client.node.create_subscription(MarkerArray, '/deposition_markers', markers.append,
                                        LATCHED)
    extrusion = []
    ros_client.node.create_subscription(JointTrajectory, '/deposition_extrusion',
                                        extrusion.append, LATCHED)
    ros_client.spin_until(lambda: late and late_trajectory and markers and extrusion, 20,
                          'late /deposition_path, trajectory, markers and extrusion', planner)
    # The extruder's trajectory: metres of bead at the joint trajectory's stamps (issue 9).
    assert list(extrusion[0].joint_names) == ['extruder']
    bead_times, bead_m, bead_rate = cv.trajectory_arrays(extrusion[0])
    assert np.array_equal(bead_times, times)
    assert np.allclose(bead_m[:, 0], folder.joints.bead_mm * 1e-3, atol=1e-9)
    assert bead_m[-1, 0] == pytest.approx(summary.path_length_m, rel=5e-3)
    assert np.all(bead_rate[:, 0] >= -1e-12)
    assert len(late[0].poses) == summary.path_points
    strips = markers[0].markers[1:]          # the first one clears older markers
    assert len(strips) == summary.layers
    assert sum(len(m.points) for m in strips) == summary.path_points

    # The executor runs the trajectory, publishes joint states and reports its tracking error.
    def done():
        return any(s.state == ExecutionStatus.DONE for s in statuses)
    ros_client.spin_until(done, 60, 'executor DONE status', planner, executor)
    final = [s for s in statuses if s.state == ExecutionStatus.DONE][-1]
    tolerance_m = json.loads(summary.summary_json)['robot']['path_tolerance_mm'] * 1e-3
    assert 0.0 <= final.max_tracking_error_m < tolerance_m, final.message
    assert final.trajectory_points == summary.trajectory_points
    # measured over the path's samples (the approach from home and the retreat lie off it)
    robot = json.loads(summary.summary_json)['robot']
    path_samples = round(robot['path_duration_s'] * robot['sample_rate_hz']) + 1
    assert path_samples <= final.executed_points < summary.trajectory_points
    assert states and list(states[-1].name) == list(trajectory.joint_names)
    assert np.allclose(states[-1].position, positions[-1], atol=1e-9)
    assert 'max tracking error' in executor.output()


def helper_processes(pid: int) -> set:
    """Return the PIDs of a process's children (the planner's helpers, ``parallel``)."""
    return {int(child) for task in Path(f'/proc/{pid}/task').iterdir()
            for child in (task / 'children').read_text().split()}


def running(pid: int) -> bool:
    """Tell whether a process is alive (not gone, not a zombie left to be reaped)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


@pytest.mark.parametrize('helpers', [False, True], ids=['one_process', 'with_helpers'])
def test_action_feedback_cancel_and_busy_refusal(start_node, ros_client, tmp_path, helpers):
    # with_helpers: the star's layers shared with a helper process, as a big part's are
    part = bundled_part(tmp_path)
    extra = ('-p', 'workers:=2', '-p', 'workers_min_path_m:=0.0') if helpers else ()
    planner = start_node(PLANNER, *planner_args(tmp_path, part.parent, extra=extra))
    client = ActionClient(ros_client.node, PlanAction, 'plan_deposition')
    assert client.wait_for_server(timeout_sec=30.0), planner.tail()
    # The client sees the server before the server has matched the client's response reader
    # (Fast DDS discovery is not symmetric); a goal sent at once can lose its acceptance reply.
    settled = time.monotonic() + DISCOVERY_SETTLE_S
    ros_client.spin_until(lambda: time.monotonic() > settled, 10, 'discovery', planner)

    feedback = []
    goal = PlanAction.Goal(part_path=str(part), **COARSE)
    handle = ros_client.wait_for(client.send_goal_async(goal, feedback_callback=feedback.append),
                                 30, 'goal acceptance', planner)
    assert handle.accepted
    result = ros_client.wait_for(handle.get_result_async(), 120, 'action result', planner)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.success and result.result.error_code == result.result.SUCCESS
    assert len(result.result.path.poses) == 0       # not asked for: only on the latched topic
    assert result.result.summary.path_points > 0 and len(result.result.output_files) == 3
    stages = [f.feedback.stage for f in feedback]
    assert {'layers', 'fill', 'path'} <= set(stages), stages
    assert all(0.0 <= f.feedback.stage_progress <= 1.0 for f in feedback)

    # Fine settings take seconds: cancel once planning is under way; meanwhile a service call is
    # refused as busy.
    feedback.clear()
    slow = PlanAction.Goal(part_path=str(part), layer_height_m=0.0003, spacing_m=0.0003)
    handle = ros_client.wait_for(client.send_goal_async(slow, feedback_callback=feedback.append),
                                 30, 'goal acceptance', planner)
    ros_client.spin_until(lambda: feedback, 30, 'feedback', planner)
    busy = call(ros_client, PlanDeposition.Request(part_path=str(part), **COARSE), 30, planner)
    assert not busy.success and busy.error_code == busy.BUSY, busy.message
    assert busy.message.startswith('planner busy'), busy.message
    asked = time.monotonic()
    ros_client.wait_for(handle.cancel_goal_async(), 10, 'cancel reply', planner)
    result = ros_client.wait_for(handle.get_result_async(), 30, 'cancelled result', planner)
    waited = time.monotonic() - asked
    assert result.status == GoalStatus.STATUS_CANCELED, result.result.message
    assert not result.result.success and 'cancelled' in result.result.message
    assert result.result.error_code == result.result.CANCELLED
    stopped_after = float(result.result.message.rsplit('after ', 1)[1].split(' s')[0])
    assert stopped_after < 1.0 and waited < 3.0, (stopped_after, waited)

    # The node still plans afterwards.
    ok = call(ros_client, PlanDeposition.Request(part_path=str(part), **COARSE), 120, planner)
    assert ok.success, ok.message
    children = helper_processes(planner.process.pid)
    assert len(children) == (1 if helpers else 0), children
    planner.stop()
    deadline = time.monotonic() + 5.0
    while any(map(running, children)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(running, children))      # the helpers stop with the node


def write_bad_parts(folder: Path) -> dict:
    """Write part files that must be refused; return name -> path."""
    folder.mkdir(parents=True)
    files = {'garbage': folder / 'garbage.stl', 'truncated': folder / 'truncated.stl',
             'open': folder / 'open.stl', 'big': folder / 'big.stl', 'text': folder / 'notes.txt',
             'dir': folder / 'looks_like.stl', 'good': folder / 'sphere.stl'}
    files['garbage'].write_bytes(b'solid broken\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n')
    files['truncated'].write_bytes(bytes(80) + struct.pack('<I', 1000) + bytes(120))
    sphere = parts.sphere()
    trimesh.Trimesh(sphere.vertices, sphere.faces[:-40]).export(files['open'])
    files['big'].write_bytes(b'\0' * (2 * 2**20))
    files['text'].write_text('not a mesh\n')
    files['dir'].mkdir()
    parts.sphere().export(files['good'])
    return files


def test_bad_requests_get_specific_messages_and_the_node_survives(start_node, ros_client,
                                                                  tmp_path):
    files = write_bad_parts(tmp_path / 'parts')
    outside = tmp_path / 'elsewhere' / 'sphere.stl'
    outside.parent.mkdir()
    parts.sphere().export(outside)
    planner = start_node(PLANNER, *planner_args(tmp_path, files['good'].parent,
                                                extra=('-p', 'max_file_mb:=1.0')))
    far = PoseStamped()
    far.pose.position.x = 1.2            # beyond the UR5 reach of 0.85 m
    far.pose.orientation.w = 1.0
    elsewhere = PoseStamped()
    elsewhere.header.frame_id = 'world'
    elsewhere.pose.orientation.w = 1.0
    zero = PoseStamped()
    zero.pose.orientation.w = 0.0
    sunk, against = PoseStamped(), PoseStamped()    # into the table; into the robot's base
    sunk.pose.position.x, sunk.pose.position.y, sunk.pose.position.z = 0.45, 0.11, -0.002
    against.pose.position.x = 0.05
    sunk.pose.orientation.w = against.pose.orientation.w = 1.0
    good = str(files['good'])
    code = PlanDeposition.Response
    cases = [
        ({'part_path': ''}, code.NOT_ALLOWED, 'part_path is empty'),
        ({'part_path': 'parts/sphere.stl'}, code.NOT_ALLOWED, 'must be absolute'),
        ({'part_path': str(outside)}, code.NOT_ALLOWED, 'outside the allowed directories'),
        ({'part_path': str(files['good'].parent / 'missing.stl')}, code.FILE_NOT_FOUND,
         'no such file'),
        ({'part_path': str(files['dir'])}, code.FILE_NOT_FOUND, 'not a regular file'),
        ({'part_path': str(files['text'])}, code.BAD_MESH, 'unsupported format'),
        ({'part_path': str(files['garbage'])}, code.BAD_MESH, 'holds no triangles'),
        ({'part_path': str(files['truncated'])}, code.BAD_MESH, 'truncated'),
        ({'part_path': str(files['open'])}, code.BAD_MESH, 'not watertight'),
        ({'part_path': str(files['big'])}, code.BAD_MESH, 'above max_file_mb'),
        ({'part_path': good, 'robot': 'abb_irb'}, code.INVALID_REQUEST, 'unknown robot'),
        ({'part_path': good, 'mode': 'vase'}, code.INVALID_REQUEST, 'mode must be one of'),
        ({'part_path': good, 'mode': 'shell'}, code.PLAN_FAILED, 'plan it in solid mode'),
        ({'part_path': good, 'layer_height_m': -0.001}, code.INVALID_REQUEST, 'must be > 0'),
        ({'part_path': good, 'use_part_pose': True, 'part_pose': elsewhere},
         code.INVALID_REQUEST, "in frame 'world'"),
        ({'part_path': good, 'use_part_pose': True, 'part_pose': zero}, code.INVALID_REQUEST,
         'zero quaternion'),
        ({'part_path': good, 'use_part_pose': True, 'part_pose': far, **COARSE},
         code.UNREACHABLE, 'ur5 cannot follow'),
        ({'part_path': good, 'use_part_pose': True, 'part_pose': sunk, **COARSE},
         code.COLLISION, 'into the table (its lowest point at z = -0.0020 m'),
        ({'part_path': good, 'use_part_pose': True, 'part_pose': against, **COARSE},
         code.COLLISION, 'part - base_link'),
        # the 3.2 mm sphere's curved layers tilt the nozzle 47 deg 2 mm above the table: the
        # holder (12 mm radius from 8 mm above the tip) would dip 1.6 mm into it
        ({'part_path': good, **COARSE}, code.COLLISION, 'holder - table'),
    ]
    for fields, error_code, expected in cases:
        response = call(ros_client, PlanDeposition.Request(**fields), 60, planner)
        assert not response.success and response.error_code == error_code, (fields, response)
        assert expected in response.message, (fields, response.message)
        assert len(response.path.poses) == 0
        assert planner.alive(), planner.tail()
    box = files['good'].parent / 'box.stl'
    parts.box().export(box)
    ok = call(ros_client, PlanDeposition.Request(part_path=str(box), return_trajectory=True,
                                                 **COARSE), 120, planner)
    assert ok.success, ok.message
    assert len(ok.path.poses) == ok.summary.path_points > 0


def move_executor(ros_client, action, trajectory, executor) -> None:
    """Bring the executor's joints to a trajectory's first point (one goal point at 0.5 s)."""
    mover = ActionClient(ros_client.node, action, FOLLOW)
    first = np.array([trajectory.points[0].positions])
    goal = action.Goal(trajectory=cv.joint_trajectory(
        trajectory.joint_names, np.array([0.5]), first, 0 * first, 0 * first, cv.make_header('')))
    handle = ros_client.wait_for(mover.send_goal_async(goal), 20, 'goal response', executor)
    result = ros_client.wait_for(handle.get_result_async(), 20, 'move to the start', executor)
    assert result.result.error_code == result.result.SUCCESSFUL, result.result.error_string


def test_with_execute_the_planner_sends_its_knots_to_the_controller_and_reports_the_result(
        start_node, ros_client, tmp_path):
    action = follow_joint_trajectory()
    if action is None:
        pytest.skip(NO_CONTROL_MSGS)
    part = bundled_part(tmp_path)
    planner = start_node(PLANNER, *planner_args(tmp_path, part.parent, extra=(
        '-p', 'execute:=true', '-p', f'controller_action:={FOLLOW}')))
    executor = start_node(EXECUTOR, '-p', 'time_scale:=4.0', '-p', 'play_topic:=false')
    statuses = []
    ros_client.node.create_subscription(ExecutionStatus, '/deposition_execution',
                                        statuses.append, LATCHED)
    request = PlanDeposition.Request(part_path=str(part), return_trajectory=True, **COARSE)
    response = call(ros_client, request, 180, planner, executor)
    trajectory = response.trajectory
    if not response.success:
        # The plan starts at the part, the executor's joints at home: refused as
        # joint_trajectory_controller (with a start check) would, the code named in the reply.
        assert response.error_code == response.PLAN_FAILED
        assert f'{FOLLOW}: INVALID_GOAL' in response.message, response.message
        assert 'start tolerance' in response.message
        move_executor(ros_client, action, trajectory, executor)
        response = call(ros_client, request, 180, planner, executor)
    assert response.success, response.message
    assert f'executed on {FOLLOW}: SUCCESSFUL' in response.message
    assert 'goal: ' in planner.output() and ' knots of ' in planner.output()
    final = statuses[-1]
    assert final.state == ExecutionStatus.DONE and 'SUCCESSFUL' in final.message
    knots = int(final.trajectory_points)
    assert 1 < knots < response.summary.trajectory_points / 3      # knots, not the samples
    assert final.duration_s == pytest.approx(response.summary.duration_s, abs=1e-6)
    tolerance_m = json.loads(response.summary.summary_json)['robot']['path_tolerance_mm'] * 1e-3
    assert 0.0 <= final.max_tracking_error_m <= tolerance_m, final.message

    # The plan action executes too, with feedback; cancelling it cancels the controller's goal.
    move_executor(ros_client, action, trajectory, executor)
    client = ActionClient(ros_client.node, PlanAction, 'plan_deposition')
    assert client.wait_for_server(timeout_sec=30.0)
    stages = []
    handle = ros_client.wait_for(client.send_goal_async(
        PlanAction.Goal(part_path=str(part), **COARSE),
        feedback_callback=lambda message: stages.append(message.feedback.stage)), 20,
        'plan goal response', planner)
    ros_client.spin_until(lambda: 'execute' in stages, 120, 'the execute stage', planner)
    asked = time.monotonic()
    ros_client.wait_for(handle.cancel_goal_async(), 10, 'cancel response', planner)
    result = ros_client.wait_for(handle.get_result_async(), 20, 'cancelled result', planner)
    assert result.status == GoalStatus.STATUS_CANCELED, result.result.message
    assert result.result.error_code == result.result.CANCELLED
    assert time.monotonic() - asked < 2.0
    ros_client.spin_until(lambda: 'goal CANCELED' in statuses[-1].message, 10,
                          'the cancelled goal in the executor', executor)
