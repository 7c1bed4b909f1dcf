# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 5: map flat-domain path points back onto their curved layer (Eq. 3, Algorithm 3).

Each point is located in a flat triangle A and carried to the matching 3D triangle B by the
per-triangle affine map T_B = V_B · V_A⁻¹ · T_A, where V_A stacks the flat corners in homogeneous
coordinates.  Point location uses a k-d tree over flat triangle centroids (k nearest candidates,
then an exact barycentric test), so it scales to large layers instead of looping over triangles.
Rings traced on the curved layer itself (the default) skip the map: ``SurfaceNormals`` only
gives their points the layer normal.
"""

from dataclasses import dataclass
from typing import Callable, Tuple

import numpy as np
from scipy.spatial import cKDTree

from curved_deposition.config import TOL
from curved_deposition.geometry.meshtools import simplify_polyline, split_segments

CANDIDATES = (8, 32)  # k-d tree candidates tried per point before the nearest-triangle fallback
NORMAL_NEIGHBOURS = 3  # layer vertices whose normals give a traced point's nozzle axis


@dataclass(frozen=True)
class FlatMap:
    """A curved layer and its flattening: uv (n, 2) mm, vertices (n, 3) mm, faces (m, 3)."""

    uv: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        """Precompute per-triangle inverse homogeneous flat corner matrices V_A⁻¹ and a tree."""
        corners = self.uv[self.faces]                           # (m, 3, 2)
        va = np.concatenate([corners.transpose(0, 2, 1),
                             np.ones((len(self.faces), 1, 3))], axis=1)  # (m, 3, 3)
        object.__setattr__(self, '_va_inv', np.linalg.pinv(va))
        object.__setattr__(self, '_tree', cKDTree(corners.mean(axis=1)))

    def locate(self, points: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Triangle index (k,) and barycentric weights (k, 3) of flat points (k, 2)."""
        points = np.asarray(points, dtype=float)
        homog = np.column_stack([points, np.ones(len(points))])
        face = np.full(len(points), -1, dtype=np.int64)
        weights = np.zeros((len(points), 3))
        todo = np.arange(len(points))
        for k in CANDIDATES:
            if len(todo) == 0:
                break
            k = min(k, len(self.faces))
            _, cand = self._tree.query(points[todo], k=k)
            cand = cand.reshape(len(todo), k)
            bary = np.einsum('pkij,pj->pki', self._va_inv[cand], homog[todo])
            ok = (bary >= -TOL.barycentric_eps).all(axis=2)
            hit = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            rows = todo[hit]
            face[rows] = cand[hit, first[hit]]
            weights[rows] = bary[hit, first[hit]]
            todo = todo[~hit]
        if len(todo):
            face[todo], weights[todo] = self._nearest(points[todo], homog[todo])
        return face, weights

    def _nearest(self, points: np.ndarray, homog: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Fallback for points just outside the flat mesh: clamp into the nearest triangle."""
        _, cand = self._tree.query(points, k=1)
        bary = np.einsum('pij,pj->pi', self._va_inv[cand], homog)
        bary = np.clip(bary, 0.0, None)
        return cand, bary / bary.sum(axis=1, keepdims=True)

    def to_3d(self, points: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Map flat points (k, 2) to 3D points (k, 3) mm and unit layer normals (k, 3)."""
        face, weights = self.locate(points)
        tri = self.faces[face]
        xyz = np.einsum('pi,pij->pj', weights, self.vertices[tri])
        normal = np.einsum('pi,pij->pj', weights, self.normals[tri])
        return xyz, normal / np.linalg.norm(normal, axis=1, keepdims=True)


@dataclass(frozen=True)
class PlaneLift:
    """The lift of a flat layer's points (k, 2) to the plane z = ``z`` mm, normals +Z."""

    z: float

    def to_3d(self, points: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return points (k, 3) mm on the plane and their normals (k, 3), all +Z."""
        return (np.column_stack([points, np.full(len(points), self.z)]),
                np.tile([0.0, 0.0, 1.0], (len(points), 1)))


@dataclass(frozen=True)
class SurfaceNormals:
    """The lift of points that already lie on a curved layer: vertices (n, 3) mm, unit normals.

    Rings traced on the layer itself need no map back, only a nozzle axis per point: the
    inverse-distance mean of the normals of the NORMAL_NEIGHBOURS nearest layer vertices.
    """

    vertices: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    def to_3d(self, points: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return the points (k, 3) unchanged and their unit layer normals (k, 3)."""
        points = np.asarray(points, dtype=float)
        distance, index = self.tree.query(points, k=min(NORMAL_NEIGHBOURS, len(self.vertices)))
        weight = 1.0 / np.maximum(distance, TOL.barycentric_eps).reshape(len(points), -1)
        index = index.reshape(len(points), -1)
        normal = np.einsum('pk,pkj->pj', weight, self.normals[index])
        return points, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def thin(points: np.ndarray, labels: np.ndarray, tolerance: float,
         max_step: float) -> Tuple[np.ndarray, np.ndarray]:
    """Drop the walk's points that a chord within ``tolerance`` replaces, before the lift.

    The walk comes sampled every quarter spacing; lifting, smoothing and timing every sample
    costs time for nothing where the path is straight.  points : (n, d) flat or layer points,
    labels : (n, ...) of the move into each point: a point whose move is labelled unlike the
    next stays (see ``simplify_polyline``), and kept points are at most ``max_step`` apart.
    """
    flags = labels.reshape(len(labels), -1)
    fixed = np.append((flags[1:] != flags[:-1]).any(axis=1), True)
    keep = simplify_polyline(points, tolerance, max_step, fixed)
    return points[keep], labels[keep]


def densify(points: np.ndarray, labels: np.ndarray, max_step: float,
            lift: Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]],
            rounds: int = 4) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Subdivide flat moves until every lifted 3D move is at most ``max_step`` long.

    points : (n, 2) flat points; labels : (n, ...) per-point labels of the move into each point
    (e.g. travel flag, ring depth), copied onto every part of a subdivided move.  After a
    round only the points it made are lifted (a point lifts the same alone or in a batch).
    Returns (xyz (k, 3), normals (k, 3), labels (k, ...)).
    """
    points = np.asarray(points, dtype=float)
    xyz, normals = lift(points)
    for _ in range(rounds):
        steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        pieces = np.ceil(steps / (0.98 * max_step)).astype(int)
        if (pieces <= 1).all():
            break
        points, labels, source = _subdivide(points, labels, pieces)
        xyz, normals = _relift(points, source, xyz, normals, lift)
    return xyz, normals, labels


def _relift(points: np.ndarray, source: np.ndarray, xyz: np.ndarray, normals: np.ndarray,
            lift: Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]
            ) -> Tuple[np.ndarray, np.ndarray]:
    """Lift subdivided points (k, d), reusing the lift of those lifted before.

    ``source`` (k,) is the row in ``xyz``, ``normals`` of the old point a new one equals
    exactly, else -1 (lifted now).
    """
    new = source < 0
    lifted = lift(points[new])
    out_xyz, out_normals = xyz[source], normals[source]
    out_xyz[new], out_normals[new] = lifted
    return out_xyz, out_normals


def _subdivide(points: np.ndarray, labels: np.ndarray,
               pieces: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split move i into pieces[i] equal flat parts, each labelled like the whole move.

    Also returns, per new point, the row of the old point it equals exactly, else -1.
    """
    pieces = np.maximum(pieces, 1)
    seg_index, t = split_segments(pieces)
    t = (t + 1.0 / pieces[seg_index])[:, None]          # the end of each part
    new = points[seg_index] + t * (points[seg_index + 1] - points[seg_index])
    same = (new == points[seg_index + 1]).all(axis=1)                # mostly each move's end
    source = np.concatenate([[0], np.where(same, seg_index + 1, -1)])
    return (np.concatenate([points[:1], new]),
            np.concatenate([labels[:1], labels[seg_index + 1]]), source)
