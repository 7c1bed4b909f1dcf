# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
What a joint trajectory controller is sent, and a simulated one: no ROS here.

:func:`knot_rows` picks the samples of a finely timed trajectory that a controller
interpolating with quintics (ros2_control's ``joint_trajectory_controller`` does, given
positions, velocities and accelerations) needs to follow it: the planner sends those knots,
not every 250 Hz sample. :class:`FollowRun` is one FollowJointTrajectory goal as that
controller runs it, on simulated joints: validation, the start check, quintic interpolation,
path and goal tolerances, the result codes (control_msgs' names).
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from curved_deposition.robot.joints import JointPlan
from curved_deposition.robot.quintic import Quintic, through_points
from curved_deposition.robot.timing import Limits, usage

FIRST_STRIDE = 64         # knot_rows starts from every this many samples, then bisects
KNOT_TOLERANCE = 1e-5     # rad (m): the knots' quintic passes every sample this close (10 um
#                           of nozzle per joint at 1 m reach; the UR5 star: 1,089 of 6,514)


def knot_rows(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
              accelerations: np.ndarray, limits: Limits,
              tolerance: float = KNOT_TOLERANCE) -> np.ndarray:
    """Rows (r,) of the samples whose quintic (:func:`through_points`) follows them all.

    times : (k,) s, uniform, strictly increasing; positions, velocities, accelerations : (k, j)
    tolerance : rad (or m), how far the quintic through the chosen rows may pass from any
    sample's positions; limits : its finite differences at the samples' rate must keep them
    (where the samples do). Starts from every FIRST_STRIDE-th sample (and the last) and splits
    each segment that fails at its middle sample until none does; a segment between
    neighbouring samples is the samples' own and never split.
    """
    count = len(times)
    rows = np.unique(np.append(np.arange(0, count, FIRST_STRIDE), count - 1))
    if count < 3:
        return np.arange(count)
    rate = 1.0 / float(np.diff(times).mean())
    allowed = [np.maximum(ratio, 1.0) for ratio in usage(positions, rate, limits)]
    while True:
        spline = through_points(times[rows], positions[rows], velocities[rows],
                                accelerations[rows])
        followed = spline(times)
        failed = np.any(np.abs(followed - positions) > tolerance, axis=1)
        for ratio, bound in zip(usage(followed, rate, limits), allowed):
            over = np.flatnonzero(ratio > bound)
            for shift in range(len(failed) - len(ratio) + 1):   # the samples each ratio spans
                failed[over + shift] = True
        bad = np.unique(np.searchsorted(rows, np.flatnonzero(failed), side='right') - 1)
        bad = bad[bad < len(rows) - 1]
        bad = bad[rows[bad + 1] - rows[bad] > 1]
        if len(bad) == 0:
            return rows
        rows = np.union1d(rows, (rows[bad] + rows[bad + 1]) // 2)


def plan_knots(plan: JointPlan) -> np.ndarray:
    """Rows of a plan's samples to send a controller: :func:`knot_rows` under its limits.

    The limits are those the plan was timed to (its report's ``joint_limits``).
    """
    given = plan.report['joint_limits']
    position = np.asarray(given['position'], dtype=float)
    rates = (np.asarray(given[k], dtype=float) for k in ('velocity', 'acceleration', 'jerk'))
    limits = Limits(position[:, 0], position[:, 1], *rates)
    return knot_rows(plan.times, plan.positions, plan.velocities, plan.accelerations, limits)


class GoalError(ValueError):
    """A goal the controller refuses; ``code`` is the control_msgs result code's name."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class Settings:
    """The simulated controller's defaults (config/planner.yaml, ``executor``).

    Tolerances in rad (m for prismatic joints) and per s; 0 = unchecked, as in
    joint_trajectory_controller's ``constraints``; goal_time_s 0 = wait as long as it takes.
    """

    start_tolerance: float
    path_tolerance: float
    goal_tolerance: float
    stopped_velocity_tolerance: float
    goal_time_s: float
    control_rate_hz: float


@dataclass(frozen=True)
class Tolerances:
    """Per-joint bounds (j,) on the position and velocity error; inf = unchecked."""

    position: np.ndarray
    velocity: np.ndarray

    def violated(self, position_error: np.ndarray, velocity_error: np.ndarray) -> np.ndarray:
        """Mask (j,) of the joints out of tolerance."""
        return (np.abs(position_error) > self.position) | (np.abs(velocity_error) > self.velocity)


def tolerances(names: Sequence[str], given: Sequence[Tuple[str, float, float]],
               position: float, velocity: float) -> Tolerances:
    """Per-joint tolerances of a goal's (name, position, velocity) list over the defaults.

    As control_msgs/JointTolerance: a value > 0 is the tolerance, 0 keeps the default, < 0
    leaves it unchecked; a default of 0 is unchecked too. Unknown names: INVALID_JOINTS.
    """
    bounds = {'position': np.full(len(names), position or np.inf),
              'velocity': np.full(len(names), velocity or np.inf)}
    for name, *values in given:
        if name not in names:
            raise GoalError('INVALID_JOINTS', f'a tolerance names the unknown joint {name!r}')
        for kind, value in zip(('position', 'velocity'), values):
            if value != 0.0:
                bounds[kind][list(names).index(name)] = value if value > 0.0 else np.inf
    return Tolerances(**bounds)


class SimulatedJoints:
    """Loopback joints: they go to each commanded position, at most at their velocity limit."""

    def __init__(self, positions: np.ndarray, velocity_limit: np.ndarray):
        self.positions = np.asarray(positions, dtype=float).copy()
        self.velocities = np.zeros_like(self.positions)
        self.velocity_limit = np.asarray(velocity_limit, dtype=float)

    def follow(self, target: np.ndarray, dt: float) -> None:
        """Move towards target (j,) for dt seconds."""
        reach = self.velocity_limit * dt
        step = np.clip(target - self.positions, -reach, reach)
        self.velocities = step / dt
        self.positions = self.positions + step

    def stop(self) -> None:
        """Hold the current positions (a cancelled or failed goal)."""
        self.velocities = np.zeros_like(self.positions)


class FollowRun:
    """One FollowJointTrajectory goal run on simulated joints, a control step at a time.

    spline : the desired joint trajectory over trajectory time from the goal's start, in the
    joints' order; duration : its last point's time, s.
    """

    def __init__(self, spline: Quintic, duration: float, path: Tolerances, goal: Tolerances,
                 settings: Settings):
        self.spline, self.duration = spline, duration
        self.path, self.goal, self.settings = path, goal, settings
        self.period = 1.0 / settings.control_rate_hz
        self.time = 0.0                                   # trajectory time of the last step
        self.desired = tuple(spline(np.zeros(1), order)[0] for order in range(3))
        self.visited: List[np.ndarray] = []              # actual positions of the steps
        self.visited_times: List[float] = []             # ... and their trajectory times

    def advance(self, joints: SimulatedJoints, until: float) -> Optional[Tuple[str, str]]:
        """Run the control steps up to trajectory time ``until``; (code, message) once done."""
        while self.time + self.period <= until + 1e-12:
            self.time += self.period
            at = np.array([min(self.time, self.duration)])
            self.desired = tuple(self.spline(at, order)[0] for order in range(3))
            joints.follow(self.desired[0], self.period)
            self.visited.append(joints.positions)
            self.visited_times.append(self.time)
            outcome = self._check(joints)
            if outcome is not None:
                joints.stop()
                return outcome
        return None

    def _check(self, joints: SimulatedJoints) -> Optional[Tuple[str, str]]:
        """Path tolerance while the trajectory runs; goal tolerance and time after its end."""
        position_error = self.desired[0] - joints.positions
        velocity_error = self.desired[1] - joints.velocities
        if self.time <= self.duration:
            bad = self.path.violated(position_error, velocity_error)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                return ('PATH_TOLERANCE_VIOLATED',
                        f'joint {k} off the path by {abs(position_error[k]):.4g} at '
                        f'{self.time:.3f} s (path tolerance {self.path.position[k]:g})')
            if self.time < self.duration:
                return None
        stopped = np.all(np.abs(joints.velocities) <= self.settings.stopped_velocity_tolerance)
        if stopped and not self.goal.violated(position_error, velocity_error).any():
            return 'SUCCESSFUL', f'reached the goal at {self.time:.3f} s'
        late = self.time - self.duration
        if 0.0 < self.settings.goal_time_s < late:
            worst = float(np.abs(position_error).max())
            return ('GOAL_TOLERANCE_VIOLATED',
                    f'not at the goal {late:.3f} s after the end (off by {worst:.4g}, goal '
                    f'tolerance {float(self.goal.position.min()):g}, goal time '
                    f'{self.settings.goal_time_s:g} s)')
        return None


def follow_run(names: Sequence[str], goal_names: Sequence[str], points: Tuple[np.ndarray, ...],
               joints: SimulatedJoints, path: Tolerances, goal: Tolerances,
               settings: Settings) -> FollowRun:
    """Validate a goal's trajectory and start its run from the joints' current state.

    names : the controller's joints; goal_names : the trajectory's; points : times (k,) s from
    the goal's start, positions (k, j) and velocities, accelerations (k, j) or None, columns in
    goal_names order. A first point after time 0 is reached from the current state (as
    joint_trajectory_controller does); a first point at time 0 must be within the start
    tolerance of it. Raises GoalError with INVALID_JOINTS or INVALID_GOAL.
    """
    unknown = sorted(set(goal_names) - set(names))
    if unknown or len(set(goal_names)) != len(goal_names) or len(goal_names) != len(names):
        raise GoalError('INVALID_JOINTS', f'the goal joints {list(goal_names)} are not the '
                        f'controller joints {list(names)}' +
                        (f' (unknown: {unknown})' if unknown else ''))
    times, *values = points
    if len(times) == 0 or np.any(np.diff(times) <= 0.0) or times[0] < 0.0:
        raise GoalError('INVALID_GOAL', 'the trajectory needs points at strictly increasing '
                        'times from start')
    order = np.array([list(goal_names).index(n) for n in names])
    values = [None if v is None else np.asarray(v, dtype=float)[:, order] for v in values]
    q = values[0]
    if not np.all(np.isfinite(q)):
        raise GoalError('INVALID_GOAL', 'the trajectory has non-finite positions')
    if times[0] == 0.0:
        off = np.abs(q[0] - joints.positions)
        if off.max() > settings.start_tolerance:
            k = int(off.argmax())
            raise GoalError('INVALID_GOAL', f'the trajectory starts {off[k]:.4g} from the '
                            f'current state at {names[k]} (start tolerance '
                            f'{settings.start_tolerance:g})')
    else:
        times = np.concatenate([[0.0], times])
        current = (joints.positions, joints.velocities, np.zeros_like(joints.positions))
        values = [None if v is None else np.vstack([c, v]) for c, v in zip(current, values)]
    if len(times) == 1:
        times, values = np.array([0.0, 1e-9]), [None if v is None else np.repeat(v, 2, axis=0)
                                                for v in values]
    return FollowRun(through_points(times, *values), float(times[-1]), path, goal, settings)
