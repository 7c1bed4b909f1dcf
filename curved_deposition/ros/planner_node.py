# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 planner node: plan a part into one continuous deposition path and a joint trajectory.

Offers the service and the action ``plan_deposition`` (curved_deposition_interfaces) and
publishes, RELIABLE + TRANSIENT_LOCAL so late subscribers still get them, ``/deposition_path``
(nav_msgs/Path, metres, robot base frame, pose z axis = nozzle axis), ``/deposition_trajectory``
(trajectory_msgs/JointTrajectory), ``/deposition_markers`` (MarkerArray coloured by layer) and
``/deposition_extrusion`` (JointTrajectory of one joint ``extruder``: metres of bead laid, m/s,
at the trajectory's stamps).
The reply carries the summary, the output files and an error code; the Path and the trajectory
only when the request sets ``return_trajectory``. The trajectory starts at the request's
``start_state`` (with ``use_start_state``), else at the last ``/joint_states`` received, else
at the robot's home posture. One request is planned at a time; another one
meanwhile is refused with error code BUSY.

With the parameter ``execute`` true, every successful plan is also sent, as a
control_msgs/action/FollowJointTrajectory goal, to the action ``controller_action`` (the
executor's by default; ``/scaled_joint_trajectory_controller/follow_joint_trajectory`` for a UR
under ur_robot_driver), and the reply waits for its result: the message names the result code,
and a goal the controller refuses or fails is ``success`` false, PLAN_FAILED (cancelling the
plan action cancels the goal too). The goal holds the trajectory's knots (positions,
velocities, accelerations; :func:`curved_deposition.robot.controller.plan_knots`), which a
controller interpolating with quintics follows within the path tolerance, not every sample.
"""

from dataclasses import fields
import threading
import time
from typing import Callable, Optional

from nav_msgs.msg import Path
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanCancelled
from curved_deposition.geometry.frames import m_to_mm, mm_to_m
from curved_deposition.outputs.plan_folder import summary_json
from curved_deposition.robot.controller import plan_knots
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.node_support import declare_yaml_parameters, follow_joint_trajectory
from curved_deposition.ros.node_support import LATCHED, NO_CONTROL_MSGS, parameter_values, spin
from curved_deposition.ros.request import failure_kind, PlanOutcome, PlanRequest, RequestError
from curved_deposition.ros.request import run_request
from curved_deposition_interfaces.action import PlanDeposition as PlanAction
from curved_deposition_interfaces.msg import DepositionSummary
from curved_deposition_interfaces.srv import PlanDeposition

FEEDBACK_PERIOD_S = 0.1
SERVER_WAIT_S = 5.0       # how long the planner waits for the controller's action server
POLL_S = 0.02             # how often it looks at the goal's futures
CANCEL_WAIT_S = 5.0       # how long a cancelled goal may take to report its result


class FeedbackThrottle:
    """Progress callback for an action goal: feedback at most every 0.1 s, and cancellation."""

    def __init__(self, goal_handle, state: dict):
        self.goal_handle = goal_handle
        self.state = state
        self.last = ('', -1.0)

    def __call__(self, stage: str, fraction: float) -> None:
        """Raise PlanCancelled once a cancel was requested; else maybe publish feedback."""
        self.state['stage'] = stage
        if self.goal_handle.is_cancel_requested:
            raise PlanCancelled(f'cancelled during {stage}')
        now = time.monotonic()
        if stage != self.last[0] or now - self.last[1] >= FEEDBACK_PERIOD_S:
            self.goal_handle.publish_feedback(
                PlanAction.Feedback(stage=stage, stage_progress=float(min(max(fraction, 0), 1))))
            self.last = (stage, now)


class PlannerNode(Node):
    """The planner: parameters, service, action and latched publications."""

    def __init__(self):
        super().__init__('planner')
        declare_yaml_parameters(self, 'planner')
        self._busy = threading.Lock()
        self._current = {'file': '', 'stage': '', 'since': 0.0, 'cancel_asked': 0.0}
        self._joint_states: Optional[JointState] = None   # the last one: where the robot is
        self.create_subscription(JointState, '/joint_states', self._on_joint_states, 10)
        group = ReentrantCallbackGroup()
        self._path_pub = self.create_publisher(Path, '/deposition_path', LATCHED)
        self._trajectory_pub = self.create_publisher(JointTrajectory, '/deposition_trajectory',
                                                     LATCHED)
        self._marker_pub = self.create_publisher(MarkerArray, '/deposition_markers', LATCHED)
        self._extrusion_pub = self.create_publisher(JointTrajectory, '/deposition_extrusion',
                                                    LATCHED)
        self.create_service(PlanDeposition, 'plan_deposition', self._on_service,
                            callback_group=group)
        self._action = ActionServer(self, PlanAction, 'plan_deposition', self._on_goal,
                                    goal_callback=lambda goal: GoalResponse.ACCEPT,
                                    cancel_callback=self._on_cancel,
                                    callback_group=group)
        self._group = group
        self._follow = follow_joint_trajectory()
        self._controllers = {}               # action name -> ActionClient
        if self._follow is None:
            self.get_logger().info(NO_CONTROL_MSGS + ': execute is unavailable')
        self.get_logger().info('planner ready: service and action plan_deposition')

    def config(self) -> PlannerConfig:
        """Return the planner config from the node's current parameter values."""
        return PlannerConfig(**parameter_values(self, [f.name for f in fields(PlannerConfig)]))

    def _on_joint_states(self, state: JointState) -> None:
        """Keep the last joint state: a plan without start_state approaches from there."""
        self._joint_states = state

    def _start_state(self, request) -> Optional[tuple]:
        """(names, positions, source) of the request's start_state or the last /joint_states."""
        if request.use_start_state:
            state, source = request.start_state, 'start_state'
        elif self._joint_states is not None:
            state, source = self._joint_states, 'joint_states'
        else:
            return None
        return tuple(state.name), tuple(float(v) for v in state.position), source

    def _on_service(self, request, response):
        """Serve PlanDeposition: plan (or refuse) and fill the response."""
        self._plan(request, response, None)
        return response

    def _on_goal(self, goal_handle):
        """Run a PlanDeposition action goal with feedback; honour cancellation."""
        result = PlanAction.Result()
        self._plan(goal_handle.request, result, FeedbackThrottle(goal_handle, self._current))
        if result.error_code == result.CANCELLED:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _on_cancel(self, goal_handle) -> CancelResponse:
        """Accept every cancel request; the running plan stops at its next progress call."""
        self._current['cancel_asked'] = time.monotonic()
        return CancelResponse.ACCEPT

    def _plan_request(self, request) -> PlanRequest:
        """Turn a service request or action goal (SI units) into a PlanRequest (mm)."""
        pose, frame = None, ''
        if request.use_part_pose:
            try:
                pose = cv.pose_to_matrix(request.part_pose.pose)
            except ValueError as exc:
                raise RequestError('invalid_request', str(exc)) from exc
            frame = request.part_pose.header.frame_id
        return PlanRequest(part_path=request.part_path,
                           robot=request.robot or self.get_parameter('robot').value,
                           mode=request.mode,
                           layer_height_mm=float(m_to_mm(request.layer_height_m)),
                           spacing_mm=float(m_to_mm(request.spacing_m)),
                           part_pose=pose, part_frame=frame,
                           start_state=self._start_state(request))

    def _plan(self, message, reply, progress: Optional[Callable]) -> None:
        """Plan one request (srv Request or action Goal) into reply (Response or Result).

        Every failure becomes success=false, an error code and a message; no exception leaves
        this method.
        """
        if not self._busy.acquire(blocking=False):
            busy = self._current
            self._fail(reply, 'busy', f'planner busy: planning {busy["file"]} '
                       f'({busy["stage"] or "start"}, {time.monotonic() - busy["since"]:.0f} s '
                       'so far); retry when it finishes or cancel the running action goal',
                       message.part_path)
            return
        try:
            self._current.update(file=message.part_path, stage='', since=time.monotonic())
            request = self._plan_request(message)
            outcome = run_request(request, self.config(),
                                  self.get_parameter('allowed_directories').value,
                                  self.get_parameter('output_directory').value, progress)
            self._reply(outcome, reply, message.return_trajectory)
            if self.get_parameter('execute').value:
                self._execute(outcome, reply, progress, message.part_path)
        except PlanCancelled as exc:
            waited = time.monotonic() - self._current['cancel_asked']
            self._fail(reply, 'cancelled', f'{exc}, stopped after {waited:.2f} s',
                       message.part_path)
        except Exception as exc:  # a bug or resource error must not kill the node
            kind = failure_kind(exc)
            if kind == 'internal_error':
                self.get_logger().error(f'planning {message.part_path} crashed: {exc!r}')
                exc = f'internal error ({type(exc).__name__}): {exc}'
            self._fail(reply, kind, str(exc), message.part_path)
        finally:
            self._busy.release()

    def _execute(self, outcome: PlanOutcome, reply, progress: Optional[Callable],
                 part_path: str) -> None:
        """Send the plan's knots to the controller as a goal; its result goes into reply."""
        name = self.get_parameter('controller_action').value
        if self._follow is None:
            self._fail(reply, 'plan_failed', f'planned, not executed: {NO_CONTROL_MSGS}',
                       part_path)
            return
        if name not in self._controllers:
            self._controllers[name] = ActionClient(self, self._follow, name,
                                                   callback_group=self._group)
        client = self._controllers[name]
        if not client.wait_for_server(timeout_sec=SERVER_WAIT_S):
            self._fail(reply, 'plan_failed', f'planned, not executed: no FollowJointTrajectory '
                       f'server at {name} within {SERVER_WAIT_S:g} s', part_path)
            return
        goal, duration = self._goal(outcome)
        state = {'fraction': 0.0}

        def on_feedback(message) -> None:
            elapsed = cv.duration_to_seconds(message.feedback.desired.time_from_start)
            state['fraction'] = min(elapsed / duration, 1.0) if duration > 0 else 1.0
        handle = wait_done(client.send_goal_async(goal, feedback_callback=on_feedback))
        if handle is None or not handle.accepted:
            self._fail(reply, 'plan_failed', f'planned, not executed: {name} did not accept '
                       'the goal', part_path)
            return
        result = self._await_result(handle, progress, state).result
        text = f'{name}: {result_code_name(result)} ({result.error_string})'
        if result.error_code != result.SUCCESSFUL:
            self._fail(reply, 'plan_failed', f'planned, but the controller did not run it: '
                       f'{text}', part_path)
            return
        reply.message += f'; executed on {text}'
        self.get_logger().info(f'executed on {text}')

    def _goal(self, outcome: PlanOutcome) -> tuple:
        """Return the FollowJointTrajectory goal of a plan's knots and its duration, s."""
        joints = outcome.joints
        start = time.perf_counter()
        rows = plan_knots(joints)
        header = cv.make_header(self.get_parameter('frame_id').value or joints.base_frame)
        trajectory = cv.joint_trajectory(joints.joint_names, *(
            a[rows] for a in (joints.times, joints.positions, joints.velocities,
                              joints.accelerations)), header)     # stamp 0: start on arrival
        self.get_logger().info(f'goal: {len(rows)} knots of {len(joints.times)} samples, built '
                               f'in {time.perf_counter() - start:.2f} s')
        return self._follow.Goal(trajectory=trajectory), float(joints.times[rows[-1]])

    def _await_result(self, handle, progress: Optional[Callable], state: dict):
        """Wait for an accepted goal's result; a cancelled plan cancels the goal, then raises."""
        future = handle.get_result_async()
        while not future.done():
            if not self.context.ok():
                raise PlanCancelled('the planner is shutting down')
            try:
                if progress is not None:
                    progress('execute', state['fraction'])
            except PlanCancelled:
                wait_done(handle.cancel_goal_async())
                wait_done(future, CANCEL_WAIT_S)
                raise
            time.sleep(POLL_S)
        return future.result()

    def _fail(self, reply, kind: str, text: str, part_path: str) -> None:
        """Fill a failed reply with the error code of kind and log it."""
        reply.success = False
        reply.error_code = getattr(type(reply), kind.upper())
        reply.message = text
        self.get_logger().warning(f'{part_path}: {text}')

    def _reply(self, outcome: PlanOutcome, reply, return_trajectory: bool) -> None:
        """Publish the plan latched and fill the reply; path and trajectory only on request."""
        path, trajectory = self._publish_latched(outcome)
        summary = summary_message(outcome)
        reply.success = True
        reply.error_code = type(reply).SUCCESS
        reply.summary = summary
        reply.output_files = outcome.output_files()
        if return_trajectory:
            reply.path, reply.trajectory = path, trajectory
        reply.message = (f'planned {summary.path_points} points in {summary.layers} layers, '
                         f'{summary.path_length_m:.3f} m of bead, {summary.duration_s:.1f} s of '
                         f'motion; files in {summary.output_directory}')
        self.get_logger().info(reply.message)

    def _publish_latched(self, outcome: PlanOutcome) -> tuple:
        """Publish every latched topic of a plan once; return its Path and JointTrajectory.

        The one place the plan's big messages are built and published.
        """
        toolpath, joints = outcome.plan.toolpath, outcome.joints
        frame = self.get_parameter('frame_id').value or joints.base_frame
        header = cv.make_header(frame, self.get_clock().now().to_msg())
        path = cv.toolpath_to_path(toolpath.points, toolpath.axes, joints.part_pose, header)
        trajectory = cv.joint_trajectory(joints.joint_names, joints.times, joints.positions,
                                         joints.velocities, joints.accelerations, header)
        points_m = cv.part_points_in_base(toolpath.points, joints.part_pose)
        markers = cv.layer_markers(points_m, toolpath.layer, header,
                                   mm_to_m(self.get_parameter('nozzle_diameter_mm').value))
        self._path_pub.publish(path)
        self._trajectory_pub.publish(trajectory)
        self._marker_pub.publish(markers)
        self._extrusion_pub.publish(cv.extrusion_trajectory(joints.times, joints.bead_mm, header))
        return path, trajectory


def result_code_name(result) -> str:
    """Return the name of a FollowJointTrajectory result's error code (its constant's)."""
    for name in dir(type(result)):
        value = getattr(result, name)
        if name.isupper() and isinstance(value, int) and value == result.error_code:
            return name
    return str(result.error_code)


def wait_done(future, timeout: float = SERVER_WAIT_S):
    """Wait for a future that another executor thread completes; its result, None on time-out."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            return None
        time.sleep(POLL_S)
    return future.result()


def summary_message(outcome: PlanOutcome) -> DepositionSummary:
    """Return the DepositionSummary of a finished plan (SI units)."""
    toolpath, joints = outcome.plan.toolpath, outcome.joints
    summary = dict(outcome.plan.summary, robot=joints.summary())
    return DepositionSummary(
        path_points=len(toolpath.points), layers=len(set(toolpath.layer.tolist())),
        path_length_m=float(mm_to_m(toolpath.length_mm)),
        travel_moves=toolpath.travel_moves, trajectory_points=len(joints.times),
        duration_s=float(joints.times[-1]), planning_time_s=outcome.planning_time_s,
        output_directory=str(outcome.output_directory), summary_json=summary_json(summary))


def main(args: Optional[list] = None) -> None:
    """Run the planner node (console script ``planner``)."""
    spin(PlannerNode, args)


if __name__ == '__main__':
    main()
