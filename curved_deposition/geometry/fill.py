# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 4: fill a layer piece with contour-parallel rings and join them into one path.

Rings sit at (k + 1/2)·spacing from the piece's rim, made one of two ways (``ring_method``):

* ``geodesic`` (default): iso-lines of the geodesic distance from the rim computed on the curved
  layer itself (potpourri3d heat method; near the rim the straight rim distance), traced on the
  layer itself by marching triangles (``geodesic_rings``, ``iso_loops``), so their 3D spacing is
  the bead spacing and the walk below runs on 3D rings: no flattening, no map back;
* ``offset`` (the paper's): inward offsets of the flat outline with pyclipper (Clipper's integer
  offsetting, each ring from the previous one, cleaned so round joins do not pile up vertices).

Each ring is cut open at one nozzle width and linked to the adjacent inner ring at the point
nearest to where the previous ring stopped, as in the paper; rings nest as a tree, walked depth
first, so a ring with holes returns outward along its hole rings.
"""

from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np
import pyclipper
from scipy.spatial import cKDTree
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.ops import unary_union

from curved_deposition.config import TOL
from curved_deposition.geometry.flatten import heat_solver
from curved_deposition.geometry.meshtools import boundary_edges, resample_polyline
from curved_deposition.geometry.meshtools import sample_segments

SLIVER_WIDTH = 0.1  # offset results narrower than this fraction of the step are degenerate
CORE_BAND = 0.25   # a core wider than this × spacing beyond the last ring band gets one more ring
LEAF_GAP = 0.05    # the last ring of a chain closes to within this fraction of the spacing
SATELLITE = 3.0    # a loop shorter than this many spacings beside a longer one is a ripple
NEAR_RIM = 1.5     # within this many spacings of the rim the straight rim distance is used
HOP_SAMPLE = 0.05  # a long hop on a curved layer is checked at samples this × spacing apart


@dataclass(eq=False)
class Ring:
    """A closed offset ring: ``points`` (k, 2) mm, not repeating the first point."""

    points: np.ndarray
    depth: int
    hole: bool
    children: List['Ring']


@dataclass(frozen=True)
class LayerPath2D:
    """One layer's path in its flat domain.

    points : (n, 2) float, mm
    travel : (n,) bool, True where the move into point i does not deposit (a jump between
        islands or between rings that are not adjacent)
    ring : (n,) int, depth of the ring each point lies on (0 = outermost)
    """

    points: np.ndarray
    travel: np.ndarray
    ring: np.ndarray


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
    points = _from_clipper(path)
    perimeter = float(np.linalg.norm(points - np.roll(points, -1, axis=0), axis=1).sum())
    return 2.0 * abs(_signed_area(points)) / max(perimeter, 1e-12)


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


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def ring_tree(levels: List[List[np.ndarray]], up: Optional[np.ndarray] = None) -> List[Ring]:
    """Nest rings: each ring of level k+1 becomes a child of the level-k ring it lies next to.

    Rings are points (k, 2) in a flat domain or (k, 3) on a curved layer; a hole ring runs
    clockwise, in the plane or seen from ``up`` (the curved layer's mean normal).  The nearest
    ring of the level before is found with one k-d tree per level, not ring by ring.
    """
    roots: List[Ring] = []
    previous: List[Ring] = []
    for depth, level in enumerate(levels):
        current = [Ring(points=p, depth=depth, hole=_orientation(p, up) < 0, children=[])
                   for p in level]
        if previous:
            owner = np.concatenate([np.full(len(r.points), i) for i, r in enumerate(previous)])
            tree = cKDTree(np.concatenate([r.points for r in previous]))
            nearest = owner[tree.query(np.array([r.points[0] for r in current]))[1]]
        for i, ring in enumerate(current):
            (previous[nearest[i]].children if previous else roots).append(ring)
        previous = current
    return roots


def _orientation(points: np.ndarray, up: Optional[np.ndarray]) -> float:
    """Signed area of a closed ring: in the plane (2D), else its vector area along ``up``."""
    if points.shape[1] == 2:
        return _signed_area(points)
    return float(0.5 * np.cross(points, np.roll(points, -1, axis=0)).sum(axis=0) @ up)


def _nearest_ring(rings: List[Ring], point: np.ndarray) -> Ring:
    return min(rings, key=lambda r: np.min(np.linalg.norm(r.points - point, axis=1)))


def _closest_on_ring(points: np.ndarray, target: np.ndarray) -> Tuple[int, np.ndarray]:
    """Index of the segment start and the point on the closed ring nearest to ``target``."""
    a = points
    b = np.roll(points, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum('ij,ij->i', target - a, ab) / np.maximum(
        np.einsum('ij,ij->i', ab, ab), 1e-18), 0.0, 1.0)
    closest = a + t[:, None] * ab
    i = int(np.argmin(np.linalg.norm(closest - target, axis=1)))
    return i, closest[i]


def cut_ring(points: np.ndarray, start_near: np.ndarray, gap: float) -> np.ndarray:
    """Open a closed ring at the point nearest ``start_near``; leave a ``gap`` before closing.

    Returns the open polyline (k, 2) from the start point along the ring's orientation.
    """
    i, start = _closest_on_ring(points, start_near)
    order = np.concatenate([points[i + 1:], points[:i + 1]])
    line = np.concatenate([start[None], order, start[None]])
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    length = float(seg.sum())
    keep = length - min(gap, 0.25 * length)
    if keep >= length:
        return line
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    j = int(np.searchsorted(cum, keep, side='right'))
    t = (keep - cum[j - 1]) / max(seg[j - 1], 1e-18)
    end = line[j - 1] + t * (line[j] - line[j - 1])
    return np.concatenate([line[:j], end[None]])


def _walk(ring: Ring, position: np.ndarray, gap: float,
          out: List[Tuple[np.ndarray, int]]) -> np.ndarray:
    """Depth-first walk: this ring, its children nearest first, then back out."""
    line = cut_ring(ring.points, position, gap if ring.children else LEAF_GAP * gap)
    out.append((line, ring.depth))
    position = line[-1]
    children = list(ring.children)
    while children:
        child = _nearest_ring(children, position)
        children.remove(child)
        position = _walk(child, position, gap, out)
    return position


def _chain(ring: Ring) -> Optional[List[Ring]]:
    """Return the rings of a simple-chain subtree (no branching), root first, else None."""
    chain = [ring]
    while len(chain[-1].children) == 1:
        chain.append(chain[-1].children[0])
    return chain if not chain[-1].children else None


class _Roots:
    """The root rings still to walk, with one k-d tree over all their entry points.

    A root is entered on its own ring (walked outside-in) or, for a chain that starts at a hole,
    on the chain's innermost ring (walked innermost first: it leads back out to the hole, which
    keeps an outside-in walk of the outer rings continuous).
    """

    def __init__(self, roots: List[Ring]) -> None:
        """Index the entry points of every root once."""
        self.roots = list(roots)
        self.left = np.ones(len(roots), dtype=bool)
        points, owner, inward = [], [], []
        for i, root in enumerate(roots):
            entries = [(root, False)]
            chain = _chain(root) if root.hole else None
            if chain and len(chain) > 1:
                entries.append((chain[-1], True))
            for ring, reverse in entries:
                points.append(ring.points)
                owner.append(np.full(len(ring.points), i))
                inward.append(np.full(len(ring.points), reverse))
        if roots:
            self.owner, self.inward = np.concatenate(owner), np.concatenate(inward)
            self.tree = cKDTree(np.concatenate(points))

    def take(self, position: np.ndarray) -> Tuple[Ring, bool]:
        """Remove and return the root nearest ``position`` and whether to walk it inward first."""
        k = 1
        while True:
            k = min(4 * k, self.tree.n)
            index = np.asarray(self.tree.query(position, k=k)[1]).reshape(-1)
            alive = index[self.left[self.owner[index]]]
            if len(alive) or k == self.tree.n:
                break
        self.left[self.owner[alive[0]]] = False
        return self.roots[self.owner[alive[0]]], bool(self.inward[alive[0]])

    def __bool__(self) -> bool:
        """Tell whether roots are left to walk."""
        return bool(self.left.any())


def fill_polygons(polygons: Sequence[Polygon], spacing: float,
                  start_near: Optional[np.ndarray] = None) -> Optional[LayerPath2D]:
    """One continuous contour-parallel path of offset rings over the polygons, or None."""
    return fill_rings(offset_rings(polygons, spacing), polygons, spacing, start_near)


def fill_rings(levels: List[List[np.ndarray]], polygons: Optional[Sequence[Polygon]],
               spacing: float, start_near: Optional[np.ndarray] = None,
               surface: Optional['Surface'] = None) -> Optional[LayerPath2D]:
    """Cut and join rings into one path, or None if there are none.

    Rings are taken level by level, outer rings counter-clockwise, holes clockwise.

    The walk starts on the outer ring nearest ``start_near``.  A move between consecutive rings
    deposits when they are adjacent (at most ~1.5 spacing apart) or when it stays inside the
    region without crossing other rings; anything else (a jump between islands) is travel.
    Rings traced on a curved layer (points (k, 3)) come with that layer's ``surface`` instead
    of flat ``polygons``; the returned points are then 3D.
    """
    if not levels:
        return None
    roots = ring_tree(levels, None if surface is None else surface.up)
    outer_roots = [r for r in roots if not r.hole] or roots
    position = np.asarray(start_near if start_near is not None else outer_roots[0].points[0],
                          dtype=float)
    lines: List[Tuple[np.ndarray, int]] = []
    first = _nearest_ring(outer_roots, position)
    remaining = _Roots([r for r in roots if r is not first])
    position = _walk(first, position, spacing, lines)
    while remaining:
        root, reverse = remaining.take(position)
        if reverse:
            chain = _chain(root)[::-1]
            for i, ring in enumerate(chain):
                gap = spacing if i < len(chain) - 1 else LEAF_GAP * spacing
                lines.append((cut_ring(ring.points, position, gap), ring.depth))
                position = lines[-1][0][-1]
        else:
            position = _walk(root, position, spacing, lines)
    is_travel = (_flat_hops(polygons, lines, spacing) if surface is None
                 else _surface_hops(surface, lines, spacing))
    points, travel, depth = [], [], []
    for line, ring_depth in lines:
        flags = np.zeros(len(line), dtype=bool)
        if points:
            flags[0] = is_travel(points[-1][-1], line[0])
        points.append(line)
        travel.append(flags)
        depth.append(np.full(len(line), ring_depth))
    return LayerPath2D(points=np.concatenate(points), travel=np.concatenate(travel),
                       ring=np.concatenate(depth))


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
    for value in values:
        loops = _drop_satellites([loop for loop in iso_loops(uv, faces, distance, value, vertices)
                                  if len(loop) >= 3], spacing)
        if loops:
            levels.append(loops)
    return levels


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


def boundary_distance(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> np.ndarray:
    """Geodesic distance (n,) mm from the mesh boundary, on the curved surface.

    The heat method gives the distance across the layer; within a few beads of the rim, where
    it is smoothed most, the straight distance to the densely sampled rim takes over (the two
    agree there to far below a bead), blended linearly so the field stays continuous.
    """
    rim_edges = boundary_edges(faces)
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
    f = field - value
    f = np.where(np.abs(f) < 1e-12, 1e-12, f)
    above = f[faces] > 0
    tri = faces[above.any(axis=1) & ~above.all(axis=1)]
    if len(tri) == 0:
        return []
    a, b = tri, np.roll(tri, -1, axis=1)                    # the three edges of each face
    crosses = (f[a] > 0) != (f[b] > 0)                      # exactly two per face
    t = f[a] / np.where(crosses, f[a] - f[b], 1.0)
    points = coords[a] + t[..., None] * (coords[b] - coords[a])  # (k, 3, d)
    keys = np.minimum(a, b) * len(coords) + np.maximum(a, b)
    order = np.argsort(~crosses, axis=1, kind='stable')[:, :2]
    rows = np.arange(len(tri))[:, None]
    p0, p1 = points[rows, order[:, :1]][:, 0], points[rows, order[:, 1:]][:, 0]
    k0, k1 = keys[rows, order[:, :1]][:, 0], keys[rows, order[:, 1:]][:, 0]
    flip = _right_of_gradient(coords if vertices is None else vertices, tri, f, t, order, rows)
    p0[flip], p1[flip] = p1[flip], p0[flip].copy()
    k0[flip], k1[flip] = k1[flip], k0[flip].copy()
    following = dict(zip(k0.tolist(), range(len(k0))))
    used = np.zeros(len(k0), dtype=bool)
    heads = ~np.isin(k0, k1)                                # open lines start on the rim
    loops = []
    for start in np.concatenate([np.flatnonzero(heads), np.flatnonzero(~heads)]):
        if used[start]:
            continue
        loop, i = [], int(start)
        while i is not None and not used[i]:
            used[i] = True
            loop.append(i)
            i = following.get(int(k1[i]))
        loops.append(p0[loop] if i is not None else np.vstack([p0[loop], p1[loop[-1:]]]))
    return loops


def _right_of_gradient(points: np.ndarray, tri: np.ndarray, f: np.ndarray, t: np.ndarray,
                       order: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Flag where the segment (first crossing -> second) has the higher field on its right."""
    a, b = tri, np.roll(tri, -1, axis=1)
    crossing = points[a] + t[..., None] * (points[b] - points[a])
    q0, q1 = crossing[rows, order[:, :1]][:, 0], crossing[rows, order[:, 1:]][:, 0]
    direction = q1 - q0
    if points.shape[1] == 2:
        gradient = _face_gradients(points[tri], f[tri])
        return direction[:, 0] * gradient[:, 1] - direction[:, 1] * gradient[:, 0] < 0
    corners = points[tri]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    high = corners[np.arange(len(tri)), np.argmax(f[tri], axis=1)]
    return np.einsum('ij,ij->i', np.cross(normal, direction), high - q0) < 0


def _face_gradients(corners: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Gradients (k, 2) of the linear interpolants of values (k, 3) over flat triangles."""
    edges = corners[:, 1:] - corners[:, :1]                 # (k, 2, 2)
    rhs = values[:, 1:] - values[:, :1]                     # (k, 2)
    det = edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0]
    det = np.where(np.abs(det) < 1e-18, 1e-18, det)
    gx = (rhs[:, 0] * edges[:, 1, 1] - rhs[:, 1] * edges[:, 0, 1]) / det
    gy = (edges[:, 0, 0] * rhs[:, 1] - edges[:, 1, 0] * rhs[:, 0]) / det
    return np.column_stack([gx, gy])


def _flat_hops(polygons: Sequence[Polygon], lines: List[Tuple[np.ndarray, int]],
               spacing: float) -> Callable[[np.ndarray, np.ndarray], bool]:
    """Return the travel test of hops between flat rings: leaving the region or crossing rings."""
    region = unary_union(list(polygons)).buffer(1e-6)
    rings = MultiLineString([line for line, _ in lines if len(line) > 1])
    return lambda a, b: _is_travel(a, b, spacing, region, rings)


@dataclass(frozen=True)
class Surface:
    """The curved layer piece rings were traced on: vertex tree, unit normals (n, 3), mean up."""

    tree: cKDTree
    normals: np.ndarray
    up: np.ndarray


def _surface_hops(surface: Surface, lines: List[Tuple[np.ndarray, int]],
                  spacing: float) -> Callable[[np.ndarray, np.ndarray], bool]:
    """Return the travel test of hops between rings traced on a curved layer.

    As on a flat layer: a hop longer than adjacent beads deposits when it stays on the layer
    (samples HOP_SAMPLE spacings apart, each within a spacing of a layer vertex) and crosses no
    ring.  Crossing is judged in the layer's tangent plane at the hop's middle, against the ring
    segments near the hop (found with one k-d tree of segment middles, built on first use).
    """
    segments: List[Tuple[np.ndarray, np.ndarray, cKDTree, float]] = []

    def nearby_segments(middle: np.ndarray, radius: float) -> Tuple[np.ndarray, np.ndarray]:
        if not segments:
            a = np.concatenate([line[:-1] for line, _ in lines if len(line) > 1])
            b = np.concatenate([line[1:] for line, _ in lines if len(line) > 1])
            longest = float(np.linalg.norm(b - a, axis=1).max())
            segments.append((a, b, cKDTree(0.5 * (a + b)), longest))
        a, b, tree, longest = segments[0]
        index = np.asarray(tree.query_ball_point(middle, radius + longest), dtype=np.int64)
        return a[index], b[index]

    def is_travel(start: np.ndarray, end: np.ndarray) -> bool:
        length = float(np.linalg.norm(end - start))
        if length <= 1.5 * spacing:
            return False
        samples = resample_polyline(np.stack([start, end]), HOP_SAMPLE * spacing)
        if (surface.tree.query(samples)[0] > spacing).any():
            return True
        middle = 0.5 * (start + end)
        normal = surface.normals[surface.tree.query(middle)[1]]
        along = (end - start) / length
        side = np.cross(normal, along)
        a, b = nearby_segments(middle, 0.5 * length)
        ya, yb = (a - start) @ side, (b - start) @ side
        xa, xb = (a - start) @ along, (b - start) @ along
        straddle = ya * yb < 0
        x = xa[straddle] - ya[straddle] * (xb[straddle] - xa[straddle]) / (
            yb[straddle] - ya[straddle])
        return bool(((x > HOP_SAMPLE * spacing) & (x < length - HOP_SAMPLE * spacing)).any())
    return is_travel


def _is_travel(a: np.ndarray, b: np.ndarray, spacing: float, region, rings) -> bool:
    """Tell whether a hop is travel.

    A hop deposits if it is short, or stays in the region without crossing other rings.
    """
    if np.linalg.norm(b - a) <= 1.5 * spacing:
        return False
    hop = LineString([a, b])
    return not region.contains(hop) or hop.crosses(rings)
