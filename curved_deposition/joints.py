# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7: the continuous toolpath as a timed joint trajectory of one robot, verified.

:func:`plan_joints` places the part (pose of the part frame in the robot base frame), solves the
IK of every path point (:mod:`curved_deposition.ik`), fails with UnreachableError naming the
first points out of reach, joins the joint knots with a spline that keeps the nozzle within the
path tolerance (inserting IK knots where it would not), times it with ruckig
(:mod:`curved_deposition.timing`) and checks the samples: forward kinematics against the path,
finite differences against the joint limits.
"""

from dataclasses import dataclass
import logging
from pathlib import Path
import time
from typing import Callable, List, Optional, Tuple, Union

import numpy as np

from curved_deposition.conversions import part_axes_in_base, part_points_in_base
from curved_deposition.errors import PlanError, UnreachableError
from curved_deposition.ik import blend, position_axis_errors, Solver
from curved_deposition.loopback import Polyline
from curved_deposition.path import Toolpath
from curved_deposition.poses import check_placement
from curved_deposition.robot import load_robot, Robot
from curved_deposition.timing import (
    finite_difference_check, joint_spline, JointSpline, parameter_steps, time_spline, Timing)

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
REPORTED_POINTS = 5                  # unreachable points named in the error message
CHECK_FRACTIONS = (0.25, 0.5, 0.75)  # where each spline segment is checked against its chord
REFINE_SHARE = 0.5                   # insert knots where the spline leaves its chord by more
#                                      than this share of the path tolerance
REFINE_ROUNDS = 8
PATH_NEIGHBOURS = 8                  # path vertices whose segments are searched per sample
SEARCH_SAMPLES = 200                 # path points tried per candidate placement
MIN_KNOT_STEP_MM = 0.02              # a knot closer than this in u to its predecessor is dropped


@dataclass(frozen=True)
class JointPlan:
    """A robot's timed joint trajectory for one toolpath.

    times : (k,) s, uniform at the sample rate, from 0
    positions, velocities, accelerations : (k, j) rad, m (prismatic), per s, per s^2
    path_positions : (n, j) joint values at each path point (the IK solutions)
    part_pose : (4, 4) pose of the part frame in the base frame, translation m
    report : the measured figures of :meth:`summary`
    """

    robot: str
    base_frame: str
    joint_names: tuple
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    path_positions: np.ndarray
    part_pose: np.ndarray
    report: dict

    def summary(self) -> dict:
        """Return the summary.json ``robot`` object."""
        return {'name': self.robot, 'joints': list(self.joint_names),
                'base_frame': self.base_frame, 'part_pose': self.part_pose.tolist(),
                **self.report}

    def write_csv(self, path: Union[str, Path]) -> Path:
        """Write trajectory.csv: header ``t`` then the joint names; s, then rad or m."""
        table = np.column_stack([self.times, self.positions])
        np.savetxt(path, table, delimiter=',', header=','.join(('t',) + self.joint_names),
                   comments='', fmt=['%.6f'] + ['%.9f'] * len(self.joint_names))
        return Path(path)


@dataclass(frozen=True)
class Knots:
    """Joint knots with their targets: world tips (m, 3), nozzle z (m, 3), IK and joints."""

    positions: np.ndarray
    directions: np.ndarray
    q_ik: np.ndarray
    q: np.ndarray

    @property
    def tool_steps_mm(self) -> np.ndarray:
        """Tip moves between consecutive knots, mm."""
        return np.linalg.norm(np.diff(self.positions, axis=0), axis=1) * 1e3


def plan_joints(toolpath: Toolpath, robot: Union[str, Robot], progress: Optional[Progress] = None,
                part_pose: Optional[np.ndarray] = None) -> JointPlan:
    """Solve and time the joints of ``robot`` (name or Robot) along ``toolpath``.

    part_pose : (4, 4) float, part frame in the robot base frame, translation m; None = the
        robot's default placement (searched for when its config says ``placement.search``)
    Raises UnreachableError naming the first points out of reach, PlanError if the trajectory
    cannot be verified; a progress callback raising PlanCancelled stops it.
    """
    machine = robot if isinstance(robot, Robot) else load_robot(robot)
    notify = progress or (lambda stage, fraction: None)
    if len(toolpath.points) < 2:
        raise PlanError('the toolpath needs at least two points')
    solver = Solver(machine)
    if part_pose is not None:
        pose = check_placement(part_pose)
        ik = solve_placed(solver, toolpath, pose, notify)
    else:
        pose, ik = place_and_solve(solver, toolpath, notify)
    targets = path_targets(machine, toolpath, pose)
    path_positions = machine.actuate(ik.q)
    knots = Knots(*targets, ik.q, path_positions)
    notify('timing', 0.0)
    start = time.perf_counter()
    kept = unique_knots(machine, knots)
    refined, spline = refine_knots(solver, kept)
    notify('timing', 0.3)
    c = machine.config
    timing = time_spline(spline, machine.limits, c.print_speed_mm_s, c.timing_sample_rate_hz,
                         c.timing_limit_margin)
    notify('timing', 0.7)
    report = verify(machine, targets, path_positions, refined, spline, timing, ik)
    report.update(knots_dropped=len(knots.q) - len(kept.q),
                  knots_inserted=len(refined.q) - len(kept.q),
                  timing_seconds=time.perf_counter() - start, ruckig_seconds=timing.seconds)
    notify('timing', 1.0)
    LOG.info('%s: %d points, %.1f s of motion, deviation %.4f mm', machine.name,
             len(toolpath.points), timing.duration, report['max_path_deviation_mm'])
    return JointPlan(robot=machine.name, base_frame=machine.base_frame,
                     joint_names=machine.joint_names, times=timing.times,
                     positions=timing.positions, velocities=timing.velocities,
                     accelerations=timing.accelerations, path_positions=path_positions,
                     part_pose=pose, report=report)


def path_targets(machine: Robot, toolpath: Toolpath,
                 pose: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """World tip targets (n, 3) m and nozzle z directions (n, 3) of the placed toolpath."""
    points = part_points_in_base(toolpath.points, pose)
    axes = part_axes_in_base(toolpath.axes, pose)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    return machine.base_to_world(points, -axes)


def solve_placed(solver: Solver, toolpath: Toolpath, pose: np.ndarray, notify: Progress):
    """IK of the whole toolpath with the part at ``pose``; UnreachableError if any point fails."""
    machine = solver.robot
    positions, directions = path_targets(machine, toolpath, pose)
    notify('ik', 0.0)
    q_start, _ = solver.approach(positions[0], directions[0])
    ik = solver.solve_path(positions, directions, q_start, lambda f: notify('ik', f))
    problems = ik_problems(solver, ik)
    if problems:
        raise unreachable(machine, toolpath, pose, problems)
    return ik


def place_and_solve(solver: Solver, toolpath: Toolpath, notify: Progress):
    """Solve at the default placement; with ``placement.search``, try the nearest others too.

    Candidates lie on a grid around the default (search_step_m, within search_radius_m),
    nearest first; each must first reach SEARCH_SAMPLES points spread along the path.
    """
    c = solver.robot.config
    default = c.placement
    try:
        return default, solve_placed(solver, toolpath, default, notify)
    except UnreachableError as failure:
        if not c.placement_search:
            raise
        first = failure
    sample = np.unique(np.linspace(0, len(toolpath.points) - 1, SEARCH_SAMPLES).astype(int))
    for offset in search_offsets(c.placement_search_radius_m, c.placement_search_step_m):
        pose = default.copy()
        pose[:3, 3] += offset
        positions, directions = path_targets(solver.robot, toolpath, pose)
        if not solver.reaches(positions[sample], directions[sample]):
            continue
        try:
            ik = solve_placed(solver, toolpath, pose, notify)
        except UnreachableError:
            continue
        LOG.info('%s: part placed at %s m (the default is out of reach)', c.name, pose[:3, 3])
        return pose, ik
    raise UnreachableError(f'{first} No placement within {c.placement_search_radius_m} m of the '
                           'default reaches every point either.')


def search_offsets(radius: float, step: float) -> List[np.ndarray]:
    """Grid offsets (3,) m within ``radius``, nearest first, the zero offset excluded."""
    ticks = np.arange(-radius, radius + 1e-9, step)
    grid = np.stack(np.meshgrid(ticks, ticks, ticks, indexing='ij'), -1).reshape(-1, 3)
    norms = np.linalg.norm(grid, axis=1)
    keep = (norms <= radius + 1e-9) & (norms > 1e-12)
    return list(grid[keep][np.argsort(norms[keep], kind='stable')])


def ik_problems(solver: Solver, ik) -> List[Tuple[int, str]]:
    """(index, reason) of path points without a valid IK solution, by index."""
    machine, s = solver.robot, solver.settings
    problems = {}
    for i in np.flatnonzero(~ik.converged).tolist():
        at_limit = [name for k, name in enumerate(machine.config.ik_joints)
                    if not solver.lower[k] + 1e-9 < ik.q[i, k] < solver.upper[k] - 1e-9]
        problems[i] = (f'no IK solution within {s.max_iterations} iterations: tip '
                       f'{ik.position_error[i] * 1e3:.3f} mm and axis '
                       f'{np.degrees(ik.axis_error[i]):.2f} deg off' +
                       (f', {", ".join(at_limit)} at their limit' if at_limit else ''))
    steps = np.abs(np.diff(ik.q, axis=0))
    for i, k in zip(*np.nonzero(steps > solver.max_step)):
        unit = 'rad' if machine.ik_revolute[k] else 'm'
        problems.setdefault(int(i) + 1, f'{machine.config.ik_joints[k]} jumps {steps[i, k]:.3f} '
                            f'{unit} from the previous point (max_joint_step_{unit} '
                            f'{solver.max_step[k]:g}): a branch flip')
    for i, reason in machine.limit_problems(ik.q):
        problems.setdefault(i, reason)
    return sorted(problems.items())


def unreachable(machine: Robot, toolpath: Toolpath, pose: np.ndarray,
                problems: List[Tuple[int, str]]) -> UnreachableError:
    """Build the error naming the first unreachable points (index, part-frame mm, reason)."""
    named = [f'#{i} at ({", ".join(f"{v:.3f}" for v in toolpath.points[i])}) mm: {reason}'
             for i, reason in problems[:REPORTED_POINTS]]
    error = UnreachableError(
        f'{machine.name} cannot follow {len(problems)} of {len(toolpath.points)} path points '
        f'with the part frame at {np.round(pose[:3, 3], 4).tolist()} m in {machine.base_frame}; '
        f'first: {"; ".join(named)}. Move the part (placement in the robot config, or '
        'part_pose) or set placement.search: true.')
    error.points = [{'index': i, 'position_mm': toolpath.points[i].tolist(), 'reason': reason}
                    for i, reason in problems[:REPORTED_POINTS]]
    return error


def unique_knots(machine: Robot, knots: Knots) -> Knots:
    """Drop knots within MIN_KNOT_STEP_MM of path parameter of the previous kept knot.

    The last knot is always kept (the one before it goes instead).
    """
    c = machine.config
    du = parameter_steps(knots.q, knots.tool_steps_mm, machine.limits, c.print_speed_mm_s)
    keep = np.ones(len(knots.q), dtype=bool)
    gap, last = 0.0, 0
    for i, step in enumerate(du.tolist(), start=1):
        gap += step
        if gap < MIN_KNOT_STEP_MM:
            keep[i] = False
        else:
            gap, last = 0.0, i
    if not keep[-1]:
        keep[last] = last == 0
        keep[-1] = True
    if keep.sum() < 2:
        raise PlanError('the toolpath does not move: every point repeats the first')
    return Knots(knots.positions[keep], knots.directions[keep], knots.q_ik[keep], knots.q[keep])


def refine_knots(solver: Solver, knots: Knots) -> Tuple[Knots, JointSpline]:
    """Spline the knots; where a segment leaves its chord, insert the IK of the mid target.

    Returns the final knots and their spline, whose segments all stay within REFINE_SHARE of
    the path tolerance of their chords at CHECK_FRACTIONS.
    """
    machine = solver.robot
    c = machine.config
    limit = REFINE_SHARE * c.timing_path_tolerance_mm
    for _ in range(REFINE_ROUNDS):
        spline = joint_spline(knots.q, knots.tool_steps_mm, machine.limits, c.print_speed_mm_s)
        deviation = segment_deviation(machine, spline, knots.positions, knots.q_ik)
        bad = np.flatnonzero(deviation > limit)
        if not len(bad):
            return knots, spline
        knots = insert_midpoints(solver, knots, bad)
    raise PlanError(f'{machine.name}: the joint path leaves the tool path by '
                    f'{deviation.max():.4f} mm near knots {bad[:REPORTED_POINTS].tolist()} even '
                    f'after {REFINE_ROUNDS} refinements (tolerance '
                    f'{c.timing_path_tolerance_mm} mm)')


def segment_deviation(machine: Robot, spline: JointSpline, chords: np.ndarray,
                      q_ik: np.ndarray) -> np.ndarray:
    """Largest distance (m-1,) mm from the spline's tip to each segment's chord (knot tips).

    q_ik : (m, nq) the knots' IK configurations, starts for iterative forward kinematics
    """
    h = np.diff(spline.u)
    fractions = np.asarray(CHECK_FRACTIONS)
    u = (spline.u[:-1, None] + h[:, None] * fractions).ravel()
    segment = np.repeat(np.arange(len(h)), len(fractions))
    _, tips = machine.forward(spline(u), near=q_ik[segment])
    distance = chord_distance(tips, chords[segment], chords[segment + 1])
    return distance.reshape(len(h), len(fractions)).max(axis=1) * 1e3


def chord_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distances (k,) from points (k, 3) to the segments start -> end (k, 3)."""
    chord = end - start
    length2 = np.einsum('ki,ki->k', chord, chord)
    along = np.einsum('ki,ki->k', points - start, chord)
    t = np.clip(np.divide(along, length2, out=np.zeros_like(along), where=length2 > 0), 0, 1)
    return np.linalg.norm(points - (start + t[:, None] * chord), axis=1)


def insert_midpoints(solver: Solver, knots: Knots, segments: np.ndarray) -> Knots:
    """Add a knot in the middle of each listed segment: blended target, its IK."""
    targets = [blend((knots.positions[i], knots.directions[i]),
                     (knots.positions[i + 1], knots.directions[i + 1]), 0.5) for i in segments]
    positions = np.array([t[0] for t in targets])
    directions = np.array([t[1] for t in targets])
    start = 0.5 * (knots.q_ik[segments] + knots.q_ik[segments + 1])
    q_ik, ok = solver.solve_batch(start, positions, directions)
    if not ok.all():
        i = int(segments[np.flatnonzero(~ok)[0]])
        raise UnreachableError(f'{solver.robot.name}: no IK solution between path knots {i} and '
                               f'{i + 1} (needed to keep the nozzle on the path)')
    at = segments + 1
    return Knots(np.insert(knots.positions, at, positions, axis=0),
                 np.insert(knots.directions, at, directions, axis=0),
                 np.insert(knots.q_ik, at, q_ik, axis=0),
                 np.insert(knots.q, at, solver.robot.actuate(q_ik), axis=0))


def verify(machine: Robot, targets: Tuple[np.ndarray, np.ndarray], path_positions: np.ndarray,
           knots: Knots, spline: JointSpline, timing: Timing, ik) -> dict:
    """Measure the plan: IK accuracy by forward kinematics, path deviation and limits.

    targets : world tips (n, 3) m and nozzle z directions (n, 3) of the path points; the
        deviation of a sample is its distance to the path polyline through the tips
    Raises PlanError if a sample leaves the path tolerance or breaks a joint limit.
    """
    c = machine.config
    rotations, tips = machine.forward(path_positions, near=ik.q)
    position_error, axis_error = position_axis_errors(rotations, tips, *targets)
    segment = spline.segment_of(timing.parameter)
    _, sampled, bent = machine.checked_forward(timing.positions, near=knots.q_ik[segment])
    deviation = Polyline(targets[0], PATH_NEIGHBOURS).distances(sampled) * 1e3
    limits = finite_difference_check(timing.times, timing.positions, machine.limits)
    if deviation.max() > c.timing_path_tolerance_mm or not limits['ok'] or bent:
        raise PlanError(f'{machine.name}: the timed trajectory fails its check: path deviation '
                        f'{deviation.max():.4f} mm (tolerance {c.timing_path_tolerance_mm}), '
                        f'limit ratios {limits}, joint limits {bent[:1]}')
    speed = np.linalg.norm(np.diff(sampled, axis=0), axis=1) * 1e3 * c.timing_sample_rate_hz
    steps = np.abs(np.diff(ik.q, axis=0))
    prismatic = ~np.array([name in machine.config.ik_joints and
                           bool(machine.ik_revolute[machine.config.ik_joints.index(name)])
                           for name in machine.joint_names])
    report = {
        'duration_s': timing.duration,
        'samples': len(timing.times),
        'sample_rate_hz': c.timing_sample_rate_hz,
        'print_speed_mm_s': c.print_speed_mm_s,
        'mean_tool_speed_mm_s': float(speed.mean()) if len(speed) else 0.0,
        'share_at_print_speed': float(np.mean(speed >= 0.95 * c.print_speed_mm_s))
        if len(speed) else 0.0,
        'ik_seconds': ik.seconds,
        'ik_poses_per_s': len(path_positions) / max(ik.seconds, 1e-9),
        'ik_max_position_error_mm': float(position_error.max() * 1e3),
        'ik_max_axis_error_deg': float(np.degrees(axis_error.max())),
        'max_joint_step_rad': float(steps[:, machine.ik_revolute].max(initial=0.0)),
        'max_path_deviation_mm': float(deviation.max()),
        'path_tolerance_mm': c.timing_path_tolerance_mm,
        'limits_ok': limits['ok'],
        'limit_usage': {k: limits[k] for k in ('velocity', 'acceleration', 'jerk')},
        'joint_limits': {'position': np.column_stack([machine.limits.lower,
                                                      machine.limits.upper]).tolist(),
                         'velocity': machine.limits.velocity.tolist(),
                         'acceleration': machine.limits.acceleration.tolist(),
                         'jerk': machine.limits.jerk.tolist()},
        'knots': len(knots.q),
        'timing_zones': timing.zones,
        'unreachable': [],
    }
    if prismatic.any():
        report['max_joint_step_m'] = float(np.abs(np.diff(path_positions, axis=0))[:, prismatic]
                                           .max(initial=0.0))
    return report
