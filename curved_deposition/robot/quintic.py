# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Piecewise quintics in Bezier form: the joint spline's segments and a trajectory controller's.

ros2_control's ``joint_trajectory_controller`` joins the points of a trajectory with a quintic
when every point carries positions, velocities and accelerations, with a cubic when they carry
positions and velocities, and with straight lines for positions only; :func:`through_points`
does the same as one piecewise quintic (a cubic or a line is the quintic Hermite interpolant of
its own end values).
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

EVALUATION_CHUNK = 65536  # samples evaluated at once (bounds the temporary arrays)


@dataclass(frozen=True)
class Quintic:
    """A piecewise quintic x(u), its segments in Bezier form.

    u : (m,) float, strictly increasing breakpoints (path parameter mm, or time s)
    control : (m-1, 6, j) Bezier control points of each segment
    """

    u: np.ndarray
    control: np.ndarray

    def __call__(self, u: np.ndarray, order: int = 0) -> np.ndarray:
        """Values (k, j), or their ``order``-th derivative (order <= 3), at u (k,).

        Outside [u[0], u[-1]] the end segments' end values are returned (clamped).
        """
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
        """Index of the segment holding each parameter."""
        return np.clip(np.searchsorted(self.u, u, side='right') - 1, 0, len(self.u) - 2)


def bernstein(degree: int, t: np.ndarray) -> np.ndarray:
    """Bernstein basis (k, degree + 1) at t (k,)."""
    k = np.arange(degree + 1)
    binomial = np.array([math.comb(degree, i) for i in k], dtype=float)
    return binomial * t[:, None] ** k * (1.0 - t[:, None]) ** (degree - k)


def hermite_control(q: np.ndarray, ends: tuple, h: np.ndarray) -> np.ndarray:
    """Bezier control points (m-1, 6, j) of the quintic Hermite segments between knots.

    q : (m, j) values at the knots; h : (m-1, 1) segment lengths
    ends : (v0, v1, a0, a1), each (m-1, j): first and second derivatives at each segment's
        start and end
    """
    p0, p1 = q[:-1], q[1:]
    v0, v1, a0, a1 = ends
    return np.stack([p0, p0 + h * v0 / 5, p0 + 2 * h * v0 / 5 + h * h * a0 / 20,
                     p1 - 2 * h * v1 / 5 + h * h * a1 / 20, p1 - h * v1 / 5, p1], axis=1)


def through_points(times: np.ndarray, positions: np.ndarray,
                   velocities: Optional[np.ndarray] = None,
                   accelerations: Optional[np.ndarray] = None) -> Quintic:
    """Join timed points as joint_trajectory_controller does: quintic, cubic or linear.

    times : (m,) s, strictly increasing, m >= 2; positions : (m, j); velocities and
    accelerations : (m, j) or None (then cubic from positions and velocities, or straight
    lines from positions only).
    """
    times = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    if len(times) < 2 or np.any(np.diff(times) <= 0.0) or len(q) != len(times):
        raise ValueError('a quintic needs at least two points at strictly increasing times')
    h = np.diff(times)[:, None]
    step = np.diff(q, axis=0)
    if velocities is None:
        slope, zero = step / h, 0.0 * step
        return Quintic(times, hermite_control(q, (slope, slope, zero, zero), h))
    v = np.asarray(velocities, dtype=float)
    if accelerations is None:    # the cubic Hermite segment's own end accelerations
        a0 = (6 * step - 2 * h * (2 * v[:-1] + v[1:])) / h ** 2
        a1 = (-6 * step + 2 * h * (v[:-1] + 2 * v[1:])) / h ** 2
        return Quintic(times, hermite_control(q, (v[:-1], v[1:], a0, a1), h))
    a = np.asarray(accelerations, dtype=float)
    return Quintic(times, hermite_control(q, (v[:-1], v[1:], a[:-1], a[1:]), h))
