# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Generated test and sample parts: analogs of the paper's five parts plus a few extras.

Every solid is a watertight trimesh.Trimesh in mm, Z up, resting on z = 0, wound outward.
``edge_mm`` is the target triangle edge length (the resolution); triangles are kept close to
that size and free of long slivers, so the defaults give a few thousand faces for the small
parts. ``cylinder_patch`` is the one open surface (a developable sheet for flattening tests).
"""

import math
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree, Delaunay
import shapely
from shapely.geometry import Point, Polygon
import trimesh

from curved_deposition.geometry.mesh import boundary_loops

MIN_RING = 6           # fewest points on a revolved ring next to a pole
PROFILE_SAMPLES = 400  # dense samples per analytic profile segment before resampling
WELD_MM = 1e-9         # generated vertices closer than this are one vertex


def sphere(diameter: float = 3.2, edge_mm: float = 0.15) -> trimesh.Trimesh:
    """Return a geodesic ball (the paper's first part is 3.2 mm across) resting on z = 0."""
    radius = diameter / 2.0
    frequency = math.ceil(radius * icosahedron_edge_ratio() / edge_mm)
    vertices, faces = geodesic(frequency, project=True)
    return finish(vertices * radius, faces)


def subdivided_sphere(faces_target: int, diameter: float = 20.0) -> trimesh.Trimesh:
    """Return a geodesic sphere with about ``faces_target`` faces (20 f^2), for benchmarks."""
    frequency = max(1, round(math.sqrt(faces_target / 20.0)))
    vertices, faces = geodesic(frequency, project=True)
    return finish(vertices * diameter / 2.0, faces)


def icosahedron(size: float = 3.0, edge_mm: float = 0.15) -> trimesh.Trimesh:
    """Return a flat-faced icosahedron of circumscribed diameter ``size``, resting on a face.

    Each of the 20 faces is split into equal flat triangles of about ``edge_mm``.
    """
    radius = size / 2.0
    frequency = math.ceil(radius * icosahedron_edge_ratio() / edge_mm)
    vertices, faces = geodesic(frequency, project=False)
    corners = vertices[faces[0]]
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    rotation = trimesh.geometry.align_vectors(normal, [0.0, 0.0, -1.0])[:3, :3]
    return finish(vertices @ rotation.T * radius, faces)


def domed_star(width: float = 10.0, length: float = 13.0, height: float = 2.0,
               edge_height: float = 0.8, edge_mm: float = 0.35) -> trimesh.Trimesh:
    """Return a 5-point star prism with a flat base, vertical sides and a smooth domed top.

    The outline is a regular star stretched to ``width`` (x) by ``length`` (y), tip along +y.
    The top is an elliptic paraboloid over it: ``height`` at the centre, ``edge_height`` at the
    five tips, so the sides are lowest at the tips.
    """
    plane, faces, (sx, sy) = star_triangulation(width, length, edge_mm)
    unit_radius_squared = (plane[:, 0] / sx) ** 2 + (plane[:, 1] / sy) ** 2
    top = height - (height - edge_height) * unit_radius_squared
    return height_field_prism(plane, faces, top, edge_mm)


def spinning_top(diameter: float = 3.3, height: float = 3.8, edge_mm: float = 0.15,
                 tip_diameter: float = 0.6) -> trimesh.Trimesh:
    """Return a revolved spinning top: cone tip at the bottom, smooth dome with a knob on top.

    The tip is blunted to a flat of ``tip_diameter`` so the part stands on the bed. Above the
    equator the profile is z = ellipse + a broad Gaussian knob, smooth and nearly convex.
    """
    radius = diameter / 2.0
    equator = 0.42 * height
    knob, knob_width = 0.13 * height, 0.5 * radius
    dome = height - equator - knob
    phi = np.linspace(0.0, math.pi / 2.0, PROFILE_SAMPLES)
    r = radius * np.cos(phi)
    z = equator + dome * np.sin(phi) + knob * np.exp(-(r / knob_width) ** 2) * np.sin(phi) ** 2
    segments = [line((0.0, 0.0), (tip_diameter / 2.0, 0.0)),
                line((tip_diameter / 2.0, 0.0), (radius, equator)),
                np.stack([r, z], axis=1)]
    return revolve(segments, edge_mm)


def queen(diameter: float = 3.3, height: float = 3.9, edge_mm: float = 0.15) -> trimesh.Trimesh:
    """Return a revolved chess-queen-like part: base, waisted stem, crown bulge, domed top.

    Its undercuts are no finer than a bead (0.4 mm), so 0.4 mm layers can fill it.

    Above the flat base the whole side is one smooth clamped cubic spline through the control
    points, vertical at the base edge and horizontal at the top pole.
    """
    radius = diameter / 2.0
    # (r, z) control points as fractions of (radius, height), from the base edge to the pole
    control = np.array([
        [1.00, 0.00], [1.00, 0.07], [0.78, 0.18], [0.56, 0.30], [0.46, 0.45], [0.48, 0.58],
        [0.58, 0.70], [0.66, 0.80], [0.60, 0.88], [0.40, 0.95], [0.00, 1.00]])
    points = control * [radius, height]
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    spline = CubicSpline(chord, points, bc_type=((1, [0.0, 1.0]), (1, [-1.0, 0.0])))
    side = spline(np.linspace(0.0, chord[-1], 4 * PROFILE_SAMPLES))
    side[:, 0] = np.clip(side[:, 0], 0.0, radius)
    segments = [line((0.0, 0.0), (radius, 0.0)), side]
    return revolve(segments, edge_mm)


def dome_shell(diameter: float = 50.0, thickness: float = 2.0,
               edge_mm: float = 1.5) -> trimesh.Trimesh:
    """Return a hemispherical shell of outer ``diameter`` resting on its flat annular rim."""
    outer = diameter / 2.0
    inner = outer - thickness
    phi = np.linspace(0.0, math.pi / 2.0, PROFILE_SAMPLES)
    segments = [np.stack([outer * np.sin(phi), outer * np.cos(phi)], axis=1),
                line((outer, 0.0), (inner, 0.0)),
                np.stack([inner * np.cos(phi), inner * np.sin(phi)], axis=1)]
    return revolve(segments, edge_mm)


def box(width: float = 8.0, depth: float = 6.0, height: float = 3.0) -> trimesh.Trimesh:
    """Return a plain box resting on z = 0: flat layers only, its height not whole layers."""
    mesh = trimesh.creation.box([width, depth, height])
    return finish(mesh.vertices, mesh.faces)


def flat_top_dome(diameter: float = 20.0, wall_height: float = 4.0, cap_height: float = 3.0,
                  edge_mm: float = 0.6) -> trimesh.Trimesh:
    """Return a cylinder with a spherical-cap top: flat base, vertical wall, curved top."""
    radius = diameter / 2.0
    sphere_radius = (radius ** 2 + cap_height ** 2) / (2.0 * cap_height)
    centre = wall_height + cap_height - sphere_radius
    phi = np.linspace(math.asin(radius / sphere_radius), 0.0, PROFILE_SAMPLES)
    segments = [line((0.0, 0.0), (radius, 0.0)),
                line((radius, 0.0), (radius, wall_height)),
                np.stack([sphere_radius * np.sin(phi), centre + sphere_radius * np.cos(phi)],
                         axis=1)]
    return revolve(segments, edge_mm)


def cylinder_patch(radius: float = 10.0, angle_deg: float = 90.0, height: float = 10.0,
                   edge_mm: float = 0.5) -> trimesh.Trimesh:
    """Return an OPEN patch of a cylinder (axis along y), normals up, lowest points on z = 0.

    A developable surface: it flattens without distortion, for flattening tests.
    """
    half = math.radians(angle_deg) / 2.0
    columns = max(1, math.ceil(radius * 2.0 * half / edge_mm))
    rows = max(1, math.ceil(height / edge_mm))
    theta, y = np.meshgrid(np.linspace(-half, half, columns + 1),
                           np.linspace(0.0, height, rows + 1))
    vertices = np.stack([radius * np.sin(theta), y, radius * (np.cos(theta) - math.cos(half))],
                        axis=2).reshape(-1, 3)
    corner = (np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)[None]).ravel()
    right, up = corner + 1, corner + columns + 1
    faces = np.concatenate([np.stack([corner, right, up], axis=1),
                            np.stack([right, up + 1, up], axis=1)])
    return trimesh.Trimesh(vertices, faces, process=False)


PARTS: dict[str, Callable[..., trimesh.Trimesh]] = {
    'sphere': sphere,
    'icosahedron': icosahedron,
    'domed_star': domed_star,
    'spinning_top': spinning_top,
    'queen': queen,
    'dome_shell': dome_shell,
    'flat_top_dome': flat_top_dome,
}
"""The seven watertight acceptance parts by name (the paper's five, then the two extras)."""


def icosahedron_edge_ratio() -> float:
    """Return the edge length of an icosahedron with unit circumradius (1 / sin 72 deg)."""
    return 1.0 / math.sin(2.0 * math.pi / 5.0)


def geodesic(frequency: int, project: bool) -> tuple[np.ndarray, np.ndarray]:
    """Split each face of a unit icosahedron into frequency^2 triangles; optionally project.

    Returns vertices (n, 3) on (or inside) the unit sphere and faces (20 f^2, 3) int.
    """
    base = trimesh.creation.icosahedron()
    corners = base.vertices / np.linalg.norm(base.vertices, axis=1)[:, None]
    vertices, faces = split_triangles(corners[base.faces], frequency)
    if project:
        vertices = vertices / np.linalg.norm(vertices, axis=1)[:, None]
    return vertices, faces


def split_triangles(corners: np.ndarray, frequency: int) -> tuple[np.ndarray, np.ndarray]:
    """Split triangles into frequency^2 similar ones each, welded into one conforming mesh.

    corners : (t, 3, d) float, the triangles' corners (d = 2 or 3), mm
    Returns vertices (n, d) and faces (t f^2, 3) int, wound like their parent triangles.
    """
    rows, cols = np.array([(r, s) for r in range(frequency + 1) for s in range(r + 1)]).T
    weights = np.stack([frequency - rows, rows - cols, cols], axis=1) / frequency
    index = {(r, s): i for i, (r, s) in enumerate(zip(rows.tolist(), cols.tolist()))}
    up = [(index[r, s], index[r + 1, s], index[r + 1, s + 1])
          for r in range(frequency) for s in range(r + 1)]
    down = [(index[r, s], index[r + 1, s + 1], index[r, s + 1])
            for r in range(1, frequency) for s in range(r)]
    local = np.array(up + down)
    points = np.einsum('pk,tkd->tpd', weights, corners).reshape(-1, corners.shape[2])
    faces = local[None] + (np.arange(len(corners)) * len(weights))[:, None, None]
    return weld(points, faces.reshape(-1, 3))


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than WELD_MM (clusters found with a KD-tree, not by rounding)."""
    pairs = cKDTree(vertices).query_pairs(WELD_MM, output_type='ndarray')
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(vertices), len(vertices)))
    _, labels = connected_components(graph, directed=False)
    _, first, remap = np.unique(labels, return_index=True, return_inverse=True)
    return vertices[first], remap.ravel()[faces]


def finish(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    """Build the mesh, wind it outward and translate it so it rests on z = 0."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    trimesh.repair.fix_normals(mesh)
    mesh.apply_translation([0.0, 0.0, -mesh.vertices[:, 2].min()])
    return mesh


def line(start: tuple[float, float], end: tuple[float, float]) -> np.ndarray:
    """Return a straight profile segment (2, 2) of (r, z) points, mm."""
    return np.array([start, end], dtype=float)


def resample(segments: list[np.ndarray], edge_mm: float) -> np.ndarray:
    """Join (r, z) polylines end to start, each resampled at about ``edge_mm`` by arc length.

    Segment ends are kept, so the corners between segments stay sharp.
    """
    pieces = []
    for segment in segments:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(segment, axis=0), axis=1))])
        at = np.linspace(0.0, arc[-1], max(1, math.ceil(arc[-1] / edge_mm)) + 1)
        points = np.stack([np.interp(at, arc, segment[:, 0]), np.interp(at, arc, segment[:, 1])],
                          axis=1)
        pieces.append(points if not pieces else points[1:])
    return np.vstack(pieces)


def revolve(segments: list[np.ndarray], edge_mm: float) -> trimesh.Trimesh:
    """Revolve a pole-to-pole (r, z) profile about +Z with about ``edge_mm`` triangles.

    Unlike a fixed number of sections, each ring gets a point count matching its
    circumference, so triangles near the axis do not become slivers.
    """
    profile = resample(segments, edge_mm)
    on_axis = profile[:, 0] <= WELD_MM
    if not (on_axis[0] and on_axis[-1]) or on_axis[1:-1].any():
        raise ValueError('a revolved profile must start and end on the axis, and only there')
    return finish(*revolved_surface(profile, edge_mm))


def revolved_surface(profile: np.ndarray, edge_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Revolve resampled (r, z) points about +Z: vertices (n, 3) mm and faces (m, 3) int."""
    rings, vertices, start = [], [], 0
    for r, z in profile:
        count = 1 if r <= WELD_MM else max(MIN_RING, math.ceil(2.0 * math.pi * r / edge_mm))
        theta = 2.0 * math.pi * np.arange(count) / count
        vertices.append(np.column_stack([r * np.cos(theta), r * np.sin(theta),
                                         np.full(count, z)]))
        rings.append(np.arange(start, start + count))
        start += count
    faces = [stitch(lower, upper) for lower, upper in zip(rings[:-1], rings[1:])]
    return np.vstack(vertices), np.vstack(faces)


def stitch(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Triangulate the band between two coaxial rings (either may be a single pole vertex).

    Walks both rings by angle, always advancing the ring whose next point comes first.
    """
    triangles = []
    i = j = 0
    n, m = len(lower), len(upper)
    while i < n or j < m:
        if j == m or (i < n and (i + 1) * m < (j + 1) * n):
            if n > 1:
                triangles.append((lower[i], lower[(i + 1) % n], upper[j % m]))
            i += 1
        else:
            if m > 1:
                triangles.append((lower[i % n], upper[(j + 1) % m], upper[j % m]))
            j += 1
    return np.array(triangles, dtype=np.int64)


def star_triangulation(width: float, length: float,
                       edge_mm: float) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Triangulate a stretched regular 5-point star in the plane with about ``edge_mm`` edges.

    Ten coarse triangles (five tips, five around the centre; smallest angle 36 deg before the
    stretch) are each split into equal similar triangles, edges at most ``edge_mm``. Returns
    points (n, 2) mm, faces (m, 3) int wound CCW, and the stretch (sx, sy) in mm per unit
    circumradius.
    """
    tips = math.pi / 2.0 + 2.0 * math.pi * np.arange(5) / 5.0
    inner_ratio = math.sin(math.pi / 10.0) / math.sin(3.0 * math.pi / 10.0)
    angles = np.stack([tips, tips + math.pi / 5.0], axis=1).ravel()
    radii = np.tile([1.0, inner_ratio], 5)
    sx = width / (2.0 * math.cos(math.pi / 10.0))
    sy = length / (1.0 + math.cos(math.pi / 5.0))
    points = np.vstack([[0.0, 0.0], np.stack([sx * radii * np.cos(angles),
                                              sy * radii * np.sin(angles)], axis=1)])
    k = np.arange(5)
    tip, inner = 1 + 2 * k, 2 + 2 * k
    faces = np.concatenate([np.stack([np.roll(inner, 1), tip, inner], axis=1),
                            np.stack([np.zeros(5, dtype=int), inner, np.roll(inner, -1)], axis=1)])
    longest = np.linalg.norm(points[faces] - points[np.roll(faces, 1, axis=1)], axis=2).max()
    plane, faces = split_triangles(points[faces], max(1, math.ceil(longest / edge_mm)))
    return plane, faces, (sx, sy)


def height_field_prism(plane: np.ndarray, faces: np.ndarray, top: np.ndarray,
                       edge_mm: float) -> trimesh.Trimesh:
    """Close a planar triangulation into a solid: flat base at 0, vertical walls, top at ``top``.

    plane : (n, 2) float, mm, CCW-wound triangulation with one boundary loop
    top : (n,) float, mm, height of the top surface above each plane point
    """
    count = len(plane)
    loop = boundary_loops(faces)[0]
    rows = max(1, round(float(top[loop].mean()) / edge_mm))  # wall rows, about square
    fraction = np.arange(1, rows) / rows
    wall = np.column_stack([np.repeat(plane[loop], rows - 1, axis=0),
                            (top[loop][:, None] * fraction[None]).ravel()])
    grid = np.empty((len(loop), rows + 1), dtype=np.int64)
    grid[:, 0] = loop + count
    grid[:, rows] = loop
    grid[:, 1:rows] = 2 * count + np.arange(len(loop) * (rows - 1)).reshape(len(loop), rows - 1)
    here, there = grid[:, :-1], np.roll(grid, -1, axis=0)[:, :-1]
    here_up, there_up = grid[:, 1:], np.roll(grid, -1, axis=0)[:, 1:]
    walls = np.concatenate([np.stack([here, there, there_up], axis=2).reshape(-1, 3),
                            np.stack([here, there_up, here_up], axis=2).reshape(-1, 3)])
    vertices = np.vstack([np.column_stack([plane, top]),
                          np.column_stack([plane, np.zeros(count)]), wall])
    return finish(vertices, np.vstack([faces, faces[:, ::-1] + count, walls]))


def open_revolved(segments: list[np.ndarray], edge_mm: float) -> trimesh.Trimesh:
    """Revolve an (r, z) profile into an OPEN surface; its ends may lie off the axis (rims)."""
    return trimesh.Trimesh(*revolved_surface(resample(segments, edge_mm), edge_mm),
                           process=False)


def open_cylinder(diameter: float = 20.0, height: float = 20.0,
                  edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return an open tube (no base, no lid) standing on z = 0: the simplest shell wall."""
    radius = diameter / 2.0
    return open_revolved([line((radius, 0.0), (radius, height))], edge_mm)


def open_cone(bottom_diameter: float = 30.0, top_diameter: float = 10.0, height: float = 20.0,
              edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return an open truncated cone (a lampshade) standing on its wide rim at z = 0."""
    return open_revolved([line((bottom_diameter / 2.0, 0.0), (top_diameter / 2.0, height))],
                         edge_mm)


def hemisphere_cap(diameter: float = 20.0, edge_mm: float = 0.6) -> trimesh.Trimesh:
    """Return an open hemisphere (one rim, at z = 0) closing over its pole."""
    radius = diameter / 2.0
    phi = np.linspace(0.0, math.pi / 2.0, PROFILE_SAMPLES)
    return open_revolved([np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1)],
                         edge_mm)


def wavy_vase(diameter: float = 30.0, height: float = 30.0, waves: int = 6,
              amplitude: float = 1.0, bulge: float = 0.15,
              edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return an open vase wall: a bulging tube with ``waves`` radial ripples round it.

    The radius is r(z) (1 + bulge sin(pi z / height)) + amplitude sin(waves theta), mm.
    """
    radius = diameter / 2.0
    z = np.linspace(0.0, height, PROFILE_SAMPLES)
    profile = np.stack([radius * (1.0 + bulge * np.sin(math.pi * z / height)), z], axis=1)
    mesh = open_revolved([profile], edge_mm)
    vertices = mesh.vertices.copy()
    theta = np.arctan2(vertices[:, 1], vertices[:, 0])
    radial = np.linalg.norm(vertices[:, :2], axis=1)
    vertices[:, :2] *= ((radial + amplitude * np.sin(waves * theta)) / radial)[:, None]
    return trimesh.Trimesh(vertices, mesh.faces, process=False)


def sheet_with_hole(width: float = 30.0, height: float = 20.0, hole_diameter: float = 8.0,
                    wave_amplitude: float = 2.0, wavelength: float = 15.0,
                    edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return a vertical wavy panel standing on z = 0 with a teardrop hole in its middle.

    The hole is a circle with 45-degree sides meeting above it (the shape a wall prints without
    bridging).  Its boundary loops: the panel's outline and the hole.
    """
    hole = teardrop(np.array([width / 2.0, height / 2.0]), hole_diameter / 2.0)
    panel = Polygon([(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]).difference(hole)
    return wavy_panel(panel, wave_amplitude, wavelength, edge_mm)


def y_sheet(stem_width: float = 8.0, stem_height: float = 10.0, height: float = 24.0,
            spread: float = 16.0, wave_amplitude: float = 2.0, wavelength: float = 15.0,
            edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return a vertical wavy Y-shaped panel: a stem on z = 0 forking into two arms (two tops).

    The arms run from the top of the stem to tops ``spread`` mm apart at ``height``, each as
    wide as the stem, their tops cut level.
    """
    half = stem_width / 2.0
    centre = spread / 2.0 + half
    stem = Polygon([(centre - half, 0.0), (centre + half, 0.0), (centre + half, stem_height),
                    (centre - half, stem_height)])
    arms = [Polygon([(centre - half, stem_height - half), (centre + half, stem_height - half),
                     (centre + side * spread / 2.0 + half, height),
                     (centre + side * spread / 2.0 - half, height)]) for side in (-1.0, 1.0)]
    return wavy_panel(shapely.union_all([stem, *arms]), wave_amplitude, wavelength, edge_mm)


def spiral_sheet(turns: float = 1.5, inner_radius: float = 5.0, pitch: float = 6.0,
                 height: float = 10.0, edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return a vertical sheet standing on z = 0 along an Archimedean spiral (a scroll).

    The spiral's radius grows from ``inner_radius`` by ``pitch`` mm per turn.
    """
    theta = np.linspace(0.0, 2.0 * math.pi * turns, PROFILE_SAMPLES * max(1, math.ceil(turns)))
    radius = inner_radius + pitch * theta / (2.0 * math.pi)
    curve = resample([np.column_stack([radius * np.cos(theta), radius * np.sin(theta)])],
                     edge_mm)
    return grid_sheet(np.column_stack([curve, np.zeros(len(curve))]),
                      np.linspace(0.0, height, max(1, math.ceil(height / edge_mm)) + 1),
                      closed=False)


def sea_shell(size: float = 30.0, whorls: float = 3.0, growth: float = 0.1,
              tube: float = 0.35, drop: float = 1.0, open_apex: bool = False,
              edge_mm: float = 0.8) -> trimesh.Trimesh:
    """Return a spiral sea shell: a tube winding up a cone, narrowing from its aperture.

    The tube's centre runs along s (cos t, sin t, -drop) size / 2 with s = exp(growth (t - T))
    (T = 2 pi whorls: s = 1 at the aperture, the lowest rim), its radius tube s size / 2; the
    whorls clear each other for tube < 0.43.  Rings are spaced and sampled at about
    ``edge_mm`` at the aperture, finer towards the apex, whose first ring is collapsed to one
    point (zero-area faces a loader drops: a closed tip), or left open (a small second rim).
    """
    end = 2.0 * math.pi * whorls
    around = max(MIN_RING, math.ceil(2.0 * math.pi * tube * size / 2.0 / edge_mm))
    rings = max(2, math.ceil(end * size / 2.0 / edge_mm))
    t = np.linspace(0.0, end, rings)
    scale = np.exp(growth * (t - end)) * size / 2.0
    radial = np.column_stack([np.cos(t), np.sin(t), np.zeros(rings)])
    centre = scale[:, None] * (radial - [0.0, 0.0, drop])
    u = 2.0 * math.pi * np.arange(around) / around
    radius = tube * scale * (t > 0.0 if not open_apex else 1.0)
    vertices = (centre[:, None] + radius[:, None, None]
                * (np.cos(u)[None, :, None] * radial[:, None] + np.sin(u)[None, :, None]
                   * np.array([0.0, 0.0, 1.0]))).reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices, band_faces(rings, around, closed=True), process=False)
    return mesh.apply_translation([0.0, 0.0, -vertices[:, 2].min()])


def grid_sheet(curve: np.ndarray, heights: np.ndarray, closed: bool) -> trimesh.Trimesh:
    """Return the sheet swept by a curve (k, 3) raised to each of ``heights`` (z offsets)."""
    vertices = (curve[None] + heights[:, None, None] * np.array([0.0, 0.0, 1.0])).reshape(-1, 3)
    return trimesh.Trimesh(vertices, band_faces(len(heights), len(curve), closed),
                           process=False)


def band_faces(rows: int, columns: int, closed: bool) -> np.ndarray:
    """Triangles (m, 3) of a rows x columns vertex grid, row-major; ``closed`` wraps columns."""
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(columns if closed else columns - 1),
                       indexing='ij')
    a = i * columns + j
    b = i * columns + (j + 1) % columns
    c, d = a + columns, b + columns
    return np.concatenate([np.stack([a, b, d], axis=-1).reshape(-1, 3),
                           np.stack([a, d, c], axis=-1).reshape(-1, 3)])


def with_defects(mesh: trimesh.Trimesh, share: float = 0.05, seed: int = 0) -> trimesh.Trimesh:
    """Return a copy with a file's defects: degenerate and flipped faces, duplicate vertices.

    ``share`` of the faces get a vertex at their first edge's midpoint, half of them lifted
    0.001 mm off it, a face along that edge (zero-area, or a sliver) and the two halves (the
    neighbour keeps the long edge: a T-junction); ``share`` of all faces are wound the other
    way; every face then gets its own corners (as STL stores them, in shuffled order), a share
    of them moved by less than the loader's merge tolerance.
    """
    rng = np.random.default_rng(seed)
    vertices, faces = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces)
    picked = rng.random(len(faces)) < share
    a, b, c = faces[picked].T
    middle = len(vertices) + np.arange(int(picked.sum()))
    lift = 1e-3 * (rng.random(len(middle)) < 0.5)[:, None] * mesh.face_normals[picked]
    vertices = np.vstack([vertices, 0.5 * (vertices[a] + vertices[b]) + lift])
    faces = np.vstack([faces[~picked], np.column_stack([a, middle, c]),
                       np.column_stack([middle, b, c]), np.column_stack([a, b, middle])])
    flipped = rng.random(len(faces)) < share
    faces[flipped] = faces[flipped, ::-1]
    corners = vertices[faces.ravel()]
    corners += (rng.random(corners.shape) < share) * rng.uniform(-2e-7, 2e-7, corners.shape)
    order = rng.permutation(len(faces))
    return trimesh.Trimesh(corners, np.arange(3 * len(faces)).reshape(-1, 3)[order],
                           process=False)


def wavy_panel(region: Polygon, wave_amplitude: float, wavelength: float,
               edge_mm: float) -> trimesh.Trimesh:
    """Triangulate a plane region (s, z) with about ``edge_mm`` triangles and stand it up wavy.

    Points: a triangular lattice inside the region, off its rims by half an edge, plus its rims
    resampled at ``edge_mm``; Delaunay triangles whose centre lies outside are dropped.  The
    region's s becomes x and the panel bends to y = wave_amplitude sin(2 pi x / wavelength).
    """
    (low_s, low_z, high_s, high_z) = region.bounds
    rows = math.ceil((high_z - low_z) / (edge_mm * math.sqrt(3.0) / 2.0))
    columns = math.ceil((high_s - low_s) / edge_mm)
    s, z = np.meshgrid(np.linspace(low_s, high_s, columns + 1),
                       np.linspace(low_z, high_z, rows + 1))
    s = s + np.where(np.arange(rows + 1)[:, None] % 2, 0.5 * (high_s - low_s) / columns, 0.0)
    grid = np.column_stack([s.ravel(), z.ravel()])
    inside = shapely.contains(region, shapely.points(grid))
    away = shapely.distance(region.boundary, shapely.points(grid)) > 0.5 * edge_mm
    rims = [np.asarray(ring.coords) for ring in [region.exterior, *region.interiors]]
    plane = np.vstack([grid[inside & away]] + [resample([rim], edge_mm)[:-1] for rim in rims])
    faces = Delaunay(plane).simplices
    faces = faces[shapely.contains(region, shapely.points(plane[faces].mean(axis=1)))]
    x = plane[:, 0]
    vertices = np.column_stack([x, wave_amplitude * np.sin(2.0 * math.pi * x / wavelength),
                                plane[:, 1]])
    return trimesh.Trimesh(vertices, faces, process=False)


def teardrop(centre: np.ndarray, radius: float) -> Polygon:
    """Return a circle of ``radius`` whose upper half ends in a 45-degree point (a polygon)."""
    side = radius / math.sqrt(2.0)
    point = Polygon([centre + [-side, side], centre + [0.0, radius * math.sqrt(2.0)],
                     centre + [side, side], centre])
    return Point(centre).buffer(radius, quad_segs=64).union(point)


OPEN_PARTS: dict[str, Callable[..., trimesh.Trimesh]] = {
    'open_cylinder': open_cylinder,
    'open_cone': open_cone,
    'wavy_vase': wavy_vase,
    'hemisphere_cap': hemisphere_cap,
    'sheet_with_hole': sheet_with_hole,
    'y_sheet': y_sheet,
    'spiral_sheet': spiral_sheet,
    'sea_shell': sea_shell,
}
"""The open acceptance surfaces of shell mode by name (issue 12's five, a Y, issue 24's two)."""


def ribbed_dome(diameter: float = 10.0, wall_height: float = 1.5, cap_height: float = 2.0,
                ribs: int = 6, rib_height: float = 0.8, rib_width: float = 1.0,
                edge_mm: float = 0.4) -> trimesh.Trimesh:
    """Return a domed cylinder with ``ribs`` radial ribs standing on its top.

    The ribs run from a quarter of the radius to the rim, ``rib_height`` tall with a rounded
    (parabolic) section ``rib_width`` wide, so near the top the curved layers split around
    them.
    """
    radius = diameter / 2.0
    plane, faces = disk_triangulation(radius, edge_mm)
    r = np.linalg.norm(plane, axis=1)
    top = wall_height + cap_height * (1.0 - (r / radius) ** 2)
    theta = np.arctan2(plane[:, 1], plane[:, 0])
    for k in range(ribs):
        across = r * np.abs(np.sin(theta - 2.0 * math.pi * k / ribs))
        along = r * np.cos(theta - 2.0 * math.pi * k / ribs)
        bump = np.clip(1.0 - (2.0 * across / rib_width) ** 2, 0.0, None)
        top = top + rib_height * bump * (along > 0.25 * radius)
    return height_field_prism(plane, faces, top, edge_mm)


def slab_with_bosses(width: float = 16.0, depth: float = 8.0, thickness: float = 2.0,
                     bosses: tuple = ((-4.0, 0.0, 2.5, 5.0), (4.0, 0.0, 2.0, 3.5)),
                     edge_mm: float = 0.3) -> trimesh.Trimesh:
    """Return a flat slab with round bosses of different heights, each with a domed top.

    ``bosses`` holds (x, y, radius, height) per boss; each is a steep-walled column whose top
    is a spherical-looking cap rising a radius' third above its wall.
    """
    plane, faces = grid_triangulation(width, depth, edge_mm)
    top = np.full(len(plane), thickness)
    for x, y, radius, height in bosses:
        d = np.linalg.norm(plane - [x, y], axis=1) / radius
        cap = height - radius / 3.0 + radius / 3.0 * np.sqrt(np.clip(1.0 - d ** 2, 0.0, None))
        wall = np.clip((1.0 - d) / (edge_mm / radius) + 1.0, 0.0, 1.0)   # one edge wide
        top = np.maximum(top, thickness + (cap - thickness) * wall)
    return height_field_prism(plane, faces, top, edge_mm)


def cone_with_peg(diameter: float = 8.0, length: float = 7.0, peg_diameter: float = 3.0,
                  peg_length: float = 3.0, edge_mm: float = 0.3) -> trimesh.Trimesh:
    """Return a cone with a cylindrical peg on its base, lying on its side (axis along x).

    Its upper surface is two separate upward regions, the cone's and the peg's, so layers
    under one hang beside the other: a real spinning top exported lying down.
    """
    radius, peg = diameter / 2.0, peg_diameter / 2.0
    segments = [line((0.0, -peg_length), (peg, -peg_length)),
                line((peg, -peg_length), (peg, 0.0)), line((peg, 0.0), (radius, 0.0)),
                line((radius, 0.0), (0.0, length))]
    mesh = revolve(segments, edge_mm)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2.0, [0, 1, 0]))
    return finish(mesh.vertices, mesh.faces)


def wavy_block(size: float = 30.0, height: float = 6.0, amplitude: float = 1.0,
               wavelength: float = 20.0, edge_mm: float = 0.5) -> trimesh.Trimesh:
    """Return a square block whose top is a cos·cos egg crate: peaks, valleys and saddles.

    The top is z = height + amplitude cos(2 pi x / wavelength) cos(2 pi y / wavelength), so
    its steepest slope is atan(2 pi amplitude / wavelength) (17.4 degrees by default): one
    smooth upward region with horizontal points inside it.
    """
    plane, faces = grid_triangulation(size, size, edge_mm)
    k = 2.0 * math.pi / wavelength
    top = height + amplitude * np.cos(k * plane[:, 0]) * np.cos(k * plane[:, 1])
    return height_field_prism(plane, faces, top, edge_mm)


def smooth_top(seed: int = 0, shape: str = 'block', size: float = 16.0, height: float = 4.0,
               relief: float = 1.2, max_slope_deg: float = 20.0,
               edge_mm: float = 0.5) -> trimesh.Trimesh:
    """Return a block or cylinder (``shape``) with a random smooth top, for property tests.

    The top is ``height`` plus a sum of four plane waves of random direction, phase and
    wavelength (a third to all of ``size``), scaled to ``relief`` from lowest to highest
    point or less, so that no slope exceeds ``max_slope_deg``.
    """
    rng = np.random.default_rng(seed)
    if shape == 'block':
        plane, faces = grid_triangulation(size, size, edge_mm)
    else:
        plane, faces = disk_triangulation(size / 2.0, edge_mm)
    angle = rng.uniform(0.0, math.pi, 4)
    wave = 2.0 * math.pi / rng.uniform(size / 3.0, size, 4)
    k = np.stack([np.cos(angle), np.sin(angle)], axis=1) * wave[:, None]
    phase = plane @ k.T + rng.uniform(0.0, 2.0 * math.pi, 4)
    weight = rng.uniform(0.5, 1.0, 4)
    field = np.cos(phase) @ weight
    slope = np.linalg.norm(-np.sin(phase) @ (weight[:, None] * k), axis=1).max()
    scale = min(relief / np.ptp(field), math.tan(math.radians(max_slope_deg)) / slope)
    return height_field_prism(plane, faces, height + scale * (field - field.min()), edge_mm)


def stepped_disc(diameter: float = 20.0, step_height: float = 3.0, top_diameter: float = 12.0,
                 top_height: float = 6.0, cap_height: float = 1.5,
                 edge_mm: float = 0.4) -> trimesh.Trimesh:
    """Return a disc with a narrower domed disc on it: a horizontal step at ``step_height``.

    The upper disc's wall rises to ``top_height``, its spherical cap ``cap_height`` above.
    """
    radius, upper = diameter / 2.0, top_diameter / 2.0
    sphere_radius = (upper ** 2 + cap_height ** 2) / (2.0 * cap_height)
    centre = top_height + cap_height - sphere_radius
    phi = np.linspace(math.asin(upper / sphere_radius), 0.0, PROFILE_SAMPLES)
    segments = [line((0.0, 0.0), (radius, 0.0)), line((radius, 0.0), (radius, step_height)),
                line((radius, step_height), (upper, step_height)),
                line((upper, step_height), (upper, top_height)),
                np.stack([sphere_radius * np.sin(phi), centre + sphere_radius * np.cos(phi)],
                         axis=1)]
    return revolve(segments, edge_mm)


def collared_piece(scale: float = 1.0, edge_mm: float = 0.3) -> trimesh.Trimesh:
    """Return a revolved chess-piece-like part: a sloped collar under a wider crown.

    A base disc (radius 6, 1.5 high), a 35-degree collar up to a stem of radius 2.5, the
    stem, a crown flaring out at 45 degrees to radius 4.5 and a domed top.  The crown covers
    the collar's inner half: an upward surface that shows but that something lies above.
    """
    sphere_radius = (4.5 ** 2 + 2.0 ** 2) / 4.0
    phi = np.linspace(math.asin(4.5 / sphere_radius), 0.0, PROFILE_SAMPLES)
    dome = np.stack([sphere_radius * np.sin(phi), 12.0 + 2.0 - sphere_radius
                     + sphere_radius * np.cos(phi)], axis=1)
    collar_top = 1.5 + 3.5 * math.tan(math.radians(35.0))
    corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 1.5), (2.5, collar_top), (2.5, 9.0),
               (4.5, 11.0), (4.5, 12.0)]
    segments = [line(a, b) for a, b in zip(corners[:-1], corners[1:])] + [dome]
    return revolve([segment * scale for segment in segments], edge_mm)


def disk_triangulation(radius: float, edge_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a disk with concentric rings about ``edge_mm`` apart; faces wound CCW."""
    rings, points, start = [], [np.zeros((1, 2))], 1
    rings.append(np.array([0]))
    for r in np.linspace(0.0, radius, max(1, math.ceil(radius / edge_mm)) + 1)[1:]:
        count = max(MIN_RING, math.ceil(2.0 * math.pi * r / edge_mm))
        theta = 2.0 * math.pi * np.arange(count) / count
        points.append(np.column_stack([r * np.cos(theta), r * np.sin(theta)]))
        rings.append(np.arange(start, start + count))
        start += count
    faces = np.vstack([stitch(inner, outer) for inner, outer in zip(rings[:-1], rings[1:])])
    plane = np.vstack(points)
    return plane, ccw(plane, faces)


def grid_triangulation(width: float, depth: float,
                       edge_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a ``width`` x ``depth`` rectangle centred on the origin; faces wound CCW."""
    nx, ny = max(1, math.ceil(width / edge_mm)), max(1, math.ceil(depth / edge_mm))
    x, y = np.meshgrid(np.linspace(-width / 2, width / 2, nx + 1),
                       np.linspace(-depth / 2, depth / 2, ny + 1))
    corner = (np.arange(ny)[:, None] * (nx + 1) + np.arange(nx)[None]).ravel()
    right, up = corner + 1, corner + nx + 1
    faces = np.concatenate([np.stack([corner, right, up + 1], axis=1),
                            np.stack([corner, up + 1, up], axis=1)])
    plane = np.column_stack([x.ravel(), y.ravel()])
    return plane, ccw(plane, faces)


def ccw(plane: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Wind planar triangles counter-clockwise."""
    a, b, c = plane[faces[:, 0]], plane[faces[:, 1]], plane[faces[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    return np.where((cross < 0)[:, None], faces[:, ::-1], faces)


SUB_VOLUME_PARTS: dict[str, Callable[..., trimesh.Trimesh]] = {
    'ribbed_dome': ribbed_dome,
    'cone_with_peg': cone_with_peg,
    'slab_with_bosses': slab_with_bosses,
}
"""Parts whose top splits the rings or falls into several upward regions (issue 13)."""
