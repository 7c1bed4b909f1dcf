# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The planner: mesh -> layers -> flat -> fill -> map back -> one path, with a summary.

Each stage lives in its own module; this one only sequences them, times them and reports.
"""

from collections import defaultdict
from dataclasses import dataclass, field
import logging
import math
from pathlib import Path
import resource
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from scipy.spatial import cKDTree
import trimesh

from .config import PlannerConfig, TOL
from .errors import PlanError
from .fill import boundary_distance, fill_rings, geodesic_rings, offset_rings
from .flatten import flatten, is_injective, perimeter_distortion, signed_areas
from .layers import build_layers, clip_mesh, Layer, split_pinched_vertices
from .mapping import densify, FlatMap
from .mesh import load_part, validate_mesh
from .path import join_layers, LayerPath, orientations, Toolpath

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
REVERSE_TRIES = 4  # start points tried so an inside-out layer begins near the previous end
FALLBACK_FLATTENING = 'lscm'  # used when the configured flattening overlaps itself
MAX_SPLITS = 6  # times a layer piece that is not a disk is halved before planning gives up


@dataclass
class Plan:
    """A planned part: the continuous toolpath, its layers and the summary.json content."""

    toolpath: Toolpath
    layers: List[Layer]
    summary: dict
    part: trimesh.Trimesh
    layer_stats: List[dict] = field(default_factory=list)


class _Clock:
    """Accumulates wall time per stage and the process's peak memory at the end of each."""

    def __init__(self) -> None:
        self.seconds: Dict[str, float] = defaultdict(float)
        self.peak_mib: Dict[str, float] = {}

    def run(self, stage: str, fn, *args, **kwargs):
        """Call fn(*args, **kwargs), charging its time to ``stage``."""
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            self.seconds[stage] += time.perf_counter() - start
            self.peak_mib[stage] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def plan_file(path, config: PlannerConfig, progress: Optional[Progress] = None) -> Plan:
    """Load, validate and repair a part file, then plan it."""
    clock = _Clock()
    loaded = clock.run('load', load_part, Path(path), config)
    return plan_mesh(loaded.mesh, config, progress, repairs=loaded.repairs, clock=clock)


def plan_mesh(mesh: trimesh.Trimesh, config: PlannerConfig,
              progress: Optional[Progress] = None, repairs: Sequence[str] = (),
              clock: Optional[_Clock] = None) -> Plan:
    """Plan one continuous curved-layer path for a watertight part mesh in mm."""
    clock = clock or _Clock()
    notify = progress or (lambda stage, fraction: None)
    if 'load' not in clock.seconds:
        mesh, more = clock.run('load', validate_mesh, mesh, config, 'part')
        repairs = list(repairs) + list(more)
    notify('layers', 0.0)
    layers, layer_info = clock.run('layers', build_layers, mesh, config, notify)
    domains, stats = [], []
    for i, layer in enumerate(layers):
        notify('flatten', i / len(layers))
        layer_domains, info = _domains(layer, config, clock)
        domains.append(layer_domains)
        stats.append(info)
    paths = _fill_all(layers, domains, config, clock, notify)
    if not paths:
        raise PlanError('no layer is wide enough for one bead: the part is smaller than the '
                        f'nozzle ({config.path_spacing_mm} mm spacing)')
    notify('path', 0.0)
    toolpath, hops = clock.run('path', join_layers, paths, config)
    notify('path', 1.0)
    summary = summarise(mesh, config, layers, toolpath, stats, layer_info, clock, repairs)
    summary['max_layer_hop_mm'] = max(hops, default=0.0)
    if abs(summary['volume_ratio'] - 1.0) > TOL.volume_ratio_limit:
        raise PlanError(f"the planned path would deposit {summary['volume_ratio']:.2f} x the "
                        f'part volume with {config.layer_method} layers: they do not fit this '
                        "part's shape; try layer_method 'flat'")
    return Plan(toolpath=toolpath, layers=layers, summary=summary, part=mesh, layer_stats=stats)


@dataclass(frozen=True)
class _Domain:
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

    def flat_hint(self, point: Optional[np.ndarray]) -> Optional[np.ndarray]:
        """Express a 3D point in this domain's flat coordinates (nearest vertex if curved)."""
        if point is None:
            return None
        if self.uv is None:
            return np.asarray(point[:2], dtype=float)
        return self.uv[int(self._tree.query(point)[1])]

    def distance(self, point: Optional[np.ndarray]) -> float:
        """Distance from a 3D point to the piece (0 for flat layers, which are one domain)."""
        if point is None or self.vertices is None:
            return 0.0
        return float(self._tree.query(point)[0])


def _domains(layer: Layer, config: PlannerConfig, clock: _Clock) -> Tuple[List[_Domain], dict]:
    """Flatten a layer's pieces (curved layers) and score them with Eq. 2."""
    info = {'index': layer.index, 'kind': layer.kind, 'level_mm': float(layer.level_mm),
            'area_mm2': layer.area_mm2, 'method': layer.method}
    if layer.kind == 'flat':
        z = float(layer.level_mm)

        def lift(points):
            return (np.column_stack([points, np.full(len(points), z)]),
                    np.tile([0.0, 0.0, 1.0], (len(points), 1)))
        return [_Domain(polygons=list(layer.polygons), lift=lift)], info
    domains, distortion, faces, methods, skipped = [], 0.0, 0, [], []
    for vertices, tri, normals, uv, method in _flat_pieces(layer.vertices, layer.faces,
                                                           layer.normals, config, clock, skipped):
        methods.append(method)
        distortion += perimeter_distortion(vertices, tri, uv)[0]
        faces += len(tri)
        fmap = FlatMap(uv=uv, vertices=vertices, faces=tri, normals=normals)
        distance = (boundary_distance(vertices, tri, config.path_spacing_mm)
                    if config.ring_method == 'geodesic'
                    else None)
        domains.append(_Domain(polygons=_outline(uv, tri), lift=fmap.to_3d, vertices=vertices,
                               uv=uv, faces=tri, boundary_distance=distance))
    info.update({'eq2_total': distortion, 'eq2_mean': distortion / max(faces, 1),
                 'components': len(domains), 'flatten_methods': methods,
                 'unfilled_area_mm2': float(sum(skipped))})
    return domains, info


def _flatten_injective(vertices: np.ndarray, faces: np.ndarray,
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


def _fill_layer(domains: List[_Domain], index: int, config: PlannerConfig,
                position: Optional[np.ndarray], clock: _Clock) -> Optional[LayerPath]:
    """Fill every piece of a layer outside-in, nearest piece first, starting near ``position``."""
    spacing = config.path_spacing_mm
    pieces: List[LayerPath] = []
    todo = list(domains)
    while todo:
        domain = todo.pop(int(np.argmin([d.distance(position) for d in todo])))
        flat = clock.run('fill', lambda: fill_rings(domain.rings(spacing), domain.polygons,
                                                    spacing, domain.flat_hint(position)))
        if flat is None:
            continue
        labels = np.column_stack([flat.travel, flat.ring]).astype(np.int64)
        xyz, axes, labels = clock.run('map', densify, flat.points, labels, spacing, domain.lift)
        pieces.append(LayerPath(xyz, axes, labels[:, 0].astype(bool), labels[:, 1], index))
        position = xyz[-1]
    return LayerPath.concatenate(pieces, spacing) if pieces else None


def _fill_all(layers: List[Layer], domains: List[List[_Domain]], config: PlannerConfig,
              clock: _Clock, notify: Progress) -> List[LayerPath]:
    """Fill all layers, choose their walking directions, then refill with the final start hints."""
    first, kept = [], []
    position = None
    for i, (layer, layer_domains) in enumerate(zip(layers, domains)):
        notify('fill', 0.5 * i / len(layers))
        path = _fill_layer(layer_domains, layer.index, config, position, clock)
        if path is not None:
            first.append(path)
            kept.append(i)
            position = path.points[-1]
    if not first:
        return []
    reverse, ends = orientations(first)
    paths, position = [], None
    for n, i in enumerate(kept):
        notify('fill', 0.5 + 0.5 * n / len(kept))
        if reverse[n]:
            path = _reversed_layer(domains[i], layers[i].index, config, position, ends[n],
                                   first[n], clock)
        else:
            path = _fill_layer(domains[i], layers[i].index, config, position, clock)
        paths.append(path)
        position = path.points[-1]
    return paths


def _reversed_layer(domains: List[_Domain], index: int, config: PlannerConfig,
                    position: Optional[np.ndarray], end_hint: Optional[np.ndarray],
                    forward: LayerPath, clock: _Clock) -> LayerPath:
    """Walk a layer inside-out with its inner start as close as possible to ``position``.

    Where the outside-in walk starts on the outer ring decides where it ends, so the start is
    moved along the outer ring by the arc length that the end missed by, a few times.
    """
    ring = forward.points[forward.ring == forward.ring.min()]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
    tree = cKDTree(ring)

    def arc_of(point: np.ndarray) -> float:
        return float(arc[tree.query(point)[1]])

    hint = end_hint if end_hint is not None else position
    best = None
    for _ in range(REVERSE_TRIES):
        path = _fill_layer(domains, index, config, hint, clock).backwards()
        gap = 0.0 if position is None else float(np.linalg.norm(path.points[0] - position))
        if best is None or gap < best[0]:
            best = (gap, path)
        if gap <= 1.5 * config.layer_height_mm or arc[-1] <= 0:
            break
        target = (arc_of(hint) + arc_of(position) - arc_of(path.points[0])) % arc[-1]
        hint = ring[int(np.searchsorted(arc, target).clip(0, len(ring) - 1))]
    return best[1]


def _components(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray):
    """Yield the connected pieces of a mesh as (vertices, faces, normals), re-indexed.

    Pinched vertices are split so that each piece is a manifold.
    """
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(vertices, faces, process=False).face_adjacency, node_count=len(faces))
    for label in np.unique(labels):
        tri = faces[labels == label]
        used, inverse = np.unique(tri, return_inverse=True)
        yield split_pinched_vertices(vertices[used], inverse.reshape(-1, 3), normals[used])


def _flat_pieces(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 config: PlannerConfig, clock: _Clock, skipped: List[float], splits: int = 0):
    """Yield (vertices, faces, normals, uv, method) for every flattenable piece of a layer.

    A piece that is not a disk with holes (a closed bubble around a local maximum of depth, a
    handle) is cut in two across its longest extent (then the others in turn) and each half tried
    again, a few times; a piece that still does not flatten is left out, logged and counted in
    ``skipped``.
    """
    for piece_v, piece_f, piece_n in _components(vertices, faces, normals):
        try:
            uv, method = clock.run('flatten', _flatten_injective, piece_v, piece_f, config)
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
                    yield from _flat_pieces(half_v[:, :3], half_f, half_n, config, clock,
                                            skipped, splits + 1)
            continue
        yield piece_v, piece_f, piece_n, uv, method


def _outline(uv: np.ndarray, faces: np.ndarray):
    """Return the flat layer's outline as shapely polygons (union of its flat triangles)."""
    import shapely
    triangles = shapely.polygons(uv[faces])
    merged = shapely.union_all(triangles[shapely.area(triangles) > 0], grid_size=None)
    merged = merged.buffer(0)
    return [g for g in getattr(merged, 'geoms', [merged]) if g.area > 0]


def summarise(mesh: trimesh.Trimesh, config: PlannerConfig, layers: List[Layer],
              toolpath: Toolpath, stats: List[dict], layer_info: dict, clock: _Clock,
              repairs: Sequence[str]) -> dict:
    """Build the summary.json content: sizes, the volume check, path quality and stage timings."""
    volume = float(mesh.volume)
    length = toolpath.length_mm
    spacing, height = config.path_spacing_mm, config.layer_height_mm
    bead = math.pi * (config.nozzle_diameter_mm / 2.0) ** 2
    tilt = np.degrees(np.arccos(np.clip(toolpath.axes[:, 2], -1.0, 1.0)))
    curved = [s for s in stats if s['kind'] == 'curved']
    return {
        'faces': int(len(mesh.faces)),
        'part_volume_mm3': volume,
        'bbox_mm': (mesh.bounds[1] - mesh.bounds[0]).tolist(),
        'layers': len(layers),
        'curved_layers': sum(1 for layer in layers if layer.kind == 'curved'),
        'flat_layers': sum(1 for layer in layers if layer.kind == 'flat'),
        'split_height_mm': layer_info.get('split_height_mm'),
        'layer_method': config.layer_method,
        'flatten_method': config.flatten_method,
        'path_points': int(len(toolpath.points)),
        'path_length_mm': length,
        'spacing_mm': spacing,
        'layer_height_mm': height,
        'nozzle_diameter_mm': config.nozzle_diameter_mm,
        'volume_ratio': length * spacing * height / volume,
        'paper_volume_ratio': length * bead / volume,
        'travel_moves': toolpath.travel_moves,
        'max_step_mm': float(toolpath.steps.max()) if len(toolpath.points) > 1 else 0.0,
        'max_tilt_deg': float(tilt.max()),
        'eq2_mean_per_face': (float(np.mean([s['eq2_mean'] for s in curved]))
                              if curved else 0.0),
        'unfilled_area_mm2': float(sum(s.get('unfilled_area_mm2', 0.0) for s in curved)),
        'stage_seconds': {k: round(v, 4) for k, v in clock.seconds.items()},
        'stage_peak_rss_mib': {k: round(v, 1) for k, v in clock.peak_mib.items()},
        'repairs': list(repairs),
        'layer_stats': stats,
    }
