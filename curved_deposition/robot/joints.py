# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7: the continuous toolpath as a timed joint trajectory of one robot, verified.

:func:`plan_joints` places the part (pose of the part frame in the robot base frame), solves the
IK of every path point (:mod:`curved_deposition.robot.ik`), fails with UnreachableError naming the
first points out of reach, then joins IK knots with a joint spline: one knot per THIN_STEP_MM of
path parameter to start, path points (or IK of mid targets) added back wherever the nozzle
would leave the path, or its axis the planned axis, by more than half the tolerance
(``timing.path_tolerance_mm``, ``timing.axis_tolerance_deg``), so corners and jitter are
smoothed only within it. It times the spline (TOPP-RA and a jerk pass,
:mod:`curved_deposition.robot.timing`), checks every sample (forward kinematics against the
path and its axes, finite differences against the joint limits) and measures what it deposits
(:mod:`curved_deposition.robot.deposit`). The approach from home (or a given start state) and
the retreat after the path are ruckig moves around it (:mod:`curved_deposition.robot.approach`);
``JointPlan.path_span`` says which samples follow the path.
"""

from dataclasses import dataclass, replace
import logging
import time
from typing import Callable, List, Optional, Tuple, Union

import numpy as np

from curved_deposition.errors import PlanError, UnreachableError
from curved_deposition.geometry.axis import deviation_deg, unit
from curved_deposition.geometry.frames import (check_placement, m_to_mm, part_axes_in_base,
                                               part_points_in_base)
from curved_deposition.geometry.meshtools import segment_distances
from curved_deposition.geometry.path import Toolpath
from curved_deposition.robot.approach import approach_and_retreat, checked_start, Move
from curved_deposition.robot.deposit import (
    axis_figures, between_points, binding_limit, demand_at_print_speed, Deposit, deposit,
    part_axes, path_point_of, point_times, SLOW_SHARE, speed_figures)
from curved_deposition.robot.ik import blend, position_axis_errors, Solver
from curved_deposition.robot.model import Robot
from curved_deposition.robot.registry import load_robot
from curved_deposition.robot.timing import (
    finite_difference_check, joint_spline, JointSpline, parameter_steps, time_spline, Timing)

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
REPORTED_POINTS = 5                  # unreachable points named in the error message
CHECK_FRACTIONS = tuple(np.arange(1, 8) / 8)   # where each spline segment is checked
REFINE_SHARE = 0.5                   # insert knots where the spline leaves its chord by more
#                                      than this share of the path tolerance
REFINE_ROUNDS = 64
REACH = 4                            # knots whose spline segments a new knot changes enough to
#                                      re-measure (the cubic spline's slopes change by ~0.27x per
#                                      knot away from it: 0.5 % four knots away)
SEARCH_SAMPLES = 200                 # path points tried per candidate placement
RATIO_SAMPLES = 8                    # tool speed measured at this many steps per knot segment
THIN_STEP_MM = 1.0                   # at most one knot per this much path parameter to start
REPEAT_MM = 1e-6                     # a path point this close to the previous one ...
REPEAT_RAD = 1e-6                    # ... with its axis this close repeats it


@dataclass(frozen=True)
class JointPlan:
    """A robot's timed joint trajectory for one toolpath.

    times : (k,) s, uniform at the sample rate, from 0
    positions, velocities, accelerations : (k, j) rad, m (prismatic), per s, per s^2
    path_positions : (n, j) joint values at each path point (the IK solutions)
    part_pose : (4, 4) pose of the part frame in the base frame, translation m
    bead_mm : (k,) bead deposited by each sample, mm (:mod:`curved_deposition.robot.deposit`)
    path_times : (n,) s, when the nozzle passes each path point
    report : the measured figures of :meth:`summary`
    path_span : first and last sample on the path; before it the approach, after it the
        retreat (:mod:`curved_deposition.robot.approach`), where bead_mm stays flat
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
    bead_mm: np.ndarray
    path_times: np.ndarray
    report: dict
    path_span: Tuple[int, int]

    @property
    def on_path(self) -> slice:
        """Return the slice of the samples that follow the path (:attr:`path_span`)."""
        return slice(self.path_span[0], self.path_span[1] + 1)

    def summary(self) -> dict:
        """Return the summary.json ``robot`` object."""
        return {'name': self.robot, 'joints': list(self.joint_names),
                'base_frame': self.base_frame, 'part_pose': self.part_pose.tolist(),
                **self.report}


@dataclass(frozen=True)
class Knots:
    """Joint knots with their targets: world tips (m, 3), nozzle z (m, 3), IK and joints.

    index : (m,) the path point of each knot or, for a knot inserted between path points
        (exact False), the path point before it
    """

    positions: np.ndarray
    directions: np.ndarray
    q_ik: np.ndarray
    q: np.ndarray
    index: np.ndarray
    exact: np.ndarray

    def take(self, rows: np.ndarray) -> 'Knots':
        """Return the knots at ``rows`` (indices or a mask)."""
        return Knots(*(getattr(self, f)[rows] for f in KNOT_FIELDS))

    def spans(self) -> Tuple[np.ndarray, np.ndarray]:
        """Path points (m-1,) at or before and at or after each knot segment."""
        return self.index[:-1], self.index[1:] + ~self.exact[1:]

    @property
    def tool_steps_mm(self) -> np.ndarray:
        """Tip moves between consecutive knots, mm."""
        return m_to_mm(np.linalg.norm(np.diff(self.positions, axis=0), axis=1))


KNOT_FIELDS = ('positions', 'directions', 'q_ik', 'q', 'index', 'exact')


def plan_joints(toolpath: Toolpath, robot: Union[str, Robot], progress: Optional[Progress] = None,
                part_pose: Optional[np.ndarray] = None, start: Optional[np.ndarray] = None,
                start_name: str = 'start_state') -> JointPlan:
    """Solve and time the joints of ``robot`` (name or Robot) along ``toolpath``.

    part_pose : (4, 4) float, part frame in the robot base frame, translation m; None = the
        robot's default placement (searched for when its config says ``placement.search``)
    start : (j,) actuated joints (``joint_names`` order) the robot rests at before the plan;
        None = its home posture. start_name : where the start comes from, for the report
    Raises UnreachableError naming the first points out of reach, PlanError for a bad start or
    if the trajectory cannot be verified; a progress callback raising PlanCancelled stops it.
    """
    robot = robot if isinstance(robot, Robot) else load_robot(robot)
    start = None if start is None else checked_start(robot, start)
    notify = progress or (lambda stage, fraction: None)
    if len(toolpath.points) < 2:
        raise PlanError('the toolpath needs at least two points')
    keep = distinct_points(toolpath)
    if keep.sum() < 2:
        raise PlanError('the toolpath does not move: every point repeats the first')
    path = take_points(toolpath, keep)
    numbering = np.flatnonzero(keep)
    solver = Solver(robot)
    if part_pose is not None:
        pose = check_placement(part_pose)
        ik = solve_placed(solver, path, pose, notify, numbering)
    else:
        pose, ik = place_and_solve(solver, path, notify, numbering)
    targets = path_targets(robot, path, pose)
    path_positions = robot.actuate(ik.q)
    n = len(path_positions)
    knots = Knots(*targets, ik.q, path_positions, np.arange(n), np.ones(n, dtype=bool))
    notify('timing', 0.0)
    begin = time.perf_counter()
    kept = thin_knots(robot, knots)
    refined, spline = refine_knots(solver, kept, knots)
    spline = measured_tool_ratio(robot, spline, refined)
    notify('timing', 0.3)
    c = robot.config
    timing = time_spline(spline, robot.limits, c.print_speed_mm_s, c.timing_sample_rate_hz,
                         c.timing_limit_margin, c.timing_jerk_method,
                         lambda fraction: notify('timing', 0.3 + 0.4 * fraction))
    notify('timing', 0.7)
    report, rotations, tips = verify(robot, knots, refined, spline, timing, ik)
    position = path_point_of(timing.parameter, spline.u, *refined.spans())
    laid = deposit(path, rotations, tips, position, c.timing_sample_rate_hz)
    report.update(deposit_report(robot, path, pose, timing, laid, spline))
    report.update(knots=len(refined.q), path_points_skipped=int(n - refined.exact.sum()),
                  knots_inserted=int((~refined.exact).sum()), repeated_points=int((~keep).sum()),
                  timing_seconds=time.perf_counter() - begin,
                  parameterisation_seconds=timing.seconds, timing_rounds=timing.rounds,
                  timing_stretch=timing.stretch)
    moves = approach_and_retreat(solver, *((ik.q[i], targets[0][i], targets[1][i])
                                           for i in (0, -1)),
                                 start, 'home' if start is None else start_name)
    whole, span = moves.around(Move(timing.positions, timing.velocities, timing.accelerations))
    times = np.arange(len(whole.positions)) / c.timing_sample_rate_hz
    limits = finite_difference_check(times, whole.positions, robot.limits)
    if not limits['ok']:
        raise PlanError(f'{robot.name}: the trajectory with its approach and retreat breaks a '
                        f'joint limit: ratios {limits}')
    report.update(moves.report, duration_s=float(times[-1]), path_duration_s=timing.duration,
                  samples=len(times), limits_ok=True,
                  limit_usage={k: limits[k] for k in ('velocity', 'acceleration', 'jerk')})
    notify('timing', 1.0)
    LOG.info('%s: %d points, %.1f s of motion (%.2f x the print speed), deviation %.4f mm; '
             'approach %.1f s, retreat %.1f s', robot.name, len(toolpath.points),
             timing.duration, report['print_speed_ratio'], report['max_path_deviation_mm'],
             report['approach']['duration_s'], report['retreat']['duration_s'])
    every = np.cumsum(keep) - 1                      # each path point's distinct point
    bead = np.concatenate([np.zeros(span[0]), laid.bead_mm,
                           np.full(len(times) - span[1] - 1, laid.bead_mm[-1])])
    return JointPlan(robot=robot.name, base_frame=robot.base_frame,
                     joint_names=robot.joint_names, times=times, positions=whole.positions,
                     velocities=whole.velocities, accelerations=whole.accelerations,
                     path_positions=path_positions[every], part_pose=pose, bead_mm=bead,
                     path_times=times[span[0]] + point_times(path, position,
                                                             timing.times)[every],
                     report=report, path_span=span)


def distinct_points(toolpath: Toolpath) -> np.ndarray:
    """Mask (n,) of the path points that differ from their predecessor (position or axis).

    A repeated point (within REPEAT_MM and REPEAT_RAD) adds no motion; as a knot it would
    repeat its neighbour, and the spline's parameter would not increase.
    """
    moved = toolpath.steps > REPEAT_MM
    cosine = np.einsum('ij,ij->i', toolpath.axes[1:], toolpath.axes[:-1])
    turned = cosine < np.cos(REPEAT_RAD)
    return np.concatenate([[True], moved | turned])


def take_points(toolpath: Toolpath, keep: np.ndarray) -> Toolpath:
    """Return the toolpath without the points ``keep`` (n,) drops (they repeat a point)."""
    if keep.all():
        return toolpath
    normals = None if toolpath.normals is None else toolpath.normals[keep]
    return Toolpath(toolpath.points[keep], toolpath.axes[keep], toolpath.layer[keep],
                    toolpath.extrude[keep], normals)


def deposit_report(robot: Robot, path: Toolpath, pose: np.ndarray, timing: Timing,
                   laid: Deposit, spline: JointSpline) -> dict:
    """Speed, bead, axis and binding-limit figures of the timed trajectory.

    The binding limit also says what that joint would need at the print speed (spline).
    """
    c = robot.config
    slow = laid.speed < SLOW_SHARE * c.print_speed_mm_s
    layer = path.layer[np.minimum(laid.point + 1, len(path.points) - 1)]
    binding = binding_limit(timing.positions, c.timing_sample_rate_hz, robot.limits,
                            robot.joint_names, slow, layer)
    binding.update(demand_at_print_speed(binding, spline, timing.parameter, slow, robot.limits,
                                         robot.joint_names, c.print_speed_mm_s))
    return {**speed_figures(laid, timing.duration, c.print_speed_mm_s),
            'depositing_length_mm': path.length_mm,
            **axis_figures(path, part_axes(robot, laid.rotations, pose), laid.position),
            'binding': binding}


def path_targets(robot: Robot, toolpath: Toolpath,
                 pose: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """World tip targets (n, 3) m and nozzle z directions (n, 3) of the placed toolpath."""
    points = part_points_in_base(toolpath.points, pose)
    axes = part_axes_in_base(toolpath.axes, pose)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    return robot.base_to_world(points, -axes)


def solve_placed(solver: Solver, toolpath: Toolpath, pose: np.ndarray, notify: Progress,
                 numbering: Optional[np.ndarray] = None):
    """IK of the whole toolpath with the part at ``pose``; UnreachableError if any point fails.

    numbering : (n,) the index each point has in the caller's path (errors name those)
    """
    robot = solver.robot
    positions, directions = path_targets(robot, toolpath, pose)
    notify('ik', 0.0)
    q_start, _ = solver.approach(positions[0], directions[0])
    ik = solver.solve_path(positions, directions, q_start, lambda f: notify('ik', f))
    problems = ik_problems(solver, ik)
    if problems:
        raise unreachable(robot, toolpath, pose, problems, numbering)
    return ik


def place_and_solve(solver: Solver, toolpath: Toolpath, notify: Progress,
                    numbering: Optional[np.ndarray] = None):
    """Solve at the default placement; with ``placement.search``, try the nearest others too.

    Candidates lie on a grid around the default (search_step_m, within search_radius_m),
    nearest first; each must first reach SEARCH_SAMPLES points spread along the path.
    """
    c = solver.robot.config
    default = c.placement
    try:
        return default, solve_placed(solver, toolpath, default, notify, numbering)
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
            ik = solve_placed(solver, toolpath, pose, notify, numbering)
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
    robot, s = solver.robot, solver.settings
    problems = {}
    for i in np.flatnonzero(~ik.converged).tolist():
        at_limit = [name for k, name in enumerate(robot.config.ik_joints)
                    if not solver.lower[k] + 1e-9 < ik.q[i, k] < solver.upper[k] - 1e-9]
        problems[i] = (f'no IK solution within {s.max_iterations} iterations: tip '
                       f'{m_to_mm(ik.position_error[i]):.3f} mm and axis '
                       f'{np.degrees(ik.axis_error[i]):.2f} deg off' +
                       (f', {", ".join(at_limit)} at their limit' if at_limit else ''))
    steps = np.abs(np.diff(ik.q, axis=0))
    for i, k in zip(*np.nonzero(steps > solver.max_step)):
        unit = 'rad' if robot.ik_revolute[k] else 'm'
        problems.setdefault(int(i) + 1, f'{robot.config.ik_joints[k]} jumps {steps[i, k]:.3f} '
                            f'{unit} from the previous point (max_joint_step_{unit} '
                            f'{solver.max_step[k]:g}): a branch flip')
    for i, reason in robot.limit_problems(ik.q):
        problems.setdefault(i, reason)
    return sorted(problems.items())


def unreachable(robot: Robot, toolpath: Toolpath, pose: np.ndarray,
                problems: List[Tuple[int, str]],
                numbering: Optional[np.ndarray] = None) -> UnreachableError:
    """Build the error naming the first unreachable points (index, part-frame mm, reason)."""
    number = (lambda i: i) if numbering is None else (lambda i: int(numbering[i]))
    named = [f'#{number(i)} at ({", ".join(f"{v:.3f}" for v in toolpath.points[i])}) mm: {reason}'
             for i, reason in problems[:REPORTED_POINTS]]
    error = UnreachableError(
        f'{robot.name} cannot follow {len(problems)} of {len(toolpath.points)} path points '
        f'with the part frame at {np.round(pose[:3, 3], 4).tolist()} m in {robot.base_frame}; '
        f'first: {"; ".join(named)}. Move the part (placement in the robot config, or '
        'part_pose) or set placement.search: true.')
    error.points = [{'index': number(i), 'position_mm': toolpath.points[i].tolist(),
                     'reason': reason}
                    for i, reason in problems[:REPORTED_POINTS]]
    return error


def thin_knots(robot: Robot, knots: Knots) -> Knots:
    """Keep one knot per THIN_STEP_MM of path parameter (and always the first and last).

    Dense, slightly jittery path points make a jerky joint spline (third derivatives grow as
    1/step^3); :func:`refine_knots` brings skipped points back wherever the nozzle would leave
    the path tolerance, so corners are rounded only within it.
    """
    c = robot.config
    du = parameter_steps(knots.q, knots.tool_steps_mm, robot.limits, c.print_speed_mm_s)
    keep = np.ones(len(knots.q), dtype=bool)
    gap, last = 0.0, 0
    for i, step in enumerate(du.tolist(), start=1):
        gap += step
        if gap < THIN_STEP_MM:
            keep[i] = False
        else:
            gap, last = 0.0, i
    if not keep[-1]:
        keep[last] = last == 0
        keep[-1] = True
    if keep.sum() < 2 or np.any(parameter_steps(knots.q[keep], knots.take(keep).tool_steps_mm,
                                                robot.limits, c.print_speed_mm_s) <= 0.0):
        raise PlanError('the toolpath does not move: every point repeats the first')
    return knots.take(keep)


def refine_knots(solver: Solver, knots: Knots, path: Knots) -> Tuple[Knots, JointSpline]:
    """Spline the knots; where the nozzle leaves the path or its axis, add a knot there.

    path : the knots of every path point. The knot added is the middle path point the segment
    skipped or, between consecutive path points, the IK of the blended mid target. A new knot
    only changes the spline within REACH knots, so only segments there are measured again.
    Returns the final knots and their spline, whose nozzle stays within REFINE_SHARE of the
    path tolerance of the stretch of path it follows, and its axis within REFINE_SHARE of the
    axis tolerance of the planned axis, at CHECK_FRACTIONS of every segment (after
    REFINE_ROUNDS, within the tolerances themselves).
    """
    robot = solver.robot
    c = robot.config
    tolerance = np.array([c.timing_path_tolerance_mm, c.timing_axis_tolerance_deg])
    spline = joint_spline(knots.q, knots.tool_steps_mm, robot.limits, c.print_speed_mm_s)
    deviation = segment_deviation(robot, spline, knots, path)
    for _ in range(REFINE_ROUNDS):
        bad = np.flatnonzero((deviation > REFINE_SHARE * tolerance).any(axis=1))
        if not len(bad):
            return knots, spline
        knots = insert_knots(solver, knots, path, bad)
        at = bad + 1 + np.arange(len(bad))               # the new knots' indices
        deviation = np.insert(deviation, bad + 1, np.nan, axis=0)   # old values move along
        spline = joint_spline(knots.q, knots.tool_steps_mm, robot.limits, c.print_speed_mm_s)
        near = np.unique(np.clip((at[:, None] + np.arange(-REACH, REACH)).ravel(), 0,
                                 len(deviation) - 1))
        deviation[near] = segment_deviation(robot, spline, knots, path, near)
    if np.all(deviation <= tolerance):
        return knots, spline            # within the tolerances, if not within the target share
    bad = np.flatnonzero((deviation > tolerance).any(axis=1))
    worst = deviation.max(axis=0)
    raise PlanError(f'{robot.name}: the joint path leaves the tool path by {worst[0]:.4f} mm '
                    f'(tolerance {c.timing_path_tolerance_mm} mm) or its nozzle axis by '
                    f'{worst[1]:.2f} deg (tolerance {c.timing_axis_tolerance_deg} deg) near knots '
                    f'{bad[:REPORTED_POINTS].tolist()} even after {REFINE_ROUNDS} refinements')


def measured_tool_ratio(robot: Robot, spline: JointSpline, knots: Knots) -> JointSpline:
    """Return the spline with its tool ratio measured on RATIO_SAMPLES steps of each segment.

    The knots' chords give the mean tool mm per mm of u; the nozzle's own path (forward
    kinematics) runs faster in places, and the print-speed cap on du/dt uses the local ratio,
    so the nozzle stays near the print speed there without slowing the rest of the segment.
    """
    fractions = np.linspace(0.0, 1.0, RATIO_SAMPLES + 1)
    h = np.diff(spline.u)
    u = spline.u[:-1, None] + h[:, None] * fractions
    segment = np.repeat(np.arange(len(h)), len(fractions))
    _, tips = robot.forward(spline(u.ravel()), near=knots.q_ik[segment])
    steps = np.linalg.norm(np.diff(tips.reshape(len(h), len(fractions), 3), axis=1), axis=2)
    return replace(spline, tool_profile=m_to_mm(steps) * RATIO_SAMPLES / h[:, None])


def segment_deviation(robot: Robot, spline: JointSpline, knots: Knots, path: Knots,
                      segments: Optional[np.ndarray] = None) -> np.ndarray:
    """Largest nozzle deviation (s, 2) on each knot segment: from the path mm, its axis deg.

    path : the knots of every path point. Each segment is measured against the stretch of path
    between its knots: the distance to that polyline, and the angle to the planned nozzle axis
    there (:func:`planned_directions`). segments : which (s,) (default all m-1)
    """
    segments = np.arange(len(spline.u) - 1) if segments is None else segments
    h = np.diff(spline.u)[segments]
    fractions = np.asarray(CHECK_FRACTIONS)
    u = (spline.u[segments, None] + h[:, None] * fractions).ravel()
    segment = np.repeat(segments, len(fractions))
    rotations, tips = robot.forward(spline(u), near=knots.q_ik[segment])
    first, last = knots.spans()
    distance = m_to_mm(span_distance(tips, path.positions, first[segment], last[segment]))
    angle = deviation_deg(rotations[:, :, 2], planned_directions(spline, knots, path, u))
    return np.column_stack([distance.reshape(len(h), -1).max(axis=1),
                            angle.reshape(len(h), -1).max(axis=1)])


def planned_directions(spline: JointSpline, knots: Knots, path: Knots,
                       u: np.ndarray) -> np.ndarray:
    """Return the planned nozzle z (k, 3), world, at spline parameters u (k,).

    On a segment that skips path points, the path's directions at the fractional path point
    (:func:`path_point_of`); on one between neighbouring path points or from a knot inserted
    between them, where that mapping is off by up to half a move, its two knots' directions
    interpolated along u.
    """
    first, last = knots.spans()
    segment = spline.segment_of(u)
    along = between_points(path.directions, path_point_of(u, spline.u, first, last))
    fraction = np.clip((u - spline.u[segment]) / np.diff(spline.u)[segment], 0.0, 1.0)
    ends = knots.directions[segment], knots.directions[segment + 1]
    chord = unit((1.0 - fraction[:, None]) * ends[0] + fraction[:, None] * ends[1])
    return np.where((last - first >= 2)[segment, None], along, chord)


def span_distance(points: np.ndarray, path: np.ndarray, first: np.ndarray,
                  last: np.ndarray) -> np.ndarray:
    """Distances (k,) from points (k, 3) to the path polyline (n, 3) from first to last (k,)."""
    count = np.maximum(last - first, 1)
    best = np.full(len(points), np.inf)
    for offset in range(int(count.max(initial=0))):
        rows = np.flatnonzero(offset < count)
        start = np.minimum(first[rows] + offset, len(path) - 2)
        distance = segment_distances(points[rows], path[start], path[start + 1])
        best[rows] = np.minimum(best[rows], distance)
    return best


def insert_knots(solver: Solver, knots: Knots, path: Knots, segments: np.ndarray) -> Knots:
    """Add one knot inside each listed segment (see :func:`refine_knots`)."""
    first, last = (ends[segments] for ends in knots.spans())
    skipped = last - first >= 2
    added = [path.take((first[skipped] + last[skipped]) // 2)]
    between = segments[~skipped]
    if len(between):
        targets = [blend((knots.positions[i], knots.directions[i]),
                         (knots.positions[i + 1], knots.directions[i + 1]), 0.5)
                   for i in between]
        positions = np.array([t[0] for t in targets])
        directions = np.array([t[1] for t in targets])
        start = 0.5 * (knots.q_ik[between] + knots.q_ik[between + 1])
        q_ik, ok = solver.solve_batch(start, positions, directions)
        if not ok.all():
            i = int(between[np.flatnonzero(~ok)[0]])
            raise UnreachableError(f'{solver.robot.name}: no IK solution between knots {i} and '
                                   f'{i + 1} (needed to keep the nozzle on the path)')
        added.append(Knots(positions, directions, q_ik, solver.robot.actuate(q_ik),
                           knots.index[between], np.zeros(len(between), dtype=bool)))
    where = np.concatenate([segments[skipped], between])
    order = np.argsort(where, kind='stable')
    new = [np.concatenate([getattr(k, f) for k in added])[order] for f in KNOT_FIELDS]
    at = where[order] + 1
    return Knots(*(np.insert(getattr(knots, f), at, values, axis=0)
                   for f, values in zip(KNOT_FIELDS, new)))


def verify(robot: Robot, path: Knots, knots: Knots, spline: JointSpline, timing: Timing,
           ik) -> Tuple[dict, np.ndarray, np.ndarray]:
    """Measure the plan: IK accuracy by forward kinematics, path and axis deviation, limits.

    path : the knots of every path point (world tip and nozzle z targets, joint values); the
        deviation of a sample is its distance to the stretch of path polyline its knot
        segment follows, and its axis error the angle to :func:`planned_directions`
    Returns the report and the samples' nozzle rotations (k, 3, 3) and tips (k, 3) m, world.
    Raises PlanError if a sample leaves the path tolerance or breaks a joint limit.
    """
    c = robot.config
    rotations, tips = robot.forward(path.q, near=ik.q)
    position_error, axis_error = position_axis_errors(rotations, tips, path.positions,
                                                      path.directions)
    segment = spline.segment_of(timing.parameter)
    sampled_rotations, sampled, bent = robot.checked_forward(timing.positions,
                                                             near=knots.q_ik[segment])
    first, last = knots.spans()
    deviation = m_to_mm(span_distance(sampled, path.positions, first[segment], last[segment]))
    turned = deviation_deg(sampled_rotations[:, :, 2],
                           planned_directions(spline, knots, path, timing.parameter))
    limits = finite_difference_check(timing.times, timing.positions, robot.limits)
    if (deviation.max() > c.timing_path_tolerance_mm or not limits['ok'] or bent
            or turned.max() > c.timing_axis_tolerance_deg):
        raise PlanError(f'{robot.name}: the timed trajectory fails its check: path deviation '
                        f'{deviation.max():.4f} mm (tolerance {c.timing_path_tolerance_mm}), '
                        f'axis off the plan {turned.max():.2f} deg (tolerance '
                        f'{c.timing_axis_tolerance_deg}), limit ratios {limits}, joint limits '
                        f'{bent[:1]}')
    steps = np.abs(np.diff(ik.q, axis=0))
    prismatic = ~np.array([name in robot.config.ik_joints and
                           bool(robot.ik_revolute[robot.config.ik_joints.index(name)])
                           for name in robot.joint_names])
    report = {
        'duration_s': timing.duration,
        'samples': len(timing.times),
        'sample_rate_hz': c.timing_sample_rate_hz,
        'print_speed_mm_s': c.print_speed_mm_s,
        'ik_seconds': ik.seconds,
        'ik_poses_per_s': len(path.q) / max(ik.seconds, 1e-9),
        'ik_max_position_error_mm': float(m_to_mm(position_error.max())),
        'ik_max_axis_error_deg': float(np.degrees(axis_error.max())),
        'max_joint_step_rad': float(steps[:, robot.ik_revolute].max(initial=0.0)),
        'max_path_deviation_mm': float(deviation.max()),
        'path_tolerance_mm': c.timing_path_tolerance_mm,
        'max_planned_axis_error_deg': float(turned.max()),
        'axis_tolerance_deg': c.timing_axis_tolerance_deg,
        'limits_ok': limits['ok'],
        'limit_usage': {k: limits[k] for k in ('velocity', 'acceleration', 'jerk')},
        'joint_limits': {'position': np.column_stack([robot.limits.lower,
                                                      robot.limits.upper]).tolist(),
                         'velocity': robot.limits.velocity.tolist(),
                         'acceleration': robot.limits.acceleration.tolist(),
                         'jerk': robot.limits.jerk.tolist()},
        'unreachable': [],
    }
    if prismatic.any():
        report['max_joint_step_m'] = float(np.abs(np.diff(path.q, axis=0))[:, prismatic]
                                           .max(initial=0.0))
    return report, sampled_rotations, sampled
