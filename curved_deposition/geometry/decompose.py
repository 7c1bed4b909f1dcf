# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 2: split the part into printable sub-volumes, each with its own layers, in print order.

This generalises the paper's mixed layers.  The upward regions of the part's surface (connected
faces that face up, are not horizontal and that the nozzle can follow, within ``max_tilt_deg``)
are found.  A part with at most one such region gets the mixed layers of :mod:`layers` (flat up
to the top cap, curved above).  With several, each region whose XY footprint nothing else
covers and whose base rests on the part gets a column of curved layers following that region
alone, above its lowest point; the rest of the part is sliced flat, and the flat pieces are
grouped into stacks (sub-volumes) that split or merge only where the sections do.  Sub-volumes
are printed depth first: after one, the next is one that rests on what is printed, preferring
one that rests on the last, and whose printing would not bring the nozzle (a cone up to the
holder, then a cylinder: ``nozzle_cone_deg``, ``nozzle_length_mm``, ``holder_radius_mm``) into
material already printed.
"""

from dataclasses import dataclass, field, replace
import logging
import math
from typing import Callable, List, Optional, Tuple

import numpy as np
from scipy.ndimage import grey_dilation
import shapely
from shapely.geometry import Polygon
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry.layers import (build_layers, Column, curved_layers, Layer,
                                               section_polygons, upper_surface)
from curved_deposition.geometry.meshtools import face_components, triangle_areas

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
MIN_REGION_BEADS = 25.0   # an upward region smaller than this many bead squares prints flat
GROW = 2.0                # a column's footprint reaches this many beads past its region
SLIVER = 1.0              # flat pieces narrower than this many beads are left out
SPECK_BEADS = 4.0         # column layer pieces under this many bead squares are left out
SUPPORTED = 0.5           # a column rests on the part when this share of its footprint does
SAMPLES = 1500            # points per sub-volume for the nozzle clearance check
GRID_CELLS = 120          # cells along the longer side of the clearance height map (>= 1 mm)
LOOKAHEAD = 4             # candidates tried for not blocking the next ones


@dataclass
class SubVolume:
    """Layers printed one after the other without leaving: a stack of flat pieces or a column.

    kind : 'flat' or 'curved' (a column of curved layers above flat ones is two sub-volumes)
    layers : in print order; rests_on : indices of the sub-volumes it is printed on
    """

    index: int
    kind: str
    layers: List[Layer] = field(default_factory=list)
    rests_on: List[int] = field(default_factory=list)

    @property
    def bottom(self) -> float:
        """Lowest z of the sub-volume's layers, mm."""
        return min(_lowest(layer) for layer in self.layers)

    def samples(self, count: int) -> np.ndarray:
        """Up to ``count`` points (k, 3) on the sub-volume's layers, mm."""
        points = np.concatenate([_layer_points(layer) for layer in self.layers])
        return points[np.linspace(0, len(points) - 1, min(count, len(points))).astype(int)]


def decompose(mesh: trimesh.Trimesh, config: PlannerConfig,
              progress: Optional[Progress] = None) -> Tuple[List[Layer], List[dict], dict]:
    """All layers in print order, the sub-volumes they form (summary rows) and build stats."""
    columns = _columns(mesh, config) if config.layer_method != 'flat' else []
    if len(columns) < 2:
        return _mixed(mesh, config, progress)
    volumes = _stacks(_flat_sections(mesh, columns, config))
    for column, z_f in columns:
        layers, _ = curved_layers(mesh, z_f, config, progress, column=column)
        layers = [kept for kept in (_without_specks(layer, config) for layer in layers)
                  if kept is not None]
        if layers:
            rests = [v.index for v in volumes
                     if v.kind == 'flat' and _under(v, column, z_f, config.layer_height_mm)]
            volumes.append(SubVolume(len(volumes), 'curved', layers, rests))
    order, conflicts = _print_order(volumes, config)
    layers, rows = _in_order(order)
    if not layers:
        raise PlanError('the part yields no layers: is it thinner than one layer height?')
    return layers, rows, {'split_height_mm': min(z for _, z in columns),
                          'curved_method': config.layer_method,
                          'clearance_conflicts': conflicts}


def _mixed(mesh: trimesh.Trimesh, config: PlannerConfig,
           progress: Optional[Progress]) -> Tuple[List[Layer], List[dict], dict]:
    """Return the paper's mixed layers, their flat part in stacks printed depth first.

    The layers are those of :func:`layers.build_layers`; where a flat section falls apart (the
    legs of a letter, separate bodies) each leg is a stack of its own, so it is printed up to
    where the legs meet before the nozzle moves to the next, instead of once per layer.
    """
    layers, stats = build_layers(mesh, config, progress)
    flat = [layer for layer in layers if layer.kind == 'flat']
    flats = [(layer.height_mm, list(layer.polygons)) for layer in flat]
    volumes = _stacks(flats, flat[0].thickness_mm if flat else None)
    curved = [layer for layer in layers if layer.kind == 'curved']
    if curved:
        top = max((z for z, _ in flats), default=None)
        rests = [v.index for v in volumes if top is not None and v.layers[-1].height_mm == top]
        volumes.append(SubVolume(len(volumes), 'curved', curved, rests))
    order, conflicts = _print_order(volumes, config) if len(volumes) > 1 else (volumes, 0)
    return _in_order(order) + (dict(stats, clearance_conflicts=conflicts),)


def _in_order(order: List[SubVolume]) -> Tuple[List[Layer], List[dict]]:
    """Return the layers of sub-volumes numbered in print order, and the summary rows."""
    layers, rows = [], []
    for volume in order:
        volume.layers = [replace(layer, index=len(layers) + i)
                         for i, layer in enumerate(volume.layers)]
        layers.extend(volume.layers)
        rows.append(_row(volume))
    return layers, rows


def _columns(mesh: trimesh.Trimesh, config: PlannerConfig) -> List[Tuple[Column, float]]:
    """Upward regions that get curved layers: (column, z_f), lowest first.

    A region qualifies when it is large enough, nothing else of the part lies above it and it
    rests on the part (most of its footprint is solid just below its lowest point).
    """
    nz = mesh.face_normals[:, 2]
    steep = math.cos(math.radians(config.max_tilt_deg))
    candidate = upper_surface(mesh, config) & (nz < config.horizontal_normal_z) & (nz >= steep)
    if not candidate.any():
        return []
    index, labels = face_components(mesh, candidate)
    regions = [index[labels == label] for label in np.unique(labels)]
    bead = config.path_spacing_mm ** 2
    regions = [r for r in regions if mesh.area_faces[r].sum() >= MIN_REGION_BEADS * bead]
    if len(regions) < 2:
        return [(None, 0.0)] * len(regions)
    columns = []
    for faces in regions:
        column, z_f = _column(mesh, faces, config)
        if column is not None and _clear_above(mesh, faces, column) and \
                _rests(mesh, column, z_f, config):
            columns.append((column, z_f))
    columns = [(c, z) for c, z in columns
               if not any(c is not d and c.footprint.intersection(d.footprint).area > bead
                          for d, _ in columns)]
    return sorted(_grown(columns, GROW * config.path_spacing_mm), key=lambda cz: cz[1])


def _grown(columns: List[Tuple[Column, float]], by: float) -> List[Tuple[Column, float]]:
    """Widen each footprint by ``by`` over the steep rim band, where no other one widens."""
    wide = [c.footprint.buffer(by) for c, _ in columns]
    grown = []
    for i, (column, z_f) in enumerate(columns):
        others = shapely.union_all([w for j, w in enumerate(wide) if j != i])
        footprint = column.footprint.union(wide[i].difference(others)).buffer(0)
        if footprint.geom_type != 'Polygon':
            footprint = max(footprint.geoms, key=lambda g: g.area)
        grown.append((Column(faces=column.faces, footprint=footprint), z_f))
    return grown


def _column(mesh: trimesh.Trimesh, faces: np.ndarray,
            config: PlannerConfig) -> Tuple[Optional[Column], float]:
    """Return the column of one region: footprint and split height (whole layers up)."""
    triangles = shapely.polygons(mesh.vertices[mesh.faces[faces]][:, :, :2])
    footprint = shapely.union_all(triangles[shapely.area(triangles) > 0]).buffer(0)
    if footprint.is_empty:
        return None, 0.0
    if footprint.geom_type != 'Polygon':
        footprint = max(footprint.geoms, key=lambda g: g.area)
    mask = np.zeros(len(mesh.faces), dtype=bool)
    mask[faces] = True
    z0, h = mesh.bounds[0, 2], config.layer_height_mm
    z_low = mesh.vertices[mesh.faces[faces]][:, :, 2].min()
    z_f = float(z0 + math.floor((z_low - z0) / h + 1e-6) * h)
    return Column(faces=mask, footprint=footprint), z_f


def _clear_above(mesh: trimesh.Trimesh, faces: np.ndarray, column: Column) -> bool:
    """Tell whether no other upward face lies inside the footprint above the region's base."""
    others = np.ones(len(mesh.faces), dtype=bool)
    others[faces] = False
    others &= mesh.face_normals[:, 2] > 0
    centres = mesh.triangles_center[others]
    base = mesh.vertices[mesh.faces[faces]][:, :, 2].min()
    inner = column.footprint.buffer(-1e-3)
    above = centres[:, 2] > base + 1e-6
    if not above.any() or inner.is_empty:
        return True
    return not shapely.contains_xy(inner, centres[above, 0], centres[above, 1]).any()


def _rests(mesh: trimesh.Trimesh, column: Column, z_f: float, config: PlannerConfig) -> bool:
    """Tell whether most of the footprint is solid half a layer below the split height."""
    if z_f <= mesh.bounds[0, 2] + 1e-9:
        return True
    below = shapely.union_all(_sections(mesh, [z_f - 0.5 * config.layer_height_mm])[0])
    area = column.footprint.area
    return area > 0 and column.footprint.intersection(below).area >= SUPPORTED * area


def _flat_sections(mesh: trimesh.Trimesh, columns: List[Tuple[Column, float]],
                   config: PlannerConfig) -> List[Tuple[float, List[Polygon]]]:
    """Flat sections (z, polygons) at (k + 1/2)·h above the bed, outside the columns."""
    z0, z1 = mesh.bounds[:, 2]
    h = config.layer_height_mm
    heights = z0 + (np.arange(int(math.ceil((z1 - z0) / h))) + 0.5) * h
    return [(float(z), _flat_section(section, z, columns, config))
            for z, section in zip(heights, _sections(mesh, heights))]


def _sections(mesh: trimesh.Trimesh, heights: np.ndarray) -> List[Tuple[Polygon, ...]]:
    """Cross-sections of the solid at the given heights as XY polygons, cut in one pass."""
    cuts = mesh.section_multiplane(plane_origin=[0.0, 0.0, 0.0],
                                   plane_normal=[0.0, 0.0, 1.0], heights=list(heights))
    return [section_polygons(cut) for cut in cuts]


def _stacks(sections: List[Tuple[float, List[Polygon]]],
            thickness: Optional[float] = None) -> List[SubVolume]:
    """Group flat sections (z, polygons), bottom up, into stacks that neither split nor merge.

    ``thickness`` is the slab each section fills (None: the layer height).

    A piece continues the stack of the one piece under it that it overlaps when that piece has
    no other piece over it; otherwise it starts a new stack resting on those under it.
    """
    stacks: List[SubVolume] = []
    previous: List[Tuple[Polygon, int]] = []
    for z, polygons in sections:
        below = [[j for j, (p, _) in enumerate(previous) if p.intersects(q)] for q in polygons]
        above = [sum(1 for b in below if j in b) for j in range(len(previous))]
        current = []
        for q, supports in zip(polygons, below):
            owner = previous[supports[0]][1] if len(supports) == 1 else None
            if owner is not None and above[supports[0]] == 1:
                stack = stacks[owner]
            else:
                stack = SubVolume(len(stacks), 'flat',
                                  rests_on=sorted({previous[j][1] for j in supports}))
                stacks.append(stack)
            stack.layers.append(Layer(index=0, kind='flat', height_mm=z, polygons=(q,),
                                      thickness_mm=thickness))
            current.append((q, stack.index))
        previous = current
    return stacks


def _flat_section(polygons: Tuple[Polygon, ...], z: float,
                  columns: List[Tuple[Column, float]], config: PlannerConfig) -> List[Polygon]:
    """Return the section at z without the columns standing there, pieces wide enough."""
    section = shapely.union_all(polygons)
    for column, z_f in columns:
        if z > z_f:
            section = section.difference(column.footprint)
    parts = getattr(section, 'geoms', [section])
    return [p for p in parts if p.geom_type == 'Polygon' and not p.is_empty
            and not p.buffer(-0.5 * SLIVER * config.path_spacing_mm).is_empty]


def _without_specks(layer: Layer, config: PlannerConfig) -> Optional[Layer]:
    """Drop the pieces of a column's curved layer smaller than a few beads (rim specks).

    Where a level set meets the column's footprint or split height it can leave specks that
    no ring fits in but that would each cost a travel move; None when nothing is left.
    """
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(layer.vertices, layer.faces, process=False).face_adjacency,
        node_count=len(layer.faces))
    area = np.bincount(labels, weights=triangle_areas(layer.vertices, layer.faces))
    keep = area[labels] >= SPECK_BEADS * config.path_spacing_mm ** 2
    if keep.all():
        return layer
    if not keep.any():
        return None
    return replace(layer, faces=layer.faces[keep])


def _under(volume: SubVolume, column: Column, z_f: float, h: float) -> bool:
    """Tell whether a flat stack has a layer just below z_f that meets the column's footprint."""
    return any(z_f - h <= layer.height_mm < z_f and layer.polygons[0].intersects(column.footprint)
               for layer in volume.layers)


def _print_order(volumes: List[SubVolume], config: PlannerConfig) -> Tuple[List[SubVolume], int]:
    """Depth-first print order under the nozzle clearance check; also count forced conflicts.

    Of the sub-volumes whose supports are printed, those resting on the last one come first,
    lowest first; the first that the nozzle can print without hitting printed material, and
    after which the next few candidates still can, is taken.  When none can, the first is
    taken anyway and counted as a clearance conflict.
    """
    clearance = Clearance(volumes, config)
    done: List[SubVolume] = []
    conflicts = 0
    todo = list(volumes)
    while todo:
        printed = {d.index for d in done}
        ready = [v for v in todo if all(r in printed for r in v.rests_on)] or todo
        last = done[-1].index if done else None
        ready.sort(key=lambda v: (last not in v.rests_on, v.bottom))
        clear = [v for v in ready if clearance.allows(v)]
        if not clear:
            conflicts += 1
        chosen = next((v for v in clear[:LOOKAHEAD]
                       if all(clearance.allows(w, v) for w in clear if w is not v)),
                      (clear or ready)[0])
        todo.remove(chosen)
        done.append(chosen)
        clearance.add(chosen)
    return done, conflicts


class Clearance:
    """Printed material as a height map, and where a vertical nozzle tip may still go.

    The nozzle is a cone of half-angle ``nozzle_cone_deg`` from its tip up to
    ``nozzle_length_mm``, then its holder, a cylinder of ``holder_radius_mm``.  Material of
    height H at horizontal distance d keeps the tip above H - min(d / tan(angle), length)
    within the holder's radius: a grey dilation of the height map.
    """

    def __init__(self, volumes: List[SubVolume], config: PlannerConfig) -> None:
        """Grid the XY box of all sub-volumes at a cell size fine enough for the cone."""
        points = np.concatenate([v.samples(SAMPLES) for v in volumes])
        self.origin = points[:, :2].min(axis=0) - config.holder_radius_mm
        extent = points[:, :2].max(axis=0) + config.holder_radius_mm - self.origin
        self.cell = max(float(extent.max()) / GRID_CELLS, 1.0)
        self.height = np.full(np.ceil(extent / self.cell).astype(int) + 1, -np.inf)
        reach = int(math.ceil(config.holder_radius_mm / self.cell))
        offset = np.arange(-reach, reach + 1) * self.cell
        d = np.hypot(*np.meshgrid(offset, offset, indexing='ij'))
        tangent = math.tan(math.radians(config.nozzle_cone_deg))
        self.structure = np.where(d <= config.holder_radius_mm,
                                  -np.minimum(d / tangent, config.nozzle_length_mm), -1e9)
        self.tolerance = config.layer_height_mm
        self.allowed = np.full(self.height.shape, -np.inf)

    def _cells(self, points: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Grid indices of XY points."""
        ij = np.floor((points[:, :2] - self.origin) / self.cell).astype(int)
        return ij[:, 0], ij[:, 1]

    def _heights(self, volume: SubVolume, height: np.ndarray) -> np.ndarray:
        """Return the height map with a sub-volume's material added."""
        points = volume.samples(4 * SAMPLES)
        i, j = self._cells(points)
        height = height.copy()
        np.maximum.at(height, (i, j), points[:, 2])
        return height

    def _allowed(self, height: np.ndarray) -> np.ndarray:
        """Lowest nozzle tip height allowed per cell for a height map."""
        finite = np.where(np.isfinite(height), height, -1e9)
        return grey_dilation(finite, structure=self.structure, mode='constant', cval=-1e9)

    def allows(self, volume: SubVolume, after: Optional[SubVolume] = None) -> bool:
        """Tell whether the nozzle can print ``volume`` now (or once ``after`` is printed)."""
        allowed = self.allowed if after is None else self._allowed(
            self._heights(after, self.height))
        points = volume.samples(SAMPLES)
        i, j = self._cells(points)
        return bool((points[:, 2] + self.tolerance >= allowed[i, j]).all())

    def add(self, volume: SubVolume) -> None:
        """Record a printed sub-volume."""
        self.height = self._heights(volume, self.height)
        self.allowed = self._allowed(self.height)


def _row(volume: SubVolume) -> dict:
    """Return the summary row of a sub-volume: its layers and their kinds."""
    kinds = [layer.kind for layer in volume.layers]
    return {'index': volume.index, 'kind': volume.kind, 'layers': len(kinds),
            'flat_layers': kinds.count('flat'), 'curved_layers': kinds.count('curved'),
            'first_layer': volume.layers[0].index if kinds else None,
            'rests_on': list(volume.rests_on)}


def _lowest(layer: Layer) -> float:
    """Lowest z of a layer, mm."""
    return float(layer.height_mm) if layer.kind == 'flat' else float(layer.vertices[:, 2].min())


def _layer_points(layer: Layer) -> np.ndarray:
    """Points (k, 3) on a layer: polygon vertices at its height, or its mesh vertices, mm."""
    if layer.kind == 'curved':
        return layer.vertices
    rings = [np.asarray(p.exterior.coords) for p in layer.polygons]
    xy = np.concatenate(rings) if rings else np.zeros((0, 2))
    return np.column_stack([xy[:, :2], np.full(len(xy), layer.height_mm)])
