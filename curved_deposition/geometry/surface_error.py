# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""How true a printed top surface is: the error along the normal between the part and its beads.

One bead model for every path, so that a curved-layer toolpath and a planar slicer's G-code are
measured alike.  A bead is a depositing move swept by a rectangle ``height`` high along the nozzle
axis (made perpendicular to the move) and ``width`` wide across it, centred on the move: an
oriented box.  Where consecutive beads meet, the rectangle turns about the nozzle axis, so each
bead's ends carry a disc ``width`` across and ``height`` high (the sweep's joint, without which
every outer corner would leave a wedge).  Points are sampled, area-weighted, on the part's
upward faces that the nozzle can follow (n_z >= cos ``max_tilt_deg``); along each point's
outward normal n, offsets o from ``-INWARD`` to ``+OUTWARD`` mm in ``STEP`` steps are tested for
lying inside a bead.  A point inside a bead has over-fill error: how far the beads reach out
beyond the surface (the contiguous run of inside offsets from 0 outwards).  A point outside
every bead has under-fill error: how deep below it the first bead starts (``INWARD`` when none
does within reach).
"""

from dataclasses import dataclass
import math
from typing import Dict, Sequence

import numpy as np
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.geometry.axis import unit
from curved_deposition.geometry.meshtools import cross_rows, triangle_areas
from curved_deposition.geometry.path import Toolpath

INWARD = 0.8        # mm tested below the surface
OUTWARD = 0.6       # mm tested above it
STEP = 0.02         # mm between tested offsets
PIECE_MM = 0.5      # longer beads are indexed in pieces of at most this length
SLOPED_NZ = 0.999   # faces with a smaller normal z count as sloped
CHUNK = 200_000     # (point, bead) pairs tested at once
QUERY_STOPS = 5     # balls along a point's test line that find the beads near it


@dataclass(frozen=True)
class Beads:
    """Depositing moves as boxes: starts, ends, unit axes (m, 3) mm; heights, widths (m,) mm."""

    starts: np.ndarray
    ends: np.ndarray
    axes: np.ndarray
    heights: np.ndarray
    widths: np.ndarray


def toolpath_beads(toolpath: Toolpath, heights: np.ndarray, widths: np.ndarray) -> Beads:
    """Return the beads of a toolpath's depositing moves; heights, widths (n,) per point, mm.

    Move i-1 -> i takes point i's layer values and the mean of its two end axes.
    """
    move = np.flatnonzero(toolpath.extrude[1:]) + 1
    axes = toolpath.axes[move - 1] + toolpath.axes[move]
    return Beads(toolpath.points[move - 1], toolpath.points[move], unit(axes),
                 np.asarray(heights, dtype=float)[move], np.asarray(widths, dtype=float)[move])


def layer_bead_sizes(toolpath: Toolpath, layers: Sequence, spacing: float,
                     height: float) -> tuple:
    """Per path point: the slab height and ring spacing of its layer, mm (see ``Layer``)."""
    slab = {layer.index: layer.slab_mm(height) for layer in layers}
    ring = {layer.index: layer.ring_spacing(spacing, height) for layer in layers}
    keys = np.unique(toolpath.layer)
    where = np.searchsorted(keys, toolpath.layer)
    heights = np.array([slab.get(int(k), height) for k in keys])[where]
    widths = np.array([ring.get(int(k), spacing) for k in keys])[where]
    return heights, widths


def top_surface_error(mesh: trimesh.Trimesh, beads: Beads, max_tilt_deg: float,
                      samples: int = 4000, seed: int = 0) -> Dict[str, float]:
    """Return the top-surface error of beads against a part: mean, p95 and shares, mm.

    ``all`` covers the upward faces within the tilt limit, ``sloped`` those with n_z < 0.999;
    each has ``mean``, ``p95``, ``under_share`` (points outside every bead), ``over_share`` and
    ``points``.
    """
    points, normals = upward_samples(mesh, max_tilt_deg, samples, seed)
    if len(points) == 0:
        return {'points': 0}
    errors, inside = point_errors(points, normals, beads)
    result = {'max_tilt_deg': float(max_tilt_deg), **_stats(errors, inside)}
    sloped = normals[:, 2] < SLOPED_NZ
    result['sloped'] = _stats(errors[sloped], inside[sloped])
    return result


def upward_samples(mesh: trimesh.Trimesh, max_tilt_deg: float, count: int,
                   seed: int = 0) -> tuple:
    """Area-weighted random points (k, 3) and outward normals on the followable upward faces."""
    normals = mesh.face_normals
    upward = np.flatnonzero(normals[:, 2] >= math.cos(math.radians(max_tilt_deg)) - 1e-9)
    if len(upward) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    areas = triangle_areas(mesh.vertices, mesh.faces[upward])
    rng = np.random.default_rng(seed)
    face = upward[rng.choice(len(upward), size=count, p=areas / areas.sum())]
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    corners = mesh.vertices[mesh.faces[face]]
    points = corners[:, 0] + u[:, None] * (corners[:, 1] - corners[:, 0]) \
        + v[:, None] * (corners[:, 2] - corners[:, 0])
    return points, normals[face]


def point_errors(points: np.ndarray, normals: np.ndarray, beads: Beads) -> tuple:
    """Error (k,) mm at each point along its normal, and whether the point is inside a bead."""
    offsets = np.arange(-INWARD, OUTWARD + STEP / 2, STEP)
    zero = int(round(INWARD / STEP))
    hits = _inside_offsets(points, normals, _pieces(beads), offsets)
    inside = hits[:, zero]
    beyond = np.cumprod(hits[:, zero:], axis=1).sum(axis=1) - 1
    below = hits[:, :zero][:, ::-1]
    first = np.where(below.any(axis=1), np.argmax(below, axis=1) + 1, zero)
    errors = np.where(inside, np.maximum(beyond, 0) * STEP, first * STEP)
    return errors, inside


def _inside_offsets(points: np.ndarray, normals: np.ndarray, beads: Beads,
                    offsets: np.ndarray) -> np.ndarray:
    """(k, offsets) bool: which offsets along each point's normal fall inside some bead."""
    hits = np.zeros((len(points), len(offsets) + 1), dtype=np.int64)
    if len(beads.starts) == 0:
        return hits[:, :-1] > 0
    centres = 0.5 * (beads.starts + beads.ends)
    along = beads.ends - beads.starts
    length = np.linalg.norm(along, axis=1)
    reach = 0.5 * (length.max() + np.hypot(beads.heights.max(), beads.widths.max()))
    point, bead = _candidates(points, normals, cKDTree(centres), reach)
    frames = _frames(along, length, beads.axes)
    halves = np.column_stack([0.5 * length, 0.5 * beads.heights, 0.5 * beads.widths])
    for lo_pair in range(0, len(point), CHUNK):
        p, b = point[lo_pair:lo_pair + CHUNK], bead[lo_pair:lo_pair + CHUNK]
        lo, hi = _empty_as_none(*_box_interval(points[p] - centres[b], normals[p], frames[b],
                                               halves[b]))
        for end in (beads.starts, beads.ends):   # box and end discs: one convex stadium prism
            joint = _empty_as_none(*_disc_interval(points[p] - end[b], normals[p],
                                                   frames[b, 1], halves[b, 1:]))
            lo, hi = np.minimum(lo, joint[0]), np.maximum(hi, joint[1])
        lo, hi = np.clip(lo, -1e3, 1e3), np.clip(hi, -1e3, 1e3)
        first = np.ceil((lo - offsets[0]) / STEP - 1e-9).astype(np.int64)
        last = np.floor((hi - offsets[0]) / STEP + 1e-9).astype(np.int64)
        first, last = np.clip(first, 0, len(offsets)), np.clip(last + 1, 0, len(offsets))
        keep = first < last
        row = p[keep] * hits.shape[1]
        hits += np.bincount(row + first[keep], minlength=hits.size).reshape(hits.shape)
        hits -= np.bincount(row + last[keep], minlength=hits.size).reshape(hits.shape)
    return np.cumsum(hits, axis=1)[:, :-1] > 0


def _candidates(points: np.ndarray, normals: np.ndarray, tree: cKDTree,
                reach: float) -> tuple:
    """(point, bead) index pairs whose bead centre may lie within reach of a point's test line.

    The line from -INWARD to +OUTWARD is covered by QUERY_STOPS balls; a pair found by two balls
    is kept twice (marking the same offsets twice costs less than finding the repeats).
    """
    stops = np.linspace(-INWARD, OUTWARD, QUERY_STOPS)
    radius = 0.5 * (stops[1] - stops[0]) + reach
    probes = (points[:, None, :] + stops[None, :, None] * normals[:, None, :]).reshape(-1, 3)
    near = tree.query_ball_point(probes, radius)
    counts = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(near))
    if counts.sum() == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    owner = np.repeat(np.arange(len(probes)) // QUERY_STOPS, counts)
    return owner, np.concatenate([np.asarray(n, dtype=np.int64) for n in near if n])


def _frames(along: np.ndarray, length: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(m, 3, 3) rows: the move's direction, the axis made perpendicular to it, across."""
    direction = along / np.maximum(length, 1e-12)[:, None]
    up = axes - np.sum(axes * direction, axis=1)[:, None] * direction
    weak = np.linalg.norm(up, axis=1) < 1e-6   # a move along the axis: any perpendicular
    up[weak] = np.cross(direction[weak], [1.0, 0.0, 0.0])
    up = unit(up)
    return np.stack([direction, up, cross_rows(direction, up)], axis=1)


def _box_interval(relative: np.ndarray, normals: np.ndarray, frames: np.ndarray,
                  halves: np.ndarray) -> tuple:
    """Offsets [lo, hi] along the normals from the points inside each box (empty: lo > hi)."""
    start = np.einsum('kij,kj->ki', frames, relative)
    rate = np.einsum('kij,kj->ki', frames, normals)
    flat = np.abs(rate) < 1e-12
    safe = np.where(flat, 1.0, rate)
    a, b = (-halves - start) / safe, (halves - start) / safe
    low, high = np.minimum(a, b), np.maximum(a, b)
    outside = flat & (np.abs(start) > halves)
    low = np.where(flat, np.where(outside, np.inf, -np.inf), low)
    high = np.where(flat, np.where(outside, -np.inf, np.inf), high)
    return low.max(axis=1), high.min(axis=1)


def _disc_interval(relative: np.ndarray, normals: np.ndarray, axes: np.ndarray,
                   halves: np.ndarray) -> tuple:
    """Offsets [lo, hi] along the normals inside discs on the axes (height, radius halves)."""
    start, rate = np.sum(relative * axes, axis=1), np.sum(normals * axes, axis=1)
    flat = np.abs(rate) < 1e-12
    safe = np.where(flat, 1.0, rate)
    a, b = (-halves[:, 0] - start) / safe, (halves[:, 0] - start) / safe
    level = np.abs(start) <= halves[:, 0]
    low = np.where(flat, np.where(level, -np.inf, np.inf), np.minimum(a, b))
    high = np.where(flat, np.where(level, np.inf, -np.inf), np.maximum(a, b))
    radial = relative - start[:, None] * axes            # across the axis: |radial + o drift| <= r
    drift = normals - rate[:, None] * axes
    qa = np.sum(drift * drift, axis=1)
    qb = 2.0 * np.sum(radial * drift, axis=1)
    qc = np.sum(radial * radial, axis=1) - halves[:, 1] ** 2
    root = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
    still = qa < 1e-12
    safe_a = np.where(still, 1.0, 2.0 * qa)
    near = np.where(still, np.where(qc <= 0, -np.inf, np.inf), (-qb - root) / safe_a)
    far = np.where(still, np.where(qc <= 0, np.inf, -np.inf), (-qb + root) / safe_a)
    missed = ~still & (qb * qb - 4.0 * qa * qc < 0)
    return np.maximum(low, near), np.where(missed, -np.inf, np.minimum(high, far))


def _empty_as_none(lo: np.ndarray, hi: np.ndarray) -> tuple:
    """Intervals with empty ones as (inf, -inf), so that unions are minima and maxima."""
    empty = lo > hi
    return np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)


def _pieces(beads: Beads) -> Beads:
    """Split beads longer than PIECE_MM into equal pieces, so a k-d tree of centres finds them."""
    length = np.linalg.norm(beads.ends - beads.starts, axis=1)
    count = np.maximum(1, np.ceil(length / PIECE_MM).astype(np.int64))
    if count.max() == 1:
        return beads
    owner = np.repeat(np.arange(len(count)), count)
    part = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    step = (beads.ends - beads.starts)[owner] / count[owner][:, None]
    starts = beads.starts[owner] + part[:, None] * step
    return Beads(starts, starts + step, beads.axes[owner], beads.heights[owner],
                 beads.widths[owner])


def _stats(errors: np.ndarray, inside: np.ndarray) -> Dict[str, float]:
    """Mean, p95 and under/over shares of point errors, mm."""
    if len(errors) == 0:
        return {'points': 0}
    return {'mean': float(errors.mean()), 'p95': float(np.percentile(errors, 95)),
            'under_share': float(np.mean(~inside)), 'over_share': float(np.mean(inside)),
            'points': int(len(errors))}
