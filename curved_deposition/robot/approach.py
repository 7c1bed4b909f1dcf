# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7d: approach and retreat around the path, timed by ruckig (offline, state to state).

The trajectory starts at rest at the robot's home posture (``Robot.home_joints``) or a given
joint state. One ruckig trajectory in joint space, jerk-limited and time-synchronised, takes
the robot to rest ``approach.distance_mm`` above the first path point along its nozzle axis;
the nozzle then comes down that axis onto the path: a straight line, solved by IK every
LINE_STEP_MM, joined by a cubic joint spline and timed by a 1-D ruckig profile on the
distance (at most ``approach.speed_mm_s``, its acceleration and jerk bounds from the joint
limits through dq/ds). After the path the nozzle rises along the last point's axis the same
way and, with ``approach.return_home``, one more ruckig trajectory returns it home. Every
move starts and ends at rest on a sample (ruckig's discrete durations), so the moves and the
path's own timing (TOPP-RA + the FIR jerk pass, :mod:`curved_deposition.robot.timing`,
measured faster than ruckig along the path) join into one trajectory at the sample rate.
Where a move's finite differences still exceed a limit (the line's dq/ds varies), it is
slowed uniformly and timed again. ruckig's intermediate waypoints (a cloud API) are never used.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
import ruckig
from scipy.interpolate import CubicSpline

from curved_deposition.errors import PlanError, UnreachableError
from curved_deposition.geometry.axis import deviation_deg
from curved_deposition.geometry.frames import m_to_mm, mm_to_m
from curved_deposition.geometry.meshtools import segment_distances
from curved_deposition.robot.ik import Solver
from curved_deposition.robot.model import Robot
from curved_deposition.robot.timing import usage

LINE_STEP_MM = 1.0         # IK knots along an approach or retreat line
SLOW_ROUNDS = 6            # uniform slow-downs of a move whose samples break a limit
SLOW_SLACK = 1.05          # ... each by this much more than the worst sample needs
USAGE_TARGET = 0.999       # every finite-difference ratio of a move ends at or below this
# One end of the path: IK variables (nq,), nozzle tip (3,) m and nozzle z (3,), world.
PathEnd = Tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Move:
    """Joint samples of one move at the sample rate, at rest at both ends.

    positions, velocities, accelerations : (k, j) actuated joints, rad or m, per s, per s^2
    distance : (k,) m along the line of a line move, else None
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    distance: Optional[np.ndarray] = None

    @classmethod
    def join(cls, *moves: 'Move') -> 'Move':
        """Concatenate moves whose ends meet (each next one's first sample repeats a last)."""
        first = moves[0]
        rest = moves[1:]
        return cls(*(np.concatenate([getattr(first, f)] + [getattr(m, f)[1:] for m in rest])
                     for f in ('positions', 'velocities', 'accelerations')))

    def seconds(self, rate: float) -> float:
        """Return the move's duration at ``rate`` Hz, s."""
        return (len(self.positions) - 1) / rate


@dataclass(frozen=True)
class Moves:
    """The moves before and after the path and their summary figures."""

    before: Move
    after: Move
    report: dict

    def around(self, path: Move) -> Tuple[Move, Tuple[int, int]]:
        """Return the whole trajectory and the first and last sample of the path in it."""
        first = len(self.before.positions) - 1
        return (Move.join(self.before, path, self.after),
                (first, first + len(path.positions) - 1))


def approach_and_retreat(solver: Solver, first: PathEnd, last: PathEnd,
                         start: Optional[np.ndarray] = None,
                         start_name: str = 'home') -> Moves:
    """Plan the moves from ``start`` (None: home) onto the path and from it back home.

    first, last : the path's first and last points (:data:`PathEnd`); start : (j,) actuated
    joints in ``robot.joint_names`` order (:func:`checked_start`), the robot at rest there;
    start_name says where it comes from in the report. Raises UnreachableError if a line
    along a nozzle axis cannot be followed.
    """
    robot = solver.robot
    home = robot.home_joints
    down = axis_line(solver, first, 'approach')
    up = axis_line(solver, last, 'retreat')
    to_top = joint_move(robot, home if start is None else start, down.positions[0])
    back = joint_move(robot, up.positions[-1], home) if robot.config.approach_return_home \
        else None
    report = {'approach': move_report(robot, to_top, down, {'from': start_name}),
              'retreat': move_report(robot, back, up, {
                  'to': 'home' if back is not None else 'above the last point'})}
    after = [up] if back is None else [up, back]
    return Moves(Move.join(to_top, down), Move.join(*after), report)


def move_report(robot: Robot, joint: Optional[Move], line: Move, where: dict) -> dict:
    """Durations (s) of a joint move (or None) and a line, and their peak limit ratios."""
    rate = robot.config.timing_sample_rate_hz
    moves = [line] if joint is None else [joint, line]
    joint_s = 0.0 if joint is None else joint.seconds(rate)
    return {**where, 'duration_s': joint_s + line.seconds(rate), 'joint_move_s': joint_s,
            'line_s': line.seconds(rate), 'distance_mm': robot.config.approach_distance_mm,
            **move_usage(robot, moves)}


def checked_start(robot: Robot, start: np.ndarray) -> np.ndarray:
    """Return a start state (j,) as floats, or raise PlanError naming what is wrong with it."""
    start = np.asarray(start, dtype=float).ravel()
    if len(start) != len(robot.joint_names):
        raise PlanError(f'the start state has {len(start)} joint values; {robot.name} has '
                        f'{len(robot.joint_names)} ({", ".join(robot.joint_names)})')
    if not np.all(np.isfinite(start)):
        raise PlanError('the start state has a joint value that is not a finite number')
    problems = robot.sample_problems(start[None])
    if problems:
        raise PlanError(f'the start state is outside the joint limits: {problems[0][1]}')
    return start


def move_usage(robot: Robot, moves: list) -> dict:
    """Largest finite-difference ratios of the moves to the velocity, acceleration, jerk limits."""
    rate = robot.config.timing_sample_rate_hz
    ratios = [usage(m.positions, rate, robot.limits) for m in moves]
    return {'limit_usage': {kind: float(max(r[k].max(initial=0.0) for r in ratios))
                            for k, kind in enumerate(('velocity', 'acceleration', 'jerk'))}}


def joint_move(robot: Robot, start: np.ndarray, end: np.ndarray) -> Move:
    """Rest-to-rest ruckig trajectory in joint space, time-synchronised, sampled at the rate.

    Within ``timing.limit_margin`` of the velocity, acceleration and jerk limits; a
    rest-to-rest synchronised profile does not overshoot, so positions stay between the ends.
    """
    c = robot.config
    limits = robot.limits
    bounds = tuple(c.timing_limit_margin * v for v in
                   (limits.velocity, limits.acceleration, limits.jerk))
    return slowed(robot, lambda slow: ruckig_samples(
        np.asarray(start, dtype=float), np.asarray(end, dtype=float),
        (bounds[0] / slow, bounds[1] / slow ** 2, bounds[2] / slow ** 3),
        c.timing_sample_rate_hz))


def ruckig_samples(start: np.ndarray, end: np.ndarray,
                   bounds: Tuple[np.ndarray, np.ndarray, np.ndarray], rate: float) -> Move:
    """Sample one offline ruckig trajectory from rest at start (d,) to rest at end (d,).

    bounds : largest |velocity|, |acceleration|, |jerk| per coordinate; the duration is a
    whole number of samples (ruckig's discrete durations), so the last sample is the end.
    """
    dofs = len(start)
    generator = ruckig.Ruckig(dofs, 1.0 / rate)
    given = ruckig.InputParameter(dofs)
    given.current_position, given.target_position = start.tolist(), end.tolist()
    zero = [0.0] * dofs
    given.current_velocity, given.current_acceleration = zero, zero
    given.target_velocity, given.target_acceleration = zero, zero
    given.max_velocity, given.max_acceleration, given.max_jerk = (
        np.asarray(b, dtype=float).tolist() for b in bounds)
    given.duration_discretization = ruckig.DurationDiscretization.Discrete
    trajectory = ruckig.Trajectory(dofs)
    try:
        result = generator.calculate(given, trajectory)
    except (ruckig.RuckigError, ValueError) as error:
        raise PlanError(f'ruckig found no move from {np.round(start, 4).tolist()} to '
                        f'{np.round(end, 4).tolist()}: {error}') from error
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise PlanError(f'ruckig found no move from {np.round(start, 4).tolist()} to '
                        f'{np.round(end, 4).tolist()}: {result}')
    count = int(round(trajectory.duration * rate))
    states = [trajectory.at_time(k / rate) for k in range(count + 1)]
    positions, velocities, accelerations = (np.array([s[i] for s in states]) for i in range(3))
    positions[-1], velocities[-1], accelerations[-1] = end, 0.0, 0.0
    positions[0], velocities[0], accelerations[0] = start, 0.0, 0.0
    return Move(positions, velocities, accelerations)


def slowed(robot: Robot, timed) -> Move:
    """Return ``timed(slow)`` at the first slow-down (1, then more) that keeps every limit.

    Checked by finite differences of the samples; PlanError after SLOW_ROUNDS slow-downs.
    """
    rate = robot.config.timing_sample_rate_hz
    slow = 1.0
    for _ in range(SLOW_ROUNDS + 1):
        move = timed(slow)
        need = max((float(r.max(initial=0.0)) / USAGE_TARGET) ** (1.0 / power)
                   for power, r in enumerate(usage(move.positions, rate, robot.limits), 1))
        if need <= 1.0:
            return move
        slow *= SLOW_SLACK * need
    raise PlanError(f'{robot.name}: an approach or retreat move still breaks a joint limit by '
                    f'{need:.3f}x after slowing it {slow:.2f}x')


def axis_line(solver: Solver, end: PathEnd, kind: str) -> Move:
    """Move the nozzle along the nozzle axis of a path end: down onto it or up from it.

    kind : 'approach' (from the top down to the point) or 'retreat' (from the point up).
    IK knots every LINE_STEP_MM from the point up to ``approach.distance_mm``, tracked from
    the point's solution; the samples' nozzle stays within ``timing.path_tolerance_mm`` of
    the line and its axis within ``timing.axis_tolerance_deg`` (else PlanError).
    """
    robot = solver.robot
    c = robot.config
    q_ik, tip, axis = end
    length = mm_to_m(c.approach_distance_mm)
    q_point = robot.actuate(q_ik)
    if length <= 0.0:
        rest = np.zeros_like(q_point)
        return Move(q_point, rest, rest)
    count = max(2, int(math.ceil(c.approach_distance_mm / LINE_STEP_MM)))
    s = np.linspace(0.0, length, count + 1)
    tips = tip - s[:, None] * axis                 # the nozzle z points down into the bead
    knots = [np.asarray(q_ik, dtype=float)]
    for k in range(1, len(s)):
        q, ok = solver.track(knots[-1], (tips[k - 1], axis), (tips[k], axis))
        if not ok or solver.jumps(knots[-1], q) or robot.limit_problems(q[None]):
            raise UnreachableError(
                f'{robot.name}: the {kind} line along the nozzle axis is out of reach '
                f'{m_to_mm(s[k]):.1f} mm above the {"first" if kind == "approach" else "last"}'
                ' path point: lower approach.distance_mm or move the part')
        knots.append(q)
    knots = np.array(knots)
    joints = CubicSpline(s, robot.actuate(knots), axis=0)
    ik = CubicSpline(s, knots, axis=0)
    ends = (length, 0.0) if kind == 'approach' else (0.0, length)
    move = slowed(robot, lambda slow: line_samples(robot, joints, s, ends, slow))
    check_line(robot, move, ik, length, tip, axis, kind)
    return move


def line_samples(robot: Robot, joints: CubicSpline, s: np.ndarray, ends: Tuple[float, float],
                 slow: float) -> Move:
    """Time a line from distance ends[0] to ends[1] (m) by 1-D ruckig on the distance.

    Its speed bound is ``approach.speed_mm_s`` and what the joint velocity limits allow at
    the largest |dq/ds| on the line; its acceleration and jerk bounds come the same way from
    the joint limits, all within ``timing.limit_margin`` and divided by slow, slow^2, slow^3.
    """
    c = robot.config
    limits = robot.limits
    dense = np.linspace(s[0], s[-1], 8 * len(s))
    slope = np.abs(joints(dense, 1)).max(axis=0)
    with np.errstate(divide='ignore'):
        bound = [float(np.min(c.timing_limit_margin * limit / slope))
                 for limit in (limits.velocity, limits.acceleration, limits.jerk)]
    bound[0] = min(bound[0], mm_to_m(c.approach_speed_mm_s))
    profile = ruckig_samples(np.array([ends[0]]), np.array([ends[1]]),
                             (np.array([bound[0] / slow]), np.array([bound[1] / slow ** 2]),
                              np.array([bound[2] / slow ** 3])), c.timing_sample_rate_hz)
    d, ds, dds = (v[:, 0] for v in (profile.positions, profile.velocities,
                                    profile.accelerations))
    d1 = joints(d, 1)
    return Move(joints(d), d1 * ds[:, None], joints(d, 2) * (ds ** 2)[:, None] +
                d1 * dds[:, None], d)


def check_line(robot: Robot, move: Move, ik: CubicSpline, length: float, tip: np.ndarray,
               axis: np.ndarray, kind: str) -> None:
    """Raise PlanError if a sample's nozzle leaves the line or its axis (the tolerances)."""
    c = robot.config
    rotations, tips = robot.forward(move.positions, near=ik(move.distance))
    top = tip - length * axis
    distance = m_to_mm(segment_distances(tips, np.repeat(tip[None], len(tips), 0),
                                         np.repeat(top[None], len(tips), 0)))
    turned = deviation_deg(rotations[:, :, 2], np.repeat(axis[None], len(tips), 0))
    if distance.max() > c.timing_path_tolerance_mm or turned.max() > c.timing_axis_tolerance_deg:
        raise PlanError(f'{robot.name}: the {kind} line leaves its axis by {distance.max():.4f} '
                        f'mm (tolerance {c.timing_path_tolerance_mm}) or turns the nozzle '
                        f'{turned.max():.2f} deg (tolerance {c.timing_axis_tolerance_deg})')
