# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
The A/C machine's own nozzle axis: rotary angles chosen within the cone the path allows.

The path's axis may lean ``axis_tolerance_deg`` off the layer normal and ``max_tilt_deg`` off
+Z. On a table-table A/C machine the axis at tilt A and azimuth C is
``(sin A sin C, sin A cos C, cos A)``; a signed A lets one C serve both sides of the pole. Near
the pole (where the cone holds +Z) every C fits, so C is held and the axis leans across the
pole in A alone. Elsewhere C must stay within ``asin(sin cone / sin tilt)`` of the normal's
azimuth (mod 180 deg with a signed A): C is the smoothest sequence inside those intervals
(a penalised least-squares fit over the moves' times, ``SMOOTH_BY_ACCEL`` x speed / acceleration
its time scale, the intervals held by an active set), then a forward-backward pass keeps every
move's turn within the rotary speed at the move's own time where the intervals allow. A is then
chosen the same way inside the interval of tilts that the chosen C leaves within the cone.
"""

from typing import Tuple

import numpy as np
from scipy.linalg import solveh_banded

CONE_MARGIN_DEG = 0.1     # the chosen axis keeps this far inside the cone and the tilt limit
SMOOTH_BY_ACCEL = 2.0     # smoothing time scale = this x max speed / max acceleration, s,
MAX_SMOOTH_S = 1.0        # but at most this (a longer one only bends the fit's conditioning)
ACTIVE_ROUNDS = 16        # least-squares solves that move violated intervals onto their bounds
HOLD_WEIGHT = 1e4         # weight of a bound the active set holds, x a free point's weight
MIN_TIME_S = 1e-3         # move times below this count as this in the smoothing (conditioning)
NULL_MOVE_S = 1e-4        # moves shorter than this (no XYZ travel) set no rotary acceleration
ACCEL_PASSES = 400        # most slow-down passes of ``accel_limited``


def cone_rotary(normals: np.ndarray, times: np.ndarray, cone_deg: float, tilt_deg: float,
                speed_deg_s: float, accel_deg_s2: float, signed_a: bool) -> np.ndarray:
    """
    Return (A, C) in rad per point: the axis in each normal's cone, A and C smooth in time.

    normals : (n, 3) unit cone centres (the layer normals), part frame
    times : (n-1,) s per move before any rotary slowdown
    signed_a : A may take both signs (the machine's A limits hold +-tilt_deg); else A >= 0
    returns : (n, 2) float, rad, A (signed) and C (continuous), before controller signs
    """
    cone = np.radians(max(cone_deg - CONE_MARGIN_DEG, 0.0))
    tilt_limit = np.radians(max(tilt_deg - CONE_MARGIN_DEG, 0.0))
    tilt = np.arccos(np.clip(normals[:, 2], -1.0, 1.0))
    azimuth = np.arctan2(normals[:, 0], normals[:, 1])
    scale = min(SMOOTH_BY_ACCEL * speed_deg_s / accel_deg_s2, MAX_SMOOTH_S)
    step = np.radians(speed_deg_s) * np.asarray(times, dtype=float)
    c = _smooth_c(tilt, azimuth, cone, np.pi if signed_a else 2 * np.pi, times, scale, step)
    centre, half = a_interval(tilt, azimuth, c, cone)
    low = np.maximum(centre - half, -tilt_limit if signed_a else 0.0)
    high = np.minimum(centre + half, tilt_limit)
    high = np.maximum(high, low)
    a = rate_limited(smooth_within(centre, np.ones(len(c)), low, high, times, scale),
                     low, high, step)
    return np.column_stack([a, c])


def _smooth_c(tilt: np.ndarray, azimuth: np.ndarray, cone: float, period: float,
              times: np.ndarray, scale: float, step: np.ndarray) -> np.ndarray:
    """C (rad) per point: inside the azimuth interval where the cone excludes the pole."""
    bound = np.flatnonzero(tilt > cone)
    n = len(tilt)
    if len(bound) == 0:
        return np.zeros(n)
    centre = np.zeros(n)
    centre[bound] = np.unwrap(azimuth[bound], period=period)
    centre[:bound[0]] = centre[bound[0]]
    half = np.full(n, np.inf)
    half[bound] = np.arcsin(np.minimum(np.sin(cone) / np.sin(tilt[bound]), 1.0))
    weight = np.zeros(n)
    weight[bound] = 1.0
    low, high = centre - half, centre + half
    return rate_limited(smooth_within(centre, weight, low, high, times, scale), low, high, step)


def a_interval(tilt: np.ndarray, azimuth: np.ndarray, c: np.ndarray,
               cone: float) -> Tuple[np.ndarray, np.ndarray]:
    """Signed A (rad) nearest each normal on the meridian at C, and the half-width in the cone.

    On the meridian at C the angle to a normal of tilt t and azimuth p is at least the angle
    whose cosine is R = hypot(cos t, sin t cos(C - p)), reached at A0; the cone is met within
    arccos(cos(cone) / R) of A0 (zero when C leaves the cone: A0 is then the nearest axis).
    """
    along = np.sin(tilt) * np.cos(c - azimuth)
    centre = np.arctan2(along, np.cos(tilt))
    reach = np.cos(cone) / np.hypot(np.cos(tilt), along)
    return centre, np.arccos(np.clip(reach, -1.0, 1.0))


def smooth_within(target: np.ndarray, weight: np.ndarray, low: np.ndarray, high: np.ndarray,
                  times: np.ndarray, scale: float) -> np.ndarray:
    """
    Return the sequence nearest the weighted target with the least rate and acceleration.

    Minimises sum w (x - target)^2 dt + scale^2 sum x'^2 dt + scale^4 sum x''^2 dt over the
    moves' times (a banded solve); bounds a solution breaks are held by a stiff weight, holds
    that pull the solution back inside are let go, and the fit is solved again (an active set,
    ACTIVE_ROUNDS at most), then the result is clipped into [low, high].
    """
    n = len(target)
    if n < 3:
        return np.clip(target, low, high)
    h = np.maximum(np.asarray(times, dtype=float), MIN_TIME_S)
    share = np.concatenate([[h[0]], h[1:] + h[:-1], [h[-1]]]) / 2.0
    smooth = _penalty_bands(h, scale)
    target = np.asarray(target, dtype=float)
    free = weight * share
    held = np.zeros(n, dtype=np.int8)            # -1 held at low, +1 held at high
    for _ in range(ACTIVE_ROUNDS):
        goal = np.where(held < 0, low, np.where(held > 0, high, target))
        stiff = np.where(held != 0, HOLD_WEIGHT * share, free)
        bands = smooth.copy()
        bands[2] += stiff
        x = solveh_banded(bands, stiff * goal, check_finite=False)
        inside = ((held < 0) & (x > low)) | ((held > 0) & (x < high))   # the hold pulls out
        below, above = (held == 0) & (x < low - 1e-9), (held == 0) & (x > high + 1e-9)
        if not (inside.any() or below.any() or above.any()):
            break
        held[inside] = 0
        held[below], held[above] = -1, 1
    return np.clip(x, low, high)


def _penalty_bands(h: np.ndarray, scale: float) -> np.ndarray:
    """Upper banded form (3, n) of scale^2 D1' H D1 + scale^4 D2' H D2 for move times h (n-1,)."""
    n = len(h) + 1
    bands = np.zeros((3, n))
    rate = scale ** 2 / h                     # first differences: (dx / h)^2 h
    bands[2, :-1] += rate
    bands[2, 1:] += rate
    bands[1, 1:] -= rate
    mid = (h[1:] + h[:-1]) / 2.0              # second differences at the inner points
    rows = np.column_stack([1.0 / h[:-1], -1.0 / h[:-1] - 1.0 / h[1:], 1.0 / h[1:]])
    rows *= np.sqrt(scale ** 4 / mid)[:, None]
    for j in range(3):
        for k in range(j, 3):
            bands[2 - (k - j), k:k + len(mid)] += rows[:, j] * rows[:, k]
    return bands


def rate_limited(target: np.ndarray, low: np.ndarray, high: np.ndarray,
                 step: np.ndarray) -> np.ndarray:
    """
    Return the sequence nearest the target in [low, high], turning <= ``step`` (n-1,) a move.

    A forward pass keeps the interval reachable at each point; where none is, the nearest bound
    is taken (that move is slowed by the writer). A backward pass then clips the target into
    what is reachable and within ``step`` of the next point.
    """
    lo, hi, steps = low.tolist(), high.tolist(), step.tolist()
    reach_lo, reach_hi = [lo[0]], [hi[0]]
    a, b = lo[0], hi[0]
    for low_i, high_i, s in zip(lo[1:], hi[1:], steps):      # plain floats: a tight loop
        a, b = a - s, b + s
        a = low_i if low_i > a else a
        b = high_i if high_i < b else b
        if a > b:                             # unreachable: the bound nearest the reachable
            a = b = low_i if low_i > b else high_i
        reach_lo.append(a)
        reach_hi.append(b)
    out = target.tolist()
    x = min(max(out[-1], reach_lo[-1]), reach_hi[-1])
    out[-1] = x
    for i in range(len(out) - 2, -1, -1):
        s, r_lo, r_hi = steps[i], reach_lo[i], reach_hi[i]
        a, b = x - s, x + s
        a = r_lo if r_lo > a else a
        b = r_hi if r_hi < b else b
        if a > b:
            a, b = r_lo, r_hi
        x = out[i]
        x = a if x < a else (b if x > b else x)
        out[i] = x
    return np.array(out)


def accel_limited(times: np.ndarray, angles: np.ndarray, accel: float) -> np.ndarray:
    """
    Move times (n-1,) s, none shorter than given, so that no rotary axis accelerates past accel.

    angles : (n, k) deg per point. The acceleration at the junction of two moves is the change
    of their speeds over the mean of their times. Where it is over the limit, the faster move
    is slowed by the square root of the excess if both turn the same way, both moves if they
    turn opposite ways (which meets the limit exactly for equal times), and the passes repeat
    until every junction keeps to it. Junctions next to a null move (shorter than NULL_MOVE_S,
    where the writer holds A and C) are not counted.
    """
    times = np.asarray(times, dtype=float).copy()
    turns = np.diff(angles, axis=0)
    if len(times) < 2:
        return times
    counted = ((times[1:] >= NULL_MOVE_S) & (times[:-1] >= NULL_MOVE_S))[:, None]
    for _ in range(ACCEL_PASSES):
        speed = turns / times[:, None]
        before, after = speed[:-1], speed[1:]
        excess = np.abs(after - before) / (0.5 * (times[1:] + times[:-1]))[:, None] / accel
        factor = np.where(counted, np.sqrt(np.maximum(excess, 1.0)), 1.0)
        if factor.max() <= 1.0 + 1e-6:
            break
        same_way = before * after > 0.0
        faster_first = np.abs(before) >= np.abs(after)
        slow = np.ones(len(times))
        slow[:-1] = np.where(same_way & ~faster_first, 1.0, factor).max(axis=1)
        slow[1:] = np.maximum(slow[1:], np.where(same_way & faster_first, 1.0, factor).max(axis=1))
        times *= slow
    return times
