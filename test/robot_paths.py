# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Synthetic parts and toolpaths for the robot tests: a spiral over a cap, a wavy-top block."""

import numpy as np
import trimesh

from curved_deposition.geometry import parts
from curved_deposition.geometry.path import Toolpath


def spiral_on_cap(radius: float, polar_max: float, spacing: float, step: float,
                  samples: int = 400000) -> np.ndarray:
    """Return points (k, 3) of a spiral on a sphere about the origin, pole to polar_max (rad).

    Turns are ``spacing`` apart on the sphere and points ``step`` apart along the spiral.
    """
    turns = radius * polar_max / spacing
    phi = np.linspace(0.0, 2 * np.pi * turns, samples)
    polar = phi / (2 * np.pi * turns) * polar_max
    dense = radius * np.column_stack([np.sin(polar) * np.cos(phi), np.sin(polar) * np.sin(phi),
                                      np.cos(polar)])
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    return dense[np.searchsorted(along, np.arange(0.0, along[-1], step))]


def cap_spiral(radius: float = 15.0, max_tilt_deg: float = 45.0, spacing: float = 0.4,
               step: float = 0.4) -> Toolpath:
    """Return a spiral from the pole of a sphere cap to its rim, points ``step`` mm apart.

    Axes are the outward surface normals, so the nozzle tilts from 0 up to ``max_tilt_deg``;
    the cap rests on z = 0 (part frame, mm) and the path is one layer, all depositing.
    """
    polar_max = np.radians(max_tilt_deg)
    points = spiral_on_cap(radius, polar_max, spacing, step)
    axes = points / radius
    points = points - [0.0, 0.0, radius * np.cos(polar_max)]
    n = len(points)
    return Toolpath(points=points, axes=axes, layer=np.zeros(n, dtype=int),
                    extrude=np.concatenate([[False], np.ones(n - 1, dtype=bool)]))


def wavy_block(size: float = 10.0, bump: float = 1.5, period: float = 5.0, base: float = 3.0,
               edge_mm: float = 0.5) -> trimesh.Trimesh:
    """Return a square block, flat base, with a top of cosine bumps (mm, Z up, on z = 0).

    The top is base + bump cos(2 pi x / period) cos(2 pi y / period) over [-size/2, size/2]^2:
    the 30 mm version of this part broke the robot stage (a singular matrix in the timing).
    """
    n = int(round(size / edge_mm)) + 1
    ticks = np.linspace(-size / 2.0, size / 2.0, n)
    x, y = np.meshgrid(ticks, ticks, indexing='ij')
    plane = np.column_stack([x.ravel(), y.ravel()])
    grid = np.arange(n * n).reshape(n, n)
    a, b = grid[:-1, :-1].ravel(), grid[1:, :-1].ravel()
    c, d = grid[1:, 1:].ravel(), grid[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])
    wave = np.cos(2 * np.pi * plane[:, 0] / period) * np.cos(2 * np.pi * plane[:, 1] / period)
    return parts.height_field_prism(plane, faces, base + bump * wave, edge_mm)


def post_and_pad(post_first: bool, height: float = 16.0, radius: float = 1.0,
                 pad: tuple = (9.0, 12.0, -2.0, 2.0), spacing: float = 0.4,
                 step: float = 0.3) -> tuple:
    """Return (toolpath, mesh) of a tall thin post beside a low pad, in either print order.

    The post is a helix of ``radius`` rising ``spacing`` per turn up to ``height``, the pad one
    layer of raster lines over x0 x1 y0 y1 at z = spacing / 2: beyond the nozzle cone's reach
    of the post (planner.yaml: 6.7 mm at 8 mm above the tip) but within the holder's (12 mm).
    Post first, the nozzle travels up, over and down onto the pad, its holder sweeping into
    the finished post: an order a slicer's layers would never choose.
    """
    turns = (height - spacing) / spacing
    phi = np.arange(0.0, 2 * np.pi * turns, step / radius)
    post = np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                            spacing / 2 + spacing * phi / (2 * np.pi)])
    x0, x1, y0, y1 = pad
    rows = []
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, spacing)):
        xs = np.arange(x1, x0 - 1e-9, -step)
        rows.append(np.column_stack([xs[::-1] if k % 2 else xs, np.full(len(xs), y),
                                     np.full(len(xs), spacing / 2)]))
    raster = np.concatenate(rows)
    if post_first:
        lift = post[-1] + [0.0, 0.0, height]
        above = np.r_[raster[0, :2], lift[2]]
        travel = [(post[-1], lift), (lift, above), (above, raster[0])]
        first, second = post, raster
    else:
        travel = [(raster[-1], post[0])]
        first, second = raster, post
    moves = np.concatenate([line3(a, b, step) for a, b in travel])
    points = np.concatenate([first, moves, second])
    extrude = np.ones(len(points), dtype=bool)
    extrude[:1] = False
    extrude[len(first):len(first) + len(moves) + 1] = False
    layer = np.r_[np.zeros(len(first) + len(moves), dtype=int), np.ones(len(second), dtype=int)]
    toolpath = Toolpath(points=points, axes=np.tile([0.0, 0.0, 1.0], (len(points), 1)),
                        layer=layer, extrude=extrude)
    column = trimesh.creation.cylinder(radius + spacing / 2, height, sections=32)
    column.apply_translation([0.0, 0.0, height / 2])
    slab = trimesh.creation.box(extents=[x1 - x0 + spacing, y1 - y0 + spacing, spacing])
    slab.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2, spacing / 2])
    return toolpath, trimesh.util.concatenate([column, slab])


def line3(start: np.ndarray, end: np.ndarray, step: float) -> np.ndarray:
    """Return points (k, 3) from start (excluded) to end (included), at most ``step`` apart."""
    count = max(int(np.ceil(np.linalg.norm(np.subtract(end, start)) / step)), 1)
    return start + np.linspace(0.0, 1.0, count + 1)[1:, None] * np.subtract(end, start)
