# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 6: join the filled layers bottom to top into ONE continuous path with nozzle axes."""

from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist
import trimesh

from curved_deposition.clock import StageClock
from curved_deposition.config import PlannerConfig
from curved_deposition.geometry.axis import (
    MAX_TURN_DEG, smooth_axes, split_rows, turn_splits, unit, Z)
from curved_deposition.geometry.axis_fit import least_acceleration_axes
from curved_deposition.geometry.connect import BRIDGE, Rings, walk_end
from curved_deposition.geometry.layers import Layer, RING_SQUEEZE, RING_STRETCH, step_heights
from curved_deposition.geometry.mapping import densify, thin
from curved_deposition.geometry.meshtools import split_segments
from curved_deposition.geometry.pieces import LayerPiece


@dataclass(frozen=True)
class Toolpath:
    """One continuous deposition path in the part frame.

    points : (n, 3) float, mm, execution order
    axes : (n, 3) float, unit nozzle axis (pointing away from deposited material)
    layer : (n,) int, layer index, 0 = printed first
    extrude : (n,) bool, True when the move from row i-1 to row i deposits material
    normals : (n, 3) float, unit layer normal within the tilt limit, or None when the axes are
        the normals; the axes stay within ``axis_tolerance_deg`` of them
    """

    points: np.ndarray
    axes: np.ndarray
    layer: np.ndarray
    extrude: np.ndarray
    normals: Optional[np.ndarray] = None

    @property
    def layer_normals(self) -> np.ndarray:
        """Return the unit layer normals (n, 3): ``normals``, or the axes if none were kept."""
        return self.axes if self.normals is None else self.normals

    @property
    def steps(self) -> np.ndarray:
        """Lengths of the n-1 moves between consecutive points, mm."""
        return np.linalg.norm(np.diff(self.points, axis=0), axis=1)

    @property
    def length_mm(self) -> float:
        """Total length of the depositing moves, mm."""
        return float(self.steps[self.extrude[1:]].sum())

    def rotated(self, rotation: np.ndarray) -> 'Toolpath':
        """Return the path with points and axes rotated by a (3, 3) matrix (e.g. back to Y-up)."""
        rotation = np.asarray(rotation, dtype=float)
        normals = None if self.normals is None else self.normals @ rotation.T
        return Toolpath(self.points @ rotation.T, self.axes @ rotation.T, self.layer,
                        self.extrude, normals)

    @property
    def travel_moves(self) -> int:
        """Count the travel moves: runs of consecutive non-depositing steps (0 if continuous)."""
        travel = ~self.extrude[1:]
        return int((travel & ~np.concatenate([[False], travel[:-1]])).sum())

    @property
    def travel_length_mm(self) -> float:
        """Total length of the non-depositing moves, mm."""
        return float(self.steps[~self.extrude[1:]].sum())


MAX_SEAMS = 256  # candidate start points per layer for the seam search
SPACING_TRIES = 5  # ring spacings tried across the bead's spread when fitting a piece's rings
FIT_TOLERANCE = 0.03  # a piece whose rings miss its slab volume by more has its spacing fitted
CHORD_TOLERANCE = 0.025  # x spacing: how far a thinned walk may stray from its samples
THIN_STEP = 0.95  # x spacing: the longest move thinning makes (densify splits longer ones)
ARRIVE_TOLERANCE = 0.025  # x spacing: a walk arrives from where the layer below was foreseen
#                           to end if that one ended this near it (``fill_layers``)


@dataclass(frozen=True)
class LayerPath:
    """One layer's mapped path.

    points (k, 3) mm, axes (k, 3) unit, extrude (k,) bool: the move into each point deposits,
    ring (k,) int ring depth (0 = outermost), the layer index and the longest depositing
    connection between its rings or pieces (3D chord, mm).
    """

    points: np.ndarray
    axes: np.ndarray
    extrude: np.ndarray
    ring: np.ndarray
    layer: int
    bridge_mm: float = 0.0

    @staticmethod
    def concatenate(pieces: List['LayerPath'], spacing: float) -> 'LayerPath':
        """Join the pieces of one layer; a hop longer than a bridge is travel."""
        extrude = [pieces[0].extrude]
        longest = max(p.bridge_mm for p in pieces)
        for before, piece in zip(pieces, pieces[1:]):
            flags = piece.extrude.copy()
            hop = float(np.linalg.norm(piece.points[0] - before.points[-1]))
            flags[0] = hop <= BRIDGE * spacing
            longest = max(longest, hop) if flags[0] else longest
            extrude.append(flags)
        return LayerPath(np.concatenate([p.points for p in pieces]),
                         np.concatenate([p.axes for p in pieces]), np.concatenate(extrude),
                         np.concatenate([p.ring for p in pieces]), pieces[0].layer, longest)


def limit_tilt(axes: np.ndarray, max_tilt_deg: float) -> np.ndarray:
    """Tilt unit axes (n, 3) back towards +Z where they lean more than ``max_tilt_deg``."""
    axes = np.asarray(axes, dtype=float)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    limit = np.radians(max_tilt_deg)
    tilt = np.arccos(np.clip(axes[:, 2], -1.0, 1.0))
    over = tilt > limit
    if over.any():
        horizontal = axes[over, :2]
        norm = np.linalg.norm(horizontal, axis=1, keepdims=True)
        direction = np.where(norm > 1e-12, horizontal / np.maximum(norm, 1e-12), [[1.0, 0.0]])
        axes[over, :2] = np.sin(limit) * direction
        axes[over, 2] = np.cos(limit)
    return axes


def _hop(start: np.ndarray, end: np.ndarray, axis_start: np.ndarray, axis_end: np.ndarray,
         max_step: float, height: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Intermediate points and axes of a hop, excluding both ends.

    Straight, or with a ``height`` up to it over the start, across, and down onto the end.
    """
    corners = [start, end] if height is None else [
        start, np.append(start[:2], height), np.append(end[:2], height), end]
    legs = [(a, b) for a, b in zip(corners, corners[1:]) if np.linalg.norm(b - a) > 0]
    if not legs:
        return np.zeros((0, 3)), np.zeros((0, 3))
    points = np.concatenate([a + split_segments([np.ceil(np.linalg.norm(b - a) / (
        0.98 * max_step))])[1][:, None] * (b - a) for a, b in legs])[1:]   # each leg's start
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(
        np.vstack([start, points, end]), axis=0), axis=1))])
    t = (along[1:-1] / along[-1])[:, None]
    axes = (1 - t) * axis_start + t * axis_end
    return points, axes / np.linalg.norm(axes, axis=1, keepdims=True)


class _Printed:
    """The layer paths' points in print order, to find printed material under a travel move."""

    def __init__(self, paths: List['LayerPath'], spacing: float) -> None:
        """Index the XY of every layer point (hop points are not material, so left out)."""
        self.points = np.concatenate([p.points for p in paths]) if paths else np.zeros((0, 3))
        self.order = np.cumsum([0] + [len(p.points) for p in paths])
        self.tree = None
        self.spacing = spacing

    def lift(self, start: np.ndarray, end: np.ndarray, before: int, lift: float
             ) -> Optional[float]:
        """Height a travel from start to end must rise to, or None when its line is clear.

        The line is clear when no point of the ``before`` layer paths printed before it lies
        within a spacing of it in XY and above it; otherwise the move rises ``lift`` over
        the highest such point and both ends.
        """
        if lift <= 0.0:
            return None
        if self.tree is None:
            self.tree = cKDTree(self.points[:, :2])
        steps = max(int(np.ceil(np.linalg.norm(end[:2] - start[:2]) / self.spacing)), 1)
        line = start + np.linspace(0.0, 1.0, steps + 1)[:, None] * (end - start)
        near = self.tree.query_ball_point(line[:, :2], self.spacing)
        top = np.array([self._highest(np.asarray(found, dtype=int), self.order[before])
                        for found in near])
        if not (top > line[:, 2] + 1e-6).any():
            return None
        return float(max(top.max(), start[2], end[2]) + lift)

    def _highest(self, found: np.ndarray, rows: int) -> float:
        """Highest z of the points ``found`` among the first ``rows`` (-inf when none)."""
        found = found[found < rows]
        return float(self.points[found, 2].max()) if len(found) else -np.inf


def join_layers(paths: List[LayerPath], config) -> Tuple[Toolpath, List[float]]:
    """Join layer paths bottom to top into one Toolpath with short depositing hops.

    Consecutive points end up at most one spacing apart; a layer hop longer than BRIDGE ×
    spacing is marked as travel rather than deposited. The nozzle axes are the layer normals
    smoothed along the path within their cone (:mod:`.axis`), with points added where they
    would turn by more than MAX_TURN_DEG in one move. A travel hop whose straight line would
    pass through printed material rises ``travel_lift_mm`` over it instead (``_Printed``).
    Also returns the straight length of each hop between layers, mm.
    """
    spacing = config.path_spacing_mm
    far = BRIDGE * spacing
    points, axes, layer, extrude, hops = [], [], [], [], []
    printed = _Printed(paths, spacing)
    for k, path in enumerate(paths):
        if points:
            start, end = points[-1][-1], path.points[0]
            hops.append(float(np.linalg.norm(end - start)))
            bridged = bool(np.linalg.norm(end - start) <= far)
            hop_points, hop_axes = _hop(start, end, axes[-1][-1], path.axes[0], spacing,
                                        None if bridged else
                                        printed.lift(start, end, k, config.travel_lift_mm))
            points.append(hop_points)
            axes.append(hop_axes)
            layer.append(np.full(len(hop_points), path.layer))
            extrude.append(np.full(len(hop_points), bridged))
            first = path.extrude.copy()
            first[0] = bridged
        else:
            first = path.extrude
        points.append(path.points)
        axes.append(path.axes)
        layer.append(np.full(len(path.points), path.layer))
        extrude.append(first)
    deposits = np.concatenate(extrude)
    deposits[0] = True
    points = np.concatenate(points)
    normals = limit_tilt(np.concatenate(axes), config.max_tilt_deg)
    axes = nozzle_axes(points, normals, np.concatenate(layer), config)
    move, fraction = turn_splits(axes, MAX_TURN_DEG)
    inside = fraction > 0.0                     # points added inside a move take its flags
    owner = np.append(np.where(inside, move + 1, move), len(points) - 1)
    rows = split_rows(np.hstack([points, axes, normals]), move, fraction)  # one gather, not 3
    return Toolpath(points=rows[:, :3], axes=unit(rows[:, 3:6]),
                    layer=np.concatenate(layer).astype(np.int64)[owner],
                    extrude=deposits[owner], normals=unit(rows[:, 6:])), hops


def nozzle_axes(points: np.ndarray, normals: np.ndarray, layer: np.ndarray,
                config: PlannerConfig) -> np.ndarray:
    """Axes (n, 3) of the joined path within the cone: ``axis_method`` chooses the field.

    least_acceleration (:mod:`.axis_fit`) holds the axis of a flat layer (every normal +Z)
    exactly vertical; gaussian (:mod:`.axis`) smooths with sigma ``axis_smoothing_mm``.
    """
    if config.axis_method == 'gaussian' or config.axis_smoothing_mm <= 0.0:
        return smooth_axes(points, normals, config.axis_smoothing_mm, config.axis_tolerance_deg,
                           config.max_tilt_deg)
    vertical = np.all(normals == Z, axis=1)
    uneven = np.bincount(layer, ~vertical, layer.max() + 1) > 0
    return least_acceleration_axes(points, normals, ~uneven[layer], config.axis_tolerance_deg,
                                   config.max_tilt_deg)


FillJob = Tuple[int, Optional[np.ndarray], Optional[np.ndarray], Optional[np.ndarray]]
Fill = Callable[[List[FillJob], Callable[[float], None]], List[Optional[LayerPath]]]


def fill_layer(pieces: List[LayerPiece], rings: List[Rings], index: int,
               config: PlannerConfig, position: Optional[np.ndarray],
               clock: StageClock, arriving_from: Optional[np.ndarray] = None,
               leaving_to: Optional[np.ndarray] = None) -> Optional[LayerPath]:
    """Fill every piece of a layer, nearest piece first, starting near ``position``.

    Each piece's rings are joined into one walk (:mod:`connect`) that closes where it started,
    thinned where a chord replaces its samples (``thin``) and lifted to 3D; ``arriving_from``
    is where the nozzle comes from (next to the previous layer's end), ``leaving_to`` where it
    goes next (the next layer's start).
    """
    spacing = config.path_spacing_mm
    walked: List[LayerPath] = []
    todo = list(range(len(pieces)))
    while todo:
        k = todo.pop(int(np.argmin([pieces[k].distance(position) for k in todo])))
        flat = clock.run('fill', rings[k].join, position, arriving_from,
                         leaving_to if not todo else None)
        if flat is None:
            continue
        labels = np.column_stack([flat.extrude, flat.ring]).astype(np.int64)
        points, labels = clock.run('map', thin, flat.points, labels, CHORD_TOLERANCE * spacing,
                                   THIN_STEP * spacing)
        xyz, axes, labels = clock.run('map', densify, points, labels, spacing, pieces[k].lift)
        walked.append(LayerPath(xyz, axes, labels[:, 0].astype(bool), labels[:, 1], index,
                                flat.longest_bridge_mm))
        position = arriving_from = xyz[-1]
    return LayerPath.concatenate(walked, spacing) if walked else None


def fill_layers(layers: List[Layer], candidates: List[np.ndarray], sizes: List[np.ndarray],
                config: PlannerConfig, clock: StageClock, notify: Callable[[str, float], None],
                fill: Fill, ahead: bool = False) -> List[LayerPath]:
    """Fill the layers in print order, each starting at its seam point (``SeamSearch``).

    ``candidates`` are each layer's ring samples, ring by ring, ``sizes`` their counts per
    ring; ``fill`` fills layers from ``FillJob``s (``fill_layer`` on the rings spaced to lay
    the bead over the piece's slab, ``fitted_rings``, joined with bridges of at most BRIDGE
    nozzle spacings all the same, so a depositing move never spans more, and the walk ends
    within that of the next layer's start).  A walk arrives from where the layer below ends,
    foreseen from that layer's samples (``walk_end``), so with ``ahead`` every layer is filled
    at once first (in parallel).  Where the layer below ended more than ARRIVE_TOLERANCE
    spacings from where foreseen (its rings took more than one walk, or it has pieces), the
    walk arrives from where it ended and the layer is filled again; where it ended off this
    layer's seam, the seams from here up are chosen again first.
    """
    spacing = config.path_spacing_mm
    reach = BRIDGE * spacing
    search = SeamSearch(candidates, reach)
    starts = clock.run('fill', search.choose)
    first = _foreseen_jobs(starts, candidates, sizes, spacing) if ahead else []
    early = fill(first, lambda fraction: notify('fill', fraction)) if ahead else []
    paths: List[LayerPath] = []
    below: Optional[FillJob] = None                      # the job of the last layer filled
    for i in range(len(layers)):
        notify('fill', 1.0 if ahead else i / len(layers))
        end = paths[-1].points[-1] if paths else None
        if _off_seam(starts[i], end, reach):
            near = candidates[i][np.linalg.norm(candidates[i] - end, axis=1) <= reach]
            if len(near):
                starts[i:] = clock.run('fill', search.choose, i, near)
        arrive = None if below is None else _arrival(below, candidates, sizes, spacing, end)
        job = (i, starts[i], arrive, _above(starts, i))
        path = early[i] if ahead and _same(job, first[i]) else fill([job], lambda _: None)[0]
        if path is not None:
            paths.append(path)
            below = job
    return paths


def _foreseen_jobs(starts: List[Optional[np.ndarray]], candidates: List[np.ndarray],
                   sizes: List[np.ndarray], spacing: float) -> List[FillJob]:
    """Every layer's fill job, each arriving from where the layer below is foreseen to end."""
    jobs: List[FillJob] = []
    below: Optional[FillJob] = None
    for i, start in enumerate(starts):
        arrive = None if below is None else _foreseen(below, candidates, sizes, spacing)
        jobs.append((i, start, arrive, _above(starts, i)))
        if start is not None:       # a layer with ring samples gets a path
            below = jobs[-1]
    return jobs


def _foreseen(job: FillJob, candidates: List[np.ndarray], sizes: List[np.ndarray],
              spacing: float) -> Optional[np.ndarray]:
    """Where a layer's walk is foreseen to end (3,): see ``walk_end``."""
    i, start, arrive, leave = job
    return walk_end(candidates[i], sizes[i], start, arrive, leave, spacing)


def _arrival(below: FillJob, candidates: List[np.ndarray], sizes: List[np.ndarray],
             spacing: float, end: np.ndarray) -> np.ndarray:
    """Where a walk arrives from: where the layer below was foreseen to end, if it ended there.

    Else (more than ARRIVE_TOLERANCE spacings from it) where it ended, ``end``.
    """
    foreseen = _foreseen(below, candidates, sizes, spacing)
    if foreseen is not None and np.linalg.norm(foreseen - end) <= ARRIVE_TOLERANCE * spacing:
        return foreseen
    return end


def _above(starts: List[Optional[np.ndarray]], i: int) -> Optional[np.ndarray]:
    """Return the seam of the first layer above layer i that has one, or None."""
    return next((p for p in starts[i + 1:] if p is not None), None)


def _same(job: FillJob, other: FillJob) -> bool:
    """Tell whether two fill jobs are the same (points compared exactly, None with None)."""
    return all((a is None and b is None) or (a is not None and b is not None
                                             and np.array_equal(a, b))
               for a, b in zip(job, other))


def showing_layers(layers: List[Layer], mesh: trimesh.Trimesh,
                   config: PlannerConfig) -> List[bool]:
    """Tell which layers show at the top: a layer's rings get tip spurs there (``tip_spurs``).

    The bare wedges beyond sharp ring tips are holes in the top surface where a layer shows,
    and only there are they worth their bead: a curved layer within its slab of the surface,
    or a flat layer whose slab reaches a horizontal upward face of the part (``step_heights``).
    """
    height = config.layer_height_mm
    tops = np.sort(step_heights(mesh, config))
    skins = []
    for layer in layers:
        slab = layer.slab_mm(height)
        if layer.kind == 'curved':
            skins.append(layer.depth_mm is not None and layer.depth_mm < slab)
        else:
            above = np.searchsorted(tops, layer.height_mm, side='right')
            skins.append(bool(above < len(tops) and tops[above] <= layer.height_mm + slab))
    return skins


def fitted_rings(piece: LayerPiece, layer: Layer, config: PlannerConfig,
                 skin: bool = False) -> Rings:
    """Return the piece's rings at the spacing whose rings lay its slab's volume best.

    A narrow piece holds a whole number of rings, so the layer's spacing alone
    (``Layer.ring_spacing``) can drop a ring (a 0.8 mm wall at 0.45 mm: 0.76 x its volume) or
    keep one too many (a 0.58 mm band: two rings, 1.4 x).  Spacings across the bead's spread,
    RING_SQUEEZE to RING_STRETCH x the nozzle's, are tried when the layer's own misses by more
    than FIT_TOLERANCE (wide pieces keep it: their rings round off little), and the rings
    whose length x spacing x height is nearest the piece's area x slab thickness are kept,
    among those that need no more walks (travel) than the layer's spacing and split no level
    into more loops (a ring near the piece's ridge frays: a 0.58 mm band's at 0.27 mm is 73
    fragments, whose joins become travel).
    """
    spacing, height = config.path_spacing_mm, config.layer_height_mm
    target = piece.area_mm2 * layer.slab_mm(height) / (spacing * height)
    apart = layer.ring_spacing(spacing, height)
    own = Rings(piece.rings(apart, skin), spacing, piece.place)
    if abs(own.length_mm - piece.spur_mm(apart) - target) <= FIT_TOLERANCE * target:
        return own
    found = [(own, apart)] + [(Rings(piece.rings(a, skin), spacing, piece.place), a)
                              for a in spacing * np.linspace(RING_SQUEEZE, RING_STRETCH,
                                                             SPACING_TRIES)]
    return min(((r, a) for r, a in found
                if r.walks <= own.walks and r.widest_level <= own.widest_level),
               key=lambda ra: abs(ra[0].length_mm - piece.spur_mm(ra[1]) - target))[0]


def _off_seam(seam: Optional[np.ndarray], end: Optional[np.ndarray], reach: float) -> bool:
    """Tell whether the last layer ended out of reach of this layer's seam.

    A layer whose rings took more than one walk ends away from its own seam; the seams from
    there up are then chosen again, starting within reach of where it ended.
    """
    return seam is not None and end is not None and np.linalg.norm(seam - end) > reach


class SeamSearch:
    """Choose where each layer's closed walk starts (and so ends) so layer hops stay short.

    candidates : per layer, (k, 3) ring points on it, mm (k may be 0).  A dynamic programme
    over the layers picks one point per layer minimising the hops longer than ``reach`` (each
    a travel move), then the total hop length.  The layers' spreads and k-d trees are kept,
    so searching again from a layer up (``choose``) costs only the programme.
    """

    def __init__(self, candidates: List[np.ndarray], reach: float) -> None:
        """Keep the layers' candidates and spreads; their k-d trees are built when first used."""
        self.candidates = candidates
        self.reach = reach
        self.spreads = [_spread(c) for c in candidates]
        self.trees: List[Optional[cKDTree]] = [None] * len(candidates)

    def tree(self, layer: int) -> cKDTree:
        """Return the k-d tree of a layer's candidates, built when first asked for."""
        if self.trees[layer] is None:
            self.trees[layer] = _tree(self.candidates[layer])
        return self.trees[layer]

    def choose(self, first: int = 0, points: Optional[np.ndarray] = None
               ) -> List[Optional[np.ndarray]]:
        """Return the seams of the layers from ``first`` up (None for empty layers).

        ``points`` (k, 3), when given, replace layer ``first``'s candidates (where the layer
        below ended off its seam, the points within reach of its end).
        """
        count = len(self.candidates)
        layers = [(first, points, _tree(points))] if points is not None else []
        layers += [(i, self.candidates[i], self.tree(i))
                   for i in range(first + len(layers), count) if len(self.candidates[i])]
        if not layers:
            return [None] * (count - first)
        above = [self.spreads[i] for i, _, _ in layers[1:]] + [np.zeros((0, 3))]
        picks = [_seam_candidates(layers[0][1], layers[0][2], np.zeros((0, 3)), above[0])]
        cost, choices = np.zeros(len(picks[0])), []
        for (_, on, tree), spread in zip(layers[1:], above[1:]):
            best = picks[-1][np.argsort(cost)[:MAX_SEAMS]]
            picks.append(_seam_candidates(on, tree, best, spread))
            choice, cost = _step(picks[-2], cost, picks[-1], self.reach)
            choices.append(choice)
        chosen = [int(np.argmin(cost))]
        for choice in choices[::-1]:
            chosen.append(int(choice[chosen[-1]]))
        result: List[Optional[np.ndarray]] = [None] * (count - first)
        for (i, _, _), layer_picks, pick in zip(layers, picks, chosen[::-1]):
            result[i - first] = layer_picks[pick]
        return result


def _step(before: np.ndarray, cost: np.ndarray, after: np.ndarray, reach: float
          ) -> Tuple[np.ndarray, np.ndarray]:
    """Return each of ``after``'s cheapest predecessor among ``before`` and its cost.

    A hop costs 1 when longer than ``reach`` plus 1e-3 per reach of its length.  Only the
    pairs within reach are measured, unless a point's best of them is no cheaper than the
    cheapest predecessor plus 1 (a longer hop's least cost): that point is measured against
    all of ``before``.  Ties go to the first predecessor, as an argmin over all would.
    """
    pairs = cKDTree(before).sparse_distance_matrix(cKDTree(after), reach * (1 + 1e-9),
                                                   output_type='ndarray')
    i, j = pairs['i'], pairs['j']
    near = _hop_cost(cost[i], np.linalg.norm(after[j] - before[i], axis=1), reach)
    order = np.lexsort((i, near, j))
    first = order[np.flatnonzero(np.diff(j[order], prepend=-1))]
    choice = np.zeros(len(after), dtype=np.int64)
    total = np.full(len(after), np.inf)
    choice[j[first]] = i[first]
    total[j[first]] = near[first]
    far = np.flatnonzero(~(total < cost.min() + 1))
    if len(far):
        every = _hop_cost(cost[:, None], cdist(before, after[far]), reach)
        choice[far] = np.argmin(every, axis=0)
        total[far] = every[choice[far], np.arange(len(far))]
    return choice, total


def _hop_cost(cost: np.ndarray, hop: np.ndarray, reach: float) -> np.ndarray:
    """Cost so far plus that of hops ``hop`` mm long (broadcast): see ``_step``."""
    return cost + (hop > reach) + 1e-3 * hop / reach


def _tree(points: np.ndarray) -> cKDTree:
    """Return a k-d tree of points (k, 3) built for few queries: unbalanced, large leaves."""
    return cKDTree(points, leafsize=128, balanced_tree=False, compact_nodes=False)


def _seam_candidates(points: np.ndarray, tree: cKDTree, best: np.ndarray, above: np.ndarray
                     ) -> np.ndarray:
    """Return seam candidates on a layer: a spread of it and its points nearest best and above.

    ``best`` (m, 3) are the previous layer's cheapest candidates so far, so every chain of
    short hops up the stack is carried on, even where the spread alone is sparser than a bead;
    taken by cost, not evenly, such chains no longer thin out layer by layer (the 3 mm
    hemispherical shell's eight curved layers lost them all and needed a travel move).
    ``above`` is the next layer's spread, so that a wide layer under a small one (a stack's top
    under a column's first layer) offers a seam next to it.  ``tree`` indexes ``points``.
    """
    nearest = tree.query(np.concatenate([best, above]))[1]
    return np.unique(np.concatenate([_spread(points), points[nearest]]), axis=0)


def _spread(points: np.ndarray) -> np.ndarray:
    """Return up to MAX_SEAMS points (k, 3) spread evenly over a layer's points."""
    return points[np.linspace(0, len(points) - 1, min(len(points), MAX_SEAMS)).astype(int)]
