# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 4: the contour-parallel rings of a layer piece, level by level.

Rings sit at (k + 1/2)·spacing from the piece's rim, made one of two ways (``ring_method``):

* ``geodesic`` (default): iso-lines of the geodesic distance from the rim computed on the curved
  layer itself (potpourri3d heat method; near the rim the straight rim distance), traced on the
  layer itself by marching triangles (``geodesic_rings``, ``iso_loops``), so their 3D spacing is
  the bead spacing and the walk below runs on 3D rings: no flattening, no map back;
* ``offset`` (the paper's): inward offsets of the flat outline with pyclipper (Clipper's integer
  offsetting, each ring from the previous one, cleaned so round joins do not pile up vertices).

Joining the rings into one walk without travel is :mod:`connect`'s job.
"""

from typing import List, Optional, Sequence, Tuple

import numpy as np
import pyclipper
from scipy.spatial import cKDTree
from shapely.geometry import Polygon

from curved_deposition.config import TOL
from curved_deposition.geometry.flatten import heat_solver
from curved_deposition.geometry.meshtools import boundary_edges, cross_rows
from curved_deposition.geometry.meshtools import sample_segments

SLIVER_WIDTH = 0.1  # offset results narrower than this fraction of the step are degenerate
CORE_BAND = 0.25   # a core wider than this × spacing beyond the last ring band gets one more ring
SATELLITE = 3.0    # a loop shorter than this many spacings beside a longer one is a ripple
NEAR_RIM = 1.5     # within this many spacings of the rim the straight rim distance is used
SPUR_REACH = 0.35  # a tip's spur runs this share of the bare wedge beyond the tip's bead
SPUR_MIN = 0.5     # a wedge shorter than this × spacing beyond the tip's bead gets no spur
TIP_TURN = 100.0   # a ring turning by more than this (degrees) between its arms has a tip
TIP_ARMS = 1.0     # a tip's arms are measured this × spacing either side of it
WEDGE_STEP = 0.05  # the wedge beyond a tip is probed this × spacing apart
WEDGE_MAX = 4.0    # and at most this many spacings out
NEXT_CORNER = np.array([1, 2, 0])                   # edge i of a face runs corner i -> i + 1
CROSSED_EDGES = np.array([[1, 2], [0, 2], [0, 1]])  # the edges an iso-line crosses, by the other


def _to_clipper(points: np.ndarray) -> List[List[int]]:
    return np.round(np.asarray(points) * TOL.clipper_scale).astype(np.int64).tolist()


def _from_clipper(path: Sequence[Sequence[int]]) -> np.ndarray:
    return np.asarray(path, dtype=float) / TOL.clipper_scale


def _polygon_paths(polygons: Sequence[Polygon]) -> List[List[List[int]]]:
    paths = []
    for poly in polygons:
        paths.append(_to_clipper(np.asarray(poly.exterior.coords)[:-1]))
        paths.extend(_to_clipper(np.asarray(r.coords)[:-1]) for r in poly.interiors)
    return paths


def _offset(paths: List[List[List[int]]], distance: float) -> List[List[List[int]]]:
    """Inward offset of closed paths by ``distance`` mm, cleaned of near-duplicate vertices."""
    if not paths:
        return []
    offset = pyclipper.PyclipperOffset()
    offset.ArcTolerance = 0.005 * TOL.clipper_scale
    offset.AddPaths(paths, pyclipper.JT_ROUND, pyclipper.ET_CLOSEDPOLYGON)
    result = offset.Execute(-distance * TOL.clipper_scale)
    result = pyclipper.CleanPolygons(result, TOL.clean_polygon_mm * TOL.clipper_scale)
    return [p for p in result if len(p) >= 3 and _width(p) > SLIVER_WIDTH * distance]


def _width(path: Sequence[Sequence[int]]) -> float:
    """Mean width 2·|area| / perimeter of a clipper path, mm (tiny for degenerate slivers)."""
    points = np.asarray(path, dtype=float)
    sides = np.diff(points, axis=0, append=points[:1])
    perimeter = float(np.hypot(sides[:, 0], sides[:, 1]).sum())
    return 2.0 * abs(pyclipper.Area(path)) / max(perimeter, 1e-12) / TOL.clipper_scale


def offset_rings(polygons: Sequence[Polygon], spacing: float) -> List[List[np.ndarray]]:
    """Rings at insets (k + 1/2)·spacing, level by level; a last ring covers a thin core.

    When the next full step empties the region but a core narrower than one spacing is left,
    one more ring at a quarter spacing past the last band covers it.
    """
    paths = _polygon_paths(polygons)
    levels = []
    current = _offset(paths, 0.5 * spacing)
    while current:
        levels.append([_from_clipper(p) for p in current])
        following = _offset(current, spacing)
        if not following:
            core = [p for p in _offset(current, 0.75 * spacing) if pyclipper.Orientation(p)]
            if core:
                levels.append([_from_clipper(p) for p in core])
            break
        current = following
    return levels


def geodesic_rings(uv: np.ndarray, faces: np.ndarray, distance: np.ndarray, spacing: float,
                   vertices: np.ndarray) -> List[List[np.ndarray]]:
    """Rings as iso-lines of the geodesic distance from the layer's boundary.

    ``distance`` (n,) is measured on the curved layer itself (heat method), so the rings are
    evenly spaced in 3D.  ``uv`` is where they are traced: the layer itself (its vertices
    (n, 3), the default path, no flattening) or a flat map of it (n, 2), which the per-triangle
    map carries back iso-line to iso-line.
    Each ring is oriented with the farther region on its left (outer rings counter-clockwise),
    judged on the curved layer (``vertices`` (n, 3)) so a locally flipped flat face cannot break
    a ring.
    """
    top = float(distance.max())
    count = int(np.floor(top / spacing - 0.5 + 1e-9)) + 1 if top > 0.5 * spacing else 0
    values = [(k + 0.5) * spacing for k in range(count)]
    if top - count * spacing > CORE_BAND * spacing:
        values.append(0.5 * (count * spacing + top))
    levels = []
    for lines in iso_levels(uv, faces, distance, values, vertices):
        loops = _drop_satellites([loop for loop in lines if len(loop) >= 3], spacing)
        if loops:
            levels.append(loops)
    return levels


def polygon_edges(polygons: Sequence[Polygon]) -> Tuple[np.ndarray, np.ndarray]:
    """Return the edges of polygons' outlines and holes as segment ends a, b (k, 2), mm."""
    loops = [np.asarray(ring.coords)[:-1, :2] for poly in polygons
             for ring in [poly.exterior, *poly.interiors]]
    if not loops:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return (np.concatenate(loops), np.concatenate([np.roll(loop, -1, axis=0) for loop in loops]))


def tip_spurs(levels: List[List[np.ndarray]], rim: Tuple[np.ndarray, np.ndarray],
              spacing: float) -> Tuple[List[List[np.ndarray]], float]:
    """Give each sharp ring tip an out-and-back spur into the bare wedge beyond its bead.

    Where a ring has a sharp corner (a star arm's rings, half-angle a), the next ring out (or
    the rim) runs s / sin(a) beyond it along the bisector, so the wedge between the tip's
    rounded bead end and the outer bead's sides is left bare on every layer (stacked: a hole
    in the top surface).  The bisector is probed outwards from the bead end until another
    ring's bead (its samples within half a spacing) or the rim is reached; a spur of
    SPUR_REACH of that bare length fills most of the wedge's area (at 18° half-angle about
    60 % of 0.46 s² for 0.8 s² of bead: the bead is wider than the wedge, and goes out and
    back).  ``rim``: the piece's boundary edges as segment ends a, b (k, d); loops
    are (m, d) in the coordinates they were traced in, as the rim.  Returns the levels and
    the length the spurs add (out and back), mm.
    """
    loops = [loop for level in levels for loop in level]
    if not loops or not len(rim[0]):
        return levels, 0.0
    step = WEDGE_STEP * spacing
    samples = [sample_segments(loop, np.roll(loop, -1, axis=0), step) for loop in loops]
    owner = np.repeat(np.arange(len(loops)), [len(p) for p in samples])
    beads, walls = cKDTree(np.concatenate(samples)), cKDTree(sample_segments(*rim, step))
    spurred = [_spurred(loop, i, beads, owner, walls, spacing) for i, loop in enumerate(loops)]
    added = sum(_length(new) - _length(old) for new, old in zip(spurred, loops))
    sizes = np.cumsum([0] + [len(level) for level in levels])
    return [spurred[a:b] for a, b in zip(sizes[:-1], sizes[1:])], float(added)


def _length(loop: np.ndarray) -> float:
    """Length of a closed loop (m, d), mm."""
    return float(np.linalg.norm(np.diff(loop, axis=0, append=loop[:1]), axis=1).sum())


def _spurred(loop: np.ndarray, index: int, beads: cKDTree, owner: np.ndarray, walls: cKDTree,
             spacing: float) -> np.ndarray:
    """Return ring ``index`` (m, d) with a spur at each of its tips that leaves a bare wedge.

    A tip's bisector is probed from its bead's end outwards: the wedge is bare until another
    ring's samples (``beads``, by ``owner``) come within half a spacing, or the rim
    (``walls``) is reached or passed.
    """
    tips, directions = _tips(loop, spacing)
    if not len(tips):
        return loop
    out = np.arange(1, int(WEDGE_MAX / WEDGE_STEP) + 1) * WEDGE_STEP * spacing + 0.5 * spacing
    probes = loop[tips][:, None] + out[None, :, None] * directions[:, None]   # (t, k, d)
    flat = probes.reshape(-1, loop.shape[1])
    near, which = beads.query(flat, k=8, distance_upper_bound=0.5 * spacing)
    hit = which < len(owner)
    hit[hit] = owner[which[hit]] != index
    rim = walls.query(flat)[0].reshape(probes.shape[:2])
    passed = np.diff(rim, axis=1, prepend=np.inf) > 0
    covered = hit.any(axis=1).reshape(probes.shape[:2]) | passed | (rim <= WEDGE_STEP * spacing)
    covered[:, -1] = True
    bare = out[np.argmax(covered, axis=1)] - 0.5 * spacing   # bare length beyond the bead end
    keep = bare >= SPUR_MIN * spacing
    if not keep.any():
        return loop
    pieces, last = [], 0
    for tip, direction, length in zip(tips[keep], directions[keep], bare[keep]):
        pieces += [loop[last:tip + 1], loop[tip] + SPUR_REACH * length * direction, loop[tip]]
        last = tip + 1
    pieces.append(loop[last:])
    return np.vstack([np.atleast_2d(p) for p in pieces])


def _tips(loop: np.ndarray, spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Sharp corners of a closed loop (m, d): vertex indices (t,) and unit bisectors (t, d).

    The turn at a vertex is measured between the loop's points TIP_ARMS spacings before and
    after it, so a tip rounded over a few traced vertices counts once, at its sharpest vertex; the
    bisector points out of the tip (incoming direction less outgoing).
    """
    closed = np.vstack([loop, loop[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    length = arc[-1]
    if length < 4 * spacing:
        return np.zeros(0, dtype=int), np.zeros((0, loop.shape[1]))
    here = arc[:-1]

    def at(s):
        s = np.mod(s, length)
        return np.column_stack([np.interp(s, arc, closed[:, c]) for c in range(loop.shape[1])])
    before, after = at(here - TIP_ARMS * spacing), at(here + TIP_ARMS * spacing)
    incoming, outgoing = _units(loop - before), _units(after - loop)
    turn = np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', incoming, outgoing), -1, 1)))
    sharp = turn > TIP_TURN
    best = sharp & (turn >= np.maximum(np.roll(turn, 1), np.roll(turn, -1)))
    tips = np.flatnonzero(best)
    if len(tips) > 1:          # one tip per corner: a later one within a spacing is the same
        keep = np.concatenate([[True], np.diff(here[tips]) > spacing])
        tips = tips[keep]
    return tips, _units(incoming[tips] - outgoing[tips])


def _units(vectors: np.ndarray) -> np.ndarray:
    """Rows (k, d) scaled to unit length (zero rows stay zero)."""
    norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, norms, out=np.zeros_like(vectors), where=norms > 0)


def _level_bands(faces: np.ndarray, field: np.ndarray,
                 values: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Every (face, level) pair whose field range holds the level's value, level by level.

    Bucketing the faces once keeps each level's tracing to the faces it can cross, instead of
    a pass over the whole layer per level.  Returns face indices and levels (k,), each
    level's faces in mesh order.
    """
    a, b, c = (field[faces[:, k]] for k in range(3))   # not reductions over an axis of 3
    first = np.searchsorted(values, np.minimum(np.minimum(a, b), c) - 1e-9, side='left')
    last = np.searchsorted(values, np.maximum(np.maximum(a, b), c) + 1e-9, side='right')
    count = np.maximum(last - first, 0)
    face = np.repeat(np.arange(len(faces)), count)
    level = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count) + first[face]
    order = np.argsort(level, kind='stable')
    return face[order], level[order]


def _drop_satellites(loops: List[np.ndarray], spacing: float) -> List[np.ndarray]:
    """Drop loops shorter than a few beads when a longer loop shares their level.

    Such satellites are ripples of the heat-method distance in narrow corners (star tips); the
    bead of the ring around them already covers them.
    """
    lengths = [float(np.linalg.norm(np.diff(loop, axis=0, append=loop[:1]), axis=1).sum())
               for loop in loops]
    if len(loops) < 2 or max(lengths) < SATELLITE * spacing:
        return loops
    return [loop for loop, length in zip(loops, lengths) if length >= SATELLITE * spacing]


def boundary_distance(vertices: np.ndarray, faces: np.ndarray, spacing: float,
                      rim_edges: Optional[np.ndarray] = None) -> np.ndarray:
    """Geodesic distance (n,) mm from the mesh boundary, on the curved surface.

    The heat method gives the distance across the layer; within a few beads of the rim, where
    it is smoothed most, the straight distance to the densely sampled rim takes over (the two
    agree there to far below a bead), blended linearly so the field stays continuous.
    ``rim_edges`` (k, 2) are the boundary edges when the caller has them already.
    """
    rim_edges = boundary_edges(faces) if rim_edges is None else rim_edges
    if len(rim_edges) == 0:
        return np.zeros(len(vertices))
    heat = heat_solver(vertices, faces).compute_distance_multisource(
        np.unique(rim_edges).tolist())
    rim = sample_segments(vertices[rim_edges[:, 0]], vertices[rim_edges[:, 1]], 0.05 * spacing)
    near, far = NEAR_RIM * spacing, 2 * NEAR_RIM * spacing
    straight = np.minimum(cKDTree(rim).query(vertices, distance_upper_bound=far)[0], far)
    weight = np.clip((far - straight) / (far - near), 0.0, 1.0)
    return weight * straight + (1.0 - weight) * heat


def iso_loops(coords: np.ndarray, faces: np.ndarray, field: np.ndarray, value: float,
              vertices: Optional[np.ndarray] = None) -> List[np.ndarray]:
    """Trace the iso-lines field = value of a triangle mesh (marching triangles).

    coords : (n, d) float, where the lines are traced: a flat map (d = 2) or the curved mesh
        itself (d = 3, pass it as ``vertices`` too); field : (n,) per-vertex values.
    Segments are directed so that the region above ``value`` lies on their left (seen from the
    face normal of ``vertices`` (n, 3) when given, else in the flat map), then chained through
    the mesh edges they cross.  Returns polylines (k, d): closed loops do not repeat their first
    point; a line that ends on the mesh rim is open and keeps both ends.
    """
    return iso_levels(coords, faces, field, [value], vertices)[0]


def iso_levels(coords: np.ndarray, faces: np.ndarray, field: np.ndarray,
               values: Sequence[float], vertices: Optional[np.ndarray] = None
               ) -> List[List[np.ndarray]]:
    """Trace the iso-lines (``iso_loops``) of several ascending values in one pass.

    One vectorised pass over all (face, level) crossings and one chaining walk keep the
    per-level overhead out of layers with many rings.
    """
    face, level = _level_bands(faces, field, values)
    f = field[faces[face]] - np.asarray(values, dtype=float)[level][:, None]
    f = np.where(np.abs(f) < 1e-12, 1e-12, f)               # (k, 3) at the face corners
    above = f > 0
    same = [above[:, k] == above[:, NEXT_CORNER[k]] for k in range(3)]
    crossed = ~(same[0] & same[1])                          # some corner differs
    tri, f, level = faces[face[crossed]], f[crossed], level[crossed]
    uncrossed = np.where(same[0][crossed], 0, np.where(same[1][crossed], 1, 2))
    edges = CROSSED_EDGES[uncrossed]                        # the other two, in corner order
    p0, p1 = (_crossings(coords, tri, f, edges[:, i]) for i in (0, 1))
    k0, k1 = (level * len(coords) ** 2 + _edge_keys(tri, edges[:, i], len(coords))
              for i in (0, 1))
    if vertices is None or vertices is coords:
        flip = _right_of_gradient(coords, tri, f, p0, p1)
    else:
        flip = _right_of_gradient(vertices, tri, f, *(_crossings(vertices, tri, f, edges[:, i])
                                                      for i in (0, 1)))
    p0[flip], p1[flip] = p1[flip], p0[flip].copy()
    k0[flip], k1[flip] = k1[flip], k0[flip].copy()
    lines: List[List[np.ndarray]] = [[] for _ in values]
    for chain, closed in _chains(k0, k1):
        ends = p0[chain] if closed else np.vstack([p0[chain], p1[chain[-1:]]])
        lines[level[chain[0]]].append(ends)
    return lines


def _chains(k0: np.ndarray, k1: np.ndarray) -> List[Tuple[List[int], bool]]:
    """Chain segments (start edge k0, end edge k1) into lines, each with whether it is closed.

    Open lines (starting where no segment ends: on the rim) come first, then the loops, in
    segment order.
    """
    by_start = np.argsort(k0)
    at = np.minimum(np.searchsorted(k0, k1, sorter=by_start), len(k0) - 1)
    following = np.where(k0[by_start[at]] == k1, by_start[at], -1)
    heads = np.ones(len(k0), dtype=bool)
    heads[following[following >= 0]] = False
    following = following.tolist()
    used = [False] * len(k0)
    chains = []
    for start in np.concatenate([np.flatnonzero(heads), np.flatnonzero(~heads)]).tolist():
        if used[start]:
            continue
        chain, i = [], start
        while i >= 0 and not used[i]:
            used[i] = True
            chain.append(i)
            i = following[i]
        chains.append((chain, i >= 0))
    return chains


def _crossings(points: np.ndarray, tri: np.ndarray, f: np.ndarray,
               edge: np.ndarray) -> np.ndarray:
    """Points (k, d) where edge ``edge`` (k,) (corner i to i + 1) of each face has f = 0."""
    rows = np.arange(len(tri))
    after = NEXT_CORNER[edge]
    a, b = tri[rows, edge], tri[rows, after]
    t = f[rows, edge] / (f[rows, edge] - f[rows, after])
    return points[a] + t[:, None] * (points[b] - points[a])


def _edge_keys(tri: np.ndarray, edge: np.ndarray, count: int) -> np.ndarray:
    """Keys (k,) naming edge ``edge`` of each face whichever face it is seen from."""
    rows = np.arange(len(tri))
    a, b = tri[rows, edge], tri[rows, NEXT_CORNER[edge]]
    return np.minimum(a, b) * count + np.maximum(a, b)


def _right_of_gradient(points: np.ndarray, tri: np.ndarray, f: np.ndarray, q0: np.ndarray,
                       q1: np.ndarray) -> np.ndarray:
    """Flag where the segment q0 -> q1 (on ``points``) has the higher field on its right.

    ``f`` (k, 3) is the field less the level's value at the face corners.
    """
    direction = q1 - q0
    if points.shape[1] == 2:
        gradient = _face_gradients(points[tri], f)
        return direction[:, 0] * gradient[:, 1] - direction[:, 1] * gradient[:, 0] < 0
    first, second, third = (points[tri[:, k]] for k in range(3))
    normal = cross_rows(second - first, third - first)
    f0, f1, f2 = f[:, 0], f[:, 1], f[:, 2]                # the first highest, as argmax
    highest = np.where(f0 >= f1, np.where(f0 >= f2, 0, 2), np.where(f1 >= f2, 1, 2))
    high = points[tri[np.arange(len(tri)), highest]]
    return np.einsum('ij,ij->i', cross_rows(normal, direction), high - q0) < 0


def _face_gradients(corners: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Gradients (k, 2) of the linear interpolants of values (k, 3) over flat triangles."""
    edges = corners[:, 1:] - corners[:, :1]                 # (k, 2, 2)
    rhs = values[:, 1:] - values[:, :1]                     # (k, 2)
    det = edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0]
    det = np.where(np.abs(det) < 1e-18, 1e-18, det)
    gx = (rhs[:, 0] * edges[:, 1, 1] - rhs[:, 1] * edges[:, 0, 1]) / det
    gy = (edges[:, 0, 0] * rhs[:, 1] - edges[:, 1, 0] * rhs[:, 0]) / det
    return np.column_stack([gx, gy])
