# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Simulated loopback execution: sample a timed joint trajectory and measure path tracking.

Pure numpy (no rclpy), used by the executor node.
"""

import numpy as np
from scipy.spatial import cKDTree


class TrajectorySampler:
    """Joint states between the points of a timed trajectory, by cubic Hermite interpolation.

    times : (k,) float, s, non-decreasing, first usually 0
    positions, velocities : (k, j) float, rad and rad/s (m, m/s for prismatic joints)
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray):
        self.times = np.asarray(times, dtype=float)
        self.positions = np.asarray(positions, dtype=float)
        self.velocities = np.asarray(velocities, dtype=float)
        if len(self.times) == 0 or self.positions.shape != self.velocities.shape or \
                len(self.positions) != len(self.times):
            raise ValueError('trajectory needs k >= 1 times and (k, j) positions and velocities')
        if np.any(np.diff(self.times) < 0):
            raise ValueError('trajectory times must not decrease')

    @property
    def duration(self) -> float:
        """Return the time of the last point, s."""
        return float(self.times[-1])

    def sample(self, t: float) -> tuple:
        """Return positions (j,) and velocities (j,) at time t (clamped to the trajectory)."""
        times = self.times
        if t <= times[0]:
            return self.positions[0].copy(), self.velocities[0].copy()
        if t >= times[-1]:
            return self.positions[-1].copy(), self.velocities[-1].copy()
        i = int(np.searchsorted(times, t, side='right')) - 1
        h = times[i + 1] - times[i]
        if h <= 0.0:
            return self.positions[i + 1].copy(), self.velocities[i + 1].copy()
        s = (t - times[i]) / h
        p0, p1 = self.positions[i], self.positions[i + 1]
        m0, m1 = self.velocities[i] * h, self.velocities[i + 1] * h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, \
            -2 * s**3 + 3 * s**2, s**3 - s**2
        q = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        dq = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0 +
              (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / h
        return q, dq

    def knots_between(self, t0: float, t1: float) -> np.ndarray:
        """Return the indices of the trajectory points with t0 < time <= t1."""
        return np.flatnonzero((self.times > t0) & (self.times <= t1))


class Polyline:
    """Distances from points to a polyline (the segments between its consecutive vertices).

    vertices : (m, 3) float, m >= 1.  Every segment is sampled at most a median segment length
    apart and the samples go into a KD-tree built once; the segments of the k nearest samples
    are then measured exactly.  Sampling along the segments (not only at the vertices) keeps a
    long segment that passes close by from hiding behind a cluster of nearer vertices: the
    result is at most half a sample spacing above the true distance.
    """

    def __init__(self, vertices: np.ndarray, neighbours: int = 4):
        self.vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
        if len(self.vertices) == 0:
            raise ValueError('a polyline needs at least one vertex')
        if len(self.vertices) == 1:
            self.segment = np.zeros(1, dtype=np.int64)
            samples = self.vertices
        else:
            lengths = np.linalg.norm(np.diff(self.vertices, axis=0), axis=1)
            spacing = max(float(np.median(lengths)), 1e-12)
            pieces = np.maximum(np.ceil(lengths / spacing).astype(np.int64), 1)
            self.segment = np.repeat(np.arange(len(lengths)), pieces)
            t = (np.arange(len(self.segment)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
                 ) / pieces[self.segment]
            start = self.vertices[self.segment]
            chord = self.vertices[self.segment + 1] - start
            samples = np.concatenate([start + t[:, None] * chord, self.vertices[-1:]])
            self.segment = np.concatenate([self.segment, [len(lengths) - 1]])
        self.k = min(neighbours, len(samples))
        self.tree = cKDTree(samples)

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Return the distance (n,) of each point (n, 3) to the polyline, in the input unit."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        vertices = self.vertices
        if len(vertices) == 1 or len(points) == 0:
            return np.linalg.norm(points - vertices[0], axis=1)
        _, nearest = self.tree.query(points, k=self.k)
        starts = self.segment[np.asarray(nearest).reshape(len(points), self.k)]
        a = vertices[starts]                       # (n, k, 3)
        ab = vertices[starts + 1] - a
        ap = points[:, None, :] - a
        length2 = np.maximum((ab * ab).sum(axis=2), 1e-300)
        s = np.clip((ap * ab).sum(axis=2) / length2, 0.0, 1.0)
        return np.linalg.norm(ap - s[..., None] * ab, axis=2).min(axis=1)
