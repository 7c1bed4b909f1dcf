# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 3 entry: a layer's connected pieces, each flattened and ready to fill.

Every curved layer is cut into its connected pieces (pinched vertices split), each flattened with
the configured method (LSCM where that overlaps itself, halved where a piece is not a disk) and
scored with Eq. 2; a flat layer is one piece. A piece knows its outline, its rings (geodesic
iso-lines or flat offsets, :mod:`fill`) and the lift of flat points back to 3D (:mod:`mapping`).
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
from curved_deposition.geometry.flatten import flatten, is_injective, perimeter_distortion
from curved_deposition.geometry.flatten import signed_areas
from curved_deposition.geometry.layers import clip_mesh, Layer, split_pinched_vertices
from curved_deposition.geometry.mapping import FlatMap

LOG = logging.getLogger(__name__)
FALLBACK_FLATTENING = 'lscm'  # used when the configured flattening overlaps itself
MAX_SPLITS = 6  # times a layer piece that is not a disk is halved before planning gives up


@dataclass(frozen=True)
class LayerPiece:
    """One connected piece of a layer ready to fill: flat outline and the lift back to 3D."""

    polygons: list
    lift: Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]
    vertices: Optional[np.ndarray] = None
    uv: Optional[np.ndarray] = None
    faces: Optional[np.ndarray] = None
    boundary_distance: Optional[np.ndarray] = None

    def rings(self, spacing: float) -> List[List[np.ndarray]]:
        """Ring levels: geodesic iso-lines where a boundary distance is known, else offsets."""
        if self.boundary_distance is not None:
            return geodesic_rings(self.uv, self.faces, self.boundary_distance, spacing,
                                  self.vertices)
        return offset_rings(self.polygons, spacing)

    def __post_init__(self) -> None:
        """Build the k-d tree of a curved piece's vertices once (hints and distances use it)."""
        tree = cKDTree(self.vertices) if self.vertices is not None else None
        object.__setattr__(self, '_tree', tree)

    def distance(self, point: Optional[np.ndarray]) -> float:
        """Distance from a 3D point to the piece (0 for flat layers, which are one piece)."""
        if point is None or self.vertices is None:
            return 0.0
        return float(self._tree.query(point)[0])


def layer_pieces(layer: Layer, config: PlannerConfig,
                 clock: StageClock) -> Tuple[List[LayerPiece], dict]:
    """Flatten a layer's pieces (curved layers) and score them with Eq. 2."""
    info = {'index': layer.index, 'kind': layer.kind, 'area_mm2': layer.area_mm2,
            'method': layer.method}
    info.update({'height_mm': layer.height_mm} if layer.kind == 'flat' else
                {'depth_mm': layer.depth_mm})
    if layer.kind == 'flat':
        z = float(layer.height_mm)

        def lift(points):
            return (np.column_stack([points, np.full(len(points), z)]),
                    np.tile([0.0, 0.0, 1.0], (len(points), 1)))
        return [LayerPiece(polygons=list(layer.polygons), lift=lift)], info
    pieces, distortion, faces, methods, skipped = [], 0.0, 0, [], []
    for vertices, tri, normals, uv, method in flat_pieces(layer.vertices, layer.faces,
                                                          layer.normals, config, clock, skipped):
        methods.append(method)
        distortion += perimeter_distortion(vertices, tri, uv)[0]
        faces += len(tri)
        fmap = FlatMap(uv=uv, vertices=vertices, faces=tri, normals=normals)
        distance = (boundary_distance(vertices, tri, config.path_spacing_mm)
                    if config.ring_method == 'geodesic'
                    else None)
        pieces.append(LayerPiece(polygons=outline(uv, tri), lift=fmap.to_3d, vertices=vertices,
                                 uv=uv, faces=tri, boundary_distance=distance))
    info.update({'eq2_total': distortion, 'eq2_mean': distortion / max(faces, 1),
                 'components': len(pieces), 'flatten_methods': methods,
                 'unfilled_area_mm2': float(sum(skipped))})
    return pieces, info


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
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(vertices, faces, process=False).face_adjacency, node_count=len(faces))
    for label in np.unique(labels):
        tri = faces[labels == label]
        used, inverse = np.unique(tri, return_inverse=True)
        yield split_pinched_vertices(vertices[used], inverse.reshape(-1, 3), normals[used])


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
            axis = int(np.argsort(-np.ptp(piece_v, axis=0))[splits % 3])
            middle = float(np.median(piece_v[:, axis]))
            for sign in (1.0, -1.0):
                half_v, half_f = clip_mesh(np.column_stack([piece_v, piece_n]), piece_f,
                                           sign * (piece_v[:, axis] - middle))
                if len(half_f):
                    half_n = half_v[:, 3:] / np.linalg.norm(half_v[:, 3:], axis=1, keepdims=True)
                    yield from flat_pieces(half_v[:, :3], half_f, half_n, config, clock,
                                           skipped, splits + 1)
            continue
        yield piece_v, piece_f, piece_n, uv, method


def outline(uv: np.ndarray, faces: np.ndarray):
    """Return the flat layer's outline as shapely polygons (union of its flat triangles)."""
    triangles = shapely.polygons(uv[faces])
    merged = shapely.union_all(triangles[shapely.area(triangles) > 0], grid_size=None)
    merged = merged.buffer(0)
    return [g for g in getattr(merged, 'geoms', [merged]) if g.area > 0]
