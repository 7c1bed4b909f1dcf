# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Shell mode: one continuous wall climbing an open surface from its start boundary.

The surface is the wall's mid-surface (a closed thin shell is replaced by its mid-surface).
The start is the chosen rim (``start_boundary``: the lowest, or a loop number), where the
surface rises from it.  The climbing field is the heat-method geodesic distance d0 from the
start (potpourri3d); where the surface has a top (a rim it reaches from below) the field is
interpolated towards it, u = d0 / (d0 + d1), as compas_slicer's interpolation slicer does, and
the number of turns n is chosen so that the local bead height 1 / (n |grad u|) stays within
``min_layer_height_mm``..``max_layer_height_mm`` on every face (compas_slicer only clamps the
reported height).  When no count fits, or it would move the mean bead more than TARGET_SLACK
off ``layer_height_mm``, the field is d0 / layer height: beads keep the target height and the
top cuts the last turns short.

Turns are the iso-lines at levels k + 1/2.  Stacked closed loops are printed as one spiral that
climbs one bead per turn (level first and last rings), stacked open lines (a sheet between side
edges) back and forth, ``walls`` > 1 as side-by-side passes one spacing apart about the
surface.  Where the iso-lines split or merge (a hole, two tops) each stack is a branch printed
once those below it are; a branch change is travel unless it is an adjacent hop.  The nozzle
axis is the local build direction (the surface tangent up the field) smoothed along the path
and limited to ``max_tilt_deg``.  Bead heights are measured on the path, turn to turn.
"""

from dataclasses import dataclass
import logging
import math
from typing import List, Optional, Tuple

import igl
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.errors import PlanError
from curved_deposition.geometry.axis import smooth_axes, split_rows
from curved_deposition.geometry.flatten import heat_solver
from curved_deposition.geometry.mesh import boundary_loops
from curved_deposition.geometry.meshtools import (boundary_edges, resample_polyline,
                                                  sample_segments, split_segments,
                                                  triangle_areas)
from curved_deposition.geometry.path import limit_tilt, Toolpath
from curved_deposition.geometry.surfaces import join_walls, split_surfaces, wall_order

LOG = logging.getLogger(__name__)

UPWARD = 0.3       # a rim vertex whose inward surface direction has z above this starts the wall
DOWNWARD = 0.7     # ... and below minus this ends it (a top; overhanging side edges are not)
TOP_SHARE = 0.75   # a loop with this share of vertices facing down (below -UPWARD) is a top
LINK = 1.6         # iso-line pieces closer than this x max layer height are stacked; hops
#                    between branches up to this length deposit, longer ones are travel
TARGET_SLACK = 0.1  # interpolating to the top may move the mean bead height this much at most
STACK_HOP = 3.0    # inside a stack, hops up to this x LINK x max layer height deposit (the
#                    next line's end lies further along an oblique rim); longer ones are travel
STEP = 0.9         # path points are resampled at this x spacing (steps stay under the spacing)
AXIS_SMOOTHING = 5.0  # build directions are averaged along the path over this x max layer
#                      height (Gaussian sigma), so the axis turns smoothly and points up where
#                      a turn is smaller than that (the pole of a dome)
THICKNESS_RAYS = 500  # faces shot through a closed shell to measure its wall thickness
SHEET = 0.25       # a face is on a sheet when its other side lies within this x thickness
END = 3.0          # bead heights are measured this x max layer height away from turn ends
SPLIT_ROUNDS = 4   # stretched deposited steps are halved and projected this often at most


@dataclass(frozen=True)
class Piece:
    """One connected iso-line: points (k, 3) mm, higher field on its left; closed or open."""

    points: np.ndarray
    closed: bool
    level: int


@dataclass(frozen=True)
class ShellPath:
    """A planned wall: toolpath, bead heights laid (mm), summary facts, the surface it lies on.

    ``surface`` is the input surface, or the mid-surface of a closed thin shell.
    """

    toolpath: Toolpath
    bead_heights: np.ndarray
    info: dict
    surface: trimesh.Trimesh


def plan_shell(mesh: trimesh.Trimesh, config) -> ShellPath:
    """Plan a wall on each surface of a mesh (mm, Z up), in a safe order, as one toolpath.

    One surface is one wall; several are printed one after the other (``surfaces``), each
    refused surface named by its number (largest first) and where it lies.
    """
    check_settings(config)
    pieces = split_surfaces(mesh)
    walls = []
    for number, surface in enumerate(pieces, start=1):
        try:
            walls.append(plan_wall(surface, config))
        except PlanError as exc:
            if len(pieces) == 1:
                raise
            low, high = surface.bounds
            raise PlanError(f'surface {number} of {len(pieces)} ({surface.area:.4g} mm^2, '
                            f'x {low[0]:.1f}..{high[0]:.1f}, y {low[1]:.1f}..{high[1]:.1f}, '
                            f'z {low[2]:.1f}..{high[2]:.1f} mm): {exc}; delete it from the file '
                            'or raise fragment_max_share to drop it') from None
    if len(walls) == 1:  # its branch changes are lifted travel too
        wall = walls[0]
        return ShellPath(toolpath=join_walls([wall.toolpath], config),
                         bead_heights=wall.bead_heights, info=wall.info, surface=wall.surface)
    order, conflicts = wall_order([w.toolpath for w in walls], config)
    walls = [walls[i] for i in order]
    info = {'surfaces': len(walls), 'surface_order': [i + 1 for i in order],
            'clearance_conflicts': conflicts,
            'turns': sum(w.info['turns'] for w in walls),
            'branches': sum(w.info['branches'] for w in walls),
            'boundary_loops': sum(w.info['boundary_loops'] for w in walls),
            'start_boundary': walls[0].info['start_boundary'],
            'interpolated_to_top': all(w.info['interpolated_to_top'] for w in walls),
            'mid_surface': any(w.info['mid_surface'] for w in walls),
            'walls_per_surface': [w.info for w in walls]}
    return ShellPath(toolpath=join_walls([w.toolpath for w in walls], config),
                     bead_heights=np.concatenate([w.bead_heights for w in walls]), info=info,
                     surface=trimesh.util.concatenate([w.surface for w in walls]))


def plan_wall(mesh: trimesh.Trimesh, config) -> ShellPath:
    """Plan one continuous wall over one surface as a climbing spiral.

    Of the candidate fields (``climbing_fields``) the one whose turns split into the fewest
    branches is printed (the preferred one on a tie).
    """
    closed = not len(boundary_edges(mesh.faces))
    if closed:
        mesh = mid_surface(mesh, config.mid_surface_max_thickness_mm)
    vertices = np.ascontiguousarray(mesh.vertices, dtype=float)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    start, end, number, loops = boundary_sets(vertices, faces, str(config.start_boundary))
    normals = trimesh.Trimesh(vertices, faces, process=False).face_normals
    step = STEP * config.path_spacing_mm
    tried = []
    for field, turns, interpolated in climbing_fields(vertices, faces, start, end, config):
        levels = stacked_levels(vertices, faces, normals, field, turns,
                                config.min_layer_height_mm, step)
        tried.append((field, turns, interpolated,
                      *branches(levels, LINK * config.max_layer_height_mm)))
        if len(tried[-1][3]) <= 1:
            break
    field, turns, interpolated, stacks, rests_on = min(tried, key=lambda t: len(t[3]) or 1e9)
    if not stacks:
        raise PlanError('the surface is lower than half a bead above its start boundary: '
                        'nothing to print')
    rim_edges = boundary_edges(faces)
    rim = cKDTree(sample_segments(vertices[rim_edges[:, 0]], vertices[rim_edges[:, 1]], step))
    walk = walk_stacks(stacks, rests_on, vertices[start].mean(axis=0), rim, config)
    toolpath = lay_on_surface(walk, vertices, faces, field, config)
    info = {'surfaces': 1, 'turns': turns, 'branches': len(stacks), 'start_boundary': number,
            'boundary_loops': loops, 'interpolated_to_top': interpolated,
            'mid_surface': closed}
    return ShellPath(toolpath=toolpath, bead_heights=walk.bead_heights, info=info, surface=mesh)


def mid_surface(mesh: trimesh.Trimesh, max_thickness: float) -> trimesh.Trimesh:
    """Return the open mid-surface of a closed thin shell (wound outward), or refuse the mesh.

    The wall thickness t is the median distance from face centres straight through the wall to
    the other side (rays from up to THICKNESS_RAYS faces).  Faces whose other side lies t away
    and faces back are the two sheets; the rest (the band around a rim) is dropped.  The
    larger sheet, moved t / 2 inward along its vertex normals, is the mid-surface.
    """
    vertices = np.ascontiguousarray(mesh.vertices, dtype=float)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    centres, normals = mesh.triangles_center, mesh.face_normals
    picks = np.linspace(0, len(faces) - 1, min(THICKNESS_RAYS, len(faces))).astype(int)
    through = [igl.ray_mesh_intersect(np.ascontiguousarray(centres[i] - 1e-6 * normals[i]),
                                      np.ascontiguousarray(-normals[i]), vertices, faces, True)
               for i in picks]
    depths = [hit[0][1] for hit in through if hit]
    thickness = float(np.median(depths)) if depths else np.inf
    refusal = PlanError(f'shell mode needs an open surface or a thin closed shell with a rim; '
                        f'this part is closed and {thickness:.3g} mm thick '
                        f'(mid_surface_max_thickness_mm {max_thickness:g}): plan it in solid '
                        'mode (mode: solid)')
    if thickness > max_thickness:
        raise refusal
    _, nearest, foot = igl.point_mesh_squared_distance(centres - thickness * normals, vertices,
                                                       faces)
    sheet = ((np.linalg.norm(foot - (centres - thickness * normals), axis=1) < SHEET * thickness)
             & (np.einsum('ij,ij->i', normals[nearest], normals) < -0.5))
    kept = faces[sheet]
    if not len(kept):
        raise refusal
    labels = trimesh.graph.connected_component_labels(
        trimesh.graph.face_adjacency(faces=kept), node_count=len(kept))
    areas = np.bincount(labels, weights=triangle_areas(vertices, kept))
    outer = trimesh.Trimesh(vertices, kept[labels == int(np.argmax(areas))], process=False)
    outer.remove_unreferenced_vertices()
    if not len(boundary_edges(outer.faces)):  # both sides are one sheet: a small solid
        raise refusal
    return trimesh.Trimesh(outer.vertices - 0.5 * thickness * outer.vertex_normals,
                           outer.faces, process=False)


def check_settings(config) -> None:
    """Refuse wall settings that cannot be printed: no wall, or limits around no height."""
    if config.walls < 1:
        raise PlanError(f'walls must be at least 1, not {config.walls}')
    if not 0 < config.min_layer_height_mm <= config.layer_height_mm \
            <= config.max_layer_height_mm:
        raise PlanError('shell mode needs 0 < min_layer_height_mm <= layer_height_mm <= '
                        f'max_layer_height_mm, not {config.min_layer_height_mm:g} / '
                        f'{config.layer_height_mm:g} / {config.max_layer_height_mm:g}')


def inward_directions(vertices: np.ndarray, faces: np.ndarray, loop: np.ndarray) -> np.ndarray:
    """Return unit directions (k, 3) into the surface, in its tangent plane, at a rim loop.

    ``loop`` runs the way its faces traverse their boundary edges, so the surface lies on the
    left: inward = face normal x edge direction, averaged over the two edges at each vertex.
    """
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    owner = dict(zip(map(tuple, edges.tolist()), np.repeat(np.arange(len(faces)), 3).tolist()))
    ends = np.roll(loop, -1)
    normals = trimesh.Trimesh(vertices, faces, process=False).face_normals[
        [owner[(a, b)] for a, b in zip(loop.tolist(), ends.tolist())]]
    inward = unit(np.cross(normals, vertices[ends] - vertices[loop]))
    return unit(inward + np.roll(inward, 1, axis=0))


def unit(vectors: np.ndarray) -> np.ndarray:
    """Rows (k, 3) scaled to unit length (zero rows stay zero)."""
    return vectors / np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-12)


def boundary_sets(vertices: np.ndarray, faces: np.ndarray,
                  choice: str) -> Tuple[np.ndarray, np.ndarray, int, int]:
    """Start and end vertices of the wall, the start loop's number and the number of loops.

    Loops are numbered by their lowest point (0 = lowest); ``choice`` is 'lowest' or a number.
    The start is the lowest run of the chosen loop from which the surface rises (inward
    direction up; the whole loop if none does).  The end (top) is every part from which the
    surface falls steeply on the start loop, and every part from which it falls at all on loops
    that mostly fall (a vase's rim leaning in; a hole's lower arc is not a top), but not
    the start itself (a top rim chosen as the start falls all round).
    """
    loops = sorted(boundary_loops(faces), key=lambda loop: float(vertices[loop, 2].min()))
    if not loops:
        raise PlanError('shell mode needs an open surface with a rim to start from; this mesh '
                        'is closed: plan it in solid mode (mode: solid)')
    number = 0 if choice == 'lowest' else int(choice) if choice.isdigit() else -1
    if not 0 <= number < len(loops):
        raise PlanError(f"start_boundary must be 'lowest' or a loop number from 0 (lowest) to "
                        f'{len(loops) - 1}, not {choice!r}')
    start, end = [], []
    for i, loop in enumerate(loops):
        rise = inward_directions(vertices, faces, loop)[:, 2]
        if i == number:
            start.append(lowest_run(loop, rise > UPWARD, vertices[loop, 2]))
        if i == number:
            end.append(loop[rise < -DOWNWARD])
        elif np.mean(rise < -UPWARD) >= TOP_SHARE:  # a top rim: wherever it falls at all
            end.append(loop[rise < 0.0])
    start = np.unique(np.concatenate(start))
    return (start, np.setdiff1d(np.concatenate(end), start).astype(np.int64), number,
            len(loops))


def lowest_run(loop: np.ndarray, chosen: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Return the run of consecutive chosen loop vertices holding the lowest chosen one.

    A rim can rise in several places (a Y's stem bottom and the notch between its arms); the
    wall starts from the lowest.  The whole loop when no vertex is chosen.
    """
    if not chosen.any():
        return loop
    if chosen.all():
        return loop
    shift = int(np.argmin(chosen))  # start the walk at an unchosen vertex, so runs do not wrap
    chosen, z, loop = np.roll(chosen, -shift), np.roll(z, -shift), np.roll(loop, -shift)
    run = np.cumsum(np.diff(chosen.astype(int), prepend=0) == 1) * chosen
    lowest = run[np.flatnonzero(chosen)[np.argmin(z[chosen])]]
    return loop[run == lowest]


def face_gradients(vertices: np.ndarray, faces: np.ndarray, field: np.ndarray) -> np.ndarray:
    """Gradients (m, 3) of a piecewise-linear vertex field (n,) over the triangles."""
    return np.reshape(igl.grad(vertices, faces) @ field, (3, len(faces))).T


def climbing_fields(vertices: np.ndarray, faces: np.ndarray, start: np.ndarray,
                    end: np.ndarray, config) -> List[Tuple[np.ndarray, int, bool]]:
    """Return the fields F (n,) whose levels k + 1/2 would be the turns, preferred first.

    Each comes with its turn count and whether it interpolates to the top boundary (else it
    is d0 / layer height).  The interpolated field alone when its count is on target; the
    start distance first and the interpolated field second when that count keeps the beads
    in their limits but off the target height (``choose_turns``); else the start distance.
    """
    solver = heat_solver(vertices, faces)
    d0 = source_distance(solver, start)
    field = d0 / config.layer_height_mm
    fallback = [(field, max(1, int(math.floor(field.max() + 0.5))), False)]
    if not len(end):
        return fallback
    d1 = source_distance(solver, end)
    u = d0 / np.maximum(d0 + d1, 1e-12)
    span = 1.0 / np.maximum(np.linalg.norm(face_gradients(vertices, faces, u), axis=1), 1e-12)
    keep = ~np.isin(faces, np.concatenate([start, end])).any(axis=1)
    keep |= ~keep.any()  # the faces on the start and top rims carry the heat error
    turns, on_target = choose_turns(span[keep], triangle_areas(vertices, faces)[keep], config)
    if turns is None or turns > d0.max() / config.min_layer_height_mm + 1:
        LOG.info('no turn count keeps the beads within %g-%g mm up to the top boundary; '
                 'following the start distance', config.min_layer_height_mm,
                 config.max_layer_height_mm)  # (more turns: u is flat, the top is the start)
        return fallback
    interpolated = [(u * turns, turns, True)]
    return interpolated if on_target else fallback + interpolated


def source_distance(solver, sources: np.ndarray) -> np.ndarray:
    """Heat-method distance (n,) mm from a set of vertices: 0 on them, never below.

    The heat method smooths the distance near a long source: on a 1.5 mm mesh of a wavy vase
    its values along the start rim spread over -0.7..+0.4 mm, so the first turn's iso-line
    dipped through the rim and broke into one piece per wave (a travel move each).
    """
    distance = np.maximum(solver.compute_distance_multisource(sources.tolist()), 0.0)
    distance[sources] = 0.0
    return distance


def choose_turns(span: np.ndarray, areas: np.ndarray,
                 config) -> Tuple[Optional[int], bool]:
    """Return the turn count n keeping every face's bead height span / n in the limits, or None.

    span (m,) mm is the local start-to-top extent 1 / |grad u| per face; among the counts that
    fit, the one nearest the target layer height (area-weighted mean span / layer height).
    Also returns whether that count is within TARGET_SLACK of the target: else the beads would
    mostly be thinner or thicker than asked, which the start distance alone avoids.
    """
    low, high = config.min_layer_height_mm, config.max_layer_height_mm
    fewest = max(1, int(math.ceil(span.max() / high)))
    most = int(math.floor(span.min() / low))
    target = float(np.average(span, weights=areas)) / config.layer_height_mm
    turns = int(np.clip(round(target), fewest, most))
    if fewest > most:
        return None, False
    return turns, abs(turns - target) <= TARGET_SLACK * target


def stacked_levels(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                   field: np.ndarray, turns: int, low: float, step: float) -> List[List[Piece]]:
    """Iso-line pieces of the levels k + 1/2 (k < turns), level by level.

    A piece lying closer than ``low`` mm to the level below along most of its length is
    dropped: a sliver squeezed against a boundary the iso-lines run into, which the turn below
    already covers.
    """
    levels: List[List[Piece]] = []
    for k in range(turns):
        if k + 0.5 >= field.max():
            break
        pieces = trace_level(vertices, faces, normals, field, k + 0.5, k)
        if levels and levels[-1]:
            below = [polyline(q) for q in levels[-1]]
            pieces = [p for p in pieces if np.median(np.min(
                [nearest_on_polyline(line, p.points, step)[0] for line in below], axis=0)) >= low]
        levels.append(pieces)
    return levels


def polyline(piece: Piece) -> np.ndarray:
    """Return the piece's points as a polyline, repeating the first point of a loop."""
    return np.vstack([piece.points, piece.points[:1]]) if piece.closed else piece.points


def trace_level(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                field: np.ndarray, value: float, level: int) -> List[Piece]:
    """Trace field = value on the surface (marching triangles): loops and open lines.

    Each face crossing gives one segment, directed with the higher field on its left seen from
    the face normal, so all turns run the same way round; segments are chained through the
    edges they share, open lines from the segment that no other one leads into.
    """
    f = field - value
    f = np.where(np.abs(f) < 1e-9, 1e-9, f)
    above = f[faces] > 0
    hit = np.flatnonzero(above.any(axis=1) & ~above.all(axis=1))
    if len(hit) == 0:
        return []
    tri = faces[hit]
    a, b = tri, np.roll(tri, -1, axis=1)
    crosses = (f[a] > 0) != (f[b] > 0)
    t = f[a] / np.where(crosses, f[a] - f[b], 1.0)
    points = vertices[a] + t[..., None] * (vertices[b] - vertices[a])
    keys = np.minimum(a, b) * len(vertices) + np.maximum(a, b)
    order = np.argsort(~crosses, axis=1, kind='stable')[:, :2]
    rows = np.arange(len(tri))[:, None]
    p0, p1 = points[rows, order[:, :1]][:, 0], points[rows, order[:, 1:]][:, 0]
    k0, k1 = keys[rows, order[:, :1]][:, 0], keys[rows, order[:, 1:]][:, 0]
    high = vertices[tri[np.arange(len(tri)), np.argmax(f[tri], axis=1)]]
    flip = np.einsum('ij,ij->i', np.cross(normals[hit], p1 - p0), high - p0) < 0
    p0[flip], p1[flip] = p1[flip], p0[flip].copy()
    k0[flip], k1[flip] = k1[flip], k0[flip].copy()
    following = dict(zip(k0.tolist(), range(len(k0))))
    entered = np.isin(k0, k1)
    used = np.zeros(len(k0), dtype=bool)
    pieces = []
    for first in np.concatenate([np.flatnonzero(~entered), np.flatnonzero(entered)]).tolist():
        chain, i = [], first
        while i is not None and not used[i]:
            used[i] = True
            chain.append(i)
            i = following.get(int(k1[i]))
        if not chain:
            continue
        closed = i == first
        line = p0[chain] if closed else np.vstack([p0[chain], p1[chain[-1]:chain[-1] + 1]])
        if len(line) >= (3 if closed else 2):
            pieces.append(Piece(points=line, closed=closed, level=level))
    return pieces


def branches(levels: List[List[Piece]], link: float) -> Tuple[List[List[Piece]], List[set]]:
    """Group the pieces into stacks (one piece per level, no split or merge inside).

    A piece continues the stack of the one piece below it (closer than ``link`` mm) when that
    piece has no other piece above it and both are loops or both lines; otherwise it starts a
    new stack, which rests on the stacks of the pieces below it.
    """
    stack_of, stacks, rests_on = {}, [], []
    below: List[Tuple[Piece, cKDTree]] = []
    for level in levels:
        trees = [(piece, cKDTree(piece.points)) for piece in level]
        parents = {id(p): [q for q, tree in below
                           if tree.query(p.points, distance_upper_bound=link)[0].min() < link]
                   for p in level}
        children: dict = {}
        for p in level:
            for q in parents[id(p)]:
                children.setdefault(id(q), []).append(p)
        for p in level:
            under = parents[id(p)]
            if len(under) == 1 and len(children[id(under[0])]) == 1 \
                    and under[0].closed == p.closed:
                stack = stack_of[id(under[0])]
                stacks[stack].append(p)
            else:
                stack = len(stacks)
                stacks.append([p])
                rests_on.append({stack_of[id(q)] for q in under})
            stack_of[id(p)] = stack
        below = trees
    return stacks, rests_on


@dataclass(frozen=True)
class Walk:
    """The wall before it is laid on the surface.

    points (k, 3) mm, labels (k,) turn index, extrude (k,) bool (the move into the point
    deposits), offsets (k,) mm along the surface normal (for walls > 1), bead_heights (j,) mm.
    """

    points: np.ndarray
    labels: np.ndarray
    extrude: np.ndarray
    offsets: np.ndarray
    bead_heights: np.ndarray


def walk_stacks(stacks: List[List[Piece]], rests_on: List[set], position: np.ndarray,
                rim: cKDTree, config) -> Walk:
    """Print every stack once the stacks it rests on are printed, nearest first.

    One wall of closed loops is a spiral; open lines, or several walls, are passes back and
    forth.  A hop from one stack to the next deposits when it is adjacent (up to LINK x the
    max layer height), else it is travel.
    """
    step, reach = STEP * config.path_spacing_mm, LINK * config.max_layer_height_mm
    parts: List[Tuple[np.ndarray, ...]] = []
    beads, done = [], set()
    while len(done) < len(stacks):
        todo = [i for i in range(len(stacks)) if i not in done]
        ready = [i for i in todo if rests_on[i] <= done] or todo
        chosen = min(ready, key=lambda i: float(np.min(np.linalg.norm(
            stacks[i][0].points - position, axis=1))))
        stack = stacks[chosen]
        if config.walls == 1 and stack[0].closed:
            points, labels = spiral(stack, position, step)
            extrude, offsets = np.ones(len(points), dtype=bool), np.zeros(len(points))
        else:
            exits = [end for i in todo if chosen in rests_on[i]
                     for end in (stacks[i][0].points[0], stacks[i][0].points[-1])]
            points, labels, extrude, offsets = passes_towards(
                stack, position, exits, not parts, step, reach, config)
        beads.append(turn_spacing(points, labels, END * config.max_layer_height_mm, step,
                                  ramps=int(config.walls == 1 and stack[0].closed), rim=rim))
        if parts:
            points, labels, extrude, offsets = join(parts[-1][0][-1], points, labels, extrude,
                                                    offsets, step, reach)
        parts.append((points, labels + stack[0].level, extrude, offsets))
        position = points[-1]
        done.add(chosen)
    return Walk(points=np.concatenate([p[0] for p in parts]),
                labels=np.concatenate([p[1] for p in parts]).astype(np.int64),
                extrude=np.concatenate([p[2] for p in parts]),
                offsets=np.concatenate([p[3] for p in parts]), bead_heights=np.concatenate(beads))


def passes_towards(stack: List[Piece], position: np.ndarray, exits: List[np.ndarray],
                   free: bool, step: float, reach: float, config) -> Tuple[np.ndarray, ...]:
    """Walk a stack by ``passes`` from its nearer end, or the farther if that ends nearer an exit.

    The far end is tried when the start is ``free`` or reached by travel anyway: then the
    last pass may finish next to a branch above (``exits``: its first line's ends), so the hop
    up to it deposits.
    """
    walk = passes(stack, position, step, reach, config)
    first = stack[0].points
    if not exits or stack[0].closed or (not free
                                        and np.linalg.norm(walk[0][0] - position) <= reach):
        return walk
    other = first[0] if np.linalg.norm(walk[0][0] - first[-1]) < np.linalg.norm(
        walk[0][0] - first[0]) else first[-1]
    flipped = passes(stack, other, step, reach, config)
    gaps = [float(np.min(np.linalg.norm(np.asarray(exits) - w[0][-1], axis=1)))
            for w in (walk, flipped)]
    return flipped if gaps[1] < gaps[0] else walk


def join(previous: np.ndarray, points: np.ndarray, labels: np.ndarray, extrude: np.ndarray,
         offsets: np.ndarray, step: float, reach: float) -> Tuple[np.ndarray, ...]:
    """Prefix a branch with the hop from ``previous``: deposited when short, else travel."""
    extrude = extrude.copy()
    if np.linalg.norm(points[0] - previous) > reach:
        extrude[0] = False
        return points, labels, extrude, offsets
    bridge = resample_polyline(np.vstack([previous, points[0]]), step)[1:-1]
    count = len(bridge)
    return (np.vstack([bridge, points]), np.concatenate([np.full(count, labels[0]), labels]),
            np.concatenate([np.ones(count, dtype=bool), extrude]),
            np.concatenate([np.full(count, offsets[0]), offsets]))


def resample_closed(points: np.ndarray, start: np.ndarray, step: float) -> np.ndarray:
    """Open a loop (k, 3) at its point nearest ``start``; resample it, both ends there."""
    closed = np.vstack([points, points[:1]])
    foot = nearest_on_polyline(closed, start[None], step)[1][0]
    i = int(np.argmin(np.linalg.norm(closed[:-1] - foot, axis=1)
                      + np.linalg.norm(closed[1:] - foot, axis=1)
                      - np.linalg.norm(np.diff(closed, axis=0), axis=1)))
    ring = np.vstack([foot, np.roll(points, -(i + 1), axis=0), foot])
    return resample_polyline(ring, step)


def spiral(stack: List[Piece], position: np.ndarray,
           step: float) -> Tuple[np.ndarray, np.ndarray]:
    """Points (k, 3) and turn labels (k,) of one spiral climbing a stack of loops.

    The first and last loops are printed level (a flat start on the bed, a level rim); in
    between, turn k walks loop k and moves towards the nearest points of loop k + 1 in
    proportion to the arc length walked, so it ends where turn k + 1 starts: no seam hop.
    """
    ring = resample_closed(stack[0].points, position, step)
    out, labels = [ring], [np.zeros(len(ring), dtype=np.int64)]
    for k, upper in enumerate(stack[1:], start=1):
        target = nearest_on_polyline(polyline(upper), ring, step)[1]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
        climb = resample_polyline(ring + (arc / arc[-1])[:, None] * (target - ring), step)[1:]
        out.append(climb)
        labels.append(np.full(len(climb), k))
        ring = resample_closed(upper.points, target[-1], step)
    out.append(ring[1:])
    labels.append(np.full(len(ring) - 1, len(stack)))
    return np.concatenate(out), np.concatenate(labels)


def passes(stack: List[Piece], position: np.ndarray, step: float, reach: float,
           config) -> Tuple[np.ndarray, ...]:
    """Points, turn labels, extrude flags and normal offsets of a stack walked pass by pass.

    Each piece is printed ``walls`` times side by side (offsets of one spacing about the
    surface), lines back and forth and loops from the point nearest the previous end; the wall
    order alternates between levels so each level change is a short hop.  A hop longer than
    ``reach`` is travel rather than a cut through the air.
    """
    walls = config.walls
    side = (np.arange(walls) - 0.5 * (walls - 1)) * config.path_spacing_mm
    out, labels, extrude, offsets = [], [], [], []
    for k, piece in enumerate(stack):
        for w in (range(walls) if k % 2 == 0 else range(walls - 1, -1, -1)):
            if piece.closed:
                line = resample_closed(piece.points, position, step)
            else:
                line = piece.points
                if np.linalg.norm(line[-1] - position) < np.linalg.norm(line[0] - position):
                    line = line[::-1]
                line = resample_polyline(line, step)
            flags = np.ones(len(line), dtype=bool)
            if out:
                gap = float(np.linalg.norm(line[0] - position))
                if gap > STACK_HOP * reach:
                    flags[0] = False
                elif gap > 0:
                    hop = resample_polyline(np.vstack([position, line[0]]), step)[1:-1]
                    line = np.vstack([hop, line])
                    flags = np.ones(len(line), dtype=bool)
            out.append(line)
            labels.append(np.full(len(line), k))
            extrude.append(flags)
            offsets.append(np.full(len(line), side[w]))
            position = line[-1]
    return (np.concatenate(out), np.concatenate(labels), np.concatenate(extrude),
            np.concatenate(offsets))


def turn_spacing(points: np.ndarray, labels: np.ndarray, end_mm: float, step: float,
                 ramps: int, rim: cKDTree) -> np.ndarray:
    """Distance from each wall point to the turn below it, mm: the bead heights laid.

    Points within ``end_mm`` of arc length from either end of their turn, and those ends of
    the turn below, are left out (there a spiral meets its seam and a line its hop), as are
    points within ``end_mm`` of the rim (``rim``: a k-d tree of rim samples), where iso-lines
    run into a boundary, and the ``ramps`` first and last turns of a spiral (its level start
    and rim).
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    order = np.argsort(labels, kind='stable')
    levels, first = np.unique(labels[order], return_index=True)
    turn = dict(zip(levels.tolist(), np.split(order, first[1:])))
    away = rim.query(points, distance_upper_bound=end_mm)[0] > end_mm
    out = []
    for j in levels[1 + ramps:len(levels) - ramps].tolist():
        below = inner(turn.get(j - 1, np.zeros(0, dtype=np.int64)), arc, end_mm)
        here = inner(turn[j], arc, end_mm)
        here = here[away[here]]
        if len(below) >= 2 and len(here):
            out.append(nearest_on_polyline(points[below], points[here], step)[0])
    return np.concatenate(out) if out else np.zeros(0)


def inner(index: np.ndarray, arc: np.ndarray, end_mm: float) -> np.ndarray:
    """Keep the indices of a turn farther than ``end_mm`` of arc length from both its ends."""
    if len(index) == 0:
        return index
    along = arc[index]
    return index[(along - along[0] > end_mm) & (along[-1] - along > end_mm)]


def nearest_on_polyline(line: np.ndarray, points: np.ndarray,
                        step: float) -> Tuple[np.ndarray, np.ndarray]:
    """Distance (k,) and nearest point (k, 3) on a polyline (n, 3) for each query point.

    The line is sampled at ``step``; the two segments at the nearest sample are searched.
    """
    dense = resample_polyline(line, step)
    nearest = cKDTree(dense).query(points)[1]
    best_d, best_p = np.full(len(points), np.inf), np.zeros_like(points)
    for shift in (-1, 0):
        i = np.clip(nearest + shift, 0, len(dense) - 2)
        a, ab = dense[i], dense[i + 1] - dense[i]
        t = np.clip(np.einsum('ij,ij->i', points - a, ab)
                    / np.maximum(np.einsum('ij,ij->i', ab, ab), 1e-18), 0.0, 1.0)
        foot = a + t[:, None] * ab
        d = np.linalg.norm(points - foot, axis=1)
        better = d < best_d
        best_d[better], best_p[better] = d[better], foot[better]
    return best_d, best_p


def lay_on_surface(walk: Walk, vertices: np.ndarray, faces: np.ndarray, field: np.ndarray,
                   config) -> Toolpath:
    """Project the walk onto the surface, offset extra walls and set the nozzle axes.

    Depositing steps that projection stretched beyond the spacing are halved and the new
    points projected, SPLIT_ROUNDS times; a step still longer (it spans a gap or a fold the
    walk bridged: the midpoints land on one side or the other) is split straight, a bridge.
    Repeated points are dropped.  The layer normal is the build direction (the field's
    gradient, blended between vertices) averaged along the path and tilted back to
    ``max_tilt_deg``; the axes are solid mode's field within ``axis_tolerance_deg`` of it.
    """
    frame = vertex_frames(vertices, faces, field)
    spacing = config.path_spacing_mm
    labels, extrude, offsets = walk.labels, walk.extrude, walk.offsets
    points, blended = project(walk.points, vertices, faces, frame)
    for _ in range(SPLIT_ROUNDS):
        long = np.flatnonzero((np.linalg.norm(np.diff(points, axis=0), axis=1) > spacing)
                              & extrude[1:])
        if len(long) == 0:
            break
        middle, values = project(0.5 * (points[long] + points[long + 1]), vertices, faces, frame)
        points = np.insert(points, long + 1, middle, axis=0)
        blended = np.insert(blended, long + 1, values, axis=0)
        labels = np.insert(labels, long + 1, labels[long + 1])
        extrude = np.insert(extrude, long + 1, True)
        offsets = np.insert(offsets, long + 1, offsets[long + 1])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    move, fraction = split_segments(np.where(extrude[1:], np.ceil(steps / spacing), 1))
    after = np.append(move + (fraction > 0), len(points) - 1)
    points, blended = split_rows(points, move, fraction), split_rows(blended, move, fraction)
    labels, extrude, offsets = labels[after], extrude[after], offsets[after]
    points = points + offsets[:, None] * unit(blended[:, 3:])
    moved = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6])
    points, build = points[moved], upward(blended[moved, :3])
    normals = limit_tilt(smooth_along(points, build,
                                      AXIS_SMOOTHING * config.max_layer_height_mm),
                         config.max_tilt_deg)
    axes = smooth_axes(points, normals, config.axis_smoothing_mm, config.axis_tolerance_deg,
                       config.max_tilt_deg)
    return Toolpath(points=points, axes=axes, layer=labels[moved], extrude=extrude[moved],
                    normals=normals)


def vertex_frames(vertices: np.ndarray, faces: np.ndarray, field: np.ndarray) -> np.ndarray:
    """Per-vertex build direction (area-weighted field gradient) and unit normal, (n, 6)."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    gradient = face_gradients(vertices, faces, field) * triangle_areas(vertices, faces)[:, None]
    build = np.zeros((len(vertices), 3))
    for corner in range(3):
        np.add.at(build, faces[:, corner], gradient)
    return np.hstack([build, mesh.vertex_normals])


def upward(directions: np.ndarray) -> np.ndarray:
    """Scale rows (k, 3) to unit length; +Z where one vanishes (the field is flat there)."""
    length = np.linalg.norm(directions, axis=1)
    flat = ~(length > 1e-12)
    out = directions / np.where(flat, 1.0, length)[:, None]
    out[flat] = [0.0, 0.0, 1.0]
    return out


def project(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
            vertex_values: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Closest surface points (k, 3) and per-vertex values (n, d) interpolated there."""
    _, face, closest = igl.point_mesh_squared_distance(points, vertices, faces)
    weights = trimesh.triangles.points_to_barycentric(vertices[faces[face]], closest)
    return closest, np.einsum('kc,kcd->kd', weights, vertex_values[faces[face]])


def smooth_along(points: np.ndarray, axes: np.ndarray, sigma_mm: float) -> np.ndarray:
    """Gaussian-average unit axes (k, 3) along the path's arc length (sigma in mm), unit again."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    mean_step = float(steps.mean()) if len(steps) else 1.0
    return upward(gaussian_filter1d(axes, sigma_mm / max(mean_step, 1e-9), axis=0,
                                    mode='nearest'))
