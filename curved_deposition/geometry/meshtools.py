# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Small mesh and polyline helpers that every stage reuses (as trimesh's ``grouping``/``triangles``).

Rims of triangle meshes, triangle areas, polylines resampled along their segments and the
distance from points to segments. Units are the caller's (mm in the geometry core).
"""

from typing import Optional, Tuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
import trimesh


NEXT_CORNER = np.array([1, 2, 0])  # edge k of a face runs from corner k to corner k + 1


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges (k, 2) used by exactly one face: the rim of a triangle mesh, vertex pairs sorted.

    They come ordered by their larger vertex, then their smaller one (as trimesh's
    ``group_rows`` gave them).
    """
    return components_and_rim(faces, labels=False)[1]


def edge_keys(faces: np.ndarray, vertex_count: int) -> np.ndarray:
    """Return (3 m,) int keys of the undirected edges of faces, edge k of face f at 3 f + k."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    return edges.min(axis=1) * vertex_count + edges.max(axis=1)


def edge_components(faces: np.ndarray) -> np.ndarray:
    """Label (m,) the pieces of faces joined through shared edges, numbered by first face."""
    return components_and_rim(faces)[0]


def components_and_rim(faces: np.ndarray, labels: bool = True
                       ) -> Tuple[Optional[np.ndarray], np.ndarray, np.ndarray]:
    """Label the edge-joined pieces of faces and find their rim, from one sort of the edges.

    Faces listed next to each other under one edge key share that edge: those pairs are the
    graph scipy labels (numbered by first face; a third of the time of the faces-and-edges
    graph, which needed the edges numbered too).  A key listed once is a rim edge.  Returns
    the labels (m,) (None unless ``labels``), the rim edges (k, 2) as ``boundary_edges``
    orders them and the face (k,) of each.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros(0, dtype=np.int32), np.zeros((0, 2), dtype=np.int64), np.zeros(0, int)
    count = int(faces.max()) + 1
    ahead = faces[:, NEXT_CORNER]
    keys = (np.maximum(faces, ahead) * count + np.minimum(faces, ahead)).ravel()
    order = np.argsort(keys)
    keys = keys[order]
    same = keys[1:] == keys[:-1]
    face = order // 3
    once = np.append(True, ~same) & np.append(~same, True)
    rim = np.stack([keys[once] % count, keys[once] // count], axis=1)
    if not labels:
        return None, rim, face[once]
    pairs = np.flatnonzero(same)
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (face[pairs], face[pairs + 1])),
                       shape=(len(faces), len(faces)))
    return connected_components(graph, directed=False)[1], rim, face[once]


def face_components(mesh: trimesh.Trimesh, mask: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Label the connected patches of the faces in ``mask`` (m,) bool, joined through edges.

    returns : the masked face indices (k,) and a patch label (k,) for each
    """
    index = np.flatnonzero(mask)
    return index, (edge_components(mesh.faces[index]) if len(index) else np.zeros(0, int))


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas (m,) of the triangles ``faces`` (m, 3) of ``vertices`` (n, 2 or 3).

    trimesh's ``triangles.area`` spelled out per coordinate (the same products and sums, a
    third of the time): half the length of (b - a) x (c - b).
    """
    corners = np.asarray(vertices, dtype=float)
    if corners.shape[1] == 2:
        corners = np.column_stack([corners, np.zeros(len(corners))])
    first, second, third = (corners[faces[:, k]] for k in range(3))
    x, y, z = cross_rows(second - first, third - second).T
    return np.sqrt(x * x + y * y + z * z) / 2.0


def cross_rows(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products (k, 3) of rows, as np.cross computes them (a third of its time)."""
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1], u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


def split_segments(pieces: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Split segment i into pieces[i] equal parts: the segment and start fraction of every part.

    pieces : (k,) int >= 1
    returns : segment (p,) int and fraction t (p,) in [0, 1), p = pieces.sum()
    """
    pieces = np.maximum(np.asarray(pieces, dtype=np.int64), 1)
    segment = np.repeat(np.arange(len(pieces)), pieces)
    offset = np.arange(len(segment)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    return segment, offset / pieces[segment]


def sample_segments(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    """Points along the segments a-b (k, d), at most ``step`` apart; each start, no end."""
    chords = b - a
    segment, t = split_segments(np.ceil(np.linalg.norm(chords, axis=1) / step))
    return a[segment] + t[:, None] * chords[segment]


def resample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Resample a polyline (n, d) so no two consecutive samples are more than ``step`` apart."""
    points = np.asarray(points, dtype=float)
    if len(points) < 2:
        return points.copy()
    return np.concatenate([sample_segments(points[:-1], points[1:], step), points[-1:]])


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points (..., d) to the segments a-b (..., d), broadcast together."""
    chord = b - a
    along = np.einsum('...i,...i->...', points - a, chord)
    length2 = np.einsum('...i,...i->...', chord, chord)
    t = np.clip(np.divide(along, length2, out=np.zeros_like(along), where=length2 > 0), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[..., None] * chord), axis=-1)


def simplify_polyline(points: np.ndarray, tolerance: float, max_step: float,
                      fixed: np.ndarray) -> np.ndarray:
    """
    Return the indices (k,) of the points of a polyline (n, d) worth keeping.

    A chord of length L over a curve turning by kappa rad/mm strays about kappa L^2 / 8 from
    it, so points are kept STEP_SHARE x ``max_step`` apart, or closer where that stray would
    pass ``tolerance`` (kappa measured over 2 x CURVE_WINDOW moves).  ``fixed`` (n,) bool
    points and both ends stay.  Where a chord still strays more than ``tolerance`` from a
    point it replaces, or is longer than ``max_step``, the point before its end is kept too.
    Vectorised passes, not Douglas-Peucker's recursion (a second per million points here).
    """
    points = np.asarray(points, dtype=float)
    if len(points) < 3:
        return np.arange(len(points))
    chords = np.diff(points, axis=0)
    length = np.sqrt(np.einsum('ij,ij->i', chords, chords))
    arc = np.concatenate([[0.0], np.cumsum(length)])
    step = np.minimum(STEP_SHARE * max_step, np.sqrt(8.0 * tolerance / np.maximum(
        _curvature(chords, length, arc), 1e-12)))
    along = np.concatenate([[0.0], np.cumsum(length / np.minimum(step[1:], step[:-1]))])
    keep = np.asarray(fixed, dtype=bool).copy()
    keep[[0, -1]] = True
    keep[1:] |= np.floor(along[1:]) > np.floor(along[:-1])
    check = np.ones(len(points), dtype=bool)
    while True:
        kept = np.flatnonzero(keep)
        bad = np.union1d(_straying(points, keep, kept, check, tolerance),
                         np.flatnonzero((np.diff(arc[kept]) > max_step) & (np.diff(kept) > 1)))
        if not len(bad):
            return kept
        check = _between(kept[bad], kept[bad + 1], len(points))
        keep[kept[bad + 1] - 1] = True


STEP_SHARE = 0.8    # points at most this x max_step apart at first (the last move overshoots)
CURVE_WINDOW = 2    # moves either side of a point over which its curvature is measured


def _curvature(chords: np.ndarray, length: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """Return the turning per mm (n,) at each point of a polyline of moves (n-1, d), lengths."""
    cosine = np.einsum('ij,ij->i', chords[1:], chords[:-1]) / np.maximum(
        length[1:] * length[:-1], 1e-300)
    turned = np.concatenate([[0.0, 0.0], np.cumsum(np.arccos(np.clip(cosine, -1.0, 1.0)))])
    index = np.arange(len(arc))
    low = np.maximum(index - CURVE_WINDOW, 0)
    high = np.minimum(index + CURVE_WINDOW, len(arc) - 1)
    return (turned[high] - turned[low + 1]) / np.maximum(arc[high] - arc[low], 1e-12)


def _straying(points: np.ndarray, keep: np.ndarray, kept: np.ndarray, check: np.ndarray,
              tolerance: float) -> np.ndarray:
    """Chords (k,) between ``kept`` points (``keep``) that stray from a ``check`` point."""
    dropped = np.flatnonzero(~keep & check)
    chord = np.cumsum(keep)[dropped] - 1
    distance = segment_distances(points[dropped], points[kept[chord]], points[kept[chord + 1]])
    return np.unique(chord[distance > tolerance])


def _between(start: np.ndarray, end: np.ndarray, count: int) -> np.ndarray:
    """Mask (count,) of the indices strictly between each start (k,) and end (k,)."""
    change = np.zeros(count + 1, dtype=np.int64)
    np.add.at(change, start + 1, 1)
    np.add.at(change, end, -1)
    return np.cumsum(change[:-1]) > 0
