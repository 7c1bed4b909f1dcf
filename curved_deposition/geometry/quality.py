# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Checks of a plan against its part: coverage, containment and layer spacing.

Used by the acceptance tests and the benchmarks; they measure, they never change a plan.
"""

from typing import Dict, List

import igl
import numpy as np
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.geometry.layers import Layer
from curved_deposition.geometry.meshtools import boundary_edges, resample_polyline, sample_segments
from curved_deposition.geometry.path import Toolpath


def interior_points(mesh: trimesh.Trimesh, count: int, seed: int = 0) -> np.ndarray:
    """Uniform random points (count, 3) inside a watertight mesh (rejection sampling)."""
    rng = np.random.default_rng(seed)
    found: List[np.ndarray] = []
    total = 0
    while total < count:
        batch = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(4 * count, 3))
        inside = batch[igl.fast_winding_number(mesh.vertices, mesh.faces, batch) > 0.5]
        found.append(inside)
        total += len(inside)
    return np.concatenate(found)[:count]


def coverage(mesh: trimesh.Trimesh, toolpath: Toolpath, radius: float = 0.3,
             count: int = 20000) -> float:
    """Fraction of random interior points within ``radius`` mm of the deposited polyline."""
    dense = resample_polyline(toolpath.points, radius / 10.0)
    distance, _ = cKDTree(dense).query(interior_points(mesh, count))
    return float(np.mean(distance <= radius))


def max_outside(mesh: trimesh.Trimesh, toolpath: Toolpath) -> float:
    """Largest distance of a path point outside the part, mm (negative when all are inside)."""
    signed = igl.signed_distance(np.ascontiguousarray(toolpath.points),
                                 np.ascontiguousarray(mesh.vertices, dtype=float),
                                 np.ascontiguousarray(mesh.faces, dtype=np.int64))[0]
    return float(signed.max())


def _rim_points(layer: Layer, step: float) -> np.ndarray:
    """Densely sampled boundary of a layer mesh (k, 3)."""
    edges = boundary_edges(layer.faces)
    return sample_segments(layer.vertices[edges[:, 0]], layer.vertices[edges[:, 1]], step)


def layer_spacing(layers: List[Layer]) -> Dict[str, float]:
    """Distance between consecutive curved layers relative to their level difference.

    From every vertex of a layer to the layer printed before it, keeping the pairs whose
    closest point is inside that layer, not on its rim: there the shortest segment is normal
    to the layer below, so this is the spacing measured along the normal.
    """
    curved = [layer for layer in layers if layer.kind == 'curved']
    samples = []
    for below, above in zip(curved, curved[1:]):
        height = below.depth_mm - above.depth_mm
        squared, _, foot = igl.point_mesh_squared_distance(above.vertices, below.vertices,
                                                           below.faces)
        rim = _rim_points(below, 0.01 * height)
        interior = (cKDTree(rim).query(foot)[0] > 0.05 * height if len(rim)
                    else np.ones(len(foot), dtype=bool))
        samples.append(np.sqrt(squared[interior]) / height)
    ratio = np.concatenate(samples) if samples else np.zeros(0)
    if len(ratio) == 0:
        return {'count': 0}
    return {'count': int(len(ratio)), 'p5': float(np.percentile(ratio, 5)),
            'p50': float(np.percentile(ratio, 50)), 'p95': float(np.percentile(ratio, 95))}


def max_outside_depositing(mesh: trimesh.Trimesh, toolpath: Toolpath) -> float:
    """Largest distance outside the part of a depositing move's end points, mm."""
    deposits = np.concatenate([[False], toolpath.extrude[1:]])
    ends = deposits | np.concatenate([deposits[1:], [False]])
    return max_outside(mesh, Toolpath(toolpath.points[ends], toolpath.axes[ends],
                                      toolpath.layer[ends], toolpath.extrude[ends]))


def unsupported_pieces(toolpath: Toolpath, layer_height: float) -> int:
    """Count layer pieces that start in mid-air: nothing printed before within 1.5 layers.

    A piece is a layer's depositing stretch between travel moves; it rests on the bed when it
    reaches down to within a layer height of the lowest point.
    """
    points, layer = toolpath.points, toolpath.layer
    travel = np.concatenate([[True], ~toolpath.extrude[1:]])
    piece = np.cumsum(travel | np.concatenate([[True], np.diff(layer) != 0]))
    bed = points[:, 2].min() + layer_height
    count = 0
    for k in np.unique(piece[toolpath.extrude]):
        here = (piece == k) & toolpath.extrude
        first = int(np.argmax(here))
        if points[here, 2].min() <= bed or first == 0:
            continue
        before = points[:first][layer[:first] < layer[first]]
        if len(before) == 0 or cKDTree(before).query(points[here])[0].min() > 1.5 * layer_height:
            count += 1
    return count
