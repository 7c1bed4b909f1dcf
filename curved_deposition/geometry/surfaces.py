# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Shell mode's surfaces: split, printed in a safe order and joined by lifted travel.

A shell-mode file may hold several open surfaces (and thin closed shells); loading has split
its pinched vertices and dropped its tiny fragments (``mesh.split_pinches``,
``mesh.drop_fragments``).  The shell stage plans each surface as its own wall.  The walls
are printed lowest top first, each only once the nozzle clears what is printed (the height
map of solid mode's ``Clearance``, with a wall's points as its samples); when none clears,
the lowest is taken and counted as a clearance conflict.  Every travel move rises
``travel_lift_mm`` over the printed material under it and over both its ends.
"""

from dataclasses import dataclass
from typing import List, Tuple

import numpy as np
import trimesh

from curved_deposition.geometry.axis import MAX_TURN_DEG, split_rows, turn_splits
from curved_deposition.geometry.decompose import Clearance, LOOKAHEAD
from curved_deposition.geometry.meshtools import edge_components, triangle_areas
from curved_deposition.geometry.path import _hop, _Printed, Toolpath


def split_surfaces(mesh: trimesh.Trimesh) -> List[trimesh.Trimesh]:
    """Split a mesh into its edge-joined surfaces, largest first; closed ones wound outward."""
    labels = edge_components(mesh.faces)
    areas = np.bincount(labels, weights=triangle_areas(mesh.vertices, mesh.faces))
    out = []
    for label in np.argsort(-areas, kind='stable'):
        part = trimesh.Trimesh(mesh.vertices, mesh.faces[labels == label], process=False)
        part.remove_unreferenced_vertices()
        if part.is_watertight and part.volume < 0:
            part.invert()
        out.append(part)
    return out


@dataclass(frozen=True)
class WallSamples:
    """A wall's path points as the ``samples`` the nozzle clearance check asks for."""

    points: np.ndarray

    def samples(self, count: int) -> np.ndarray:
        """Up to ``count`` points (k, 3) along the wall, mm."""
        pick = np.linspace(0, len(self.points) - 1, min(count, len(self.points))).astype(int)
        return self.points[pick]


def wall_order(paths: List[Toolpath], config) -> Tuple[List[int], int]:
    """Print order of the walls under the nozzle clearance check, and the forced conflicts.

    Lowest top first; the first wall the nozzle can print now, after which the next few
    (LOOKAHEAD) still can, is taken, else the first clear one, else the lowest (a conflict).
    """
    walls = [WallSamples(p.points[p.extrude]) for p in paths]
    clearance = Clearance(walls, config)
    todo = sorted(range(len(walls)), key=lambda i: float(walls[i].points[:, 2].max()))
    done, conflicts = [], 0
    while todo:
        clear = [i for i in todo if clearance.allows(walls[i])]
        conflicts += not clear
        chosen = next((i for i in clear[:LOOKAHEAD]
                       if all(clearance.allows(walls[j], walls[i]) for j in clear if j != i)),
                      (clear or todo)[0])
        todo.remove(chosen)
        done.append(chosen)
        clearance.add(walls[chosen])
    return done, conflicts


def join_walls(paths: List[Toolpath], config) -> Toolpath:
    """One toolpath: the walls in order, turn labels running on, every travel move lifted.

    Points are added where the nozzle axis would turn by more than MAX_TURN_DEG in one move.
    """
    offset, pieces = 0, []
    for path in paths:
        pieces.append((path.points, path.axes, path.layer_normals, path.layer + offset,
                       path.extrude.copy()))
        offset += int(path.layer.max()) + 1
    points = np.concatenate([p[0] for p in pieces])
    axes = np.concatenate([p[1] for p in pieces])
    normals = np.concatenate([p[2] for p in pieces])
    layer = np.concatenate([p[3] for p in pieces])
    extrude = np.concatenate([p[4] for p in pieces])
    starts = np.cumsum([0] + [len(p[0]) for p in pieces])[1:-1]
    extrude[starts] = False
    points, axes, normals, layer, extrude = lift_travel(points, axes, normals, layer, extrude,
                                                        config)
    move, fraction = turn_splits(axes, MAX_TURN_DEG)
    owner = np.append(np.where(fraction > 0.0, move + 1, move), len(points) - 1)
    rows = split_rows(np.hstack([points, axes, normals]), move, fraction)
    return Toolpath(points=rows[:, :3], axes=unit(rows[:, 3:6]), layer=layer[owner],
                    extrude=extrude[owner], normals=unit(rows[:, 6:]))


def lift_travel(points: np.ndarray, axes: np.ndarray, normals: np.ndarray, layer: np.ndarray,
                extrude: np.ndarray, config) -> Tuple[np.ndarray, ...]:
    """Replace each straight travel move by one up, across and down (``travel_lift_mm``).

    It rises that far over the highest printed point within a spacing of its line, and over
    both its ends; ``travel_lift_mm`` 0 keeps travel straight.
    """
    moves = np.flatnonzero(~extrude[1:])
    if config.travel_lift_mm <= 0.0 or not len(moves):
        return points, axes, normals, layer, extrude
    printed = _Printed([WallSamples(points)], config.path_spacing_mm)
    out: List[List[np.ndarray]] = [[], [], [], [], []]
    begin = 0
    for i in moves.tolist():
        start, end = points[i], points[i + 1]
        printed.order = np.array([0, i + 1])  # material: the points printed before the move
        height = printed.lift(start, end, 1, config.travel_lift_mm)
        if height is None:
            height = max(start[2], end[2]) + config.travel_lift_mm
        hop, hop_axes = _hop(start, end, axes[i], axes[i + 1], config.path_spacing_mm, height)
        for k, rows in enumerate((points, axes, normals, layer, extrude)):
            out[k].append(rows[begin:i + 1])
        for k, rows in enumerate((hop, hop_axes, hop_axes, np.full(len(hop), layer[i + 1]),
                                  np.zeros(len(hop), dtype=bool))):
            out[k].append(rows)
        begin = i + 1
    for k, rows in enumerate((points, axes, normals, layer, extrude)):
        out[k].append(rows[begin:])
    return tuple(np.concatenate(rows) for rows in out)


def unit(vectors: np.ndarray) -> np.ndarray:
    """Rows (k, 3) scaled to unit length."""
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
