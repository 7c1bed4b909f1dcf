# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 6b: the nozzle axis field of least angular acceleration within the cone of the normal.

At a constant print speed v the nozzle axis a(s) turns with angular acceleration v^2 |a''(s)|,
so the field the wrist follows fastest has the least integral of |a''(s)|^2 along the path's
arc length s (plus a little |a'(s)|^2, so that a constant axis wins where the cones allow one)
among those keeping every path point's axis within ``axis_tolerance_deg`` (less
CONE_MARGIN_DEG) of its layer normal and within ``max_tilt_deg`` of +Z. Unconstrained stretches
come out as (tension) splines. The field g is solved on a uniform arc-length grid
(GRID_STEP_MM), linear between grid values, so that each round is one banded (pentadiagonal)
Cholesky solve; the cones are met by an iterated exterior penalty (:meth:`GridFit.fit`), then
by projection onto them, so every axis is inside exactly. Flat layers (every normal exactly
+Z) get a cone of zero: their axis is +Z and the wrist stays still. On the bundled star and a
12 mm star 43 deg steep at its tips the UR5 ran 25.3 s and 58 s with this field, 26.1 s and
124 s with the Gaussian one (:func:`.axis.smooth_axes`, ``axis_method: gaussian``).
"""

import math
from typing import Optional

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

from curved_deposition.geometry.axis import CONE_MARGIN_DEG, smooth_axes, unit, within_cone, Z

GRID_STEP_MM = 0.25        # arc length between the field's grid values
TENSION_LENGTH_MM = 10.0   # plus |g'|^2 / this^2: beyond this length a constant axis beats a
#                            steady turn (|a''| alone is as happy with a drift as with none)
STIFF_LENGTH_MM = 0.7      # the first penalty balances |g''|^2 at this length scale
FREE_LENGTH_MM = 20.0      # the pull to unit length, as weak as |g''|^2 at this length
MAX_PENALTY = 1e5          # the penalty per point stops doubling here (x points per mm)
BAND_DEG = 0.05            # a pulled point stays pulled while this near its rim (without
#                            that, the pulled points and the released ones swapped each round)
MAX_ROUNDS = 40            # penalty rounds at most ...
STOP_DEG = 0.1             # ... until no axis is further than this outside its cone


def least_acceleration_axes(points: np.ndarray, normals: np.ndarray, flat: np.ndarray,
                            cone_deg: float, max_tilt_deg: float) -> np.ndarray:
    """Return unit axes (n, 3) of least |a''| along the path, in the cone and the tilt limit.

    points : (n, 3) float, mm, path order; normals : (n, 3) unit layer normals (within
    ``max_tilt_deg`` of +Z); flat : (n,) bool, points whose axis stays exactly +Z.
    cone_deg <= 0 returns the normals. The field keeps CONE_MARGIN_DEG inside the cone (as the
    Gaussian field of :mod:`.axis` does) and inside the tilt limit: the robot's sampled axes
    lean up to that far off it (on the rim of a 60 deg limit the UR5 leaned to 60.1 deg).
    """
    normals = np.asarray(normals, dtype=float)
    if cone_deg <= 0.0 or len(normals) < 2:
        return normals.copy()
    cone = np.radians(max(cone_deg - CONE_MARGIN_DEG, 0.5 * cone_deg))
    tilt = np.radians(max_tilt_deg - CONE_MARGIN_DEG)     # the robot leans up to that far off
    half = np.where(flat, 0.0, cone)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    fit = GridFit(arc, GRID_STEP_MM)
    start = smooth_axes(points, normals, TENSION_LENGTH_MM, cone_deg, max_tilt_deg)
    grid = fit.fit(normals, half, start, tilt if tilt < 0.5 * math.pi else None)
    axes = within_cone(unit(fit.values(grid)), normals, cone)
    if tilt < 0.5 * math.pi:
        axes = within_cone(axes, np.broadcast_to(Z, axes.shape), tilt)
    axes[flat] = Z
    return axes


class GridFit:
    """Values on a uniform arc-length grid, linear between grid points, seen at path points."""

    def __init__(self, arc: np.ndarray, step: float) -> None:
        """Grid of ``step`` mm over arc (n,) mm; each point's interval and weights."""
        count = max(int(math.ceil(arc[-1] / step)) + 1, 3)
        self.step = arc[-1] / (count - 1) if arc[-1] > 0.0 else step
        position = arc / self.step
        self.cell = np.clip(np.floor(position).astype(int), 0, count - 2)
        self.weight = position - self.cell
        self.count = count
        self.density = len(arc) / max(arc[-1], step)       # points per mm
        self.bands = self.smoothness()

    def values(self, grid: np.ndarray) -> np.ndarray:
        """Interpolate the grid (m, d) at the path points, linear between grid points (n, d)."""
        w = self.weight[:, None]
        return (1.0 - w) * grid[self.cell] + w * grid[self.cell + 1]

    def gather(self, values: np.ndarray) -> np.ndarray:
        """Sum point values (n, d) onto the grid (m, d): the transpose of :meth:`values`."""
        out = np.zeros((self.count, values.shape[1]))
        for k in range(values.shape[1]):
            out[:, k] = np.bincount(self.cell, (1.0 - self.weight) * values[:, k], self.count)
            out[1:, k] += np.bincount(self.cell, self.weight * values[:, k], self.count - 1)
        return out

    def smoothness(self) -> np.ndarray:
        """Upper bands (3, m) of D2^T D2 / h^3 + D1^T D1 / (TENSION_LENGTH_MM^2 h).

        The integrals of |g''|^2 and of |g'|^2 / TENSION_LENGTH_MM^2 along the grid.
        """
        m = self.count
        bands = np.zeros((3, m))
        second = np.array([1.0, -2.0, 1.0])
        for i in range(3):                          # D2^T D2: rows [1, -2, 1] at k .. k + 2
            for j in range(i, 3):
                bands[2 - (j - i), j:m - 2 + j] += second[i] * second[j]
        bands /= self.step ** 3
        tension = 1.0 / (TENSION_LENGTH_MM ** 2 * self.step)   # D1^T D1: rows [-1, 1]
        bands[2, :-1] += tension
        bands[2, 1:] += tension
        bands[1, 1:] -= tension
        return bands

    def solve(self, weights: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Grid values (m, 3) minimising smoothness + sum_i weights_i |(P g)_i - targets_i|^2."""
        m, w = self.count, self.weight
        bands = self.bands.copy()
        bands[2] += np.bincount(self.cell, weights * (1.0 - w) ** 2, m) + \
            np.bincount(self.cell + 1, weights * w ** 2, m)
        bands[1, 1:] += np.bincount(self.cell, weights * (1.0 - w) * w, m)[:-1]
        return cho_solve_banded((cholesky_banded(bands, check_finite=False), False),
                                self.gather(weights[:, None] * targets), check_finite=False)

    def fit(self, normals: np.ndarray, half_angles: np.ndarray, start: np.ndarray,
            tilt: Optional[float] = None) -> np.ndarray:
        """Grid values (m, 3) of least smoothness whose unit axes lie in the cones.

        An iterated penalty: every point is pulled weakly (FREE_LENGTH_MM) to its axis at unit
        length, which fixes the field's scale without bending it; a point outside its cone (or
        the tilt cone) is pulled towards the nearest axis on its rim, with a penalty that
        doubles per round (an exterior penalty: the pull is across the rim, so the point still
        slides along it). start : (n, 3) unit axes to begin from.
        """
        free = 1.0 / (self.density * FREE_LENGTH_MM ** 4)
        rho = 1.0 / (self.density * STIFF_LENGTH_MM ** 4)
        tilted = np.zeros(0, dtype=int) if tilt is None else np.flatnonzero(
            np.arccos(np.clip(normals[:, 2], -1.0, 1.0)) + half_angles > tilt)
        limit, rim = np.cos(half_angles + np.radians(STOP_DEG)), np.cos(half_angles)
        band = np.cos(np.maximum(half_angles - np.radians(BAND_DEG), 0.0))
        active = half_angles == 0.0                  # flat layers: pulled to +Z throughout
        axes = start
        grid = self.solve(np.full(len(normals), free), axes)
        for _ in range(MAX_ROUNDS):
            axes = unit(self.values(grid))
            target = within_cone(axes, normals, half_angles)
            if len(tilted):
                target[tilted] = within_cone(target[tilted], np.broadcast_to(
                    Z, (len(tilted), 3)), tilt)
            cosine = np.einsum('ij,ij->i', axes, normals)
            if np.all(cosine >= limit):
                break
            active = (cosine < rim) | (active & (cosine <= band))
            grid = self.solve(np.where(active, rho, free), target)
            rho = min(2.0 * rho, MAX_PENALTY / self.density)
        return grid
