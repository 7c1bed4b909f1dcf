# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 6b: a nozzle axis field the wrist can follow, within a cone of the layer normal.

The layer normal changes by about 1 deg per 0.07 mm on small rings, which makes the wrist's
acceleration, not the print speed, set the pace. The bead still lands on the layer when the
nozzle leans off the normal by a few degrees, so the axis is chosen within a cone of half-angle
``axis_tolerance_deg`` around the normal: the normals are Gaussian-filtered along the path
(``axis_smoothing_mm`` is the sigma, in mm of path), projected back into the cone and within
``max_tilt_deg`` of +Z, and filtered again, SMOOTHING_ROUNDS times (the projection only bends
the field where the cone binds, and the next filter pass smooths that bend).
"""

from typing import Tuple, Union

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from curved_deposition.geometry.meshtools import split_segments

GRID_STEP_MM = 0.5         # the filter runs on cell means of the path at this arc-length
GRID_PER_SIGMA = 10.0      # step, or sigma / this when finer: samples at 0.05 mm (100 per
#                            sigma) took 1.3 s of the pawn's axes, cell means at 0.5 mm 0.36 s,
#                            and the axes moved by at most 0.03 deg (p99 0.009 deg)
CONE_MARGIN_DEG = 2.0      # the field keeps this far inside the cone, and every robot's
#                            sampled axis stays within timing.axis_tolerance_deg (<= this) of
#                            the field (robot/joints.py adds knots where it would not): without
#                            that the UR5's axis leaned up to 4.4 deg past the field between
#                            knots on the 3-4 mm parts (17.4 deg from the normal). A 1 deg margin
#                            and tolerance ran the star 2.5 % faster, the small parts 1.5-1.6x
#                            slower on the UR5
SMOOTHING_ROUNDS = 3       # filter + projection passes
MAX_TURN_DEG = 2.0         # moves that turn the axis more than this get points in between
Z = np.array([0.0, 0.0, 1.0])


def smooth_axes(points: np.ndarray, normals: np.ndarray, sigma_mm: float, cone_deg: float,
                max_tilt_deg: float) -> np.ndarray:
    """Return unit axes (n, 3) smooth along the path, inside the cone and the tilt limit.

    points : (n, 3) float, mm, in path order; normals : (n, 3) unit layer normals (already
    within ``max_tilt_deg`` of +Z). sigma_mm <= 0 or cone_deg <= 0 returns the normals.
    """
    normals = np.asarray(normals, dtype=float)
    if sigma_mm <= 0.0 or cone_deg <= 0.0 or len(normals) < 2:
        return normals.copy()
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    step = min(GRID_STEP_MM, sigma_mm / GRID_PER_SIGMA)
    grid = np.arange(0.0, arc[-1] + step, step)
    cone = np.radians(max(cone_deg - CONE_MARGIN_DEG, 0.5 * cone_deg))
    tilt = np.radians(max_tilt_deg)
    axes = normals.copy()
    for _ in range(SMOOTHING_ROUNDS):
        sampled = gaussian_along(cell_means(arc, axes, grid, step), sigma_mm / step)
        axes = np.column_stack([np.interp(arc, grid, sampled[:, k]) for k in range(3)])
        axes = within_cone(unit(axes), normals, cone)
        axes = within_cone(axes, np.broadcast_to(Z, axes.shape), tilt)
    return axes


def cell_means(arc: np.ndarray, values: np.ndarray, grid: np.ndarray, step: float) -> np.ndarray:
    """Means (m, d) of values (n, d), linear between arc positions (n,), over grid cells (m,).

    Cell k spans grid[k] -/+ step / 2, the ends held beyond the path.  Means, not samples at
    the grid, so that points closer or farther apart than the step all count by their length.
    """
    integral = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(
        0.5 * (values[1:] + values[:-1]) * np.diff(arc)[:, None], axis=0)])
    edges = np.append(grid - 0.5 * step, grid[-1] + 0.5 * step)
    inside = np.clip(edges, 0.0, arc[-1])
    held = np.where((edges < 0.0)[:, None], values[:1], values[-1:]) * (edges - inside)[:, None]
    at_edges = np.column_stack([np.interp(inside, arc, integral[:, k])
                                for k in range(values.shape[1])]) + held
    return np.diff(at_edges, axis=0) / step


def gaussian_along(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter (sigma in samples) of values (n, d) along axis 0, edges held.

    The same kernel as ``scipy.ndimage.gaussian_filter1d(mode='nearest')`` (radius 4 sigma),
    convolved by FFT: the direct filter costs 8 sigma multiplications per sample, seconds on
    million-point paths at sigma = 100 samples.
    """
    radius = int(4.0 * sigma + 0.5)
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    padded = np.pad(values, ((radius, radius), (0, 0)), mode='edge')
    size = next_fast_len(len(padded) + 2 * radius, real=True)
    spectrum = rfft(padded, size, axis=0) * rfft(kernel / kernel.sum(), size)[:, None]
    return irfft(spectrum, size, axis=0)[2 * radius:len(padded)]


def unit(vectors: np.ndarray) -> np.ndarray:
    """Return the vectors (n, 3) scaled to unit length."""
    return vectors / np.sqrt(np.einsum('ij,ij->i', vectors, vectors))[:, None]


def within_cone(axes: np.ndarray, centres: np.ndarray,
                half_angle: Union[float, np.ndarray]) -> np.ndarray:
    """Turn unit axes (n, 3) that lie outside the cone around centres (n, 3) onto its rim.

    half_angle : rad, one for all or one (n,) per axis
    """
    cosine = np.clip(np.einsum('ij,ij->i', axes, centres), -1.0, 1.0)
    out = axes.copy()
    limit = np.broadcast_to(np.cos(half_angle), cosine.shape)
    over = np.flatnonzero(cosine < limit)
    if len(over):
        side = axes[over] - cosine[over, None] * centres[over]
        length = np.sqrt(np.einsum('ij,ij->i', side, side))
        along = length <= 1e-12                 # on the axis: any side will do
        side[~along] /= length[~along, None]
        side[along] = any_normal(centres[over[along]])
        half = np.broadcast_to(half_angle, cosine.shape)[over, None]
        out[over] = np.cos(half) * centres[over] + np.sin(half) * side
    return out


def any_normal(vectors: np.ndarray) -> np.ndarray:
    """Return unit vectors (n, 3) perpendicular to unit vectors (n, 3)."""
    helper = np.where(np.abs(vectors[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    return unit(np.cross(vectors, helper))


def deviation_deg(axes: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Angles (n,) in degrees between unit axes and unit normals (n, 3)."""
    return np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', axes, normals), -1.0, 1.0)))


def axis_deviation_summary(axes: np.ndarray, normals: np.ndarray) -> dict:
    """Summary figures: the largest and the p95 angle, deg, between the axes and the normals."""
    angles = deviation_deg(axes, normals)
    return {'axis_deviation_max_deg': float(angles.max(initial=0.0)),
            'axis_deviation_p95_deg': float(np.percentile(angles, 95)) if len(angles) else 0.0}


def turn_splits(axes: np.ndarray, max_turn_deg: float) -> Tuple[np.ndarray, np.ndarray]:
    """Where to add points so that the axis turns at most ``max_turn_deg`` per move.

    The layer normal can jump between neighbouring points (where a layer's rim meets the next
    layer, or across a fold); the cone then makes the axis jump too, and a single move turning
    the nozzle by tens of degrees looks like a branch flip to the IK. Returns, for every point
    of the split path but the last, the move it lies on (p,) and its fraction along it (p,).
    """
    cosine = np.clip(np.einsum('ij,ij->i', axes[1:], axes[:-1]), -1.0, 1.0)
    pieces = np.ceil(np.degrees(np.arccos(cosine)) / max_turn_deg)
    return split_segments(np.maximum(pieces, 1))


def split_rows(values: np.ndarray, move: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Values (n, d) at the split points: linear along each move, then the last row.

    Only the points added inside moves are interpolated; the others are the moves' starts.
    """
    rows = values[np.append(move, len(values) - 1)]
    inner = np.flatnonzero(fraction > 0.0)
    start, end = values[move[inner]], values[move[inner] + 1]
    rows[inner] = start + fraction[inner, None] * (end - start)
    return rows
