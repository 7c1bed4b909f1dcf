# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 2: mixed curved/flat layers that fill the solid, in printable bottom-to-top order.

The part's upper surface U (faces whose normal points up) is propagated into the part in steps
of about the layer height.  Curved layer k is the surface at depth (k + 1/2)·t below U (t: the
deepest depth split evenly into slabs near h, ``stack_levels``), clipped to the solid and to
the half-space above the flat/curved split height z_f; below z_f, where the upper surface has
no curvature to follow, layers are flat sections.  Two ways to build the curved
surfaces:

* ``propagation`` -- the paper's Eq. 1: every vertex of U moves along d = pinv(N)·1 (N stacks the
  unit normals of its faces; boundary vertices get the extra row [0 0 -1] with right-hand side 0,
  so the rim stays at its height), which offsets every face plane by exactly the depth;
* ``level_set`` -- iso-surfaces of the Euclidean distance to U sampled on a grid (marching cubes).
  They never fold where Eq. 1 folds over itself (creases, tips, concave parts), which is why
  they are the default; ``layer_method`` chooses, there is no automatic switch between them.

Both give layers that are equidistant along their normal, which is what makes path length × spacing
× layer height equal the part volume.
"""

from dataclasses import dataclass, replace
import logging
import math
from typing import Any, Callable, List, Optional, Tuple

import igl
import numpy as np
from scipy.ndimage import binary_dilation
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
import shapely
from shapely.geometry import MultiPolygon, Polygon
from skimage.measure import marching_cubes
import trimesh

from curved_deposition.config import PlannerConfig, TOL
from curved_deposition.errors import PlanError
from curved_deposition.geometry.covered import Ceiling
from curved_deposition.geometry.graded import Skin, skin_for
from curved_deposition.geometry.meshtools import boundary_edges, face_components, triangle_areas

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
RAY_SHIFT = 1e-3 * np.sqrt([2.0, 3.0])  # parity rays beside the nodes (× step), off round values
VERTEX_SAMPLES = 4000  # part vertices tried, with random points, when locating the deepest point
SEED_SAMPLES = 150     # points per round refining the deepest point from a coarse grid's
COARSE = 4             # that coarse grid's step, in steps of the finest level-set grid
RING_STRETCH = 4.0 / 3.0  # rings widen at most this much (the thinnest slab of 2+ is 0.75 h)
RING_SQUEEZE = 0.9  # and narrow at most this much, to fit a narrow piece's rings to its slab
OFF_VERTEX = 1e-5   # mm: a section plane this near a vertex's height is cut this much higher
CLEAR_STEPS = 100   # at most this many such steps (1e-3 mm)
STEP_LEVEL = 1e-3   # mm: a horizontal face this level is a step that slab boundaries fall on


def in_turn(fn: Callable[[Any], Any], jobs: List[Any]) -> List[Any]:
    """Return [fn(job) for job in jobs]: work shared with no one."""
    return [fn(job) for job in jobs]


@dataclass(frozen=True)
class Share:
    """How the layers' work may be shared out between processes.

    ``run`` maps a module-level function over jobs, in ``width`` processes, the caller's
    included (the pipeline's ``parallel.Pool``).
    """

    run: Callable[[Callable[[Any], Any], List[Any]], List[Any]] = in_turn
    width: int = 1


ALONE = Share()


@dataclass(frozen=True)
class Layer:
    """One layer to fill, in print order.

    kind : 'flat' (a planar section, ``polygons`` in XY at height ``height_mm``) or 'curved'
        (a triangle mesh ``vertices`` (n, 3) mm, ``faces`` (m, 3), ``normals`` (n, 3) unit,
        pointing away from the material deposited before, at ``depth_mm`` below the upper
        surface).
    method : how a curved layer was built ('propagation' or 'level_set'); '' for flat layers.
    thickness_mm : the slab it fills, mm; None for the configured layer height.  A stack whose
        height is not a whole number of layer heights is split evenly instead of leaving a
        partial slab on top (``stack_levels``), and its rings widen to keep the bead's
        cross-section (``ring_spacing``).
    rim : the rim edges (k, 2) of a curved layer that is one manifold piece, when known
        (:mod:`decompose` finds them); None otherwise.
    """

    index: int
    kind: str
    height_mm: Optional[float] = None
    depth_mm: Optional[float] = None
    polygons: Tuple[Polygon, ...] = ()
    vertices: Optional[np.ndarray] = None
    faces: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None
    method: str = ''
    thickness_mm: Optional[float] = None
    rim: Optional[np.ndarray] = None

    def slab_mm(self, height: float) -> float:
        """Return the slab the layer fills, mm: its own thickness, else the layer height."""
        return height if self.thickness_mm is None else self.thickness_mm

    def ring_spacing(self, spacing: float, height: float) -> float:
        """Return the ring spacing that lays the spacing × height bead over the slab, mm.

        A thinner slab gets wider rings (the bead spreads), a thicker one narrower; at most
        RING_STRETCH × spacing, so a slab thinner than height / RING_STRETCH is over-filled.
        """
        return spacing * min(height / self.slab_mm(height), RING_STRETCH)

    @property
    def area_mm2(self) -> float:
        """Area of the layer surface, mm²."""
        if self.kind == 'flat':
            return float(sum(p.area for p in self.polygons))
        return float(triangle_areas(self.vertices, self.faces).sum())


@dataclass(frozen=True)
class Column:
    """Where one upward region's curved layers go: the region and the XY footprint under it.

    faces : (m,) bool mask of the region's faces in the part mesh
    footprint : the region's XY shadow; its curved layers are clipped to the prism over it
    ceiling : for a region that something of the part lies above (:mod:`covered`), the region
        seen from below; its curved layers are a skin under it
    """

    faces: np.ndarray
    footprint: Polygon
    ceiling: Optional[Ceiling] = None

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Tell which points (k, 2 or 3) lie inside the footprint, seen from above: (k,) bool.

        The footprint is prepared (indexed) on first use: a column's layers ask for every
        vertex, and the footprint of a fine part has thousands of corners.
        """
        shapely.prepare(self.footprint)
        return shapely.contains_xy(self.footprint, points[:, 0], points[:, 1])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Return how far points (k, 2 or 3) lie from the footprint's edge in XY: (k,) mm."""
        return shapely.distance(self.footprint.boundary, shapely.points(points[:, :2]))

    def holds(self, points: np.ndarray) -> np.ndarray:
        """Tell which points (k, 3) lie in the column: in the footprint, under any ceiling."""
        inside = self.inside(points)
        if self.ceiling is not None:
            inside[inside] = self.ceiling.headroom(points[inside]) > 0
        return inside

    def box(self, mesh: trimesh.Trimesh, z_f: float) -> np.ndarray:
        """Bounds (2, 3) of the column: the footprint's box from z_f to the part's top.

        A covered column's box ends at its ceiling's top.
        """
        x0, y0, x1, y1 = self.footprint.bounds
        top = mesh.bounds[1, 2] if self.ceiling is None else self.ceiling.top
        return np.array([[x0, y0, max(z_f, mesh.bounds[0, 2])], [x1, y1, top]])


def upper_surface(mesh: trimesh.Trimesh, config: PlannerConfig) -> np.ndarray:
    """Return the (m,) bool mask of upward-facing faces above the area tolerance."""
    return (mesh.face_normals[:, 2] > config.upward_normal_z) & \
        (mesh.area_faces > config.area_tolerance_mm2)


def split_height(mesh: trimesh.Trimesh, up: np.ndarray, config: PlannerConfig) -> float:
    """Height z_f below which layers are flat: the lowest point of the top cap.

    The top cap is the connected patch of the upper surface that holds the part's highest
    point; below its lowest curved face the part has nothing for curved layers to follow
    (ledges lower down print flat).  Rounded up to whole layers above the bed: rounded down,
    the curved layers curled round the cap's rim into the band below it and left wedges
    unfilled along the side under it (the icosahedron's lower faces: 98.9 % coverage).
    """
    z0, z1 = mesh.bounds[:, 2]
    curved = up & (mesh.face_normals[:, 2] < config.horizontal_normal_z)
    if config.layer_method == 'flat' or not curved.any():
        return float(z1)
    cap = top_cap(mesh, up)
    cap_curved = curved & cap
    if not cap_curved.any():
        return float(z1)
    z_low = mesh.vertices[mesh.faces[cap_curved]][:, :, 2].min()
    return float(min(z0 + math.ceil((z_low - z0) / config.layer_height_mm - 1e-6)
                     * config.layer_height_mm, z1))


def top_cap(mesh: trimesh.Trimesh, up: np.ndarray) -> np.ndarray:
    """Mask (m,) of the connected upper-surface patch that contains the highest face."""
    index, labels = face_components(mesh, up)
    highest = np.argmax(mesh.vertices[mesh.faces[index]][:, :, 2].max(axis=1))
    mask = np.zeros(len(mesh.faces), dtype=bool)
    mask[index[labels == labels[highest]]] = True
    return mask


def flat_layers(mesh: trimesh.Trimesh, z_top: float, config: PlannerConfig,
                cuts: Tuple[float, ...] = ()) -> List[Layer]:
    """Planar sections mid-slab above the bed up to ``z_top``, all cut in one pass.

    Slab boundaries fall on the part's steps and on ``cuts`` (``slab_levels``), and between
    them the slabs split the height evenly: a box 3 mm tall gets eight of 0.375 mm, not seven
    of 0.4 mm and a bare top 0.2 mm.
    """
    z0 = mesh.bounds[0, 2]
    heights, thickness = slab_levels(z0, z_top, config.layer_height_mm, cuts,
                                     step_heights(mesh, config))
    layers = []
    for height, slab, polygons in zip(heights, thickness, plane_sections(mesh, heights)):
        if polygons:
            layers.append(Layer(index=len(layers), kind='flat', height_mm=float(height),
                                polygons=polygons, thickness_mm=float(slab)))
    return layers


def step_heights(mesh: trimesh.Trimesh, config: PlannerConfig) -> np.ndarray:
    """Heights (k,) mm of the part's horizontal upward faces: steps, ledges and flat tops.

    A face counts when it is level (its corners within STEP_LEVEL mm) and faces up; a height
    counts when such faces there cover at least one bead square.
    """
    corners = mesh.vertices[mesh.faces][:, :, 2]
    level = upper_surface(mesh, config) & (mesh.face_normals[:, 2] >= config.horizontal_normal_z)
    level &= np.ptp(corners, axis=1) <= STEP_LEVEL
    if not level.any():
        return np.zeros(0)
    heights, group = np.unique(np.round(corners[level, 0] / STEP_LEVEL), return_inverse=True)
    area = np.bincount(group.ravel(), weights=mesh.area_faces[level])
    return heights[area >= config.path_spacing_mm ** 2] * STEP_LEVEL


def slab_levels(z0: float, z_top: float, h: float, cuts: Tuple[float, ...] = (),
                steps: np.ndarray = np.zeros(0)) -> Tuple[np.ndarray, np.ndarray]:
    """Mid-slab heights (k,) mm from z0 to z_top and each slab's thickness (k,) mm.

    Slab boundaries fall on every one of ``cuts`` and on those ``steps`` at least h / 2 from
    the boundaries taken before them; between boundaries the height splits evenly
    (``stack_levels``), so a step lands where it is instead of inside a slab.  A slab under
    h / RING_STRETCH thick over-fills (its rings widen no more), but less than a slab that
    straddles the step: a 0.23 mm flange under a 20 mm disc's step gave 1.042 x its volume
    straddled, 1.027 x on a slab of its own.
    """
    bounds = [z0, z_top] + [float(z) for z in cuts if z0 < z < z_top]
    for z in np.sort(steps):
        if z0 < z < z_top and min(abs(z - b) for b in bounds) >= h / 2.0:
            bounds.append(float(z))
    bounds = np.unique(bounds)
    heights, thickness = [np.zeros(0)], [np.zeros(0)]
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        levels, slab = stack_levels(hi - lo, h)
        heights.append(lo + levels)
        thickness.append(np.full(len(levels), slab))
    return np.concatenate(heights), np.concatenate(thickness)


def stack_levels(total: float, h: float) -> Tuple[np.ndarray, float]:
    """Mid-slab levels of a stack ``total`` mm thick split into whole slabs near ``h``.

    The slab count is total / h rounded (at least one), so the stack's top is filled, not
    left as a partial slab, and a stack of two slabs or more has them within h / 4 of ``h``.
    Returns the levels (k,) mm from the stack's base and the slab thickness, mm.
    """
    if total <= 1e-9:
        return np.zeros(0), h
    count = max(int(round(total / h)), 1)
    thickness = total / count
    return (np.arange(count) + 0.5) * thickness, thickness


def plane_sections(mesh: trimesh.Trimesh, heights: np.ndarray) -> List[Tuple[Polygon, ...]]:
    """Cross-sections of the solid at ``heights`` (mm) as XY polygons, cut in one pass.

    A plane through a vertex touches the outline at a point or runs along a flat face, where
    trimesh's section can drop a loop (the Staunton pawn as filed, at z = 23.0 mm: one
    polygon of 42.7 mm² where a hair above gives two of 77.5 mm²), so such a plane is cut
    OFF_VERTEX above it (``clear_of_vertices``; 1e-6 mm above a pinch of the 10 mm ribbed
    dome a loop was still lost, 3e-6 mm above it not).
    """
    cuts = mesh.section_multiplane(
        plane_origin=[0.0, 0.0, 0.0], plane_normal=[0.0, 0.0, 1.0],
        heights=list(clear_of_vertices(np.asarray(heights, dtype=float), mesh.vertices[:, 2])))
    return [section_polygons(cut) for cut in cuts]


def clear_of_vertices(levels: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Return plane heights moved up OFF_VERTEX at a time until none is that near a vertex z.

    At most CLEAR_STEPS steps: a mesh whose vertex heights are denser than that leaves the
    plane where it got to.
    """
    z, levels = np.sort(z), levels.copy()
    for _ in range(CLEAR_STEPS):
        i = np.clip(np.searchsorted(z, levels), 1, len(z) - 1)
        near = np.minimum(np.abs(z[i] - levels), np.abs(z[i - 1] - levels)) < OFF_VERTEX
        if not near.any():
            break
        levels[near] += OFF_VERTEX
    return levels


def section_polygons(section: Optional[trimesh.path.Path2D]) -> Tuple[Polygon, ...]:
    """Return a planar cross-section (XY, from ``section_multiplane``) as polygons with holes."""
    if section is None:
        return ()
    polys = []
    for poly in section.polygons_full:
        fixed = poly.buffer(0)
        parts = fixed.geoms if isinstance(fixed, MultiPolygon) else [fixed]
        polys.extend(p for p in parts if p.area > 0)
    return tuple(polys)


def eq1_directions(vertices: np.ndarray, faces: np.ndarray, rim_row: bool = True) -> np.ndarray:
    """Per-vertex propagation directions d = pinv(N)·1 (Eq. 1), batched over vertices.

    N stacks the unit normals of the faces around a vertex, so n_f·d = 1 offsets every adjacent
    face plane by one unit.  Boundary vertices get the extra row [0 0 -1] with right-hand side 0,
    which keeps the rim at its height (d_z = 0) as in the paper.
    """
    vertices = np.asarray(vertices, dtype=float)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    normals = mesh.face_normals
    n = len(vertices)
    vf = [[] for _ in range(n)]
    for f, tri in enumerate(faces):
        for v in tri:
            vf[v].append(f)
    valence = max(len(x) for x in vf) + 1
    stack = np.zeros((n, valence, 3))
    rhs = np.zeros((n, valence))
    for v, adj in enumerate(vf):
        stack[v, :len(adj)] = normals[adj]
        rhs[v, :len(adj)] = 1.0
    if rim_row:
        rim = np.unique(boundary_edges(faces))
        stack[rim, -1] = [0.0, 0.0, -1.0]
    return np.einsum('nij,nj->ni', np.linalg.pinv(stack), rhs)


def clip_mesh(vertices: np.ndarray, faces: np.ndarray,
              field: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Keep the part of a triangle mesh where the per-vertex scalar ``field`` >= 0.

    Cut faces are clipped along the linearly interpolated zero set (marching triangles); values
    within a small fraction of the field's scale snap to zero so no sliver triangles appear.
    Returns (vertices, faces) with unused vertices removed.
    """
    field = np.asarray(field, dtype=float).copy()
    if len(faces) == 0:
        return np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
    edge = np.linalg.norm(vertices[faces[:, 1]] - vertices[faces[:, 0]], axis=1).mean()
    field[np.abs(field) < TOL.snap_fraction * edge] = 0.0
    inside = field >= 0
    corner = [inside[faces[:, k]] for k in range(3)]   # not reductions over an axis of 3
    every = corner[0] & corner[1] & corner[2]
    keep = faces[every]
    cut = faces[(corner[0] | corner[1] | corner[2]) & ~every]
    points, slots = _cut_points(np.asarray(vertices, dtype=float), field, cut)
    all_v = np.concatenate([np.asarray(vertices, dtype=float), points])
    all_f = np.concatenate([keep, _cut_fans(np.where(inside[cut], cut, -1), slots, len(vertices))])
    all_f = all_f.astype(np.int64)
    all_f = all_f[(all_f[:, 0] != all_f[:, 1]) & (all_f[:, 1] != all_f[:, 2])
                  & (all_f[:, 0] != all_f[:, 2])]
    used = np.zeros(len(all_v), dtype=bool)
    used[all_f] = True
    return all_v[used], (np.cumsum(used) - 1)[all_f]   # re-indexed without a sort


def _cut_points(vertices: np.ndarray, field: np.ndarray,
                cut: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Points where the cut faces' edges cross the field's zero set, each edge's once.

    Returns the points (p, k), numbered in the order the faces' edges (a, b), (b, c), (c, a)
    first meet them and interpolated from that first meeting's end, and per cut face and
    edge the point's number, or -1 where the edge does not cross.
    """
    a, b = cut, np.roll(cut, -1, axis=1)
    fa, fb = field[a], field[b]
    crossing = ((fa > 0) & (fb < 0)) | ((fb > 0) & (fa < 0))
    keys = np.minimum(a, b) * len(vertices) + np.maximum(a, b)
    _, first, number = np.unique(keys[crossing], return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    start, end = a[crossing][first[order]], b[crossing][first[order]]
    t = (field[start] / (field[start] - field[end]))[:, None]
    slots = np.full(cut.shape, -1, dtype=np.int64)
    slots[crossing] = rank[number.ravel()]
    return vertices[start] + t * (vertices[end] - vertices[start]), slots


def _cut_fans(corners: np.ndarray, slots: np.ndarray, offset: int) -> np.ndarray:
    """Fan-triangulate each cut face's kept polygon: its kept corners and crossing points.

    corners : (m, 3) kept corner or -1, slots : (m, 3) crossing point number or -1 (edge i
    runs from corner i to the next); points are numbered from ``offset``.  A polygon of k
    items gives k - 2 faces, in the order the faces and fans come.
    """
    items = np.stack([corners, np.where(slots >= 0, slots + offset, -1)], axis=2).reshape(-1, 6)
    valid = items >= 0
    order = np.argsort(~valid, axis=1, kind='stable')
    poly = np.take_along_axis(items, order, axis=1)[:, :4]
    count = valid.sum(axis=1)
    fans = np.stack([np.stack([poly[:, 0], poly[:, i], poly[:, i + 1]], axis=1)
                     for i in (1, 2)], axis=1)
    return fans[np.stack([count >= 3, count >= 4], axis=1)].reshape(-1, 3)


def split_pinched_vertices(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                           rim: Optional[np.ndarray] = None
                           ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Give each fan of faces around a pinched (non-manifold) vertex its own copy of it.

    Clipped iso-surfaces can touch themselves at single vertices; flattening needs a manifold.
    Returns the vertices, faces and normals, and the rim edges (k, 2) of the result, which the
    test needs anyway and the ring distance starts from; ``rim`` is the input's rim
    (``boundary_edges``) when the caller has it.
    """
    rim = boundary_edges(faces) if rim is None else rim
    pinched = np.flatnonzero(np.bincount(rim.ravel(), minlength=len(vertices)) > 2)
    if len(pinched) == 0:
        return vertices, faces, normals, rim
    faces = faces.copy()
    extra_v, extra_n = [], []
    for v in pinched:
        around = np.flatnonzero((faces == v).any(axis=1))
        fans = _fans(faces[around], v)
        for fan in fans[1:]:
            index = len(vertices) + len(extra_v)
            extra_v.append(vertices[v])
            extra_n.append(normals[v])
            rows = around[fan]
            faces[rows] = np.where(faces[rows] == v, index, faces[rows])
    return (np.concatenate([vertices, np.asarray(extra_v)]), faces,
            np.concatenate([normals, np.asarray(extra_n)]), boundary_edges(faces))


def _fans(around: np.ndarray, v: int) -> List[np.ndarray]:
    """Group faces around vertex v into fans connected through edges that contain v."""
    others = np.sort(np.where(around == v, -1, around), axis=1)[:, 1:]   # the two other corners
    rows = np.repeat(np.arange(len(around)), 2)
    _, edge = np.unique(others.ravel(), return_inverse=True)               # edge (v, other)
    link = coo_matrix((np.ones(len(rows)), (rows, edge.ravel())))
    count, label = connected_components(link @ link.T, directed=False)
    return [np.flatnonzero(label == k) for k in range(count)]


class SurfaceDistance:
    """Unsigned Euclidean distance from points to a triangle surface, mm.

    Its AABB tree is built once for all queries: the upper surface is asked six times per part
    and the part's surface once per layer (``igl.signed_distance`` built a tree per call);
    likewise the winding-number hierarchy of ``inside``, on first use.
    """

    def __init__(self, surface: trimesh.Trimesh) -> None:
        """Build the tree over the surface's triangles."""
        self.vertices = np.ascontiguousarray(surface.vertices, dtype=float)
        self.faces = np.ascontiguousarray(surface.faces, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.vertices, self.faces)
        self.winding: Optional[igl.FastWindingNumberBVH] = None

    def __reduce__(self) -> tuple:
        """Pickle the surface alone: the trees are built again where it is unpickled."""
        return SurfaceDistance, (trimesh.Trimesh(self.vertices, self.faces, process=False),)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Inside test (k,) bool by the fast generalised winding number (robust to defects)."""
        if self.winding is None:
            self.winding = igl.FastWindingNumberBVH()
            self.winding.init(self.vertices, self.faces)
        return self.winding.winding_number(np.ascontiguousarray(points, dtype=float)) > 0.5

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Distances (k,) of points (k, 3) to the surface, mm."""
        if len(points) == 0:
            return np.zeros(0)
        squared = self.tree.squared_distance(self.vertices, self.faces,
                                             np.ascontiguousarray(points, dtype=float))[0]
        return np.sqrt(squared)


def _clip_to_region(to_part: SurfaceDistance, vertices: np.ndarray, faces: np.ndarray,
                    z_f: float, config: PlannerConfig,
                    grid: Optional['DistanceGrid'] = None,
                    column: Optional[Column] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Clip a layer surface to the solid, to z > z_f and to the column; drop tiny faces."""
    vertices, faces = clip_mesh(vertices, faces, vertices[:, 2] - z_f)
    if len(faces) and column is not None:
        vertices, faces = clip_mesh(vertices, faces, signed_field(
            column.inside(vertices), faces, vertices, column.distance))
    if len(faces) and column is not None and column.ceiling is not None:
        vertices, faces = clip_mesh(vertices, faces, column.ceiling.headroom(vertices))
    if len(faces) == 0:
        return vertices, faces
    vertices, faces = clip_mesh(vertices, faces,
                                _inside_field(to_part, vertices, faces, grid))
    if len(faces) == 0:
        return vertices, faces
    return vertices, faces[triangle_areas(vertices, faces) > config.area_tolerance_mm2]


def _inside_field(to_part: SurfaceDistance, vertices: np.ndarray, faces: np.ndarray,
                  grid: Optional['DistanceGrid'] = None) -> np.ndarray:
    """Return a field that is positive inside the solid (``signed_field``).

    The sign is the winding number's (read off the grid where one is given), the distance the
    part surface's.
    """
    inside = to_part.inside(vertices) if grid is None else grid.contains(to_part, vertices)
    return signed_field(inside, faces, vertices, to_part)


def signed_field(inside: np.ndarray, faces: np.ndarray, vertices: np.ndarray,
                 distance: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Return a field (n,) positive at the vertices ``inside``, to clip a mesh along its zero.

    The sign, times the exact ``distance`` to the boundary at the vertices of faces that cross
    it (where the clip interpolates the field); the sign alone elsewhere, so that the distance
    is asked for a few vertices only.
    """
    field = np.where(inside, 1.0, -1.0)
    crossing = inside[faces].any(axis=1) & ~inside[faces].all(axis=1)
    near = np.unique(faces[crossing])
    field[near] *= distance(vertices[near])
    return field


def _phi_max(mesh: trimesh.Trimesh, to_upper: SurfaceDistance, z_f: float,
             inside: Callable[[np.ndarray], np.ndarray], column: Optional[Column] = None,
             seed: Optional[Tuple[np.ndarray, float]] = None) -> float:
    """Largest depth below the upper surface inside the solid (and column) above z_f, mm.

    Without a ``seed``, random samples of the region locate the deepest point; a seed (a point
    and a box half-size, from ``_grid_phi_max``) starts the search there instead.  Rounds of
    resampling in ever smaller boxes around the best point refine it.  ``inside`` tests points
    (k, 3) -> (k,) bool (the winding number, or a grid's ``contains``).
    """
    rng = np.random.default_rng(0)
    if seed is None:
        lo, hi = _box(mesh, z_f, column)
        above = mesh.vertices[mesh.vertices[:, 2] >= z_f]
        candidates = np.concatenate([rng.uniform(lo, hi, size=(8000, 3)),
                                     above[rng.permutation(len(above))[:VERTEX_SAMPLES]]])
        radius, shrink, count = float(np.linalg.norm(hi - lo)), 0.1, 2000
        best = None
    else:
        best, radius, shrink, count = seed[0], seed[1], 0.25, SEED_SAMPLES
        candidates = best + rng.uniform(-radius, radius, size=(count, 3))
    for _ in range(4):
        keep = (candidates[:, 2] >= z_f) & inside(candidates)
        if column is not None:
            keep &= column.holds(candidates)
        pts = candidates[keep]
        if best is not None:
            pts = np.concatenate([pts, best[None]])
        if len(pts) == 0:
            return 0.0
        depth = to_upper(pts)
        best = pts[np.argmax(depth)]
        radius *= shrink
        candidates = best + rng.uniform(-radius, radius, size=(count, 3))
    return float(depth.max())


def _grid_phi_max(mesh: trimesh.Trimesh, to_upper: SurfaceDistance, to_part: SurfaceDistance,
                  z_f: float, config: PlannerConfig) -> float:
    """``_phi_max`` started from the deepest node of a coarse distance grid.

    Deep points are the slowest distance queries (milliseconds each near the centre of a
    sphere's cap), so the grid, COARSE times the finest level-set step, replaces the random
    search's 12,000 samples; its own inside test replaces four winding-number trees.  For the
    whole part only: a column's deepest point can lie on its footprint's edge, where this found
    0.026 mm less than the random search on the 200 mm bar, so columns keep that search.
    """
    box = _box(mesh, z_f, None)
    step = COARSE * _grid_step(box[1] - box[0], config.grid_cells_max, config.layer_height_mm)
    grid = _sampled_grid(mesh, to_upper, box, step, rings=0)
    nodes = np.argwhere(grid.inside)
    points = grid.origin + step * nodes
    keep = points[:, 2] >= z_f
    if not keep.any():
        return _phi_max(mesh, to_upper, z_f, to_part.inside)
    deepest = points[keep][int(np.argmax(grid.values[tuple(nodes[keep].T)]))]
    return _phi_max(mesh, to_upper, z_f, lambda candidates: grid.contains(to_part, candidates),
                    None, (deepest, step))


def propagated_surface(upper: trimesh.Trimesh, directions: np.ndarray,
                       depth: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move the upper surface ``depth`` into the part along Eq. 1 directions.

    Returns (vertices, faces, folded) where ``folded`` (m,) marks faces whose normal flipped, i.e.
    where the offset folded over itself.
    """
    moved = upper.vertices - depth * directions
    tri = moved[upper.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    folded = np.einsum('ij,ij->i', normals, upper.face_normals) <= 0
    return moved, upper.faces, folded


def level_set_surface(grid: 'DistanceGrid', depth: float) -> Tuple[np.ndarray, np.ndarray]:
    """Mesh the iso-surface at ``depth`` of the distance to the upper surface (marching cubes)."""
    values = grid.values
    if not (values.min() < depth < values.max()):
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    verts, faces, _, _ = marching_cubes(values, level=depth, spacing=(grid.step,) * 3,
                                        allow_degenerate=False, mask=grid.cells)
    return verts + grid.origin, faces.astype(np.int64)


@dataclass(frozen=True)
class DistanceGrid:
    """Distance to the upper surface sampled on a regular grid (values[i, j, k], mm).

    inside : bool grid, nodes inside the solid; cells : bool grid, the cells (by their last
    corner, as marching cubes reads its mask) that it visits: the solid's nodes dilated by
    one.  Values are exact on the nodes of those cells and capped elsewhere, where they are
    never read.
    """

    origin: np.ndarray
    step: float
    values: np.ndarray
    inside: np.ndarray
    cells: np.ndarray

    def contains(self, part: SurfaceDistance, points: np.ndarray) -> np.ndarray:
        """Inside test (k,) bool: the grid's where all 8 corners of a point's cell agree.

        Only points in cells that straddle the part's surface get the winding-number test.
        """
        corner = np.clip(np.floor((points - self.origin) / self.step).astype(int), 0,
                         np.array(self.inside.shape) - 2)
        votes = np.zeros(len(points), dtype=int)
        for offset in np.ndindex(2, 2, 2):
            index = corner + offset
            votes += self.inside[index[:, 0], index[:, 1], index[:, 2]]
        inside = votes == 8
        mixed = (votes > 0) & (votes < 8)
        if mixed.any():
            inside[mixed] = part.inside(points[mixed])
        return inside

    def slope(self, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Sign of the field's change along ``directions`` at ``points``.

        Taken by central differences of the nearest grid cell; used to orient iso-surfaces.
        """
        index = np.clip(np.round((points - self.origin) / self.step).astype(int), 1,
                        np.array(self.values.shape) - 2)
        gradient = _gradient_at(self.values, index)
        return np.sign(np.einsum('ij,ij->i', gradient, directions))


def _gradient_at(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Central-difference gradient (k, 3) of a 3D array at integer indices (k, 3)."""
    columns = []
    for axis in range(3):
        step = np.zeros(3, dtype=int)
        step[axis] = 1
        ahead, behind = index + step, index - step
        columns.append(values[ahead[:, 0], ahead[:, 1], ahead[:, 2]]
                       - values[behind[:, 0], behind[:, 1], behind[:, 2]])
    return np.stack(columns, axis=1)


def _box(mesh: trimesh.Trimesh, z_f: float, column: Optional[Column]) -> np.ndarray:
    """Bounds (2, 3) of where curved layers go: the part above z_f, or the column."""
    if column is not None:
        return column.box(mesh, z_f)
    box = mesh.bounds.copy()
    box[0, 2] = max(box[0, 2], z_f)
    return box


def distance_grid(mesh: trimesh.Trimesh, to_upper: SurfaceDistance, z_f: float, phi_max: float,
                  config: PlannerConfig, column: Optional[Column] = None,
                  reach: Optional[float] = None) -> DistanceGrid:
    """Sample the distance to the upper surface over the region above z_f, bounded in size.

    The step is at most one slab (``stack_levels``): the distance is unsigned, so an iso-level
    nearer the upper surface than half a step tears where the field's V is under-sampled.
    Distances are sampled up to ``reach`` (default ``phi_max``).
    """
    lo, hi = _box(mesh, z_f, column)
    extent = hi - lo
    levels, slab = stack_levels(phi_max, config.layer_height_mm)
    step = _grid_step(extent, config.grid_cells_max, slab)
    reach = phi_max if reach is None else reach
    grid = _sampled_grid(mesh, to_upper, (lo, hi), step, cap=reach + 2 * step)
    _nudge_off_levels(grid.values, levels, step)
    return grid


def graded_grid(grid: DistanceGrid, skin: Skin,
                levels: np.ndarray) -> Tuple[DistanceGrid, np.ndarray]:
    """Return the grid of the graded field (``graded``) and phi at z_f per vertical line."""
    floor = skin.floor(grid.values, grid.origin, grid.step)
    values = _nudge_off_levels(skin.remap(grid.values, floor), levels, grid.step)
    return replace(grid, values=values), floor


def _grid_step(extent: np.ndarray, cells_max: int, slab: float) -> float:
    """Grid step, mm, for about ``cells_max`` cells over a box ``extent`` (3,), in slab/4..slab."""
    return float(np.clip((float(np.prod(extent + 1e-9)) / cells_max) ** (1.0 / 3.0),
                         slab / 4.0, slab))


def _sampled_grid(mesh: trimesh.Trimesh, to_upper: SurfaceDistance, box: Tuple[np.ndarray, ...],
                  step: float, cap: float = math.inf, rings: int = 2) -> DistanceGrid:
    """Sample the distance to the upper surface, capped at ``cap``, every ``step`` over box.

    The grid starts two steps under the box's floor (z_f).  With ``rings`` = 2 the nodes of
    the cells marching cubes visits and one ring around them are queried, but not the bottom
    plane: the cells between it and the next hold surface wholly under z_f, which the clip
    removes, and those nodes are among the deepest, slowest queries (a tenth of the sphere's
    query time).  With ``rings`` = 0 only the solid's nodes from the floor up are.  The rest
    hold the largest value plus two steps.
    """
    lo, hi = box
    extent = hi - lo
    lo = lo - 2 * step
    shape = np.ceil((extent + 4 * step) / step).astype(int) + 1
    axes = [lo[i] + step * np.arange(shape[i]) for i in range(3)]
    inside = inside_nodes(mesh, axes)
    cube = np.ones((3, 3, 3), dtype=bool)
    cells = binary_dilation(inside, cube)
    cells[:, :, :2] = False  # marching cubes reads a cell's mask at its last corner
    read = np.argwhere(binary_dilation(cells, cube) if rings else inside & cells)
    distance = np.minimum(to_upper(lo + step * read), cap)
    values = np.full(shape, cap if math.isfinite(cap) else distance.max(initial=0.0) + 2 * step)
    values[tuple(read.T)] = distance
    return DistanceGrid(origin=lo, step=step, values=values, inside=inside, cells=cells)


def inside_nodes(mesh: trimesh.Trimesh, axes: List[np.ndarray]) -> np.ndarray:
    """Inside test of every node of a regular grid at once, by ray parity along z.

    axes : three (k_i,) float arrays, mm, the grid's node coordinates.  Each triangle is crossed
    by the vertical lines through the grid columns under its xy footprint; a node is inside when
    an odd number of crossings lie below it (a closed surface, nested shells as cavities).  The
    lines run RAY_SHIFT steps beside the nodes, off round coordinates, so none meets an edge
    exactly.
    Returns a bool array of shape (k_x, k_y, k_z).
    """
    x, y, z = axes
    step = x[1] - x[0]
    x, y = x + RAY_SHIFT[0] * step, y + RAY_SHIFT[1] * step
    tri = mesh.vertices[mesh.faces]
    first = np.maximum(np.ceil((tri[:, :, :2].min(axis=1) - [x[0], y[0]]) / step), 0)
    last = np.minimum(np.floor((tri[:, :, :2].max(axis=1) - [x[0], y[0]]) / step),
                      [len(x) - 1, len(y) - 1])          # a grid may cover part of the mesh
    first, last = first.astype(int), last.astype(int)
    count = np.maximum(last - first + 1, 0)
    per_face = count[:, 0] * count[:, 1]                     # grid columns under each face
    face = np.repeat(np.arange(len(tri)), per_face)
    k = np.arange(len(face)) - np.repeat(np.cumsum(per_face) - per_face, per_face)
    i = first[face, 0] + k // count[face, 1]
    j = first[face, 1] + k % count[face, 1]
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    px, py = x[i] - a[:, 0], y[j] - a[:, 1]
    ux, uy, vx, vy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1], c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    det = ux * vy - uy * vx
    safe = np.where(det == 0, 1.0, det)
    s, t = (px * vy - py * vx) / safe, (ux * py - uy * px) / safe
    hit = (det != 0) & (s >= 0) & (t >= 0) & (s + t <= 1)
    height = (a[:, 2] + s * (b[:, 2] - a[:, 2]) + t * (c[:, 2] - a[:, 2]))[hit]
    column = (i * len(y) + j)[hit]
    span = float(z[-1] - z[0]) + 1.0
    crossings = np.sort(column * span + np.clip(height - z[0], -0.5, span - 0.5))
    columns = np.arange(len(x) * len(y))
    before = np.searchsorted(crossings, columns[:, None] * span + (z - z[0])[None, :])
    start = np.searchsorted(crossings, columns * span - 0.5)
    return ((before - start[:, None]) % 2 == 1).reshape(len(x), len(y), len(z))


def _nudge_off_levels(values: np.ndarray, levels: np.ndarray, step: float) -> np.ndarray:
    """Move samples that sit almost on an iso-level off it, in place: no marching-cubes slivers."""
    eps = 0.02 * step
    for level in levels:
        near = np.abs(values - level) < eps
        values[near] = level + np.where(values[near] >= level, eps, -eps)
    return values


def orient_layer(vertices: np.ndarray, faces: np.ndarray,
                 grid: Optional['DistanceGrid']) -> Tuple[np.ndarray, np.ndarray]:
    """Orient a layer's faces towards the upper surface; return (faces, unit vertex normals).

    Level-set faces are flipped if their normals mostly climb the sampled distance field;
    propagated faces keep the upper surface's outward orientation.
    """
    corners = vertices[faces]
    face_normals = _face_normals(corners)
    normals = trimesh.geometry.weighted_vertex_normals(len(vertices), faces, face_normals,
                                                       trimesh.triangles.angles(corners))
    centres = (corners[:, 0] + corners[:, 1] + corners[:, 2]) / 3.0  # = mean(axis=1), faster
    if grid is not None and np.mean(grid.slope(centres, face_normals)) > 0:
        return faces[:, ::-1], -normals  # the same angle weights: no second mesh to build
    return faces, normals


def _face_normals(corners: np.ndarray) -> np.ndarray:
    """Return the unit normals (m, 3) of triangles (m, 3, 3), zero where degenerate.

    trimesh's own steps without a Trimesh, whose cache hashes the arrays on every read.
    """
    normals, valid = trimesh.triangles.normals(triangles=corners,
                                               crosses=trimesh.triangles.cross(corners))
    if valid.all():
        return normals
    padded = np.zeros((len(corners), 3))
    padded[valid] = normals
    return padded


def curved_layers(mesh: trimesh.Trimesh, z_f: float, config: PlannerConfig,
                  progress: Optional[Progress] = None, first_index: int = 0,
                  column: Optional[Column] = None, share: Share = ALONE,
                  skin: Optional[Skin] = None) -> Tuple[List[Layer], dict]:
    """Curved layers above z_f, deepest first (print order); plus build statistics.

    With a ``column`` the layers follow that region only and stay inside its footprint.  With
    a ``skin`` (level sets only) they are the graded cap of :mod:`graded`, z_f its split
    height.  The level sets are meshed, clipped and oriented in ``share.width`` shares of the
    depths, each in a process of its own when there are several (``level_set_layers``).
    """
    up = upper_surface(mesh, config) if column is None else column.faces.copy()
    up &= mesh.vertices[mesh.faces][:, :, 2].max(axis=1) > z_f
    upper = trimesh.Trimesh(mesh.vertices, mesh.faces[up], process=False)
    upper.remove_unreferenced_vertices()
    if z_f >= mesh.bounds[1, 2] or len(upper.faces) == 0:
        return [], {'curved_method': 'none', 'folded_layers': 0}
    to_upper, to_part = SurfaceDistance(upper), SurfaceDistance(mesh)
    if skin is not None:
        phi_max = skin.depth_mm
    elif column is not None and column.ceiling is not None:
        phi_max = column.ceiling.skin_mm
    elif config.layer_method == 'level_set' and column is None:
        phi_max = _grid_phi_max(mesh, to_upper, to_part, z_f, config)
    else:
        phi_max = _phi_max(mesh, to_upper, z_f, to_part.inside, column)
    depths, thickness = stack_levels(phi_max, config.layer_height_mm)
    directions = (eq1_directions(upper.vertices, upper.faces)
                  if config.layer_method == 'propagation' else None)
    grid, surfaces, floor = None, [], None
    method = 'propagation' if config.layer_method == 'propagation' else 'level_set'
    if method == 'level_set' and len(depths):
        grid = distance_grid(mesh, to_upper, z_f, phi_max, config, column,
                             None if skin is None else skin.reach_mm)
        if skin is not None:
            grid, floor = graded_grid(grid, skin, depths)
        surfaces = level_set_layers(to_part, grid, depths[::-1], z_f, config, column, share)
    layers, folded_layers = [], 0
    for i, depth in enumerate(depths[::-1]):
        if progress:
            progress('layers', i / max(len(depths), 1))
        if method == 'propagation':
            verts, faces, folded = propagated_surface(upper, directions, depth)
            verts, faces = _clip_to_region(to_part, verts, faces[~folded], z_f, config,
                                           column=column)
            if folded.any():
                folded_layers += 1
        else:
            verts, faces, normals = surfaces[i]
        if len(faces) == 0:
            continue
        if i == 0 and grid is not None and _thin_remainder(grid, z_f, depths, verts, faces,
                                                           thickness):
            LOG.info('deepest curved layer at %.3f mm dropped: too little material below it',
                     depth)
            continue
        if method == 'propagation':
            faces, normals = orient_layer(verts, faces, None)
        slab = thickness if floor is None else skin.slab(
            floor, grid.origin, grid.step, verts, faces, depth, thickness)
        layers.append(Layer(index=first_index + len(layers), kind='curved', depth_mm=float(depth),
                            vertices=verts, faces=faces, normals=normals, method=method,
                            thickness_mm=slab))
    return layers, {'curved_method': config.layer_method, 'folded_layers': folded_layers,
                    'max_depth_mm': phi_max,
                    'grid_step_mm': None if grid is None else grid.step}


def level_set_layers(to_part: SurfaceDistance, grid: 'DistanceGrid', depths: np.ndarray,
                     z_f: float, config: PlannerConfig, column: Optional[Column],
                     share: Share = ALONE) -> List[tuple]:
    """Mesh, clip and orient the level sets at ``depths``: (vertices, faces, normals) each.

    The depths are dealt out to ``share.width`` shares, every width-th depth, so that each
    share has deep and shallow ones; a share in another process builds its own trees of the
    part (``SurfaceDistance`` pickles its surface alone).
    """
    width = max(1, min(share.width, len(depths)))
    jobs = [(to_part, grid, depths[k::width], z_f, config, column) for k in range(width)]
    surfaces: List[tuple] = [()] * len(depths)
    for k, share_surfaces in enumerate(share.run(_level_set_share, jobs)):
        surfaces[k::width] = share_surfaces
    return surfaces


def _level_set_share(job: tuple) -> List[tuple]:
    """One share of ``level_set_layers``: each depth's layer meshed, clipped and oriented."""
    to_part, grid, depths, z_f, config, column = job
    surfaces = []
    for depth in depths:
        verts, faces = level_set_surface(grid, depth)
        verts, faces = _clip_to_region(to_part, verts, faces, z_f, config, grid, column)
        faces, normals = orient_layer(verts, faces, grid) if len(faces) else (faces, None)
        surfaces.append((verts, faces, normals))
    return surfaces


def _thin_remainder(grid: DistanceGrid, z_f: float, depths: np.ndarray, vertices: np.ndarray,
                    faces: np.ndarray, h: float) -> bool:
    """Tell whether the deepest layer's slab is thin.

    True when the slab of the deepest layer holds under half the material the layer would lay
    down (area × h): a sliver of depth left near a rim, not a layer's worth.  The slab's volume
    is counted on the grid's inside nodes, no point list built.
    """
    if len(depths) < 2:
        return False
    area = triangle_areas(vertices, faces).sum()
    above = grid.origin[2] + grid.step * np.arange(grid.values.shape[2]) > z_f
    deep = (grid.values > (len(depths) - 1) * h) & grid.inside & above[None, None, :]
    return float(deep.sum()) * grid.step ** 3 < 0.5 * area * h


def build_layers(mesh: trimesh.Trimesh, config: PlannerConfig,
                 progress: Optional[Progress] = None, share: Share = ALONE,
                 skin: Optional[Skin] = None) -> Tuple[List[Layer], dict]:
    """All layers of the part in print order: flat ones up to z_f, then curved ones.

    With a ``skin`` the top cap is finished by that graded skin (:mod:`graded`, level sets
    only; ``graded_skin``).
    """
    if config.layer_method not in ('level_set', 'propagation', 'flat'):
        raise PlanError(f'unknown layer_method {config.layer_method!r}: '
                        'use level_set, propagation or flat')
    up = upper_surface(mesh, config)
    z_f = split_height(mesh, up, config) if skin is None else skin.z_f
    flats = flat_layers(mesh, z_f, config)
    curved, stats = curved_layers(mesh, z_f, config, progress, first_index=len(flats),
                                  share=share, skin=skin)
    stats['split_height_mm'] = z_f
    stats['graded_skin'] = skin is not None
    layers = flats + curved
    if not layers:
        raise PlanError('the part yields no layers: is it thinner than one layer height?')
    return layers, stats


def graded_skin(mesh: trimesh.Trimesh, config: PlannerConfig) -> Optional[Skin]:
    """Return the graded skin (``graded.skin_for``) of the top cap's height span, if any."""
    z = mesh.vertices[mesh.faces[top_cap(mesh, upper_surface(mesh, config))]][:, :, 2]
    return skin_for(float(z.min()), float(z.max()), float(mesh.bounds[0, 2]),
                    config.layer_height_mm, config.skin_layers, RING_STRETCH)
