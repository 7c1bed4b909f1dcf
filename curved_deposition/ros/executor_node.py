# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 executor node: run /deposition_trajectory in a simulated loopback.

Subscribes to ``/deposition_trajectory`` and ``/deposition_path`` (both latched). A trajectory is
played at ``time_scale`` trajectory seconds per wall second; at ``publish_rate_hz`` the node
publishes ``/joint_states`` (sensor_msgs/JointState), the nozzle pose from forward kinematics
(``/deposition_nozzle``, geometry_msgs/PoseStamped) and ``/deposition_execution``
(curved_deposition_interfaces/ExecutionStatus, latched). Every trajectory point passed and every
published sample is checked against the planned path; when the run ends the executed nozzle path
(one pose per published sample) goes out on ``/deposition_executed_path`` and the max tracking
error is reported. The error is measured over the trajectory's depositing span (from
``/deposition_extrusion`` with the trajectory's stamp: the approach from home and the retreat lie
off the path), over all of it when no such extrusion arrives. A new trajectory pre-empts the
running one.
"""

from dataclasses import dataclass, field
import time
from typing import List, Optional, Tuple

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import m_to_mm
from curved_deposition.robot.registry import load_robot
from curved_deposition.ros import conversions as cv
from curved_deposition.ros.loopback import depositing_span, Polyline, TrajectorySampler
from curved_deposition.ros.node_support import declare_yaml_parameters, LATCHED, spin
from curved_deposition_interfaces.msg import ExecutionStatus

STATUS_PERIOD_S = 0.2


@dataclass
class Run:
    """One trajectory being executed; joint columns in the robot's joint_names order."""

    sampler: TrajectorySampler
    frame_id: str
    started: float                      # time.monotonic() at start
    time_scale: float                   # trajectory seconds per wall second
    reached: float = -1.0               # trajectory time already executed, s
    positions: List[np.ndarray] = field(default_factory=list)  # (3,) m nozzle at each tick
    axes: List[np.ndarray] = field(default_factory=list)       # (3,) unit nozzle axis at each tick
    unchecked: List[np.ndarray] = field(default_factory=list)  # (i, 3) m, awaiting a path
    unchecked_times: List[np.ndarray] = field(default_factory=list)  # (i,) s of each of those
    stamp: tuple = ()                   # the trajectory's header stamp (sec, nanosec)
    span: Optional[Tuple[float, float]] = None  # depositing span, s; None until known
    checked: int = 0                    # nozzle positions measured against the path
    max_error: float = -1.0             # m, -1 while no path is known
    last_status: float = 0.0


class ExecutorNode(Node):
    """Simulated loopback execution of the planner's joint trajectories."""

    def __init__(self):
        super().__init__('executor')
        params = declare_yaml_parameters(self, 'executor')
        self._robot = load_robot(params['robot'])
        self._time_scale = float(params['time_scale'])
        self._max_run_s = float(params['max_run_s'])
        if self._time_scale <= 0.0:
            raise ValueError(f'time_scale must be > 0, got {self._time_scale}')
        self._run: Optional[Run] = None
        self._path: Optional[Polyline] = None
        group = MutuallyExclusiveCallbackGroup()   # one callback at a time: no locking needed
        self.create_subscription(JointTrajectory, '/deposition_trajectory', self._on_trajectory,
                                 LATCHED, callback_group=group)
        self.create_subscription(Path, '/deposition_path', self._on_path, LATCHED,
                                 callback_group=group)
        self._extrusion: Tuple[tuple, Tuple[float, float]] = ((), (-np.inf, np.inf))
        self.create_subscription(JointTrajectory, '/deposition_extrusion', self._on_extrusion,
                                 LATCHED, callback_group=group)
        self._joints_pub = self.create_publisher(JointState, '/joint_states', 10)
        self._nozzle_pub = self.create_publisher(PoseStamped, '/deposition_nozzle', 10)
        self._executed_pub = self.create_publisher(Path, '/deposition_executed_path', LATCHED)
        self._status_pub = self.create_publisher(ExecutionStatus, '/deposition_execution',
                                                 LATCHED)
        self.create_timer(1.0 / float(params['publish_rate_hz']), self._tick,
                          callback_group=group)
        self._status_pub.publish(ExecutionStatus(state=ExecutionStatus.IDLE,
                                                 max_tracking_error_m=-1.0,
                                                 message='waiting for /deposition_trajectory'))
        self.get_logger().info(f'executor ready: {params["robot"]}, time scale '
                               f'{self._time_scale:g}, {params["publish_rate_hz"]:g} Hz')

    def _on_path(self, path: Path) -> None:
        """Keep the planned path (m, base frame) to measure tracking against."""
        points, _ = cv.path_arrays(path)
        self._path = Polyline(points) if len(points) else None

    def _on_extrusion(self, extrusion: JointTrajectory) -> None:
        """Keep the depositing span of the extruder's trajectory; apply it to its run."""
        if not extrusion.points:
            return
        times, bead, _ = cv.trajectory_arrays(extrusion)
        stamp = (extrusion.header.stamp.sec, extrusion.header.stamp.nanosec)
        self._extrusion = (stamp, depositing_span(times - times[0], bead[:, 0]))
        if self._run is not None and self._run.stamp == stamp:
            self._run.span = self._extrusion[1]

    def _on_trajectory(self, trajectory: JointTrajectory) -> None:
        """Start running a new trajectory, pre-empting the one running; refuse a bad one."""
        try:
            sampler = self._sampler(trajectory)
        except (PlanError, ValueError) as exc:
            self.get_logger().error(f'ignored a /deposition_trajectory: {exc}')
            return
        if self._run is not None:
            self._publish_status(self._run, ExecutionStatus.PREEMPTED,
                                 'pre-empted by a newer trajectory')
            self.get_logger().info('running trajectory pre-empted by a newer one')
        scale = self._time_scale
        if self._max_run_s > 0.0:
            scale = max(scale, sampler.duration / self._max_run_s)
        stamp = (trajectory.header.stamp.sec, trajectory.header.stamp.nanosec)
        self._run = Run(sampler=sampler, frame_id=trajectory.header.frame_id,
                        started=time.monotonic(), time_scale=scale, stamp=stamp,
                        span=self._extrusion[1] if self._extrusion[0] == stamp else None)
        self.get_logger().info(f'running {len(sampler.times)} trajectory points, '
                               f'{sampler.duration:.2f} s at time scale {scale:g}')

    def _sampler(self, trajectory: JointTrajectory) -> TrajectorySampler:
        """Return the trajectory as a sampler in the robot's joint order, starting at t = 0."""
        if not trajectory.points:
            raise ValueError('the trajectory has no points')
        times, positions, velocities = cv.trajectory_arrays(trajectory)
        order = self._robot.joint_order(trajectory.joint_names)
        return TrajectorySampler(times - times[0], positions[:, order], velocities[:, order])

    def _tick(self) -> None:
        """Advance the running trajectory: joint states, nozzle pose, tracking, status."""
        run = self._run
        if run is None:
            return
        t = min((time.monotonic() - run.started) * run.time_scale, run.sampler.duration)
        q, dq = run.sampler.sample(t)
        header = cv.make_header(run.frame_id, self.get_clock().now().to_msg())
        self._joints_pub.publish(cv.joint_state(self._robot.joint_names, q, dq, header))
        passed = run.sampler.knots_between(run.reached, t)
        knots = run.sampler.positions[passed]
        positions, axes = self._robot.nozzle(np.vstack([knots, q]))
        self._nozzle_pub.publish(cv.path_message(positions[-1:], axes[-1:], header).poses[0])
        run.positions.append(positions[-1])
        run.axes.append(axes[-1])
        run.unchecked.append(positions)
        run.unchecked_times.append(np.append(run.sampler.times[passed], t))
        self._track(run)
        run.reached = t
        if t >= run.sampler.duration:
            self._finish(run, header)
        elif time.monotonic() - run.last_status >= STATUS_PERIOD_S:
            self._publish_status(run, ExecutionStatus.RUNNING, 'running')

    def _track(self, run: Run, final: bool = False) -> None:
        """Measure the nozzle positions not yet checked against the path, once there is one.

        Only those in the depositing span, once it is known; at the end without one, all.
        """
        if self._path is None or not run.unchecked or (run.span is None and not final):
            return
        positions, times = np.vstack(run.unchecked), np.concatenate(run.unchecked_times)
        first, last = run.span or (-np.inf, np.inf)
        positions = positions[(times >= first) & (times <= last)]
        if len(positions):
            run.max_error = max(run.max_error, float(self._path.distances(positions).max()))
        run.checked += len(positions)
        run.unchecked.clear()
        run.unchecked_times.clear()

    def _finish(self, run: Run, header) -> None:
        """Publish the executed path (one pose per tick) and the final status; log the error."""
        self._track(run, final=True)
        self._executed_pub.publish(cv.path_message(np.array(run.positions), np.array(run.axes),
                                                   header))
        message = (f'done: {len(run.sampler.times)} trajectory points in '
                   f'{run.sampler.duration:.2f} s, {run.checked} nozzle positions checked, '
                   'max tracking error ' +
                   (f'{m_to_mm(run.max_error):.4f} mm' if run.max_error >= 0 else
                    'unknown (no /deposition_path received)'))
        self.get_logger().info(message)
        self._publish_status(run, ExecutionStatus.DONE, message)
        self._run = None

    def _publish_status(self, run: Run, state: int, message: str) -> None:
        """Publish the run's ExecutionStatus."""
        duration = run.sampler.duration
        self._status_pub.publish(ExecutionStatus(
            state=state, progress=1.0 if duration <= 0 else max(run.reached, 0.0) / duration,
            time_from_start_s=max(run.reached, 0.0), duration_s=duration,
            trajectory_points=len(run.sampler.times),
            executed_points=run.checked,
            max_tracking_error_m=run.max_error, message=message))
        run.last_status = time.monotonic()


def main(args: Optional[list] = None) -> None:
    """Run the executor node (console script ``executor``)."""
    spin(ExecutorNode, args)


if __name__ == '__main__':
    main()
