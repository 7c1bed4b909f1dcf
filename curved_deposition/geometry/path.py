# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 6: join the filled layers bottom to top into ONE continuous path with nozzle axes."""

from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple

import numpy as np
from scipy.spatial import cKDTree

from curved_deposition.clock import StageClock
from curved_deposition.config import PlannerConfig
from curved_deposition.geometry.axis import (
    MAX_TURN_DEG, smooth_axes, split_rows, turn_splits, unit)
from curved_deposition.geometry.fill import fill_rings
from curved_deposition.geometry.layers import Layer
from curved_deposition.geometry.mapping import densify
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
        """Count the moves that do not deposit (0 for one continuous path)."""
        return int((~self.extrude[1:]).sum())


REVERSE_TRIES = 4  # start points tried so an inside-out layer begins near the previous end
HOP_ADJACENT = 1.5   # moves up to this × spacing between pieces deposit (adjacent beads)
LAYER_HOP = 10.0     # a hop between layers up to this × max(spacing, layer height) deposits:
#                      where shallow curved layers meet the flat ones their rims lie a few beads
#                      apart on the split plane, and the hop runs over the last flat layer


@dataclass(frozen=True)
class LayerPath:
    """One layer's mapped path.

    points (k, 3) mm, axes (k, 3) unit, travel (k,) bool flags of the move into each point,
    ring (k,) int ring depth (0 = outermost), and the layer index.
    """

    points: np.ndarray
    axes: np.ndarray
    travel: np.ndarray
    ring: np.ndarray
    layer: int

    def backwards(self) -> 'LayerPath':
        """Return the same path walked in reverse (the move flags follow their moves)."""
        travel = np.concatenate([[False], self.travel[1:][::-1]])
        return LayerPath(self.points[::-1], self.axes[::-1], travel, self.ring[::-1],
                         self.layer)

    @staticmethod
    def concatenate(pieces: List['LayerPath'], spacing: float) -> 'LayerPath':
        """Join the pieces of one layer; a hop longer than adjacent beads is travel."""
        travel = [pieces[0].travel]
        for before, piece in zip(pieces, pieces[1:]):
            flags = piece.travel.copy()
            flags[0] = np.linalg.norm(piece.points[0] - before.points[-1]) > HOP_ADJACENT * spacing
            travel.append(flags)
        return LayerPath(np.concatenate([p.points for p in pieces]),
                         np.concatenate([p.axes for p in pieces]), np.concatenate(travel),
                         np.concatenate([p.ring for p in pieces]), pieces[0].layer)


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
         max_step: float) -> Tuple[np.ndarray, np.ndarray]:
    """Intermediate points and axes of a straight hop, excluding both ends."""
    t = split_segments([np.ceil(np.linalg.norm(end - start) / (0.98 * max_step))])[1][1:, None]
    axes = (1 - t) * axis_start + t * axis_end
    return start + t * (end - start), axes / np.linalg.norm(axes, axis=1, keepdims=True)


def join_layers(paths: List[LayerPath], config) -> Tuple[Toolpath, List[float]]:
    """Join layer paths bottom to top into one Toolpath with short depositing hops.

    Consecutive points end up at most one spacing apart; a layer hop longer than LAYER_HOP ×
    max(spacing, layer height) is marked as travel rather than deposited. The nozzle axes are
    the layer normals smoothed along the path within their cone (:mod:`.axis`), with points
    added where they would turn by more than MAX_TURN_DEG in one move. Also returns the length
    of each hop between layers, mm.
    """
    spacing = config.path_spacing_mm
    far = LAYER_HOP * max(spacing, config.layer_height_mm)
    points, axes, layer, travel, hops = [], [], [], [], []
    for path in paths:
        if points:
            start, end = points[-1][-1], path.points[0]
            hops.append(float(np.linalg.norm(end - start)))
            hop_points, hop_axes = _hop(start, end, axes[-1][-1], path.axes[0], spacing)
            is_travel = bool(np.linalg.norm(end - start) > far)
            points.append(hop_points)
            axes.append(hop_axes)
            layer.append(np.full(len(hop_points), path.layer))
            travel.append(np.full(len(hop_points), is_travel))
            first = path.travel.copy()
            first[0] = is_travel
        else:
            first = path.travel
        points.append(path.points)
        axes.append(path.axes)
        layer.append(np.full(len(path.points), path.layer))
        travel.append(first)
    all_travel = np.concatenate(travel)
    all_travel[0] = False
    points = np.concatenate(points)
    normals = limit_tilt(np.concatenate(axes), config.max_tilt_deg)
    axes = smooth_axes(points, normals, config.axis_smoothing_mm, config.axis_tolerance_deg,
                       config.max_tilt_deg)
    move, fraction = turn_splits(axes, MAX_TURN_DEG)
    inside = fraction > 0.0                     # points added inside a move take its flags
    owner = np.append(np.where(inside, move + 1, move), len(points) - 1)
    return Toolpath(points=split_rows(points, move, fraction),
                    axes=unit(split_rows(axes, move, fraction)),
                    layer=np.concatenate(layer).astype(np.int64)[owner],
                    extrude=~all_travel[owner],
                    normals=unit(split_rows(normals, move, fraction))), hops


def orientations(paths: List[LayerPath]) -> Tuple[List[bool], List[np.ndarray]]:
    """Choose per layer whether to walk it outside-in or reversed, minimising layer hops.

    Each layer path (walked outside-in) can start anywhere on its outer ring and ends at its
    inner end; reversed, it starts at the inner end and ends on the outer ring.  A two-state
    dynamic programme over the layers picks the orientations; it also returns, per layer, the
    outer-ring point a reversed layer should end at (its cut hint).
    """
    outer = [cKDTree(p.points[p.ring == p.ring.min()]) for p in paths]
    inner = [p.points[-1] for p in paths]
    n = len(paths)
    cost = np.zeros((n, 2))
    choice = np.zeros((n, 2), dtype=int)
    hint = [[None, None] for _ in range(n)]
    for i in range(1, n):
        for b in (0, 1):
            options = []
            for a in (0, 1):
                hop, point = _hop_cost(outer, inner, i - 1, a, i, b)
                options.append((cost[i - 1, a] + hop, a, point))
            best = min(options, key=lambda o: o[0])
            cost[i, b], choice[i, b] = best[0], best[1]
            hint[i][b] = best[2]
    state = int(np.argmin(cost[-1]))
    reverse = [False] * n
    ends: List[np.ndarray] = [None] * n
    for i in range(n - 1, -1, -1):
        reverse[i] = bool(state)
        if i > 0:
            previous = choice[i, state]
            ends[i - 1] = hint[i][state] if previous else None
            state = previous
    return reverse, ends


def _hop_cost(outer, inner, i: int, a: int, j: int, b: int) -> Tuple[float, np.ndarray]:
    """Shortest hop from layer i (state a) to layer j (state b), and layer i's end point."""
    if a == 0 and b == 0:
        return outer[j].query(inner[i])[0], inner[i]
    if a == 0 and b == 1:
        return float(np.linalg.norm(inner[j] - inner[i])), inner[i]
    if b == 1:
        d, k = outer[i].query(inner[j])
        return d, outer[i].data[k]
    d, k = outer[j].query(outer[i].data)
    best = int(np.argmin(d))
    return float(d[best]), outer[i].data[best]


def fill_layer(pieces: List[LayerPiece], index: int, config: PlannerConfig,
               position: Optional[np.ndarray], clock: StageClock) -> Optional[LayerPath]:
    """Fill every piece of a layer outside-in, nearest piece first, starting near ``position``."""
    spacing = config.path_spacing_mm
    walked: List[LayerPath] = []
    todo = list(pieces)
    while todo:
        piece = todo.pop(int(np.argmin([p.distance(position) for p in todo])))
        flat = clock.run('fill', lambda: fill_rings(piece.rings(spacing), piece.polygons,
                                                    spacing, piece.flat_hint(position),
                                                    piece.surface))
        if flat is None:
            continue
        labels = np.column_stack([flat.travel, flat.ring]).astype(np.int64)
        xyz, axes, labels = clock.run('map', densify, flat.points, labels, spacing, piece.lift)
        walked.append(LayerPath(xyz, axes, labels[:, 0].astype(bool), labels[:, 1], index))
        position = xyz[-1]
    return LayerPath.concatenate(walked, spacing) if walked else None


def fill_layers(layers: List[Layer], pieces: List[List[LayerPiece]], config: PlannerConfig,
                clock: StageClock, notify: Callable[[str, float], None]) -> List[LayerPath]:
    """Fill all layers, choose their walking directions, then refill with the final start hints."""
    first, kept = [], []
    position = None
    for i, (layer, layer_pieces) in enumerate(zip(layers, pieces)):
        notify('fill', 0.5 * i / len(layers))
        path = fill_layer(layer_pieces, layer.index, config, position, clock)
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
            path = reversed_layer(pieces[i], layers[i].index, config, position, ends[n],
                                  first[n], clock)
        else:
            path = fill_layer(pieces[i], layers[i].index, config, position, clock)
        paths.append(path)
        position = path.points[-1]
    return paths


def reversed_layer(pieces: List[LayerPiece], index: int, config: PlannerConfig,
                   position: Optional[np.ndarray], end_hint: Optional[np.ndarray],
                   forward: LayerPath, clock: StageClock) -> LayerPath:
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
        path = fill_layer(pieces, index, config, hint, clock).backwards()
        gap = 0.0 if position is None else float(np.linalg.norm(path.points[0] - position))
        if best is None or gap < best[0]:
            best = (gap, path)
        if gap <= 1.5 * config.layer_height_mm or arc[-1] <= 0:
            break
        target = (arc_of(hint) + arc_of(position) - arc_of(path.points[0])) % arc[-1]
        hint = ring[int(np.searchsorted(arc, target).clip(0, len(ring) - 1))]
    return best[1]
