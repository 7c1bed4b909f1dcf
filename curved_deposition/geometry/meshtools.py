# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Small mesh and polyline helpers that every stage reuses (as trimesh's ``grouping``/``triangles``).

Rims of triangle meshes, triangle areas, polylines resampled along their segments and the
distance from points to segments. Units are the caller's (mm in the geometry core).
"""

from typing import Tuple

import numpy as np
import trimesh


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges (k, 2) used by exactly one face: the rim of a triangle mesh, vertex pairs sorted."""
    edges = trimesh.geometry.faces_to_edges(np.asarray(faces))
    edges = np.sort(edges, axis=1)
    return edges[trimesh.grouping.group_rows(edges, require_count=1)]


def face_components(mesh: trimesh.Trimesh, mask: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Label the connected patches of the faces in ``mask`` (m,) bool, joined through edges.

    returns : the masked face indices (k,) and a patch label (k,) for each
    """
    index = np.flatnonzero(mask)
    adjacency = mesh.face_adjacency
    keep = mask[adjacency[:, 0]] & mask[adjacency[:, 1]]
    remap = np.full(len(mesh.faces), -1)
    remap[index] = np.arange(len(index))
    labels = trimesh.graph.connected_component_labels(remap[adjacency[keep]],
                                                      node_count=len(index))
    return index, labels


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas (m,) of the triangles ``faces`` (m, 3) of ``vertices`` (n, 2 or 3)."""
    corners = np.asarray(vertices, dtype=float)[faces]
    if corners.shape[2] == 2:
        corners = np.concatenate([corners, np.zeros(corners.shape[:2] + (1,))], axis=2)
    return trimesh.triangles.area(corners)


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
