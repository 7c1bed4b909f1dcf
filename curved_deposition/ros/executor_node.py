# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 executor node: simulated robot joints, driven as a trajectory controller or a loopback.

The simulated joints start at the robot's home posture and go out on ``/joint_states``
(sensor_msgs/JointState) at ``publish_rate_hz``, with the nozzle pose from forward kinematics
(``/deposition_nozzle``, geometry_msgs/PoseStamped). Two ways to move them:

- the action ``/executor/follow_joint_trajectory`` (control_msgs/action/FollowJointTrajectory),
  run as ros2_control's joint_trajectory_controller does (:mod:`curved_deposition.robot.
  controller`): joint names checked (INVALID_JOINTS), a first point at time 0 within
  ``start_tolerance`` of the joints (else INVALID_GOAL), quintic (cubic, linear) interpolation
  of the points, path and goal tolerances (PATH_TOLERANCE_VIOLATED, GOAL_TOLERANCE_VIOLATED),
  feedback (desired, actual, error), cancel (the joints hold where they are) and preemption by
  a newer goal; header stamp 0 = start now (a stamp whose trajectory is over:
  OLD_HEADER_TIMESTAMP). The joints follow each control step
  (``control_rate_hz``) at most at the robot's velocity limits. Without control_msgs the node
  says so in one log line and serves the topic mode only;
- the latched ``/deposition_trajectory`` (trajectory_msgs/JointTrajectory), played as given
  (unless ``play_topic`` is false: with a planner that sends its plans to this action, the
  topic's copy would pre-empt them).

Both run on a simulated clock at ``time_scale`` trajectory seconds per wall second (like a UR's
speed scaling, but above 1 too: tests run fast). Every nozzle position is measured against the
latched ``/deposition_path`` over the depositing span (from ``/deposition_extrusion`` of the
same stamp, or of the same duration for a goal: the approach from home and the retreat lie off
the path; over all of it when no such extrusion arrives); ``/deposition_execution``
(ExecutionStatus, latched) reports progress and the max tracking error, and the executed nozzle
path (one pose per published sample) goes out on ``/deposition_executed_path`` at the end. A
new trajectory or goal pre-empts the running one.
"""

from dataclasses import dataclass, field, fields
import threading
import time
from typing import List, Optional, Tuple

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import m_to_mm
from curved_deposition.robot.controller import follow_run, FollowRun, GoalError, Settings
from curved_deposition.robot.controller import SimulatedJoints, tolerances
from curved_deposition.robot.registry import load_robot
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.loopback import depositing_span, Polyline, TrajectorySampler
from curved_deposition.ros.node_support import declare_yaml_parameters, follow_joint_trajectory
from curved_deposition.ros.node_support import LATCHED, NO_CONTROL_MSGS, spin
from curved_deposition_interfaces.msg import ExecutionStatus

STATUS_PERIOD_S = 0.2
RESULT_POLL_S = 0.01      # how often a goal's execute thread looks for its outcome
SAME_DURATION_S = 1e-3    # an extrusion this close in duration to a goal's belongs to it


@dataclass
class Tracking:
    """Nozzle positions of one run and their distance to the planned path."""

    positions: List[np.ndarray] = field(default_factory=list)  # (3,) m nozzle at each tick
    axes: List[np.ndarray] = field(default_factory=list)       # (3,) unit nozzle axis at each tick
    unchecked: List[np.ndarray] = field(default_factory=list)  # (i, 3) m, awaiting a path
    unchecked_times: List[np.ndarray] = field(default_factory=list)  # (i,) s of each of those
    span: Optional[Tuple[float, float]] = None  # depositing span, s; None until known
    checked: int = 0                    # nozzle positions measured against the path
    max_error: float = -1.0             # m, -1 while no path is known
    last_status: float = 0.0

    def text(self) -> str:
        """Return the max tracking error for a log line or result."""
        return (f'{self.checked} nozzle positions checked, max tracking error ' +
                (f'{m_to_mm(self.max_error):.4f} mm' if self.max_error >= 0 else
                 'unknown (no /deposition_path received)'))


@dataclass
class Run:
    """One /deposition_trajectory being played; joint columns in the robot's joint order."""

    sampler: TrajectorySampler
    frame_id: str
    started: float                      # time.monotonic() at start
    time_scale: float                   # trajectory seconds per wall second
    reached: float = -1.0               # trajectory time already executed, s
    stamp: tuple = ()                   # the trajectory's header stamp (sec, nanosec)
    tracking: Tracking = field(default_factory=Tracking)


@dataclass
class GoalRun:
    """One FollowJointTrajectory goal being run on the simulated joints."""

    handle: object                      # rclpy ServerGoalHandle
    follow: FollowRun
    points: int
    started: float                      # time.monotonic() of trajectory time 0
    time_scale: float
    tracking: Tracking = field(default_factory=Tracking)
    outcome: Optional[tuple] = None     # (code, message) once finished


class ExecutorNode(Node):
    """Simulated joints: a FollowJointTrajectory server and the latched-topic loopback."""

    def __init__(self):
        super().__init__('executor')
        params = declare_yaml_parameters(self, 'executor')
        self._robot = load_robot(params['robot'])
        self._time_scale = float(params['time_scale'])
        self._max_run_s = float(params['max_run_s'])
        if self._time_scale <= 0.0:
            raise ValueError(f'time_scale must be > 0, got {self._time_scale}')
        self._settings = Settings(**{f.name: float(params[f.name]) for f in fields(Settings)})
        self._joints = SimulatedJoints(self._robot.home_joints,
                                       self._robot.config.limits_velocity)
        self._lock = threading.Lock()       # the joints, the runs and the path
        self._run: Optional[Run] = None
        self._goal: Optional[GoalRun] = None
        self._path: Optional[Polyline] = None
        group = MutuallyExclusiveCallbackGroup()
        if params['play_topic']:
            self.create_subscription(JointTrajectory, '/deposition_trajectory',
                                     self._on_trajectory, LATCHED, callback_group=group)
        self.create_subscription(Path, '/deposition_path', self._on_path, LATCHED,
                                 callback_group=group)
        self._extrusion: Tuple[tuple, float, Tuple[float, float]] = (
            (), -1.0, (-np.inf, np.inf))
        self.create_subscription(JointTrajectory, '/deposition_extrusion', self._on_extrusion,
                                 LATCHED, callback_group=group)
        self._joints_pub = self.create_publisher(JointState, '/joint_states', 10)
        self._nozzle_pub = self.create_publisher(PoseStamped, '/deposition_nozzle', 10)
        self._executed_pub = self.create_publisher(Path, '/deposition_executed_path', LATCHED)
        self._status_pub = self.create_publisher(ExecutionStatus, '/deposition_execution',
                                                 LATCHED)
        self.create_timer(1.0 / float(params['publish_rate_hz']), self._tick,
                          callback_group=group)
        self._action = follow_joint_trajectory()
        if self._action is None:
            self.get_logger().warning(NO_CONTROL_MSGS)
        else:
            ActionServer(self, self._action, '~/follow_joint_trajectory', self._execute,
                         goal_callback=lambda goal: GoalResponse.ACCEPT,
                         cancel_callback=lambda goal: CancelResponse.ACCEPT,
                         callback_group=ReentrantCallbackGroup())
        self._status_pub.publish(ExecutionStatus(state=ExecutionStatus.IDLE,
                                                 max_tracking_error_m=-1.0,
                                                 message='waiting for a trajectory'))
        self.get_logger().info(f'executor ready: {params["robot"]}, time scale '
                               f'{self._time_scale:g}, {params["publish_rate_hz"]:g} Hz' +
                               ('' if self._action is None else
                                ', action ~/follow_joint_trajectory'))

    def _scale(self, duration: float) -> float:
        """Trajectory seconds per wall second for a run of ``duration``: see max_run_s."""
        if self._max_run_s > 0.0:
            return max(self._time_scale, duration / self._max_run_s)
        return self._time_scale

    def _on_path(self, path: Path) -> None:
        """Keep the planned path (m, base frame) to measure tracking against."""
        points, _ = cv.path_arrays(path)
        with self._lock:
            self._path = Polyline(points) if len(points) else None

    def _on_extrusion(self, extrusion: JointTrajectory) -> None:
        """Keep the extruder trajectory's depositing span; apply it to the run it belongs to."""
        if not extrusion.points:
            return
        times, bead, _ = cv.trajectory_arrays(extrusion)
        stamp = (extrusion.header.stamp.sec, extrusion.header.stamp.nanosec)
        with self._lock:
            self._extrusion = (stamp, float(times[-1] - times[0]),
                               depositing_span(times - times[0], bead[:, 0]))
            if self._run is not None and self._run.tracking.span is None:
                self._run.tracking.span = self._span(self._run.stamp, self._run.sampler.duration)
            if self._goal is not None and self._goal.tracking.span is None:
                self._goal.tracking.span = self._span(None, self._goal.follow.duration)

    def _span(self, stamp: Optional[tuple], duration: float) -> Optional[Tuple[float, float]]:
        """Return the depositing span of the run of this stamp (a goal: duration), if known."""
        known, length, span = self._extrusion
        if stamp == known or (stamp is None and abs(length - duration) < SAME_DURATION_S):
            return span
        return None

    def _on_trajectory(self, trajectory: JointTrajectory) -> None:
        """Start playing a new trajectory, pre-empting what runs; refuse a bad one."""
        try:
            sampler = self._sampler(trajectory)
        except (PlanError, ValueError) as exc:
            self.get_logger().error(f'ignored a /deposition_trajectory: {exc}')
            return
        with self._lock:
            self._preempt('pre-empted by a newer /deposition_trajectory')
            scale = self._scale(sampler.duration)
            stamp = (trajectory.header.stamp.sec, trajectory.header.stamp.nanosec)
            self._run = Run(sampler=sampler, frame_id=trajectory.header.frame_id,
                            started=time.monotonic(), time_scale=scale, stamp=stamp)
            self._run.tracking.span = self._span(stamp, sampler.duration)
        self.get_logger().info(f'running {len(sampler.times)} trajectory points, '
                               f'{sampler.duration:.2f} s at time scale {scale:g}')

    def _sampler(self, trajectory: JointTrajectory) -> TrajectorySampler:
        """Return the trajectory as a sampler in the robot's joint order, starting at t = 0."""
        if not trajectory.points:
            raise ValueError('the trajectory has no points')
        times, positions, velocities = cv.trajectory_arrays(trajectory)
        order = self._robot.joint_order(trajectory.joint_names)
        return TrajectorySampler(times - times[0], positions[:, order], velocities[:, order])

    def _preempt(self, reason: str) -> None:
        """End the running trajectory or goal because a newer one starts (lock held)."""
        if self._run is not None:
            self._publish_status(ExecutionStatus.PREEMPTED, self._run.reached,
                                 self._run.sampler.duration, len(self._run.sampler.times),
                                 self._run.tracking, reason)
            self._run = None
            self.get_logger().info(f'running trajectory {reason}')
        if self._goal is not None and self._goal.outcome is None:
            self._joints.stop()
            self._goal.outcome = ('INVALID_GOAL', reason)
            self._goal = None

    def _execute(self, handle):
        """Run one FollowJointTrajectory goal to its outcome (the tick advances it)."""
        result = self._action.Result()
        try:
            goal = self._start_goal(handle)
        except (GoalError, ValueError) as exc:
            code = getattr(exc, 'code', 'INVALID_GOAL')
            self.get_logger().warning(f'goal refused ({code}): {exc}')
            handle.abort()
            result.error_code, result.error_string = getattr(result, code), str(exc)
            return result
        while goal.outcome is None:
            if not self.context.ok():
                goal.outcome = ('INVALID_GOAL', 'the executor is shutting down')
            time.sleep(RESULT_POLL_S)
        code, message = goal.outcome
        result.error_string = f'{message}; {goal.tracking.text()}'
        if code == 'CANCELED':
            handle.canceled()
        elif code == 'SUCCESSFUL':
            handle.succeed()
        else:
            handle.abort()
        result.error_code = getattr(result, code, result.SUCCESSFUL)
        return result

    def _start_goal(self, handle) -> GoalRun:
        """Validate a goal against the joints now and make it the running one."""
        request = handle.request
        names = self._robot.joint_names
        given = [(t.name, t.position, t.velocity) for t in request.path_tolerance]
        path = tolerances(names, given, self._settings.path_tolerance, 0.0)
        given = [(t.name, t.position, t.velocity) for t in request.goal_tolerance]
        goal = tolerances(names, given, self._settings.goal_tolerance, 0.0)
        goal_time = cv.duration_to_seconds(request.goal_time_tolerance)
        settings = Settings(**dict(vars(self._settings),
                                   goal_time_s=goal_time or self._settings.goal_time_s))
        trajectory = request.trajectory
        points = cv.trajectory_points(trajectory)
        stamp = trajectory.header.stamp
        delay = 0.0 if stamp.sec == 0 and stamp.nanosec == 0 else \
            (stamp.sec + stamp.nanosec * 1e-9) - self.get_clock().now().nanoseconds * 1e-9
        with self._lock:
            follow = follow_run(names, trajectory.joint_names, points, self._joints, path, goal,
                                settings)
            scale = self._scale(follow.duration)
            if delay + follow.duration / scale < 0.0:
                raise GoalError('OLD_HEADER_TIMESTAMP', f'the trajectory ended {-delay:.3f} s '
                                'ago (header stamp)')
            self._preempt('pre-empted by a newer FollowJointTrajectory goal')
            run = GoalRun(handle=handle, follow=follow, points=len(points[0]),
                          started=time.monotonic() + delay, time_scale=scale)
            run.tracking.span = self._span(None, follow.duration)
            self._goal = run
        self.get_logger().info(f'goal accepted: {run.points} points, {follow.duration:.2f} s '
                               f'at time scale {scale:g}')
        return run

    def _tick(self) -> None:
        """Advance what runs, publish the joints and the nozzle pose."""
        with self._lock:
            header = cv.make_header(self._robot.base_frame, self.get_clock().now().to_msg())
            if self._goal is not None:
                self._advance_goal(header)
            elif self._run is not None:
                self._advance_run(header)
            else:
                self._publish_joints(header)

    def _publish_joints(self, header, tracking: Optional[Tracking] = None,
                        joints: Optional[np.ndarray] = None,
                        times: Optional[np.ndarray] = None) -> None:
        """Publish /joint_states; given joint rows (i, j) passed at times (i,), track the nozzle.

        Before any status of the same tick, so a DONE status finds the final joint state.
        """
        self._joints_pub.publish(cv.joint_state(self._robot.joint_names, self._joints.positions,
                                                self._joints.velocities, header))
        if tracking is not None:
            self._nozzle_pub.publish(cv.path_message(*self._track(tracking, joints, times),
                                                     header).poses[0])

    def _advance_run(self, header) -> None:
        """Play the latched trajectory on: joints, nozzle, tracking, status."""
        run = self._run
        t = min((time.monotonic() - run.started) * run.time_scale, run.sampler.duration)
        self._joints.positions, self._joints.velocities = run.sampler.sample(t)
        passed = run.sampler.knots_between(run.reached, t)
        self._publish_joints(header, run.tracking,
                             np.vstack([run.sampler.positions[passed], self._joints.positions]),
                             np.append(run.sampler.times[passed], t))
        run.reached = t
        if t >= run.sampler.duration:
            self._finish(run.tracking, header, ExecutionStatus.DONE,
                         f'done: {len(run.sampler.times)} trajectory points in '
                         f'{run.sampler.duration:.2f} s', t, run.sampler.duration,
                         len(run.sampler.times))
            self._run = None
        elif time.monotonic() - run.tracking.last_status >= STATUS_PERIOD_S:
            self._publish_status(ExecutionStatus.RUNNING, t, run.sampler.duration,
                                 len(run.sampler.times), run.tracking, 'running')

    def _advance_goal(self, header) -> None:
        """Run the goal's control steps due by now: tolerances, feedback, the outcome."""
        run = self._goal
        follow = run.follow
        t = (time.monotonic() - run.started) * run.time_scale
        if run.handle.is_cancel_requested:
            self._joints.stop()
            outcome = ('CANCELED', f'cancelled at {follow.time:.3f} s')
        else:
            outcome = follow.advance(self._joints, t)
        self._publish_joints(header, run.tracking,
                             np.vstack(follow.visited + [self._joints.positions]),
                             np.array(follow.visited_times + [follow.time]))
        follow.visited.clear()
        follow.visited_times.clear()
        self._feedback(run, header)
        status = (follow.time, follow.duration, run.points, run.tracking)
        if outcome is not None:
            self._finish(run.tracking, header, ExecutionStatus.DONE, f'goal {outcome[0]}: '
                         f'{outcome[1]}', *status[:3])
            run.outcome, self._goal = outcome, None
        elif time.monotonic() - run.tracking.last_status >= STATUS_PERIOD_S:
            self._publish_status(ExecutionStatus.RUNNING, *status, 'running a goal')

    def _feedback(self, run: GoalRun, header) -> None:
        """Publish the goal's feedback: desired, actual and error at the last control step."""
        desired = run.follow.desired
        stamp = cv.seconds_to_duration(run.follow.time)
        actual = (self._joints.positions, self._joints.velocities)

        def point(*values):
            return cv.ros_make('trajectory_msgs/msg/JointTrajectoryPoint', time_from_start=stamp,
                               **dict(zip(('positions', 'velocities', 'accelerations'),
                                          (np.asarray(v, dtype=float) for v in values))))
        run.handle.publish_feedback(self._action.Feedback(
            header=header, joint_names=list(self._robot.joint_names), desired=point(*desired),
            actual=point(*actual), error=point(*(d - a for d, a in zip(desired, actual)))))

    def _track(self, tracking: Tracking, joints: np.ndarray, times: np.ndarray) -> tuple:
        """Measure the nozzle at joint rows (i, j) of times (i,) s; return the last pose."""
        positions, axes = self._robot.nozzle(joints)
        tracking.positions.append(positions[-1])
        tracking.axes.append(axes[-1])
        tracking.unchecked.append(positions)
        tracking.unchecked_times.append(times)
        self._measure(tracking)
        return positions[-1:], axes[-1:]

    def _measure(self, tracking: Tracking, final: bool = False) -> None:
        """Measure the nozzle positions not yet checked against the path, once there is one.

        Only those in the depositing span, once it is known; at the end without one, all.
        """
        if self._path is None or not tracking.unchecked or (tracking.span is None and not final):
            return
        positions, times = np.vstack(tracking.unchecked), np.concatenate(tracking.unchecked_times)
        first, last = tracking.span or (-np.inf, np.inf)
        positions = positions[(times >= first) & (times <= last)]
        if len(positions):
            tracking.max_error = max(tracking.max_error,
                                     float(self._path.distances(positions).max()))
        tracking.checked += len(positions)
        tracking.unchecked.clear()
        tracking.unchecked_times.clear()

    def _finish(self, tracking: Tracking, header, state: int, text: str, reached: float,
                duration: float, points: int) -> None:
        """Publish the executed path (one pose per tick) and the final status; log the error."""
        self._measure(tracking, final=True)
        self._executed_pub.publish(cv.path_message(np.array(tracking.positions),
                                                   np.array(tracking.axes), header))
        message = f'{text}, {tracking.text()}'
        self.get_logger().info(message)
        self._publish_status(state, reached, duration, points, tracking, message)

    def _publish_status(self, state: int, reached: float, duration: float, points: int,
                        tracking: Tracking, message: str) -> None:
        """Publish an ExecutionStatus."""
        reached = max(reached, 0.0)
        self._status_pub.publish(ExecutionStatus(
            state=state, progress=1.0 if duration <= 0 else min(reached / duration, 1.0),
            time_from_start_s=reached, duration_s=duration, trajectory_points=points,
            executed_points=tracking.checked, max_tracking_error_m=tracking.max_error,
            message=message))
        tracking.last_status = time.monotonic()


def main(args: Optional[list] = None) -> None:
    """Run the executor node (console script ``executor``)."""
    spin(ExecutorNode, args)


if __name__ == '__main__':
    main()
