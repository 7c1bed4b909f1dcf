# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 2: split the part into printable sub-volumes, each with its own layers, in print order.

This generalises the paper's mixed layers.  The upward regions of the part's surface (connected
faces that face up and that the nozzle can follow, within ``max_tilt_deg``; horizontal faces
inside them, a peak's, a valley's or a saddle's, do not split them) are found.  A part with at
most one such region gets the mixed layers of :mod:`layers` (flat up to the top cap, curved
above; a graded skin, :mod:`graded`, where those would fall apart).  With several, each region
whose base rests on the part gets a column of curved layers following that region alone:
above its lowest point where nothing else of the part covers it, a skin under it where
something does (:mod:`covered`); the rest of the part is sliced flat, and the flat pieces are
grouped into stacks (sub-volumes) that split or merge only where the sections do, or end
where a skin is printed.  Sub-volumes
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
from scipy.spatial import cKDTree
import shapely
from shapely.geometry import Polygon
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry.connect import BRIDGE
from curved_deposition.geometry.covered import Ceiling
from curved_deposition.geometry.layers import (ALONE, build_layers, Column, curved_layers,
                                               graded_skin, Layer, plane_sections, Share,
                                               slab_levels, step_heights, STEP_LEVEL, top_cap,
                                               upper_surface)
from curved_deposition.geometry.meshtools import boundary_edges, face_components, triangle_areas
from curved_deposition.geometry.pieces import rimmed_components

LOG = logging.getLogger(__name__)
Progress = Callable[[str, float], None]
Supports = Callable[[Layer, List[Layer]], List[Tuple[int, float]]]
MIN_REGION_BEADS = 25.0   # an upward region smaller than this many bead squares prints flat
GROW = 2.0                # a column's footprint reaches this many beads past its region
GROW_STEPS = 4            # ... in this many steps, so that neighbours share the band between
SLIVER = 1.0              # flat pieces narrower than this many beads are left out
SPECK_BEADS = 4.0         # column layer pieces under this many bead squares are left out
SUPPORTED = 0.5           # a column rests on the part when this share of its footprint does
SAMPLES = 1500            # points per sub-volume for the nozzle clearance check
GRID_CELLS = 120          # cells along the longer side of the clearance height map (>= 1 mm)
LOOKAHEAD = 4             # candidates tried for not blocking the next ones
CONTACT = 0.1             # a curved piece rests on one under it holding this share of it
SHALLOW = 0.65            # curved layers less deep than this x the top cap's span: graded
SOLID = 0.9               # ... and the section under it covers this share of its shadow
SKIN_STACKS = 4           # skins that cut the flat part into more stacks than this many per
#                           skin (and one) are given up: the 94k-face ball's six gave 260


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


def decompose(mesh: trimesh.Trimesh, config: PlannerConfig, progress: Optional[Progress] = None,
              share: Share = ALONE) -> Tuple[List[Layer], List[dict], dict]:
    """All layers in print order, the sub-volumes they form (summary rows) and build stats.

    ``share`` shares the curved layers' work out (``layers.curved_layers``).
    """
    columns = _columns(mesh, config) if config.layer_method != 'flat' else []
    if len(columns) < 2:
        return _mixed(mesh, config, progress, share)
    volumes = _flat_volumes(mesh, columns, config)
    skins = sum(column.ceiling is not None for column, _ in columns)
    if skins and len(volumes) > SKIN_STACKS * (skins + 1):
        LOG.info('%d flat stacks around %d skins: the covered regions are sliced flat',
                 len(volumes), skins)
        columns = [(c, z) for c, z in columns if c.ceiling is None]
        if len(columns) < 2:
            return _mixed(mesh, config, progress, share)
        volumes = _flat_volumes(mesh, columns, config)
    for column, z_f in columns:
        layers, _ = curved_layers(mesh, z_f, config, progress, column=column, share=share)
        layers = [kept for kept in (_without_specks(layer, config) for layer in layers)
                  if kept is not None]
        rests = [v.index for v in volumes
                 if v.kind == 'flat' and _under(v, column, z_f, config.layer_height_mm)]
        if column.ceiling is not None:   # a skin rests on the flat layers it ends on
            rests = [v.index for v in volumes if v.kind == 'flat' and any(
                z_f - config.layer_height_mm <= layer.height_mm < column.ceiling.top
                and layer.polygons[0].intersects(column.footprint) for layer in v.layers)]
        stacks = _column_stacks(layers, rests, len(volumes), config.layer_height_mm)
        if column.ceiling is not None:
            _rest_over(volumes, stacks, column, config.layer_height_mm)
        volumes.extend(stacks)
    order, conflicts = _print_order(volumes, config)
    layers, rows = _in_order(order)
    if not layers:
        raise PlanError('the part yields no layers: is it thinner than one layer height?')
    return layers, rows, {'split_height_mm': min(z for _, z in columns),
                          'curved_method': config.layer_method,
                          'clearance_conflicts': conflicts}


def _flat_volumes(mesh: trimesh.Trimesh, columns: List[Tuple[Column, float]],
                  config: PlannerConfig) -> List[SubVolume]:
    """Return the flat stacks of the part outside its columns (and skins)."""
    return _stacks([[_flat(z, p, t) for p in polygons]
                    for z, t, polygons in _flat_sections(mesh, columns, config)],
                   _overlaps(config.path_spacing_mm), breaks=_breaks(columns))


def _mixed(mesh: trimesh.Trimesh, config: PlannerConfig, progress: Optional[Progress],
           share: Share) -> Tuple[List[Layer], List[dict], dict]:
    """Return the paper's mixed layers, their flat part in stacks printed depth first.

    The layers are those of :func:`layers.build_layers`; where a flat section falls apart (the
    legs of a letter, separate bodies) each leg is a stack of its own, so it is printed up to
    where the legs meet before the nozzle moves to the next, instead of once per layer.  Where
    the curved layers fall apart into islands (under the peaks of a top with valleys and
    saddles), the top gets a graded skin instead (:mod:`graded`) when that gives fewer
    sub-volumes: one cap over one flat stack; so it does, with as many, where they reach less
    than SHALLOW of the top cap's height span deep (bumps and dips on a plateau: one layer
    under the plateau, the dips filled flat).
    """
    layers, stats = build_layers(mesh, config, progress, share)
    volumes = _mixed_volumes(layers, config)
    split = sum(v.kind == 'curved' for v in volumes) > 1
    shallow = 'max_depth_mm' in stats and _shallow(mesh, config, stats)
    skin = graded_skin(mesh, config) if (split or shallow) and \
        config.layer_method == 'level_set' else None
    if skin is not None:
        graded, graded_stats = build_layers(mesh, config, progress, share, skin)
        graded_volumes = _mixed_volumes(graded, config)
        if len(graded_volumes) < len(volumes) + shallow:
            volumes, stats = graded_volumes, graded_stats
    order, conflicts = _print_order(volumes, config) if len(volumes) > 1 else (volumes, 0)
    return _in_order(order) + (dict(stats, clearance_conflicts=conflicts),)


def _shallow(mesh: trimesh.Trimesh, config: PlannerConfig, stats: dict) -> bool:
    """Tell whether the mixed curved layers are shallow under a solid top cap.

    Shallow: less deep than SHALLOW x the cap's height span.  Solid: the section under the
    split height covers the cap's shadow (not a shell's dome over its cavity).
    """
    cap = top_cap(mesh, upper_surface(mesh, config))
    if stats['max_depth_mm'] >= SHALLOW * np.ptp(mesh.vertices[mesh.faces[cap]][:, :, 2]):
        return False
    shadow = float((mesh.area_faces[cap] * mesh.face_normals[cap, 2]).sum())
    below = plane_sections(mesh, [stats['split_height_mm'] - 0.5 * config.layer_height_mm])
    return sum(p.area for p in below[0]) >= SOLID * shadow


def _mixed_volumes(layers: List[Layer], config: PlannerConfig) -> List[SubVolume]:
    """Group mixed layers into sub-volumes: stacks of flat pieces, then the curved ones."""
    flat = [layer for layer in layers if layer.kind == 'flat']
    volumes = _stacks([[_flat(layer.height_mm, p, layer.thickness_mm) for p in layer.polygons]
                       for layer in flat], _overlaps(config.path_spacing_mm))
    curved = [layer for layer in layers if layer.kind == 'curved']
    if curved:
        top = max((layer.height_mm for layer in flat), default=None)
        rests = [v.index for v in volumes if top is not None and v.layers[-1].height_mm == top]
        volumes.extend(_column_stacks(curved, rests, len(volumes), config.layer_height_mm))
    return volumes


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

    Regions keep their near-horizontal faces (a peak's, a valley's, a saddle's) but not
    level ones (a plateau or a step, which flat layers finish exactly and which would join
    the bosses standing on a slab into one region).  A region qualifies when it is large
    enough and it rests on the part (most of its
    footprint is solid just below its lowest point).  One that something else of the part
    lies above gets a ceiling (:mod:`covered`): its layers stay under it.  Two whose
    footprints overlap are both left flat unless one lies wholly under the other.
    """
    nz = mesh.face_normals[:, 2]
    steep = math.cos(math.radians(config.max_tilt_deg))
    level = (nz >= config.horizontal_normal_z) & (
        np.ptp(mesh.vertices[mesh.faces][:, :, 2], axis=1) <= STEP_LEVEL)
    candidate = upper_surface(mesh, config) & (nz >= steep) & ~level
    if not candidate.any():
        return []
    index, labels = face_components(mesh, candidate)
    regions = [index[labels == label] for label in np.unique(labels)]
    bead = config.path_spacing_mm ** 2
    curved = np.where(nz < config.horizontal_normal_z, mesh.area_faces, 0.0)
    regions = [r for r in regions if curved[r].sum() >= MIN_REGION_BEADS * bead]
    if len(regions) < 2:
        return [(None, 0.0)] * len(regions)
    columns = []
    for faces in regions:
        column, z_f = _column(mesh, faces, config)
        if column is None or not _rests(mesh, column, z_f, config):
            continue
        if not _clear_above(mesh, faces, column):
            if not _skin_fits(mesh, faces, column, config):
                continue
            column, z_f = _covered(mesh, faces, column, config)
        columns.append((column, z_f))
    columns = [(c, z) for c, z in columns
               if not any(c is not d and c.footprint.intersection(d.footprint).area > bead
                          and not _under_other(c, z, d, e) for d, e in columns)]
    return sorted(_grown(columns, GROW * config.path_spacing_mm), key=lambda cz: cz[1])


def _covered(mesh: trimesh.Trimesh, faces: np.ndarray, column: Column,
             config: PlannerConfig) -> Tuple[Column, float]:
    """Return a covered region's column: a skin of ``skin_layers`` under its ceiling.

    Its split height is the skin's lowest point (no slab boundary: the flat layers end
    along the skin's floor, ``Ceiling.taken``).
    """
    ceiling = Ceiling(mesh.vertices[mesh.faces[faces]],
                      config.skin_layers * config.layer_height_mm)
    return replace(column, ceiling=ceiling), max(ceiling.bottom, float(mesh.bounds[0, 2]))


def _skin_fits(mesh: trimesh.Trimesh, faces: np.ndarray, column: Column,
               config: PlannerConfig) -> bool:
    """Tell whether a covered region wants a skin and is wide enough for one.

    It wants one when most of its area is not horizontal (flat layers finish a level ledge
    exactly, as the slab under two bosses); it is wide enough when twice the footprint's area
    over its perimeter is at least twice the skin's depth (the 3.3 mm queen's collar, 0.9 mm
    wide, is not).
    """
    area = mesh.area_faces[faces]
    sloped = area[mesh.face_normals[faces, 2] < config.horizontal_normal_z].sum()
    footprint = column.footprint
    width = 2.0 * footprint.area / max(footprint.length, 1e-12)
    return sloped >= 0.5 * area.sum() and \
        width >= 2.0 * config.skin_layers * config.layer_height_mm


def _under_other(column: Column, z_f: float, other: Column, other_z_f: float) -> bool:
    """Tell whether one of two columns lies wholly under the other's split height."""
    return (column.ceiling is not None and column.ceiling.top <= other_z_f) or \
        (other.ceiling is not None and other.ceiling.top <= z_f)


def _breaks(columns: List[Tuple[Column, float]], all_z_f: bool = False) -> Tuple[float, ...]:
    """Heights where flat stacks end: a covered column's ceiling top.

    There its skin is printed between the flat layers under and beside it and those above
    it, which would otherwise be one stack printed before it (the nozzle then hits the part
    above the skin).  With ``all_z_f`` also the open columns' split heights (where slabs
    must end as well).
    """
    return tuple(column.ceiling.top if column.ceiling is not None else z_f
                 for column, z_f in columns if all_z_f or column.ceiling is not None)


def _grown(columns: List[Tuple[Column, float]], by: float) -> List[Tuple[Column, float]]:
    """Widen each footprint by ``by`` over the steep rim band, sharing a contested band.

    The footprints grow in GROW_STEPS equal steps, each into what no other holds yet, so where
    two columns' bands meet they split the gap between them about midway instead of leaving a
    sliver of flat layers (one more sub-volume and travel move) between the two.
    Covered columns keep their footprint (their rim band is the part above them).
    """
    footprints = [c.footprint for c, _ in columns]
    open_ = [c.ceiling is None for c, _ in columns]
    for _ in range(GROW_STEPS):
        footprints = [footprint if not open_[i] else _largest(
            footprint.buffer(by / GROW_STEPS).difference(shapely.union_all(
                [f for j, f in enumerate(footprints) if j != i and open_[j]])).union(
                    footprint).buffer(0))
            for i, footprint in enumerate(footprints)]
    return [(replace(column, footprint=footprint), z_f)
            for (column, z_f), footprint in zip(columns, footprints)]


def _largest(shape) -> Polygon:
    """Return a polygon itself, or the largest polygon of a collection."""
    if shape.geom_type == 'Polygon':
        return shape
    return max((g for g in shape.geoms if g.geom_type == 'Polygon'), key=lambda g: g.area)


def _column(mesh: trimesh.Trimesh, faces: np.ndarray,
            config: PlannerConfig) -> Tuple[Optional[Column], float]:
    """Return the column of one region: footprint and split height (whole layers up)."""
    triangles = shapely.polygons(mesh.vertices[mesh.faces[faces]][:, :, :2])
    footprint = shapely.union_all(triangles[shapely.area(triangles) > 0]).buffer(0)
    if footprint.is_empty:
        return None, 0.0
    footprint = _largest(footprint)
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
    below = shapely.union_all(plane_sections(mesh, [z_f - 0.5 * config.layer_height_mm])[0])
    area = column.footprint.area
    return area > 0 and column.footprint.intersection(below).area >= SUPPORTED * area


def _flat_sections(mesh: trimesh.Trimesh, columns: List[Tuple[Column, float]],
                   config: PlannerConfig) -> List[Tuple[float, float, List[Polygon]]]:
    """Flat sections (z, slab, polygons) mid-slab, outside the columns.

    Slab boundaries fall on the columns' split heights, covered columns' ceiling tops and the
    part's steps (``layers.slab_levels``).
    """
    z0, z1 = mesh.bounds[:, 2]
    heights, slabs = slab_levels(z0, z1, config.layer_height_mm, _breaks(columns, all_z_f=True),
                                 step_heights(mesh, config))
    return [(float(z), float(t), _flat_section(section, z, columns, config))
            for z, t, section in zip(heights, slabs, plane_sections(mesh, heights))]


def _stacks(levels: List[List[Layer]], supports: Supports, kind: str = 'flat', first: int = 0,
            forks_continue: bool = False, breaks: Tuple[float, ...] = ()) -> List[SubVolume]:
    """Group layer pieces, bottom up, into stacks that split or merge only at their ends.

    levels : per layer, its pieces (one-piece layers); numbering starts at ``first``.
    ``supports`` gives the pieces under a piece that it rests on, with how much.  A piece that
    rests on one piece only continues that piece's stack when nothing else rests on it, or,
    with ``forks_continue``, when of the pieces resting on it alone it rests on it most (a
    column's main layer goes on past the rim sliver that forks off it); any other piece starts
    a new stack resting on those under it; so does every piece of the first level above one
    of the heights ``breaks`` (flat levels only).
    """
    stacks: List[SubVolume] = []
    previous: List[Tuple[Layer, int]] = []
    for pieces in levels:
        below = [supports(q, [p for p, _ in previous]) for q in pieces]
        heirs = _heirs(below, len(previous), forks_continue)
        if pieces and previous and any(previous[0][0].height_mm < b <= pieces[0].height_mm
                                       for b in breaks):
            heirs = {}
        current = []
        for i, (layer, under) in enumerate(zip(pieces, below)):
            if i in heirs:
                stack = stacks[previous[heirs[i]][1] - first]
            else:
                stack = SubVolume(first + len(stacks), kind,
                                  rests_on=sorted({previous[j][1] for j, _ in under}))
                stacks.append(stack)
            stack.layers.append(layer)
            current.append((layer, stack.index))
        previous = current
    return stacks


def _heirs(below: List[List[Tuple[int, float]]], count: int, forks_continue: bool) -> dict:
    """Map each piece that continues a stack to the piece under it (see ``_stacks``)."""
    resting = np.zeros(count, dtype=int)
    alone: dict = {}
    for i, under in enumerate(below):
        for j, _ in under:
            resting[j] += 1
        if len(under) == 1:
            alone.setdefault(under[0][0], []).append((under[0][1], i))
    return {max(pieces)[1]: j for j, pieces in alone.items()
            if resting[j] == 1 or forks_continue}


def _overlaps(spacing: float) -> Supports:
    """Supports of a flat piece: the pieces under it that it overlaps half a bead wide.

    The width of an overlap is twice its area over its perimeter; the piece overlapped most
    counts too.  A contact narrower than that carries no bead, but would otherwise merge
    stacks that touch along a rim into one-layer sub-volumes.
    """
    def supports(piece: Layer, under: List[Layer]) -> List[Tuple[int, float]]:
        q = piece.polygons[0]
        touching = [j for j, p in enumerate(under) if p.polygons[0].intersects(q)]
        common = [under[j].polygons[0].intersection(q) for j in touching]
        area = np.array([c.area for c in common])
        width = 2.0 * area / np.maximum([c.length for c in common], 1e-12)
        keep = (width >= 0.5 * spacing) | (area == area.max(initial=0.0))
        return [(j, float(a)) for j, a, kept in zip(touching, area, keep) if kept]
    return supports


def _contacts(height: float) -> Supports:
    """Supports of a curved piece: the pieces under it that hold CONTACT of its vertices.

    A vertex is held when a vertex of the piece under it lies within 1.5 layer heights (the
    next level set is one layer height away along its normal); the piece holding most counts
    too.  Measured in 3D, as a steep rim sliver beside a column's main layer has next to no
    XY shadow to overlap; the k-d trees, built for one query each, are unbalanced with leaves
    of 32 (the same distances, a fifth less time on the dome).
    """
    def supports(piece: Layer, under: List[Layer]) -> List[Tuple[int, float]]:
        reach = 1.5 * height
        share = np.array([float((cKDTree(p.vertices, leafsize=32, balanced_tree=False).query(
            piece.vertices, distance_upper_bound=reach)[0] <= reach).mean()) for p in under])
        keep = (share >= CONTACT) | ((share == share.max(initial=0.0)) & (share > 0))
        return [(j, float(share[j])) for j in np.flatnonzero(keep)]
    return supports


def _flat(z: float, polygon: Polygon, thickness: Optional[float] = None) -> Layer:
    """Return a flat layer of one polygon at height z, filling a slab ``thickness`` thick."""
    return Layer(index=0, kind='flat', height_mm=z, polygons=(polygon,), thickness_mm=thickness)


def _column_stacks(layers: List[Layer], rests: List[int], first: int,
                   height: float) -> List[SubVolume]:
    """Split a column's curved layers into stacks of their connected pieces (see ``_stacks``).

    Where a column's layers fall apart (bumps rising above its split height, slivers on its
    steep rim) each part is printed up to where they meet before the nozzle moves to the
    next, instead of travelling between the parts on every layer; stacks that start on
    nothing of the column rest on the flat stacks under it (``rests``).
    """
    stacks = _stacks([_pieces(layer) for layer in layers], _contacts(height), 'curved', first,
                     forks_continue=True)
    for stack in stacks:
        stack.rests_on = stack.rests_on or list(rests)
    return stacks


def _pieces(layer: Layer) -> List[Layer]:
    """Return the connected pieces of a curved layer, each a layer with its own vertices.

    Each knows its rim, so that filling it does not look for its pieces again; a layer that is
    one piece stays as it is (it knows its rim only where it has no pinched or unused vertex).
    """
    pieces = list(rimmed_components(layer.vertices, layer.faces, layer.normals))
    if len(pieces) > 1:
        return [replace(layer, vertices=v, faces=f, normals=n, rim=rim) for v, f, n, rim in pieces]
    vertices, faces, _, rim = pieces[0]
    same = len(vertices) == len(layer.vertices) and np.array_equal(faces, layer.faces)
    return [replace(layer, rim=rim) if same else layer]


def _flat_section(polygons: Tuple[Polygon, ...], z: float,
                  columns: List[Tuple[Column, float]], config: PlannerConfig) -> List[Polygon]:
    """Return the section at z without the columns standing there, pieces wide enough."""
    section = shapely.union_all(polygons)
    for column, z_f in columns:
        if z > z_f:
            section = section.difference(column.footprint if column.ceiling is None
                                         else column.ceiling.taken(z))
    parts = getattr(section, 'geoms', [section])
    return [p for p in parts if p.geom_type == 'Polygon' and not p.is_empty
            and not p.buffer(-0.5 * SLIVER * config.path_spacing_mm).is_empty]


def _without_specks(layer: Layer, config: PlannerConfig) -> Optional[Layer]:
    """Drop the pieces of a column's curved layer smaller than a few beads or thinner than one.

    Where a level set meets the column's footprint or split height it can leave specks, and
    along a steep rim ribbons, that no ring fits in (a ribbon's width, twice its area over its
    rim's length, under a sliver; a disk that passes this is still under the speck area) but
    that would each cost a sub-volume and a travel move; None when nothing is left.
    """
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(layer.vertices, layer.faces, process=False).face_adjacency,
        node_count=len(layer.faces))
    area = np.bincount(labels, weights=triangle_areas(layer.vertices, layer.faces))
    rim = boundary_edges(layer.faces)
    owner = np.zeros(len(layer.vertices), dtype=int)
    owner[layer.faces.ravel()] = np.repeat(labels, 3)
    length = np.bincount(owner[rim[:, 0]], minlength=len(area), weights=np.linalg.norm(
        layer.vertices[rim[:, 0]] - layer.vertices[rim[:, 1]], axis=1))
    spacing = config.path_spacing_mm
    wide = 2.0 * area >= SLIVER * spacing * length
    keep = (area >= SPECK_BEADS * spacing ** 2)[labels] & wide[labels]
    if keep.all():
        return layer
    if not keep.any():
        return None
    return replace(layer, faces=layer.faces[keep])


def _rest_over(volumes: List[SubVolume], stacks: List[SubVolume], column: Column,
               h: float) -> None:
    """Make the flat stacks that start on a covered column's top rest on its stacks."""
    top, near = column.ceiling.top, column.footprint.buffer(h)
    for volume in volumes:
        first = volume.layers[0]
        if volume.kind == 'flat' and top < first.height_mm <= top + h and \
                first.polygons[0].intersects(near):
            volume.rests_on = sorted(set(volume.rests_on) | {s.index for s in stacks})


def _under(volume: SubVolume, column: Column, z_f: float, h: float) -> bool:
    """Tell whether a flat stack has a layer just below z_f that meets the column's footprint."""
    return any(z_f - h <= layer.height_mm < z_f and layer.polygons[0].intersects(column.footprint)
               for layer in volume.layers)


def _print_order(volumes: List[SubVolume], config: PlannerConfig) -> Tuple[List[SubVolume], int]:
    """Depth-first print order under the nozzle clearance check; also count forced conflicts.

    Of the sub-volumes whose supports are printed, those resting on the last one come first,
    then those whose first layer the last one's top layer comes within a bridge of (the move
    between them can deposit), lowest first; the first that the nozzle can print without
    hitting printed material, and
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
        last = done[-1] if done else None
        reach = BRIDGE * config.path_spacing_mm
        gap = _gaps_from(last.layers[-1]) if last else None
        ready.sort(key=lambda v: (last is None or last.index not in v.rests_on,
                                  gap is None or gap(v.layers[0]) > reach, v.bottom))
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


def _gaps_from(below: Layer) -> Callable[[Layer], float]:
    """Shortest distance from a layer to others, mm (polygon interiors count for flat ones).

    What it needs of ``below``, its outline or its k-d tree, is built once for all the others.
    """
    if below.kind == 'flat':
        outline = shapely.union_all(below.polygons)
        return lambda above: _flat_gap(outline, below.height_mm, _layer_points(above))
    tree = cKDTree(below.vertices)

    def gap(above: Layer) -> float:
        if above.kind == 'curved':
            return float(tree.query(above.vertices)[0].min())
        return _flat_gap(shapely.union_all(above.polygons), above.height_mm, below.vertices)
    return gap


def _flat_gap(outline, height: float, points: np.ndarray) -> float:
    """Shortest distance, mm, from points (k, 3) to a flat layer's outline at ``height``."""
    across = shapely.distance(outline, shapely.points(points[:, :2]))
    return float(np.hypot(across, points[:, 2] - height).min())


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
