# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Simulated loopback execution: sample a timed joint trajectory and measure path tracking.

Pure numpy (no rclpy), used by the executor node. The planned trajectory comes from home and
returns there (the approach and retreat, :mod:`curved_deposition.robot.approach`), off the
deposition path: tracking is measured over the depositing span only, known from the extruder's
trajectory (:func:`depositing_span`).
"""

from typing import Tuple

import numpy as np
from scipy.spatial import cKDTree

from curved_deposition.geometry.meshtools import resample_polyline, segment_distances
from curved_deposition.geometry.meshtools import split_segments
from curved_deposition.robot.quintic import through_points


def depositing_span(times: np.ndarray, bead: np.ndarray) -> Tuple[float, float]:
    """Return the times (s) from the last sample before the bead grows to the first at its end.

    times : (k,) s; bead : (k,) bead laid so far (any unit), non-decreasing. Between them the
    nozzle follows the deposition path; (-inf, inf) where the bead never grows (all of it).
    """
    grows = np.flatnonzero(np.diff(bead) > 0.0)
    if len(grows) == 0:
        return -np.inf, np.inf
    return float(times[grows[0]]), float(times[grows[-1] + 1])


class TrajectorySampler:
    """Joint states between the points of a timed trajectory (a cubic Hermite spline).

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
        last = np.append(np.diff(self.times) > 0, True)      # the last of equal time stamps
        self._spline = (through_points(self.times[last], self.positions[last],
                                       self.velocities[last])
                        if last.sum() >= 2 else None)

    @property
    def duration(self) -> float:
        """Return the time of the last point, s."""
        return float(self.times[-1])

    def sample(self, t: float) -> tuple:
        """Return positions (j,) and velocities (j,) at time t (clamped to the trajectory)."""
        if self._spline is None:
            return self.positions[-1].copy(), self.velocities[-1].copy()
        t = np.array([np.clip(t, self.times[0], self.times[-1])])
        return self._spline(t)[0], self._spline(t, 1)[0]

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
            segment, _ = split_segments(np.ceil(lengths / spacing))
            samples = resample_polyline(self.vertices, spacing)
            self.segment = np.concatenate([segment, [len(lengths) - 1]])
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
        return segment_distances(points[:, None, :], vertices[starts],
                                 vertices[starts + 1]).min(axis=1)
