# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 3 entry: a layer's connected pieces, each ready to fill.

Every curved layer is cut into its connected pieces (pinched vertices split).  With geodesic
rings (the default) a piece is filled on the layer itself: its rings are traced in 3D and need
no flattening (a closed piece is halved so that it has a rim).  With offset rings each piece is
flattened with the configured method (LSCM where that overlaps itself, halved where a piece is
not a disk) and scored with Eq. 2.  A flat layer is one piece.  A piece knows its outline, its
rings (geodesic iso-lines or flat offsets, :mod:`fill`, computed once) and the lift of its
points to 3D with normals (:mod:`mapping`).
"""

from dataclasses import dataclass
import logging
from typing import Callable, List, Optional, Tuple

import numpy as np
from scipy.spatial import cKDTree
import shapely
import trimesh

from curved_deposition.clock import StageClock
from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry.fill import boundary_distance, geodesic_rings, offset_rings
from curved_deposition.geometry.fill import polygon_edges, tip_spurs
from curved_deposition.geometry.flatten import flatten, is_injective, perimeter_distortion
from curved_deposition.geometry.flatten import signed_areas
from curved_deposition.geometry.layers import clip_mesh, Layer, split_pinched_vertices
from curved_deposition.geometry.mapping import FlatMap, PlaneLift, SurfaceNormals
from curved_deposition.geometry.meshtools import boundary_edges, components_and_rim
from curved_deposition.geometry.meshtools import triangle_areas

LOG = logging.getLogger(__name__)
FALLBACK_FLATTENING = 'lscm'  # used when the configured flattening overlaps itself
MAX_SPLITS = 6  # times a layer piece that is not a disk is halved before planning gives up


@dataclass(frozen=True)
class LayerPiece:
    """One connected piece of a layer ready to fill: its outline or surface, and the lift to 3D.

    A flat layer has ``polygons``; a flattened curved piece has ``uv`` and ``polygons`` too; a
    curved piece filled on the layer itself (``uv`` None) has a ``surface`` for its rings.
    """

    polygons: Optional[list]
    lift: Optional[Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]]
    vertices: Optional[np.ndarray] = None
    uv: Optional[np.ndarray] = None
    faces: Optional[np.ndarray] = None
    boundary_distance: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None

    def rings(self, spacing: float, spurs: bool = False) -> List[List[np.ndarray]]:
        """Ring levels, computed once per spacing; with ``spurs``, tips spurred (``tip_spurs``).

        Geodesic iso-lines where a boundary distance is known (traced in 3D, or on the flat map
        when there is one), else flat offsets.
        """
        if spacing not in self._rings:
            if self.boundary_distance is None:
                self._rings[spacing] = offset_rings(self.polygons, spacing)
            else:
                where = self.vertices if self.uv is None else self.uv
                self._rings[spacing] = geodesic_rings(where, self.faces, self.boundary_distance,
                                                      spacing, self.vertices)
        if not spurs:
            return self._rings[spacing]
        if (spacing, 'spurs') not in self._rings:
            self._rings[spacing, 'spurs'] = tip_spurs(self._rings[spacing], self._rim(), spacing)
        return self._rings[spacing, 'spurs'][0]

    def spur_mm(self, spacing: float) -> float:
        """Length the tips' spurs add to the rings at ``spacing``, mm (0 before they are made)."""
        return self._rings.get((spacing, 'spurs'), (None, 0.0))[1]

    def _rim(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the piece's outline as segment ends a, b (k, d), where its rings are traced."""
        if self.boundary_distance is None:
            return polygon_edges(self.polygons)
        where = self.vertices if self.uv is None else self.uv
        edges = boundary_edges(self.faces)
        return where[edges[:, 0]], where[edges[:, 1]]

    @property
    def area_mm2(self) -> float:
        """Area of the piece on its layer, mm²."""
        if self.vertices is not None and self.faces is not None:
            return float(triangle_areas(self.vertices, self.faces).sum())
        return float(sum(p.area for p in self.polygons))

    def __post_init__(self) -> None:
        """Build the k-d tree of a curved piece's vertices once (hints and distances use it).

        A piece filled on the layer itself also gets its lift (the points stay, normals come
        from the nearest vertices).
        """
        tree = cKDTree(self.vertices) if self.vertices is not None else None
        object.__setattr__(self, '_tree', tree)
        object.__setattr__(self, '_rings', {})
        if tree is not None and self.uv is None:
            lift = SurfaceNormals(self.vertices, self.normals, tree).to_3d
            object.__setattr__(self, 'lift', lift)

    def place(self, points: np.ndarray) -> np.ndarray:
        """Layer points (k, 3) of ring points: those traced on the layer itself already are."""
        if self.uv is None and self.vertices is not None:
            return np.asarray(points, dtype=float)
        return self.lift(points)[0]

    def distance(self, point: Optional[np.ndarray]) -> float:
        """Distance from a 3D point to the piece (0 for flat layers, which are one piece)."""
        if point is None or self.vertices is None:
            return 0.0
        return float(self._tree.query(point)[0])


def layer_pieces(layer: Layer, config: PlannerConfig,
                 clock: StageClock) -> Tuple[List[LayerPiece], dict]:
    """Split a layer into pieces to fill: on the layer itself (geodesic), else flattened."""
    info = {'index': layer.index, 'kind': layer.kind, 'area_mm2': layer.area_mm2,
            'method': layer.method, 'thickness_mm': layer.thickness_mm}
    info.update({'height_mm': layer.height_mm} if layer.kind == 'flat' else
                {'depth_mm': layer.depth_mm})
    if layer.kind == 'flat':
        lift = PlaneLift(float(layer.height_mm)).to_3d
        return [LayerPiece(polygons=list(layer.polygons), lift=lift)], info
    if config.ring_method == 'geodesic':
        return surface_pieces(layer, config, clock, info)
    pieces, distortion, faces, methods, skipped = [], 0.0, 0, [], []
    for vertices, tri, normals, uv, method in flat_pieces(layer.vertices, layer.faces,
                                                          layer.normals, config, clock, skipped):
        methods.append(method)
        distortion += perimeter_distortion(vertices, tri, uv)[0]
        faces += len(tri)
        fmap = FlatMap(uv=uv, vertices=vertices, faces=tri, normals=normals)
        pieces.append(LayerPiece(polygons=outline(uv, tri), lift=fmap.to_3d, vertices=vertices,
                                 uv=uv, faces=tri))
    info.update({'eq2_total': distortion, 'eq2_mean': distortion / max(faces, 1),
                 'components': len(pieces), 'flatten_methods': methods,
                 'unfilled_area_mm2': float(sum(skipped))})
    return pieces, info


def surface_pieces(layer: Layer, config: PlannerConfig, clock: StageClock,
                   info: dict) -> Tuple[List[LayerPiece], dict]:
    """Pieces of a curved layer whose geodesic rings are traced on the layer itself.

    A layer that knows its rim is one piece already (:mod:`decompose` split it).
    """
    pieces = []
    parts = [(layer.vertices, layer.faces, layer.normals, layer.rim)] if layer.rim is not None \
        else rimmed_components(layer.vertices, layer.faces, layer.normals)
    for piece in parts:
        for vertices, faces, normals, rim in with_rim(*piece):
            distance = clock.run('fill', boundary_distance, vertices, faces,
                                 config.path_spacing_mm, rim)
            pieces.append(LayerPiece(polygons=None, lift=None, vertices=vertices, faces=faces,
                                     boundary_distance=distance, normals=normals))
    info.update({'components': len(pieces), 'flatten_methods': []})
    return pieces, info


def with_rim(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, rim: np.ndarray):
    """Yield the piece with its rim edges when it has a rim, else its halves' pieces with theirs.

    A closed piece (a bubble around a local maximum of depth) has no rim to measure the ring
    distance from; it is cut across its longest extent.
    """
    if len(rim):
        yield vertices, faces, normals, rim
        return
    for half in halves(vertices, faces, normals, 0):
        yield from rimmed_components(*half)


def halves(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, splits: int):
    """Yield the two halves of a piece (as vertices, faces, normals) cut across one extent.

    The cut is at the median of the ``splits % 3``-th longest extent.
    """
    axis = int(np.argsort(-np.ptp(vertices, axis=0))[splits % 3])
    middle = float(np.median(vertices[:, axis]))
    for sign in (1.0, -1.0):
        half_v, half_f = clip_mesh(np.column_stack([vertices, normals]), faces,
                                   sign * (vertices[:, axis] - middle))
        if len(half_f):
            half_n = half_v[:, 3:] / np.linalg.norm(half_v[:, 3:], axis=1, keepdims=True)
            yield half_v[:, :3], half_f, half_n


def flatten_injective(vertices: np.ndarray, faces: np.ndarray,
                      config: PlannerConfig) -> Tuple[np.ndarray, str]:
    """Flatten with the configured method; where that overlaps itself, try LSCM too.

    Mapping back needs a one-to-one map, so the LSCM result is taken when it is one-to-one or
    flips fewer faces.  Returns the uv and the method used.
    """
    uv = flatten(vertices, faces, config.flatten_method, config.landmarks,
                 config.isomap_max_vertices)
    if config.flatten_method == FALLBACK_FLATTENING or is_injective(uv, faces):
        return uv, config.flatten_method
    other = flatten(vertices, faces, FALLBACK_FLATTENING)
    flipped = int((signed_areas(uv, faces) <= 0).sum())
    if is_injective(other, faces) or int((signed_areas(other, faces) <= 0).sum()) < flipped:
        LOG.info('%s flattening overlaps itself; using %s', config.flatten_method,
                 FALLBACK_FLATTENING)
        return other, FALLBACK_FLATTENING
    return uv, config.flatten_method


def components(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray):
    """Yield the connected pieces of a mesh as (vertices, faces, normals), re-indexed.

    Pinched vertices are split so that each piece is a manifold.
    """
    for piece_v, piece_f, piece_n, _ in rimmed_components(vertices, faces, normals):
        yield piece_v, piece_f, piece_n


def rimmed_components(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray):
    """Yield ``components`` with each piece's rim edges (k, 2), found once per piece.

    The rim tells where a vertex is pinched (more than two rim edges meet there), whether the
    piece is closed and where its ring distance starts, so it is passed on rather than found
    three times.
    """
    labels, rim, rim_face = components_and_rim(faces)
    order = np.argsort(labels, kind='stable')
    for label, rows in enumerate(np.split(order, np.cumsum(np.bincount(labels))[:-1])):
        used = np.zeros(len(vertices), dtype=bool)
        used[faces[rows]] = True
        index = np.cumsum(used) - 1                            # re-indexed without a sort,
        tri = index[faces[rows]]                               # which keeps the rim's order
        yield split_pinched_vertices(vertices[used], tri, normals[used],
                                     index[rim[labels[rim_face] == label]])


def flat_pieces(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                config: PlannerConfig, clock: StageClock, skipped: List[float], splits: int = 0):
    """Yield (vertices, faces, normals, uv, method) for every flattenable piece of a layer.

    A piece that is not a disk with holes (a closed bubble around a local maximum of depth, a
    handle) is cut in two across its longest extent (then the others in turn) and each half tried
    again, a few times; a piece that still does not flatten is left out, logged and counted in
    ``skipped``.
    """
    for piece_v, piece_f, piece_n in components(vertices, faces, normals):
        try:
            uv, method = clock.run('flatten', flatten_injective, piece_v, piece_f, config)
        except PlanError as exc:
            area = float(trimesh.Trimesh(piece_v, piece_f, process=False).area)
            if splits >= MAX_SPLITS or area < config.path_spacing_mm ** 2:
                log = LOG.warning if area >= config.path_spacing_mm ** 2 else LOG.info
                log('layer piece of %.3f mm^2 left unfilled: %s', area, exc)
                skipped.append(area)
                continue
            for half_v, half_f, half_n in halves(piece_v, piece_f, piece_n, splits):
                yield from flat_pieces(half_v, half_f, half_n, config, clock, skipped,
                                       splits + 1)
            continue
        yield piece_v, piece_f, piece_n, uv, method


def outline(uv: np.ndarray, faces: np.ndarray):
    """Return the flat layer's outline as shapely polygons (union of its flat triangles)."""
    triangles = shapely.polygons(uv[faces])
    merged = shapely.union_all(triangles[shapely.area(triangles) > 0], grid_size=None)
    merged = merged.buffer(0)
    return [g for g in getattr(merged, 'geoms', [merged]) if g.area > 0]
