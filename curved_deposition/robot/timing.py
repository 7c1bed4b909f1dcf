# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7b: offline time parameterisation of a joint-space path with ruckig.

Joint knots (IK solutions along the path, chosen by :mod:`curved_deposition.robot.joints`) are
joined by a C2 piecewise quintic q(u) over a path parameter u (mm): each step of u is the tool step
combined with the step's joint-velocity time at print speed, so pure reorientations get
parameter length too. The
geometry is fixed by the spline; timing only chooses u(t), so the nozzle stays on the spline
whatever the speed. u(t) is a jerk-limited 1-D ruckig trajectory built zone by zone:

1. per spline segment, bounds of |q'|, |q''|, |q'''| give caps on du/dt (print speed and
   joint velocity, plus the u-speed terms of joint acceleration and jerk), then on d2u/dt2 and
   d3u/dt3 so that q_dot = q' u_dot, q_ddot = q' u_ddot + q'' u_dot^2 and
   q_dddot = q' u_dddot + 3 q'' u_dot u_ddot + q''' u_dot^3 stay within ``margin`` x limits;
2. segments with similar speed caps merge into zones; backward and forward passes set the zone
   boundary speeds so that every speed change fits its zone (closed-form S-curve distances);
3. ruckig (community edition, state to state only: no intermediate waypoints, which would
   call the cloud API) times each zone from (u, speed, 0) to (u, speed, 0); it starts and ends
   at rest.

The result is sampled at ``sample_rate_hz``; :func:`finite_difference_check` verifies the
samples against the limits.
"""

from dataclasses import dataclass
import math
import time
from typing import List, Tuple

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

EVALUATION_CHUNK = 65536  # spline samples evaluated at once (bounds the temporary arrays)
FIT_POINTS = 5            # knots in each local fit for the knot derivatives (a quartic)
UNEVEN_RATIO = 0.5        # a fit window whose segments differ more than this is uneven
ZONE_RATIO = 0.95          # segments whose speed caps lie within this ratio share one zone
MAX_U_SPEED = 1e4         # mm/s of u: cap where a segment barely moves any joint
MAX_U_ACCELERATION = 1e6  # mm/s^2
MAX_U_JERK = 1e8          # mm/s^3
DISTANCE_SLACK = 0.999    # speed changes are planned to fit this fraction of a zone
ACCELERATION_SHARE = 0.5  # share of joint acceleration left to q'' u_dot^2 when capping speed
JERK_SPEED_SHARE = 0.3    # share of joint jerk for q''' u_dot^3 ...
JERK_CROSS_SHARE = 0.3    # ... and for 3 q'' u_dot u_ddot; the rest is for q' u_dddot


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
class JointSpline:
    """A C2 piecewise quintic q(u) through joint knots, in Bezier form.

    u : (m,) float, mm, strictly increasing knot parameter
    control : (m-1, 6, j) Bezier control points of each segment
    tool_ratio : (m-1,) float, tool path mm per mm of u on each segment
    Each segment is the quintic Hermite interpolant of the knot values and of first and second
    derivatives from a local fit around each knot; being local, it does not ring along the
    path the way a global cubic spline does at sharp turns.
    """

    u: np.ndarray
    control: np.ndarray
    tool_ratio: np.ndarray

    def __call__(self, u: np.ndarray, order: int = 0) -> np.ndarray:
        """Joint values (k, j), or their ``order``-th u-derivative (order <= 3), at u (k,)."""
        u = np.asarray(u, dtype=float)
        out = np.empty((len(u), self.control.shape[2]))
        for first in range(0, len(u), EVALUATION_CHUNK):
            part = u[first:first + EVALUATION_CHUNK]
            segment = self.segment_of(part)
            h = self.u[segment + 1] - self.u[segment]
            t = np.clip((part - self.u[segment]) / h, 0.0, 1.0)
            points = self.control[segment]
            for degree in range(5, 5 - order, -1):
                points = degree * np.diff(points, axis=1) / h[:, None, None]
            out[first:first + EVALUATION_CHUNK] = np.einsum(
                'kd,kdj->kj', bernstein(5 - order, t), points)
        return out

    def segment_of(self, u: np.ndarray) -> np.ndarray:
        """Index of the knot segment holding each parameter."""
        return np.clip(np.searchsorted(self.u, u, side='right') - 1, 0, len(self.u) - 2)


@dataclass(frozen=True)
class Timing:
    """A timed joint trajectory sampled at a fixed rate.

    times : (k,) s from 0; positions, velocities, accelerations : (k, j)
    parameter : (k,) u of each sample, mm; zones : ruckig pieces; seconds : computation time
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    parameter: np.ndarray
    zones: int
    seconds: float

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.times[-1])


def bernstein(degree: int, t: np.ndarray) -> np.ndarray:
    """Bernstein basis (k, degree + 1) at t (k,)."""
    k = np.arange(degree + 1)
    binomial = np.array([math.comb(degree, i) for i in k], dtype=float)
    return binomial * t[:, None] ** k * (1.0 - t[:, None]) ** (degree - k)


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

    The u steps come from :func:`parameter_steps` and must all be > 0; the knot derivatives
    from :func:`knot_derivatives`.
    """
    q = np.asarray(q, dtype=float)
    du = parameter_steps(q, tool_steps, limits, print_speed)
    if np.any(du <= 0.0):
        raise ValueError('consecutive knots must differ: remove repeated points first')
    u = np.concatenate([[0.0], np.cumsum(du)])
    velocity, accel = knot_derivatives(u, q)
    h = du[:, None]
    p0, p1, v0, v1, a0, a1 = q[:-1], q[1:], velocity[:-1], velocity[1:], accel[:-1], accel[1:]
    control = np.stack([p0, p0 + h * v0 / 5, p0 + 2 * h * v0 / 5 + h * h * a0 / 20,
                        p1 - 2 * h * v1 / 5 + h * h * a1 / 20, p1 - h * v1 / 5, p1], axis=1)
    return JointSpline(u=u, control=control, tool_ratio=tool_steps / du)


def knot_derivatives(u: np.ndarray, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """First and second u-derivatives (m, j) at the knots.

    Where the knot spacing is even, a quartic through the FIT_POINTS knots centred on each
    knot (shifted inwards at the ends): it keeps the third derivative of the quintic segments
    close to the path's own (a three-knot parabola lets it oscillate several times higher,
    which costs speed through the jerk limits), clipped next to sharp turns to the range of the
    two chord slopes and of the three-knot parabola curvatures around. Where a long segment
    meets short ones (ratio under UNEVEN_RATIO in the fit window), the slope of the chord over
    both neighbours and the parabola curvature scaled by the ratio: the long segment then stays
    nearly straight and the short ones take the bend, which keeps the nozzle near the path.
    """
    m = len(u)
    width = min(FIT_POINTS, m)
    first = np.clip(np.arange(m) - width // 2, 0, m - width)
    rows = first[:, None] + np.arange(width)
    x = u[rows] - u[:, None]
    coefficients = np.linalg.solve(x[..., None] ** np.arange(width), q[rows])
    h = np.diff(u)[:, None]
    slope = np.diff(q, axis=0) / h
    left, right = np.vstack([slope[:1], slope]), np.vstack([slope, slope[-1:]])
    velocity = np.clip(coefficients[:, 1], np.minimum(left, right), np.maximum(left, right))
    if m < 3:
        return velocity, np.zeros_like(q)
    parabola = np.vstack([np.zeros_like(q[:1]), 2.0 * (slope[1:] - slope[:-1]) / (h[:-1] + h[1:]),
                          np.zeros_like(q[:1])])
    around = np.stack([np.roll(parabola, 1, axis=0), parabola, np.roll(parabola, -1, axis=0)])
    around[0, 0], around[2, -1] = parabola[0], parabola[-1]
    accel = np.clip(2.0 * coefficients[:, 2], around.min(axis=0), around.max(axis=0))
    spans = np.diff(u[rows], axis=1)
    uneven = spans.min(axis=1) < UNEVEN_RATIO * spans.max(axis=1)
    chord = np.vstack([slope[:1], (q[2:] - q[:-2]) / (u[2:] - u[:-2])[:, None], slope[-1:]])
    h_left, h_right = np.concatenate([h[:1, 0], h[:, 0]]), np.concatenate([h[:, 0], h[-1:, 0]])
    ratio = (np.minimum(h_left, h_right) / np.maximum(h_left, h_right))[:, None]
    velocity[uneven] = chord[uneven]
    accel[uneven] = (parabola * ratio)[uneven]
    return velocity, accel


def time_spline(path: JointSpline, limits: Limits, print_speed: float, sample_rate: float,
                margin: float) -> Timing:
    """Time a joint spline with ruckig and sample it at ``sample_rate`` Hz (rest to rest)."""
    start = time.perf_counter()
    scaled = Limits(limits.lower, limits.upper, margin * limits.velocity,
                    margin * limits.acceleration, margin * limits.jerk)
    v_cap, a_cap, j_cap = segment_caps(path, scaled, print_speed)
    bounds, speed, accel, jerk = merge_zones(v_cap, a_cap, j_cap)
    lengths = np.diff(path.u[bounds])
    entry = boundary_speeds(lengths, speed, accel, jerk)
    pieces = ruckig_zones(path.u[bounds], entry, speed, accel, jerk)
    t, u, du, ddu = sample_zones(pieces, path.u[-1], sample_rate)
    d1, d2 = path(u, 1), path(u, 2)
    return Timing(times=t, positions=path(u), velocities=d1 * du[:, None],
                  accelerations=d2 * (du ** 2)[:, None] + d1 * ddu[:, None], parameter=u,
                  zones=len(pieces), seconds=time.perf_counter() - start)


def derivative_bounds(path: JointSpline) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper bounds (m-1, j) of |q'|, |q''| and |q'''| on each segment.

    By the convex hull property of the Bezier control points of the derivatives.
    """
    h = np.diff(path.u)[:, None]
    points = path.control
    bounds = []
    for order, degree in enumerate((5, 4, 3), start=1):
        points = degree * np.diff(points, axis=1)
        bounds.append(np.abs(points).max(axis=1) / h ** order)
    return bounds[0], bounds[1], bounds[2]


def segment_caps(path: JointSpline, limits: Limits,
                 print_speed: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Caps (m-1,) on du/dt, d2u/dt2, d3u/dt3 per segment that keep every joint in limits."""
    d1, d2, d3 = derivative_bounds(path)
    v, a, j = limits.velocity, limits.acceleration, limits.jerk
    with np.errstate(divide='ignore', invalid='ignore'):
        tool = np.where(path.tool_ratio > 0.0, print_speed / path.tool_ratio, np.inf)
        speed = np.minimum.reduce([
            tool, np.min(v / d1, axis=1), np.min(np.sqrt(ACCELERATION_SHARE * a / d2), axis=1),
            np.min(np.cbrt(JERK_SPEED_SHARE * j / d3), axis=1)])
        speed = np.minimum(speed, MAX_U_SPEED)
        s = speed[:, None]
        accel = np.min(np.minimum((a - d2 * s ** 2) / d1,
                                  JERK_CROSS_SHARE * j / (3 * d2 * s)), axis=1)
        accel = np.minimum(accel, MAX_U_ACCELERATION)
        jerk = np.min((j - d3 * s ** 3 - 3 * d2 * s * accel[:, None]) / d1, axis=1)
    return speed, accel, np.minimum(jerk, MAX_U_JERK)


def merge_zones(speed: np.ndarray, accel: np.ndarray, jerk: np.ndarray) -> Tuple[np.ndarray, ...]:
    """Group consecutive segments with speed caps within ZONE_RATIO into zones.

    Returns knot indices of the zone bounds (z+1,) and each zone's speed, acceleration and jerk
    caps (z,) (the minima over its segments).
    """
    bounds, zone_speed, zone_accel, zone_jerk = [0], [], [], []
    low = high = speed[0]
    start = 0
    for i in range(1, len(speed) + 1):
        if i < len(speed):
            new_low, new_high = min(low, speed[i]), max(high, speed[i])
            if new_low >= ZONE_RATIO * new_high:
                low, high = new_low, new_high
                continue
        bounds.append(i)
        zone_speed.append(low)
        zone_accel.append(accel[start:i].min())
        zone_jerk.append(jerk[start:i].min())
        if i < len(speed):
            start, low, high = i, speed[i], speed[i]
    return (np.array(bounds), np.array(zone_speed), np.array(zone_accel), np.array(zone_jerk))


def reachable_speed(v0: float, length: float, accel: float, jerk: float) -> float:
    """Highest speed reachable from v0 within ``length`` (S-curve, zero acceleration at ends).

    A change dv takes dv/A + A/J (or 2 sqrt(dv/J) if dv < A^2/J) at mean speed v0 + dv/2; the
    same bound holds for slowing down to v0 from the returned speed.
    """
    knee = accel * accel / jerk
    if (2 * v0 + knee) * accel / jerk >= length:
        p, q = 2 * v0, -length * math.sqrt(jerk)       # x^3 + p x + q = 0, x = sqrt(dv)
        root = math.sqrt(q * q / 4 + p ** 3 / 27)
        x = math.copysign(abs(-q / 2 + root) ** (1 / 3), -q / 2 + root) + \
            math.copysign(abs(-q / 2 - root) ** (1 / 3), -q / 2 - root)
        return v0 + x * x
    a, b, c = 1 / (2 * accel), v0 / accel + accel / (2 * jerk), v0 * accel / jerk - length
    return v0 + (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


def boundary_speeds(lengths: np.ndarray, speed: np.ndarray, accel: np.ndarray,
                    jerk: np.ndarray) -> np.ndarray:
    """Speeds (z+1,) at zone bounds: 0 at both ends, every change fitting its zone."""
    z = len(lengths)
    w = np.zeros(z + 1)
    w[1:-1] = np.minimum(speed[:-1], speed[1:])
    for k in range(z - 1, -1, -1):
        w[k] = min(w[k], reachable_speed(w[k + 1], DISTANCE_SLACK * lengths[k], accel[k],
                                         jerk[k]))
    for k in range(z):
        w[k + 1] = min(w[k + 1], reachable_speed(w[k], DISTANCE_SLACK * lengths[k], accel[k],
                                                 jerk[k]))
    return w


def ruckig_zones(bounds: np.ndarray, entry: np.ndarray, speed: np.ndarray, accel: np.ndarray,
                 jerk: np.ndarray) -> List[Trajectory]:
    """One 1-D ruckig trajectory per zone from (u_k, w_k, 0) to (u_k+1, w_k+1, 0)."""
    otg = Ruckig(1)
    pieces = []
    for k in range(len(speed)):
        inp = InputParameter(1)
        inp.current_position, inp.target_position = [bounds[k]], [bounds[k + 1]]
        inp.current_velocity, inp.target_velocity = [entry[k]], [entry[k + 1]]
        inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
        inp.max_velocity, inp.min_velocity = [speed[k]], [0.0]
        inp.max_acceleration, inp.max_jerk = [accel[k]], [jerk[k]]
        trajectory = Trajectory(1)
        result = otg.calculate(inp, trajectory)
        if result != Result.Working:
            raise RuntimeError(f'ruckig failed on zone {k} ({result}): u {bounds[k]:.3f} -> '
                               f'{bounds[k + 1]:.3f}, speeds {entry[k]:.4g} -> '
                               f'{entry[k + 1]:.4g}, caps {speed[k]:.4g}, {accel[k]:.4g}, '
                               f'{jerk[k]:.4g}')
        pieces.append(trajectory)
    return pieces


def sample_zones(pieces: List[Trajectory], end: float,
                 rate: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample the chained zones at ``rate`` Hz: times, u, du/dt, d2u/dt2 (k,) each.

    The last sample is the first one at or after the end, at rest on the end of the path.
    """
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    count = int(math.ceil(starts[-1] * rate - 1e-9)) + 1
    times = np.arange(count) / rate
    zone = np.clip(np.searchsorted(starts, times, side='right') - 1, 0, len(pieces) - 1)
    values = np.zeros((count, 3))
    for k, t in enumerate(times.tolist()):
        z = zone[k]
        if t >= starts[-1]:
            values[k] = end, 0.0, 0.0
        else:
            p, v, a = pieces[z].at_time(t - starts[z])
            values[k] = p[0], v[0], a[0]
    return times, values[:, 0], values[:, 1], values[:, 2]


def finite_difference_check(times: np.ndarray, positions: np.ndarray, limits: Limits,
                            tolerance: float = 1e-6) -> dict:
    """Check uniformly sampled positions (k, j) against the limits by finite differences.

    Returns the largest ratio of |velocity|, |acceleration|, |jerk| to its limit, the worst
    position excess beyond [lower, upper] and ``ok`` (all ratios <= 1 + tolerance and no excess
    beyond tolerance x range).
    """
    dt = float(np.diff(times).mean()) if len(times) > 1 else 1.0
    report = {}
    for order, name, limit in ((1, 'velocity', limits.velocity),
                               (2, 'acceleration', limits.acceleration),
                               (3, 'jerk', limits.jerk)):
        diff = np.diff(positions, n=order, axis=0) / dt ** order
        report[name] = float(np.max(np.abs(diff) / limit)) if len(diff) else 0.0
    excess = np.maximum(limits.lower - positions, positions - limits.upper)
    report['position_excess'] = float(max(excess.max(initial=-np.inf), 0.0))
    span = float(np.max(limits.upper - limits.lower))
    report['ok'] = bool(all(report[k] <= 1.0 + tolerance for k in
                            ('velocity', 'acceleration', 'jerk'))
                        and report['position_excess'] <= tolerance * span)
    return report
