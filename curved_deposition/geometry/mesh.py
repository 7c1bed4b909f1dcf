# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 1: load a part file, validate it and repair what is safe to repair.

``load_part`` reads STL (ASCII, binary, binary with a 'solid' header), OBJ, PLY and 3MF through
trimesh, in millimetres, rotates Y-up parts to Z-up and hands the mesh to ``validate_mesh``.

Repaired (each reported as one line in ``repairs``): vertices closer than the merge tolerance,
faces with a repeated vertex, duplicate faces, zero-area faces (retriangulated with their
neighbour across the long edge, else dropped), inconsistent winding, inside-out bodies, holes of
at most ``hole_fill_max_edges`` edges. Refused with a ``MeshError``: missing, too large,
unreadable or empty files, NaN/inf coordinates, non-manifold edges, non-orientable surfaces,
larger holes, flat (zero-volume) bodies, overlapping bodies and ambiguous nested shells.

In shell mode (``config.mode``) an open mesh keeps its rims: pinched vertices are split, and
separate pieces below ``fragment_max_share`` of its area dropped; the others are surfaces the
shell stage prints one by one.

Several bodies are kept when each is closed and no two overlap: separate bodies are planned
together, and a shell nested inside another is a cavity (oriented inward). Facet normals stored
in the file are ignored; normals follow the repaired winding.
"""

from dataclasses import dataclass
import logging
from pathlib import Path
from typing import Union

import igl
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.config import PlannerConfig, TOL
from curved_deposition.errors import MeshError, PlanError
from curved_deposition.geometry.meshtools import edge_components, edge_keys, triangle_areas

LOG = logging.getLogger(__name__)

FORMATS = {'.stl': 'stl', '.obj': 'obj', '.ply': 'ply', '.3mf': '3mf'}
BODY_SAMPLES = 256        # face centroids per body tested against the other bodies
FLIP_PASSES = 10          # rounds of zero-area face retriangulation before dropping the rest
SLIVER_RATIO = 0.01       # shell mode: a face this much higher than its longest edge is a sliver
FLAT_VOLUME_RATIO = 1e-9  # a body enclosing less than this x (its bbox diagonal)^3 is flat
MIB = 1024.0 * 1024.0


@dataclass(frozen=True)
class LoadedPart:
    """A validated part ready for planning.

    mesh : watertight trimesh.Trimesh, mm, Z up, consistent outward winding
    repairs : one human-readable line per repair made, in the order applied
    """

    mesh: trimesh.Trimesh
    repairs: list[str]


def plural(count: int, noun: str, nouns: str = '') -> str:
    """Return '1 edge' or '3 edges' (``nouns`` for an irregular plural)."""
    return f'{count} {noun if count == 1 else nouns or noun + "s"}'


def up_rotation(up_axis: str) -> np.ndarray:
    """Return the (3, 3) rotation from the file's frame to the planner's Z-up frame.

    'y' turns +Y into +Z (a right-handed quarter turn about +X); apply its transpose to map
    planner coordinates back to the file's.
    """
    if up_axis == 'z':
        return np.eye(3)
    if up_axis == 'y':
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    raise PlanError(f"up_axis must be 'z' or 'y', not {up_axis!r}")


def load_part(path: Union[str, Path], config: PlannerConfig) -> LoadedPart:
    """Read, rotate to Z-up, validate and repair a part file; raise MeshError if it is unusable."""
    path = Path(path)
    rotation = up_rotation(config.up_axis)
    check_file(path, config)
    vertices, faces, repairs = read_mesh(path, config)
    mesh = trimesh.Trimesh(vertices @ rotation.T, faces, process=False)
    mesh, more = validate_mesh(mesh, config, path.name)
    return LoadedPart(mesh=mesh, repairs=repairs + more)


def check_file(path: Path, config: PlannerConfig) -> None:
    """Refuse a path that is missing, not a file, of an unknown format or too large."""
    if not path.exists():
        raise MeshError(f'{path.name}: no such file ({path})')
    if not path.is_file():
        raise MeshError(f'{path.name}: not a regular file ({path})')
    if path.suffix.lower() not in FORMATS:
        raise MeshError(f'{path.name}: unsupported format {path.suffix!r}; '
                        'export the part as STL, OBJ, PLY or 3MF')
    size_mb = path.stat().st_size / MIB
    if size_mb > config.max_file_mb:
        raise MeshError(f'{path.name}: file is {size_mb:.1f} MiB, above max_file_mb = '
                        f'{config.max_file_mb:g}; decimate the mesh or raise max_file_mb')


def read_mesh(path: Path, config: PlannerConfig) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read vertices (n, 3) mm and faces (m, 3) int with trimesh, without any processing."""
    file_type = FORMATS[path.suffix.lower()]
    if file_type == 'stl' and check_stl_layout(path, config):
        return read_binary_stl(path)
    try:
        loaded = trimesh.load(str(path), file_type=file_type, force='mesh', process=False)
    except Exception as exc:  # trimesh's readers raise many exception types on malformed files
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise MeshError(f'{path.name}: cannot read the file as {file_type.upper()} ({reason}); '
                        'export the part again') from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        refuse_empty(path.name)
    vertices = np.asarray(loaded.vertices, dtype=float)
    repairs = []
    units = loaded.units
    if units and trimesh.units.unit_conversion(units, 'millimeters') != 1.0:
        vertices = vertices * trimesh.units.unit_conversion(units, 'millimeters')
        repairs.append(f'converted the declared unit {units!r} to millimetres')
    return vertices, np.asarray(loaded.faces, dtype=np.int64), repairs


def read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read a binary STL's vertices (3 n, 3) mm and faces (n, 3) with trimesh's STL reader.

    Called directly: ``trimesh.load`` wraps the mesh in a scene and copies it back out, nine
    tenths of the reading time (sphere_100k: 0.08 s against 0.006 s). Binary STL declares no
    unit.
    """
    with path.open('rb') as stream:
        parsed = trimesh.exchange.stl.load_stl_binary(stream)
    if len(parsed.get('faces', ())) == 0:
        refuse_empty(path.name)
    return (np.asarray(parsed['vertices'], dtype=float),
            np.asarray(parsed['faces'], dtype=np.int64), [])


def refuse_empty(name: str) -> None:
    """Raise the MeshError for a file without triangles."""
    raise MeshError(f'{name}: the file holds no triangles; export the part as a solid')


def check_stl_layout(path: Path, config: PlannerConfig) -> bool:
    """Refuse an STL that is neither binary of the announced size nor text (e.g. truncated).

    A binary STL is 84 + 50 n bytes for the n triangles its header announces, whatever its
    80-byte header says (it may start with 'solid'); anything else must be text (UTF-8). The
    face count of a binary file is checked from its header, before any triangle is parsed.
    Returns whether the file is binary.
    """
    size = path.stat().st_size
    with path.open('rb') as stream:
        header = stream.read(84)
    count = int(np.frombuffer(header[80:84], dtype='<u4')[0]) if size >= 84 else 0
    if size >= 84 and size == 84 + 50 * count:
        check_face_count(count, config, path.name)
        return True
    try:
        path.read_bytes().decode('utf-8')
    except UnicodeDecodeError:
        announced = (f'its header announces {count} triangles ({84 + 50 * count} bytes)'
                     if size >= 84 else 'it is shorter than a binary header')
        raise MeshError(f'{path.name}: not a valid STL: {announced} but the file has '
                        f'{size} bytes, and it is not ASCII text; the file is probably '
                        'truncated, export it again') from None
    return False


def check_face_count(count: int, config: PlannerConfig, name: str) -> None:
    """Refuse a part with more faces than ``max_faces`` (planning time and memory grow with it)."""
    if count > config.max_faces:
        raise MeshError(f'{name}: {count} faces exceed max_faces = {config.max_faces}; '
                        'decimate the mesh or raise max_faces')


def validate_mesh(mesh: trimesh.Trimesh, config: PlannerConfig,
                  name: str) -> tuple[trimesh.Trimesh, list[str]]:
    """Check and repair an in-memory mesh (mm, Z up); return the repaired copy and the repairs.

    Raises MeshError naming ``name`` when the mesh cannot be made a closed, oriented solid, or
    in shell mode (``config.mode``) oriented open surfaces: there rims are the surfaces' edges,
    not holes to fill, pinched vertices are split and fragments below ``fragment_max_share``
    of the area dropped (a closed mesh is checked as a solid, a thin shell).
    """
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise MeshError(f'{name}: the mesh has no triangles; export the part as a solid')
    check_face_count(len(faces), config, name)
    check_finite(vertices, faces, name)
    repairs: list[str] = []
    vertices, faces = merge_close_vertices(vertices, faces, repairs)
    if config.mode == 'shell':
        vertices, faces = weld_straddling_vertices(vertices, faces, repairs)
    faces = drop_repeated_vertex_faces(faces, repairs)
    faces = drop_duplicate_faces(faces, repairs)
    faces = retriangulate_zero_area_faces(vertices, faces, repairs)
    if len(faces) == 0:
        raise MeshError(f'{name}: every triangle is degenerate (zero area); export the part again')
    is_open = check_manifold(vertices, faces, name)
    faces = fix_winding(vertices, faces, name, repairs)
    if config.mode == 'shell' and is_open:
        faces = flip_slivers(vertices, faces, repairs)
        vertices, faces = split_pinches(vertices, faces, repairs)
        faces = drop_fragments(vertices, faces, config.fragment_max_share, repairs)
    else:  # a closed mesh in shell mode is a thin shell: the shell stage takes its mid-surface
        if is_open:
            vertices, faces = fill_small_holes(vertices, faces, config.hole_fill_max_edges,
                                               name, repairs)
        faces = orient_bodies(vertices, faces, name, repairs)
    part = trimesh.Trimesh(vertices, faces, process=False)
    part.remove_unreferenced_vertices()
    for line in repairs:
        LOG.info('%s: %s', name, line)
    return part, repairs


def split_pinches(vertices: np.ndarray, faces: np.ndarray,
                  repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Give each fan of faces around a vertex its own copy of the vertex (edges <= 2 faces).

    Face corners at one vertex are joined when their faces share an edge through it; each
    group of joined corners becomes one vertex.  A vertex with two groups is a pinch: there
    two surfaces, or two parts of one rim, touch at a point.
    """
    m = len(faces)
    tails, heads = faces.ravel(), faces[:, [1, 2, 0]].ravel()
    tail_corner = np.arange(3 * m)
    head_corner = np.arange(3 * m).reshape(m, 3)[:, [1, 2, 0]].ravel()
    keys = np.minimum(tails, heads) * (int(faces.max()) + 1) + np.maximum(tails, heads)
    order = np.argsort(keys, kind='stable')
    paired = np.flatnonzero(keys[order][1:] == keys[order][:-1])
    one, two = order[paired], order[paired + 1]
    same = tails[one] == tails[two]  # the two faces run the edge the same way
    rows = np.concatenate([tail_corner[one], head_corner[one]])
    columns = np.concatenate([np.where(same, tail_corner[two], head_corner[two]),
                              np.where(same, head_corner[two], tail_corner[two])])
    graph = coo_matrix((np.ones(len(rows)), (rows, columns)), shape=(3 * m, 3 * m))
    _, labels = connected_components(graph, directed=False)
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    pinches = len(first) - len(np.unique(tails))
    if pinches <= 0:
        return vertices, faces
    repairs.append(f'split {plural(pinches, "pinched vertex", "pinched vertices")} '
                   '(surfaces touching at a point)')
    return vertices[tails[first]], inverse.reshape(m, 3)


def drop_fragments(vertices: np.ndarray, faces: np.ndarray, max_share: float,
                   repairs: list[str]) -> np.ndarray:
    """Drop the edge-joined pieces smaller than ``max_share`` of the total area; list them."""
    labels = edge_components(faces)
    areas = np.bincount(labels, weights=triangle_areas(vertices, faces))
    small = areas < max_share * areas.sum()
    if not small.any() or small.all():
        return faces
    repairs.append(f'dropped {plural(int(small.sum()), "tiny fragment")} '
                   f'({float(areas[small].sum()):.3g} mm^2 in all, each below '
                   f'{100.0 * max_share:g} % of the area)')
    return faces[~small[labels]]


def check_finite(vertices: np.ndarray, faces: np.ndarray, name: str) -> None:
    """Refuse NaN or infinite coordinates on vertices that faces use."""
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f'{name}: faces refer to vertices that do not exist; '
                        'export the part again')
    used = used_vertices(faces, len(vertices))
    bad = ~np.isfinite(vertices[used]).all(axis=1)
    if bad.any():
        count = plural(int(bad.sum()), 'vertex', 'vertices')
        raise MeshError(f'{name}: {count} with NaN or infinite coordinates; '
                        'export the part again from your CAD tool')


def merge_close_vertices(vertices: np.ndarray, faces: np.ndarray,
                         repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Weld vertices equal after rounding to TOL.merge_digits decimals (mm).

    Exact duplicates (every STL corner is stored once per triangle) are welded silently; only
    welds between distinct positions are reported.
    """
    used = used_vertices(faces, len(vertices))
    grid = np.round(vertices[used] * 10.0 ** TOL.merge_digits).astype(np.int64)
    first, inverse = unique_rows(grid)
    remap = np.empty(len(vertices), dtype=np.int64)
    remap[used] = inverse
    welded = distinct_positions(vertices[used], first, inverse) - len(first)
    if welded:
        count = plural(welded, 'vertex', 'vertices')
        repairs.append(f'merged {count} closer than {10.0 ** -TOL.merge_digits:g} mm to another')
    return vertices[used[first]], remap[faces]


def weld_straddling_vertices(vertices: np.ndarray, faces: np.ndarray,
                             repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Weld vertices within the merge tolerance that rounding put in neighbouring cells.

    Shell mode only: an open surface has no hole filling to close the crack such a pair
    leaves, and every crack is a rim (a branch of the wall, or a fragment).
    """
    tolerance = 10.0 ** -TOL.merge_digits
    pairs = cKDTree(vertices).query_pairs(tolerance, output_type='ndarray')
    if not len(pairs):
        return vertices, faces
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(vertices), len(vertices)))
    _, labels = connected_components(graph, directed=False)
    _, first, remap = np.unique(labels, return_index=True, return_inverse=True)
    repairs.append(f'welded {plural(len(vertices) - len(first), "vertex", "vertices")} within '
                   f'{tolerance:g} mm of another across the merge grid')
    return vertices[first], remap.ravel()[faces]


def distinct_positions(points: np.ndarray, first: np.ndarray, inverse: np.ndarray) -> int:
    """Count the exactly distinct rows of points (n, 3), given their welded groups.

    When each point equals its group's first exactly (an STL's repeated corners) that is the
    group count, without sorting the points a second time.
    """
    if (points == points[first][inverse]).all():
        return len(first)
    exact, _ = unique_rows((points + 0.0).view(np.int64))  # + 0.0 turns -0.0 into 0.0
    return len(exact)


def used_vertices(faces: np.ndarray, vertex_count: int) -> np.ndarray:
    """Return the sorted indices of the vertices that faces refer to."""
    used = np.zeros(vertex_count, dtype=bool)
    used[faces.ravel()] = True
    return np.flatnonzero(used)


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of an (n, k) int array.

    Returns first : (u,) int, the lowest index of each distinct row, in ascending order, and
    inverse : (n,) int, each row's group as an index into first.
    """
    order = np.lexsort(rows.T[::-1])  # stable: equal rows stay in index order
    ordered = rows[order]
    starts = np.ones(len(rows), dtype=bool)
    starts[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    group = np.cumsum(starts) - 1
    lowest = order[starts]
    rank = np.argsort(lowest)
    relabel = np.empty_like(rank)
    relabel[rank] = np.arange(len(rank))
    inverse = np.empty(len(rows), dtype=np.int64)
    inverse[order] = relabel[group]
    return lowest[rank], inverse


def drop_repeated_vertex_faces(faces: np.ndarray, repairs: list[str]) -> np.ndarray:
    """Drop faces that use one vertex twice (collapsed by the merge or so written)."""
    bad = ((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
           | (faces[:, 0] == faces[:, 2]))
    if bad.any():
        count = plural(int(bad.sum()), 'degenerate face')
        repairs.append(f'dropped {count} with a repeated vertex')
    return faces[~bad]


def drop_duplicate_faces(faces: np.ndarray, repairs: list[str]) -> np.ndarray:
    """Keep the first of faces that use the same three vertices."""
    first, _ = unique_rows(np.sort(faces, axis=1))
    if len(first) < len(faces):
        repairs.append(f'dropped {plural(len(faces) - len(first), "duplicate face")}')
    return faces[first]


def face_heights(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return each face's height over its longest edge (mm) and the local index of its apex.

    heights : (m,) float, mm, twice the area divided by the longest edge
    apex : (m,) int in 0..2, the corner opposite the longest edge
    """
    corners = vertices[faces]
    opposite = np.linalg.norm(corners[:, [1, 2, 0]] - corners[:, [2, 0, 1]], axis=2)
    apex = opposite.argmax(axis=1)
    doubled_area = 2.0 * triangle_areas(vertices, faces)
    longest = opposite[np.arange(len(faces)), apex]
    return doubled_area / np.maximum(longest, np.finfo(float).tiny), apex


def retriangulate_zero_area_faces(vertices: np.ndarray, faces: np.ndarray,
                                  repairs: list[str]) -> np.ndarray:
    """Remove zero-area faces by flipping their long edge with the neighbour, else drop them.

    A zero-area face (a, b, c) has its apex c on the long edge ab; the neighbour (b, a, d) across
    ab is split at c into (b, c, d) and (c, a, d), which closes the mesh exactly without the
    sliver. Faces whose flip is impossible (no single neighbour, or the result is degenerate
    too) are dropped; holes they leave are then judged like any other hole.
    """
    eps = 10.0 ** -TOL.merge_digits
    faces = faces.copy()
    flipped = 0
    heights, apex = face_heights(vertices, faces)
    for _ in range(FLIP_PASSES):
        caps = np.flatnonzero(heights < eps)
        if len(caps) == 0:
            break
        done = flip_caps(vertices, faces, caps, apex[caps], eps)
        if done == 0:
            break
        flipped += done
        heights, apex = face_heights(vertices, faces)
    if flipped:
        repairs.append(f'retriangulated {plural(flipped, "zero-area face")} with neighbours')
    flat = heights < eps
    if flat.any():
        repairs.append(f'dropped {plural(int(flat.sum()), "zero-area face")}')
    return faces[~flat]


def flip_slivers(vertices: np.ndarray, faces: np.ndarray, repairs: list[str]) -> np.ndarray:
    """Flip sliver caps (apex within SLIVER_RATIO x the long edge of it) with their neighbour.

    Shell mode: on a 0.8 mm mesh a cap 0.001 mm high, its field gradient out by a thousand,
    split a wavy vase's turns into 7 branches and laid beads above the maximum height.  The
    surface moves by the cap's height at most.
    """
    eps = 10.0 ** -TOL.merge_digits
    faces = faces.copy()
    flipped = 0
    for _ in range(FLIP_PASSES):
        caps, apex = sliver_caps(vertices, faces)
        done = flip_caps(vertices, faces, caps, apex[caps], eps) if len(caps) else 0
        if done == 0:
            break
        flipped += done
    if flipped:
        repairs.append(f'flipped {plural(flipped, "sliver face")} with neighbours (apex within '
                       f'{100.0 * SLIVER_RATIO:g} % of its long edge)')
    caps, apex = sliver_caps(vertices, faces)  # on the rim: no neighbour; its normal is noise
    keys = edge_keys(faces, len(vertices))
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    rim = caps[counts[inverse[3 * caps + (apex[caps] + 1) % 3]] == 1]
    if len(rim):
        repairs.append(f'dropped {plural(len(rim), "sliver face")} on the rim')
    return np.delete(faces, rim, axis=0)


def sliver_caps(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Find the faces lower than SLIVER_RATIO x their longest edge; also every face's apex."""
    heights, apex = face_heights(vertices, faces)
    corners = vertices[faces]
    longest = np.linalg.norm(corners[:, [1, 2, 0]] - corners[:, [2, 0, 1]], axis=2).max(axis=1)
    return np.flatnonzero(heights < SLIVER_RATIO * longest), apex


def flip_caps(vertices: np.ndarray, faces: np.ndarray, caps: np.ndarray, apex: np.ndarray,
              eps: float) -> int:
    """Flip, in place, a set of caps that share no face with each other; return how many."""
    rows = np.arange(len(caps))
    c = faces[caps, apex]
    a = faces[caps, (apex + 1) % 3]
    b = faces[caps, (apex + 2) % 3]
    keys = edge_keys(faces, len(vertices))
    order = np.argsort(keys, kind='stable')
    wanted = np.minimum(a, b) * len(vertices) + np.maximum(a, b)
    lo = np.searchsorted(keys[order], wanted, side='left')
    hi = np.searchsorted(keys[order], wanted, side='right')
    single = hi - lo == 2  # the cap itself and exactly one neighbour
    pair = order[np.minimum(np.stack([lo, lo + 1], axis=1), len(order) - 1)] // 3
    neighbour = np.where(pair[:, 0] == caps, pair[:, 1], pair[:, 0])
    used: set[int] = set()
    done = 0
    for i in rows[single]:
        cap, nb = int(caps[i]), int(neighbour[i])
        if cap in used or nb in used:
            continue
        near = faces[nb]
        first = np.where(near == a[i], c[i], near)
        second = np.where(near == b[i], c[i], near)
        heights, _ = face_heights(vertices, np.stack([first, second]))
        if (heights < eps).any():
            continue
        faces[nb], faces[cap] = first, second
        used.update((cap, nb))
        done += 1
    return done


def check_manifold(vertices: np.ndarray, faces: np.ndarray, name: str) -> bool:
    """Refuse edges shared by more than two faces; return whether any edge has only one (open).

    One plain sort of the edge keys; the first offending edge is looked up only to refuse.
    """
    keys = edge_keys(faces, len(vertices))
    ordered = np.sort(keys)
    starts = np.flatnonzero(np.append(True, ordered[1:] != ordered[:-1]))
    counts = np.diff(np.append(starts, len(ordered)))
    bad = counts > 2
    if bad.any():
        face, corner = divmod(int(np.argmax(keys == ordered[starts[bad][0]])), 3)
        x, y, z = vertices[faces[face, corner]]
        raise MeshError(f'{name}: {plural(int(bad.sum()), "edge")} shared by more than two faces '
                        f'(non-manifold), the first at ({x:.3f}, {y:.3f}, {z:.3f}) mm; separate '
                        'the touching bodies or delete internal faces in your CAD tool')
    return bool((counts == 1).any())


def fix_winding(vertices: np.ndarray, faces: np.ndarray, name: str,
                repairs: list[str]) -> np.ndarray:
    """Make adjacent faces traverse their shared edge in opposite directions."""
    if winding_consistent(faces):
        return faces
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    trimesh.repair.fix_winding(mesh)
    fixed = np.asarray(mesh.faces, dtype=np.int64)
    if not winding_consistent(fixed):
        raise MeshError(f'{name}: the surface cannot be oriented consistently (non-orientable, '
                        'like a Moebius strip); rebuild the part as a closed solid')
    changed = int((fixed != faces).any(axis=1).sum())
    repairs.append(f'made the winding of {plural(changed, "face")} consistent with neighbours')
    return fixed


def winding_consistent(faces: np.ndarray) -> bool:
    """Whether no directed edge is used twice, on a mesh whose edges have at most two faces.

    There that is trimesh's ``is_winding_consistent`` (each shared edge traversed both ways),
    from one sort of integer keys instead of a Trimesh and its cached edge groups.
    """
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    keys = np.sort(edges[:, 0] * (int(faces.max()) + 1) + edges[:, 1])
    return bool((keys[1:] != keys[:-1]).all())


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Return the open boundary loops of an oriented manifold mesh.

    Each loop is an int array of vertex indices in the direction the faces traverse their
    boundary edges. A vertex where several loops touch (a pinch) appears in each of them.
    """
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    open_edges = edges[trimesh.grouping.group_rows(np.sort(edges, axis=1), require_count=1)]
    outgoing: dict[int, list[int]] = {}
    for start, end in open_edges.tolist():
        outgoing.setdefault(start, []).append(end)
    loops = []
    for start in list(outgoing):
        while outgoing[start]:
            loop = [start]
            vertex = outgoing[start].pop()
            while vertex != start and outgoing.get(vertex):
                loop.append(vertex)
                vertex = outgoing[vertex].pop()
            loops.append(np.array(loop, dtype=np.int64))
    return loops


def fill_small_holes(vertices: np.ndarray, faces: np.ndarray, max_edges: int, name: str,
                     repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Close holes of at most ``max_edges`` edges; refuse the mesh if any other hole remains.

    A triangular hole gets one triangle; a larger one a fan around a new vertex at the mean of
    its corners. Holes are filled only when all of them can be: none is larger, none touches
    another loop, no patch is degenerate and no patch just doubles an existing face (a lone
    triangle or sheet is not a solid with a hole).
    """
    loops = boundary_loops(faces)
    if not loops:
        return vertices, faces
    sizes = [len(loop) for loop in loops]
    counts = np.bincount(np.concatenate(loops), minlength=len(vertices))
    if max(sizes) > max_edges or (counts > 1).any():
        refuse_open(name, sizes, max_edges)
    new_vertices, patches = [], []
    for loop in loops:
        corners, local = hole_patch(vertices, loop)
        patches.append(np.append(loop, len(vertices) + len(new_vertices))[local])
        new_vertices.extend(corners[len(loop):])
    patched = np.vstack(patches)
    grown = np.vstack([vertices, np.reshape(new_vertices, (-1, 3))])
    both, _ = unique_rows(np.sort(np.vstack([faces, patched]), axis=1))
    if ((face_heights(grown, patched)[0] < 10.0 ** -TOL.merge_digits).any()
            or len(both) < len(faces) + len(patched)):
        refuse_open(name, sizes, max_edges)
    listed = ', '.join(str(size) for size in sorted(sizes))
    repairs.append(f'filled {plural(len(loops), "small hole")} ({listed} edges)')
    return grown, np.vstack([faces, patched])


def refuse_open(name: str, sizes: list[int], max_edges: int) -> None:
    """Raise the MeshError for a mesh whose open boundary loops (sizes in edges) stay open."""
    advice = (f'close the holes in your CAD tool (holes of up to {max_edges} edges are filled '
              'automatically)' if max(sizes) > max_edges else
              'they border loose triangles or sheets, not holes in a solid; rebuild the part as '
              'a closed solid')
    raise MeshError(f'{name}: mesh is not watertight after repair: '
                    f'{plural(len(sizes), "open boundary loop")} (largest {max(sizes)} edges); '
                    f'{advice}')


def hole_patch(vertices: np.ndarray, loop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the corners (k or k + 1, 3) mm and local faces (j, 3) closing a boundary loop.

    Local index i < k is loop[i]; index k, present for loops longer than three, is a new vertex
    at the mean of the loop's corners, the hub of a fan.
    """
    corners = vertices[loop]
    if len(loop) == 3:
        return corners, np.array([[2, 1, 0]])
    ring = np.arange(len(loop))
    local = np.stack([np.roll(ring, -1), ring, np.full(len(loop), len(loop))], axis=1)
    return np.vstack([corners, corners.mean(axis=0)]), local


def signed_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Return each face's signed volume contribution (m,) mm^3 (divergence theorem)."""
    corners = vertices[faces]
    return np.einsum('ij,ij->i', corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0


def orient_bodies(vertices: np.ndarray, faces: np.ndarray, name: str,
                  repairs: list[str]) -> np.ndarray:
    """Orient each closed body outward (cavities inward); refuse flat or overlapping bodies."""
    labels = edge_components(faces)
    volumes = np.bincount(labels, weights=signed_volumes(vertices, faces))
    low, high = body_bounds(vertices, faces, labels, len(volumes))
    diagonals = np.linalg.norm(high - low, axis=1)
    flat = np.flatnonzero(np.abs(volumes) <= FLAT_VOLUME_RATIO * diagonals ** 3)
    if len(flat):
        raise MeshError(f'{name}: {len(flat)} of {len(volumes)} bodies enclose no volume (flat '
                        'or double-sided sheets); give them thickness in your CAD tool')
    depth = nesting_depths(vertices, faces, labels, volumes, (low, high), name)
    wanted = np.where(depth % 2 == 0, 1.0, -1.0)
    flip = np.sign(volumes) != wanted
    if len(volumes) > 1:
        LOG.info('%s: %d bodies kept (%d cavities)', name, len(volumes), int((depth % 2).sum()))
    if flip.any():
        what = ('the inside-out mesh' if len(volumes) == 1 else
                f'{int(flip.sum())} inside-out bodies of {len(volumes)}')
        repairs.append(f'flipped {what} (signed volume {float(volumes[flip].sum()):.4g} mm^3)')
        faces = np.where(flip[labels][:, None], faces[:, ::-1], faces)
    return faces


def body_bounds(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                count: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the lower and upper corners (count, 3) mm of each body's bounding box.

    Every label in 0..count-1 has faces; the faces are grouped by body with one sort and
    reduced per group (``np.minimum.at`` was five times slower).
    """
    order = np.argsort(labels, kind='stable')
    starts = np.searchsorted(labels[order], np.arange(count))
    a, b, c = (vertices[faces[order, k]] for k in range(3))
    return (np.minimum.reduceat(np.minimum(np.minimum(a, b), c), starts),
            np.maximum.reduceat(np.maximum(np.maximum(a, b), c), starts))


def nesting_depths(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                   volumes: np.ndarray, bounds: tuple[np.ndarray, np.ndarray],
                   name: str) -> np.ndarray:
    """Return how many other bodies enclose each body; refuse overlaps and ambiguous shells.

    Containment is decided by generalised winding numbers of up to BODY_SAMPLES face centroids
    per body, only for pairs whose bounding boxes (``bounds``, from ``body_bounds``) overlap. A
    nested shell must face the other way from the body directly around it (a cavity), else it
    is refused as ambiguous.
    """
    count = len(volumes)
    if count == 1:
        return np.zeros(1, dtype=np.int64)
    centroids = vertices[faces].mean(axis=1)
    low, high = bounds
    touching = (low[:, None] <= high[None]).all(axis=2) & (low[None] <= high[:, None]).all(axis=2)
    members = [np.flatnonzero(labels == body) for body in range(count)]
    inside: dict[int, list[int]] = {body: [] for body in range(count)}
    for body, other in zip(*np.nonzero(touching)):
        if body == other:
            continue
        picks = members[body][np.linspace(0, len(members[body]) - 1,
                                          min(BODY_SAMPLES, len(members[body]))).astype(int)]
        winding = igl.winding_number(vertices, faces[members[other]], centroids[picks])
        enclosed = np.abs(winding) > 0.5
        if enclosed.all():
            inside[body].append(int(other))
        elif enclosed.any():
            raise MeshError(f'{name}: bodies {min(body, other) + 1} and {max(body, other) + 1} '
                            'overlap; merge them into one solid (boolean union) in your CAD tool')
    depth = np.array([len(inside[body]) for body in range(count)])
    for body in range(count):
        if inside[body]:
            parent = max(inside[body], key=lambda other: depth[other])
            if np.sign(volumes[body]) == np.sign(volumes[parent]):
                raise MeshError(f'{name}: body {body + 1} lies inside body {parent + 1} and faces '
                                'the same way; flip its triangles if it is a cavity, or delete it '
                                'if it is a solid inside the solid')
    return depth
