# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7b: time-optimal timing along the joint path, then a jerk pass; offline.

Joint knots (IK solutions along the path, chosen by :mod:`curved_deposition.robot.joints`) are
joined by a C2 piecewise quintic q(u) over a path parameter u (mm): each step of u is the tool
step combined with the step's joint-velocity time at print speed, so pure reorientations get
parameter length too. The geometry is fixed by the spline; timing only chooses u(t), so the
nozzle stays on the spline whatever the speed.

1. TOPP-RA (``toppra``) finds the fastest u(t) under the joint velocity and acceleration limits
   (times ``margin``) and a cap on du/dt: the print speed over the tool's mm per mm of u, and
   cbrt(JERK_CAP_SHARE x jerk / |q'''|) where the path's own third derivative would break the
   jerk limit at that speed. It is an extra path coordinate whose velocity limit is the cap.
2. The jerk pass is a moving average of u(t) over T = 2 a / (RAMP_SHARE j) (an FIR filter):
   du/dt becomes a mean of speeds, d2u/dt2 a mean of accelerations and d3u/dt3 is bounded by
   2 max|d2u/dt2| / T. It starts and ends at rest and adds only T to the duration.
3. The filtered samples are checked by finite differences; where a joint still exceeds a limit
   the cap there is lowered by the factor that limit needs (velocity ~ speed, acceleration ~
   speed^2, jerk ~ speed^3) and steps 1-2 run again, up to REPAIR_ROUNDS times; what is left is
   removed by slowing the whole trajectory uniformly (the TOPP-RA speeds divided and the
   filter widened by the same factor: velocity / s, acceleration / s^2, jerk / s^3).

``jerk_method: ruckig`` replaces step 2 with offline 1-D ruckig trajectories on u, state to
state along the grey opening of TOPP-RA's du/dt (its local extrema and every RUCKIG_EVERY grid
points), each no shorter than TOPP-RA's time where ruckig can; u's acceleration and jerk
bounds come from the joint limits through q'(u), q''(u) and q'''(u). ruckig's intermediate
waypoints (a cloud API) are never used. Measured (README, Robots) it is 4-21 % slower than
the FIR on the star and the 20 mm dome, so ``fir`` is the default.
"""

from dataclasses import dataclass
import logging
import math
import time
from typing import Callable, Optional, Tuple

import numpy as np
import ruckig
from scipy.interpolate import CubicSpline
from scipy.ndimage import grey_opening, minimum_filter1d
import toppra.algorithm
import toppra.constraint
from toppra.interpolator import AbstractGeometricPath

from curved_deposition.errors import PlanError
from curved_deposition.robot.quintic import hermite_control, Quintic

logging.getLogger('toppra').setLevel(logging.ERROR)   # it warns on every retried stage
GRID_PER_SEGMENT = 4      # TOPP-RA grid points per knot segment (coarser misreads the limits)
MIN_GRID_STEP_MM = 1e-6   # closer grid points are merged (toppra needs increasing points)
JERK_CAP_SHARE = 3.0      # first cap on du/dt from |q'''| du/dt^3 <= share x jerk; finite
#                           differences see less than the pointwise |q'''| (repairs do the rest)
RAMP_SHARE = 0.8          # share of the jerk limit the FIR filter's ramps may use (at 0.5 the
#                           UR5 ran the star 3 % slower)
REPAIR_ROUNDS = 24        # TOPP-RA + filter passes that lower the caps where limits break
#                           (at 12 the UR10's 50 m pawn ended with 6 samples 3.6 % over a
#                           limit and the uniform stretch slowed all of it, 3,317 s; at 24 the
#                           repairs ended them locally in 17 rounds, 2,885 s)
REPAIR_SHRINK = 0.95      # extra factor on the needed speed reduction
RETIME_WINDOW = 100       # a repair times this many grid points on each side again (400:
#                           the same pawn's repairs took 1.5x longer, to the same timing)
STRETCH_ROUNDS = 4        # then uniform slow-downs (speeds / s, filter width x s) ...
STRETCH_SLACK = 1.05      # ... by this much more than the worst sample needs: resampled,
#                           the finite differences move by a few per cent
FREE_SHARE = 0.8          # see first_speeds
MIN_CAP_MM_S = 0.01       # no cap on du/dt goes below this
USAGE_TARGET = 0.999      # every finite-difference ratio must end at or below this
JOINT_SCALE = 1e3         # toppra sees joints in mrad or mm (see CappedPath)
RUCKIG_ATTEMPTS = 20      # ruckig calculations per stretch before the pass gives up
RUCKIG_EVERY = 8          # grid points between the states ruckig joins, at most
RUCKIG_BRAKE = 0.7        # share of a speed drop kept when ruckig cannot brake in time
RUCKIG_FLOOR = 0.25       # u's acceleration and jerk bounds keep this share of the limits
JERK_METHODS = ('fir', 'ruckig')
UNLIMITED = 1e12          # the acceleration limit of the cap coordinate (toppra needs a number)


@dataclass(frozen=True)
class Limits:
    """Joint limits, one value per joint (rad or m, per s, s^2, s^3)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def arrays(self) -> Tuple[np.ndarray, ...]:
        """Return the five limit arrays in field order."""
        return self.lower, self.upper, self.velocity, self.acceleration, self.jerk


@dataclass(frozen=True)
class JointSpline(Quintic):
    """A C2 piecewise quintic q(u) through joint knots, in Bezier form.

    u : (m,) float, mm, strictly increasing knot parameter
    control : (m-1, 6, j) Bezier control points of each segment
    tool_ratio : (m-1,) float, tool path mm per mm of u on each segment (chords)
    tool_profile : (m-1, r) float, the same measured on r equal steps of each segment, or None
    Each segment is the quintic Hermite interpolant of the knot values and of the first and
    second derivatives of the cubic spline through all knots.
    """

    tool_ratio: np.ndarray = None
    tool_profile: Optional[np.ndarray] = None


@dataclass(frozen=True)
class Timing:
    """A timed joint trajectory sampled at a fixed rate.

    times : (k,) s from 0; positions, velocities, accelerations : (k, j)
    parameter : (k,) u of each sample, mm; rounds : TOPP-RA passes; stretch : the uniform
    slow-down applied at the end (1 = none); seconds : computation time
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    parameter: np.ndarray
    rounds: int
    stretch: float
    seconds: float

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.times[-1])


class CappedPath(AbstractGeometricPath):
    """The joint spline for toppra, plus one coordinate whose speed limit caps du/dt.

    That coordinate's u-derivative is print_speed / cap(u) (caps (g,) at the grid points,
    mm/s of u), so its velocity limit ``print_speed`` means du/dt <= cap(u). Joint values are
    given in 1/JOINT_SCALE units (mrad, mm): in rad or m per mm of u the constraint rows are
    ~1e-3 and toppra's LP solver returned NaN on a well-posed hexapod path.
    """

    def __init__(self, spline: JointSpline, grid: np.ndarray, caps: np.ndarray,
                 print_speed: float):
        self.spline, self.grid, self.caps, self.print_speed = spline, grid, caps, print_speed

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        """Joint values or u-derivatives (k, j + 1) at u (k,), or (j + 1,) at a scalar."""
        u = np.atleast_1d(np.asarray(path_positions, dtype=float))
        extra = (self.print_speed / np.interp(u, self.grid, self.caps) if order == 1
                 else np.zeros_like(u))
        values = np.column_stack([JOINT_SCALE * self.spline(u, order), extra])
        return values[0] if np.ndim(path_positions) == 0 else values

    @property
    def dof(self) -> int:
        """Joints plus the cap coordinate."""
        return self.spline.control.shape[2] + 1

    @property
    def path_interval(self) -> np.ndarray:
        """First and last grid u, mm."""
        return np.array([self.grid[0], self.grid[-1]])


def parameter_steps(q: np.ndarray, tool_steps: np.ndarray, limits: Limits,
                    print_speed: float) -> np.ndarray:
    """Return the steps (m-1,) of the path parameter u, mm, between joint knots q (m, j).

    Each is hypot(tool step mm, print_speed x the slowest joint's time for the step at its
    velocity limit): the tool distance where the tool leads, the joint time where it does not.
    """
    joint_time = np.max(np.abs(np.diff(q, axis=0)) / limits.velocity, axis=1)
    return np.hypot(tool_steps, print_speed * joint_time)


def joint_spline(q: np.ndarray, tool_steps: np.ndarray, limits: Limits,
                 print_speed: float) -> JointSpline:
    """Spline joint knots q (m, j) whose tool moves are tool_steps (m-1,) mm.

    The u steps come from :func:`parameter_steps` and must all be > 0. The knot slopes and
    curvatures are those of the C2 cubic spline through the knots: a local fit (a quartic
    through five knots, clipped at turns) kept the knots exact too, but its third derivative
    jumped from knot to knot, which the jerk limit turned into slow-downs (the star ran 26 s
    instead of 32 s on the UR5 with the cubic spline's).
    """
    q = np.asarray(q, dtype=float)
    du = parameter_steps(q, tool_steps, limits, print_speed)
    if np.any(du <= 0.0):
        raise PlanError('consecutive joint knots repeat: remove repeated path points first')
    u = np.concatenate([[0.0], np.cumsum(du)])
    if np.any(np.diff(u) <= 0.0):
        raise PlanError('consecutive joint knots are too close to tell apart (a parameter step '
                        f'of {du.min():.1e} mm): remove repeated path points first')
    if len(u) > 2:
        cubic = CubicSpline(u, q, axis=0)
        velocity, accel = cubic(u, 1), cubic(u, 2)
    else:
        velocity, accel = np.repeat(np.diff(q, axis=0) / du[:, None], 2, axis=0), 0.0 * q
    ends = (velocity[:-1], velocity[1:], accel[:-1], accel[1:])
    return JointSpline(u=u, control=hermite_control(q, ends, du[:, None]),
                       tool_ratio=tool_steps / du)


def time_spline(path: JointSpline, limits: Limits, print_speed: float, sample_rate: float,
                margin: float, jerk_method: str,
                progress: Callable[[float], None] = lambda fraction: None) -> Timing:
    """Time a joint spline (TOPP-RA, jerk pass, repairs), sampled at ``sample_rate`` Hz.

    jerk_method : one of JERK_METHODS: 'fir' (moving average of u(t)) or 'ruckig' (1-D ruckig
    on u), see above.  ``progress`` is told the share done after TOPP-RA and each pass, so a
    caller can cancel between them (a pass takes up to a second on a 0.3 mm star).
    """
    start = time.perf_counter()
    grid = timing_grid(path)
    caps = initial_caps(path, grid, limits, print_speed)
    width = filter_width(limits, sample_rate)
    reach = max(1, int(math.ceil(print_speed * width / sample_rate / np.median(np.diff(grid)))))
    strikes = np.zeros(len(grid), dtype=int)
    speeds = first_speeds(path, grid, caps, limits, print_speed, margin)
    progress(0.5)
    for rounds in range(1, REPAIR_ROUNDS + 1):
        u = jerk_pass(jerk_method, path, grid, speeds, sample_rate, limits, width, reach)
        need = speed_reduction(path(u), sample_rate, limits)
        progress(0.5 + 0.5 * rounds / (REPAIR_ROUNDS + STRETCH_ROUNDS))
        if need.max() <= 1.0 or rounds == REPAIR_ROUNDS:
            break
        lowered = lowered_caps(grid, caps, speeds, u, need, reach, strikes)
        speeds = retimed(path, grid, lowered, lowered < caps, speeds, limits, print_speed,
                         margin)
        caps = lowered
    stretch = 1.0
    for extra in range(1, STRETCH_ROUNDS + 1):
        if need.max() <= 1.0:
            break
        stretch *= STRETCH_SLACK * float(need.max())
        u = jerk_pass(jerk_method, path, grid, speeds, sample_rate, limits, width, reach,
                      stretch)
        need = speed_reduction(path(u), sample_rate, limits)
        progress(0.5 + 0.5 * (REPAIR_ROUNDS + extra) / (REPAIR_ROUNDS + STRETCH_ROUNDS))
    if need.max() > 1.0:
        raise PlanError(f'time parameterisation failed: the joint limits still break by '
                        f'{need.max():.3f}x after slowing the whole trajectory {stretch:.2f}x')
    du = np.gradient(u) * sample_rate
    ddu = np.gradient(du) * sample_rate
    du[[0, -1]] = ddu[[0, -1]] = 0.0       # the filter holds u at rest before and after
    d1, d2 = path(u, 1), path(u, 2)
    return Timing(times=np.arange(len(u)) / sample_rate, positions=path(u),
                  velocities=d1 * du[:, None],
                  accelerations=d2 * (du ** 2)[:, None] + d1 * ddu[:, None], parameter=u,
                  rounds=rounds, stretch=stretch, seconds=time.perf_counter() - start)


def jerk_pass(method: str, path: JointSpline, grid: np.ndarray, speeds: np.ndarray,
              rate: float, limits: Limits, width: int, reach: int,
              slow: float = 1.0) -> np.ndarray:
    """Sample u (k,) at ``rate`` Hz: TOPP-RA's speeds / ``slow`` through the jerk pass.

    width : the FIR's samples; reach : grid points it spans at print speed (each side); ruckig
    follows the grey opening of the speeds over that span (never above them, without
    TOPP-RA's grid-scale chatter between bounds, which became thousands of short stretches)
    """
    if method == 'ruckig':
        envelope = grey_opening(speeds, size=2 * reach + 1) / slow
        return ruckig_profile(path, grid, envelope, rate, limits, slow)
    return moving_average(sample_profile(grid, speeds / slow, rate), odd(width * slow))


def ruckig_profile(path: JointSpline, grid: np.ndarray, speeds: np.ndarray, rate: float,
                   limits: Limits, slow: float = 1.0) -> np.ndarray:
    """Sample u (k,) at ``rate`` Hz following TOPP-RA's speeds with offline 1-D ruckig.

    Stretches end at the local extrema of the speeds (where d2u/dt2 is zero) and every
    RUCKIG_EVERY grid points between; one ruckig trajectory runs each from (u, du/dt, d2u/dt2)
    to the next (d2u/dt2 = du/dt d(du/dt)/du of the speeds), du/dt within [0, the stretch's
    largest speed], d2u/dt2 and d3u/dt3 within :func:`parameter_bounds` (/ slow^2, / slow^3
    for a uniform slow-down), as long as TOPP-RA's time where it can. An end ruckig cannot reach
    is first made to end coasting (d2u/dt2 = 0), then lowered: towards the start speed when
    speeding up from coasting, else by RUCKIG_BRAKE on the stretch before, whose end then
    coasts too.
    """
    dt = 2.0 * np.diff(grid) / np.maximum(speeds[:-1] + speeds[1:], 1e-300)
    starts = np.concatenate([[0.0], np.cumsum(dt)])
    stops = np.union1d(speed_extrema(speeds), np.arange(0, len(grid), RUCKIG_EVERY))
    accel, jerk = parameter_bounds(path, grid, speeds, limits)
    accel, jerk = accel / slow ** 2, jerk / slow ** 3
    ends = speeds[stops].astype(float)
    slopes = np.clip(speeds * np.gradient(speeds, grid), -accel, accel)[stops]
    slopes[np.isin(stops, speed_extrema(speeds))] = 0.0
    ends[-1] = slopes[-1] = 0.0
    generator, pieces, k = ruckig.Ruckig(1), [], 1
    for _ in range(RUCKIG_ATTEMPTS * len(stops)):
        if k == len(stops):
            return sample_pieces(pieces, rate, grid[-1])
        first, stop = stops[k - 1], stops[k]
        state = (grid[first], ends[k - 1], slopes[k - 1])
        target = (grid[stop], ends[k], slopes[k])
        span = slice(first, stop + 1)
        bounds = (max(speeds[span].max(), state[1], target[1]),
                  max(accel[span].min(), abs(state[2]), abs(target[2])), jerk[span].min())
        piece = ruckig_stretch(generator, state, target, bounds, starts[stop] - starts[first])
        if piece is not None:
            pieces.append(piece)
            k += 1
        elif slopes[k] != 0.0:
            slopes[k] = 0.0                                             # end coasting
        elif target[1] > state[1] and state[2] == 0.0:
            ends[k] = 0.5 * (state[1] + target[1])                      # speed up less
        else:
            ends[k - 1] = target[1] + RUCKIG_BRAKE * (state[1] - target[1])   # brake earlier
            slopes[k - 1] = 0.0
            del pieces[k - 2:]
            k = max(k - 1, 1)
    raise PlanError('time parameterisation failed: ruckig found no trajectory from '
                    f'u = {grid[stops[k - 1]]:.3f} mm to {grid[stops[k]]:.3f} mm')


def speed_extrema(speeds: np.ndarray) -> np.ndarray:
    """Grid indices of the first, the last and every local extremum of the speeds (g,).

    A plateau counts as moving the way the speed moved before it; its last point is the turn.
    """
    slope = np.sign(np.diff(speeds))
    moving = np.flatnonzero(slope)
    if len(moving) == 0:
        return np.array([0, len(speeds) - 1])
    filled = slope[moving[np.clip(np.searchsorted(moving, np.arange(len(slope)), 'right') - 1,
                                  0, None)]]
    turns = np.flatnonzero(filled[1:] != filled[:-1]) + 1
    return np.unique(np.concatenate([[0], turns, [len(speeds) - 1]]))


def parameter_bounds(path: JointSpline, grid: np.ndarray, speeds: np.ndarray,
                     limits: Limits) -> Tuple[np.ndarray, np.ndarray]:
    """Bounds on d2u/dt2 and d3u/dt3 (g,) at the grid points from the joint limits.

    Joint acceleration is q'' du^2 + q' d2u and joint jerk q''' du^3 + 3 q'' du d2u + q' d3u:
    what the other terms leave of each limit at TOPP-RA's speed, over |q'|, slowest joint;
    never below RUCKIG_FLOOR of the limit over |q'| (where the path's own terms use up a limit,
    the repairs lower the speed).
    """
    d1, d2, d3 = (np.abs(path(grid, order)) for order in (1, 2, 3))
    v = speeds[:, None]
    with np.errstate(divide='ignore', invalid='ignore'):
        accel = np.maximum(limits.acceleration - d2 * v ** 2,
                           RUCKIG_FLOOR * limits.acceleration) / d1
        accel = np.nan_to_num(accel, nan=np.inf).min(axis=1)
        jerk = np.maximum(limits.jerk - d3 * v ** 3 - 3.0 * d2 * v * accel[:, None],
                          RUCKIG_FLOOR * limits.jerk) / d1
    return accel, np.nan_to_num(jerk, nan=np.inf).min(axis=1)


def ruckig_stretch(generator: 'ruckig.Ruckig', state: Tuple[float, float, float],
                   target: Tuple[float, float, float], bounds: Tuple[float, float, float],
                   duration: float) -> Optional['ruckig.Trajectory']:
    """Return one offline 1-D ruckig trajectory from state to target (u, du, d2u), or None.

    bounds : largest du/dt, d2u/dt2 and d3u/dt3; du/dt stays >= 0 (forwards along the path)
    It lasts at least ``duration`` where ruckig finds such a trajectory, else ruckig's own
    minimum; None where ruckig finds none (a Result other than Working/Finished, or its error).
    """
    given = ruckig.InputParameter(1)
    given.current_position, given.current_velocity, given.current_acceleration = \
        [[value] for value in state]
    given.target_position, given.target_velocity, given.target_acceleration = \
        [[value] for value in target]
    given.max_velocity, given.min_velocity = [bounds[0] * (1.0 + 1e-9) + 1e-12], [0.0]
    given.max_acceleration, given.max_jerk = [bounds[1]], [bounds[2]]
    for minimum in (float(duration), 0.0):       # TOPP-RA's time, else ruckig's own
        given.minimum_duration = minimum
        trajectory = ruckig.Trajectory(1)
        try:
            result = generator.calculate(given, trajectory)
        except (ruckig.RuckigError, ValueError) as error:    # ValueError: a Result code the
            #                                                   bindings do not name (-101)
            result = error
        if result in (ruckig.Result.Working, ruckig.Result.Finished):
            return trajectory
    return None


def sample_pieces(pieces: list, rate: float, end: float) -> np.ndarray:
    """Sample consecutive ruckig trajectories at ``rate`` Hz, the last value (``end``) too."""
    durations = np.array([piece.duration for piece in pieces])
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    times = np.arange(0.0, starts[-1], 1.0 / rate)
    which = np.clip(np.searchsorted(starts, times, side='right') - 1, 0, len(pieces) - 1)
    u = [pieces[k].at_time(t - starts[k])[0][0] for k, t in zip(which, times)]
    return np.append(u, end)


def timing_grid(path: JointSpline) -> np.ndarray:
    """TOPP-RA grid (g,): GRID_PER_SEGMENT points per knot segment, strictly increasing."""
    u = path.u
    grid = (u[:-1, None] + np.diff(u)[:, None] * np.arange(GRID_PER_SEGMENT) /
            GRID_PER_SEGMENT).ravel()
    keep = np.diff(grid, prepend=-np.inf) > MIN_GRID_STEP_MM
    grid = grid[keep]
    if u[-1] - grid[-1] <= MIN_GRID_STEP_MM:
        grid = grid[:-1]
    return np.append(grid, u[-1])


def initial_caps(path: JointSpline, grid: np.ndarray, limits: Limits,
                 print_speed: float) -> np.ndarray:
    """Caps on du/dt (g,) at the grid points: print speed and the path's third derivative."""
    segment = path.segment_of(grid)
    with np.errstate(divide='ignore'):
        tool = print_speed / local_tool_ratio(path, grid, segment)
        jerk = np.min(np.cbrt(JERK_CAP_SHARE * limits.jerk / np.abs(path(grid, 3))), axis=1)
    return np.clip(np.minimum(tool, jerk), MIN_CAP_MM_S, print_speed / 1e-6)


def local_tool_ratio(path: JointSpline, grid: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """Tool mm per mm of u (g,) at the grid points: the larger of the two measured steps there."""
    if path.tool_profile is None:
        return path.tool_ratio[segment]
    steps = path.tool_profile.shape[1]
    fraction = (grid - path.u[segment]) / np.diff(path.u)[segment]
    after = np.clip(np.floor(fraction * steps).astype(int), 0, steps - 1)
    before = np.clip(np.ceil(fraction * steps).astype(int) - 1, 0, steps - 1)
    return np.maximum(path.tool_profile[segment, after], path.tool_profile[segment, before])


def filter_width(limits: Limits, sample_rate: float) -> int:
    """Return the moving average's samples (odd): T = 2 a / (RAMP_SHARE j), slowest joint."""
    ramp = float(np.max(2.0 * limits.acceleration / (RAMP_SHARE * limits.jerk)))
    return odd(ramp * sample_rate)


def toppra_speeds(path: JointSpline, grid: np.ndarray, caps: np.ndarray, limits: Limits,
                  print_speed: float, margin: float,
                  ends: Tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Time-optimal du/dt (g,) at the grid points, from ``ends`` speeds (rest) (TOPP-RA).

    The acceleration constraint is first discretised by interpolation (it also holds halfway
    between grid points), then, where toppra finds that numerically uncontrollable (it did on
    a smooth test path), by collocation; the repairs catch what collocation misreads.
    """
    velocity = np.append(JOINT_SCALE * margin * limits.velocity, print_speed)
    accel = np.append(JOINT_SCALE * margin * limits.acceleration, UNLIMITED)
    capped = CappedPath(path, grid, caps, print_speed)
    for scheme in (toppra.constraint.DiscretizationType.Interpolation,
                   toppra.constraint.DiscretizationType.Collocation):
        constraints = [
            toppra.constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-accel, accel]),
                                                          discretization_scheme=scheme)]
        algorithm = toppra.algorithm.TOPPRA(constraints, capped, gridpoints=grid,
                                            solver_wrapper='seidel')
        _, speeds, _ = algorithm.compute_parameterization(*ends)
        if speeds is not None and np.all(np.isfinite(speeds)):
            return np.maximum(speeds, 0.0)
    raise PlanError('time parameterisation failed: TOPP-RA found no feasible speed along the '
                    'joint path (a joint limit leaves no margin)')


def first_speeds(path: JointSpline, grid: np.ndarray, caps: np.ndarray, limits: Limits,
                 print_speed: float, margin: float) -> np.ndarray:
    """TOPP-RA's du/dt (g,), run only on windows around the grid points where the caps bind.

    Where the joints follow du/dt = cap with FREE_SHARE of their margin to spare (velocity,
    and acceleration with the cap's own change along u), there and at both neighbours, the
    caps are the time-optimal speed already; :func:`retimed` times the rest between them
    (and the whole path where a window cannot keep its ends).
    """
    d1, d2 = np.abs(path(grid, 1)), path(grid, 2)
    along = 0.5 * np.gradient(caps ** 2, grid)                    # d2u/dt2 at du/dt = cap
    share = FREE_SHARE * margin
    free = np.all((d1 * caps[:, None] <= share * limits.velocity) &
                  (np.abs(d2 * caps[:, None] ** 2) + d1 * np.abs(along)[:, None]
                   <= share * limits.acceleration), axis=1)
    free = minimum_filter1d(free.astype(np.uint8), 3).astype(bool)
    free[[0, -1]] = False                                          # from and to rest
    start = np.where(free, caps, 0.0)
    return retimed(path, grid, caps, ~free, start, limits, print_speed, margin)


def retimed(path: JointSpline, grid: np.ndarray, caps: np.ndarray, changed: np.ndarray,
            speeds: np.ndarray, limits: Limits, print_speed: float, margin: float) -> np.ndarray:
    """TOPP-RA again, only on windows of RETIME_WINDOW grid points around the changed caps.

    Each window keeps its end speeds (its intervals' accelerations depend only on their own
    ends, so the joined profile stays feasible); where a window cannot keep them, the whole
    path is timed again.
    """
    around = minimum_filter1d((~changed).astype(np.uint8), 2 * RETIME_WINDOW + 1) == 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], around.astype(np.int8), [0]])))
    out = speeds.copy()
    for first, stop in zip(edges[::2], edges[1::2]):
        last = min(stop, len(grid) - 1)
        first = min(first, last - 1)
        window = slice(first, last + 1)
        try:
            out[window] = toppra_speeds(path, grid[window], caps[window], limits, print_speed,
                                        margin, (speeds[first], speeds[last]))
        except PlanError:
            return toppra_speeds(path, grid, caps, limits, print_speed, margin)
    return out


def sample_profile(grid: np.ndarray, speeds: np.ndarray, rate: float) -> np.ndarray:
    """Sample u (k,) at ``rate`` Hz from grid speeds (d2u/dt2 constant per interval), end too."""
    du = np.diff(grid)
    dt = 2.0 * du / np.maximum(speeds[:-1] + speeds[1:], 1e-300)
    starts = np.concatenate([[0.0], np.cumsum(dt)])
    times = np.arange(0.0, starts[-1], 1.0 / rate)
    k = np.clip(np.searchsorted(starts, times, side='right') - 1, 0, len(du) - 1)
    tau = times - starts[k]
    accel = (speeds[k + 1] - speeds[k]) / dt[k]
    u = np.minimum(grid[k] + speeds[k] * tau + 0.5 * accel * tau ** 2, grid[k + 1])
    return np.append(u, grid[-1])


def moving_average(u: np.ndarray, width: int) -> np.ndarray:
    """Average u (k,) over ``width`` samples, u held at rest before and after.

    Returns k + width + 1 samples from the first value to the last.
    """
    padded = np.concatenate([np.full(width, u[0]), u, np.full(width, u[-1])])
    total = np.concatenate([[0.0], np.cumsum(padded - u[0])])
    averaged = u[0] + (total[width:] - total[:-width]) / width
    # the first and last windows hold only the rest values: exact, free of the sums' round-off
    averaged[0], averaged[-1] = u[0], u[-1]
    return averaged


def usage(positions: np.ndarray, rate: float, limits: Limits) -> Tuple[np.ndarray, ...]:
    """Largest finite-difference ratio to the velocity, acceleration, jerk limit per sample."""
    ratios = []
    for order, limit in ((1, limits.velocity), (2, limits.acceleration), (3, limits.jerk)):
        diff = np.diff(positions, n=order, axis=0) * rate ** order
        ratios.append(np.abs(diff / limit).max(axis=1, initial=0.0))
    return tuple(ratios)


def speed_reduction(positions: np.ndarray, rate: float, limits: Limits) -> np.ndarray:
    """Factor (k,) by which each sample's speed must fall for every limit to hold (>= 1)."""
    need = np.ones(len(positions))
    for power, ratio in enumerate(usage(positions, rate, limits), start=1):
        scaled = (ratio / USAGE_TARGET) ** (1.0 / power)
        need[:len(ratio)] = np.maximum(need[:len(ratio)], scaled)
    return need


def lowered_caps(grid: np.ndarray, caps: np.ndarray, speeds: np.ndarray, u: np.ndarray,
                 need: np.ndarray, reach: int, strikes: np.ndarray) -> np.ndarray:
    """Caps lowered to speed / need x REPAIR_SHRINK^strikes around samples that broke a limit.

    reach : grid points on each side that share a sample's reduction (the filter's span)
    strikes : (g,) int, how often each grid point was lowered, counted up here: a spot that
        breaks a limit again is lowered harder
    """
    bad = np.flatnonzero(need > 1.0)
    nearest = np.clip(np.searchsorted(grid, u[bad]), 0, len(grid) - 1)
    factor = np.ones(len(grid))
    np.minimum.at(factor, nearest, 1.0 / need[bad])
    factor = minimum_filter1d(factor, 2 * reach + 1)
    hit = factor < 1.0
    strikes[hit] += 1
    lowered = caps.copy()
    target = REPAIR_SHRINK ** strikes[hit] * factor[hit] * speeds[hit]
    lowered[hit] = np.maximum(np.minimum(caps[hit], target), MIN_CAP_MM_S)
    return lowered


def odd(count: float) -> int:
    """Return the odd integer at or above ``count``."""
    return 2 * int(math.ceil((count - 1.0) / 2.0)) + 1


def finite_difference_check(times: np.ndarray, positions: np.ndarray, limits: Limits,
                            tolerance: float = 1e-6) -> dict:
    """Check uniformly sampled positions (k, j) against the limits by finite differences.

    Returns the largest ratio of |velocity|, |acceleration|, |jerk| to its limit, the worst
    position excess beyond [lower, upper] and ``ok`` (all ratios <= 1 + tolerance and no excess
    beyond tolerance x range).
    """
    dt = float(np.diff(times).mean()) if len(times) > 1 else 1.0
    report = {}
    for name, ratio in zip(('velocity', 'acceleration', 'jerk'),
                           usage(positions, 1.0 / dt, limits)):
        report[name] = float(ratio.max(initial=0.0))
    excess = np.maximum(limits.lower - positions, positions - limits.upper)
    report['position_excess'] = float(max(excess.max(initial=-np.inf), 0.0))
    span = float(np.max(limits.upper - limits.lower))
    report['ok'] = bool(all(report[k] <= 1.0 + tolerance for k in
                            ('velocity', 'acceleration', 'jerk'))
                        and report['position_excess'] <= tolerance * span)
    return report
