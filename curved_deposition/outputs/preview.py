# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
preview.png: the path rasterised with a depth buffer from two viewpoints, in numpy.

Each extruding segment is sampled about once a pixel in an orthographic view; the nearest
sample wins each pixel, and lines are widened to LINE_PX. Colour is the sub-volume (when there
are several) or the layer, in the markers' blue-to-red colours (``frames.layer_colour``),
shaded by a light above the viewer: the layer normal facing it, the bead lying across it (a
thin cylinder) and nearness brighten. The time grows with the points and the drawn length in
pixels, not with line objects: about 1 s for a 450k-point plan where matplotlib's 3D lines took
17 s. Pillow writes the PNG and the labels (a title, an axis triad and a scale bar per view).
"""

from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from curved_deposition.geometry.frames import layer_colour
from curved_deposition.geometry.path import Toolpath

VIEWS = ((30.0, -60.0, 'elevation 30°, azimuth -60°'), (0.0, -90.0, 'front (elevation 0°)'))
PANEL_PX = 550                    # each view is a square panel this wide
TITLE_PX = 34                     # band above the panels for the title
MARGIN_PX = 36                    # free border inside a panel (axis triad, scale bar, caption)
TRIAD_PX = 28                     # length of the x/y/z arrows
LINE_PX = 2                       # bead drawn this many pixels wide
LIGHT = np.array([-0.48, 0.6, 0.64])  # towards the light in view axes: upper left, unit
BACKGROUND = 255


def write_preview(toolpath: Toolpath, path: Path, title: str = '',
                  sub_volumes: Optional[List[dict]] = None) -> Path:
    """Render the path from two viewpoints into a PNG, coloured by sub-volume (else by layer).

    sub_volumes : the summary's rows (``first_layer``, ``layers``) in print order.
    """
    colours = point_colours(toolpath.layer, sub_volumes)
    image = Image.new('RGB', (PANEL_PX * len(VIEWS), PANEL_PX + TITLE_PX), (BACKGROUND,) * 3)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=14)
    for i, (elevation, azimuth, caption) in enumerate(VIEWS):
        rotation = view_rotation(elevation, azimuth)
        pixels, px_per_mm = rasterise(toolpath, colours, rotation, PANEL_PX)
        corner = (i * PANEL_PX, TITLE_PX)
        image.paste(Image.fromarray(pixels), corner)
        _label_panel(draw, font, corner, rotation, px_per_mm, caption)
    what = 'sub-volume' if sub_volumes and len(sub_volumes) > 1 else 'layer'
    layers = int(toolpath.layer.max(initial=0)) + 1
    draw.text((image.width / 2, TITLE_PX / 2), title or
              f'{len(toolpath.points)} points, {layers} layers (colour = {what})',
              fill=(0, 0, 0), font=font, anchor='mm')
    image.save(path, format='PNG', compress_level=1)        # fast; the file is still small
    return Path(path)


def point_colours(layer: np.ndarray, sub_volumes: Optional[List[dict]]) -> np.ndarray:
    """Return RGB (n, 3) in 0..1 per point: by sub-volume when there are several, else by layer."""
    layer = np.asarray(layer, dtype=int)
    if sub_volumes and len(sub_volumes) > 1:
        starts = np.array([row['first_layer'] for row in sub_volumes])
        index, count = np.searchsorted(starts, layer, side='right') - 1, len(sub_volumes)
    else:
        index, count = layer - layer.min(initial=0), int(np.ptp(layer)) + 1 if len(layer) else 1
    table = np.array([layer_colour(k, count)[:3] for k in range(count)])
    return table[np.clip(index, 0, count - 1)]


def view_rotation(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Rows: screen right, screen up and towards the viewer, for matplotlib's (elev, azim)."""
    elevation, azimuth = np.radians(elevation_deg), np.radians(azimuth_deg)
    eye = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                    np.sin(elevation)])
    right = np.cross([0.0, 0.0, 1.0], eye)
    right /= np.linalg.norm(right)
    return np.vstack([right, np.cross(eye, right), eye])


def rasterise(toolpath: Toolpath, colours: np.ndarray, rotation: np.ndarray,
              size: int) -> Tuple[np.ndarray, float]:
    """
    Draw the extruding segments into a (size, size, 3) uint8 image; return it and px per mm.

    The view fits all points, travel included (the path's hops stay within the part).

    colours : (n, 3) float in 0..1, per point (a segment takes its end point's colour)
    rotation : (3, 3) rows screen right, up, towards the viewer (``view_rotation``)
    """
    image = np.full((size * size, 3), BACKGROUND, dtype=np.uint8)
    ends = np.flatnonzero(toolpath.extrude[1:]) + 1
    if len(ends) == 0:
        return image.reshape(size, size, 3), 1.0
    screen = rotation @ np.asarray(toolpath.points, dtype=float).T       # (3, n): x, y, depth
    low, high = screen.min(axis=1), screen.max(axis=1)
    px_per_mm = (size - 2 * MARGIN_PX - LINE_PX) / max(float((high - low)[:2].max()), 1e-9)
    screen[:2] = (screen[:2] - (low[:2, None] + high[:2, None]) / 2) * px_per_mm \
        + (size - LINE_PX) / 2
    screen[1] = size - LINE_PX - screen[1]                  # image rows grow downwards
    pixel, depth, segment = _samples(screen, ends, size)
    nearest = np.full(size * size, -np.inf)
    np.maximum.at(nearest, pixel, depth)
    wins = depth >= nearest[pixel]
    pixel, depth, end = pixel[wins], depth[wins], ends[segment[wins]]
    light = LIGHT @ rotation
    shade = _shade(toolpath.layer_normals[end] @ light, _tangents(toolpath.points, end) @ light,
                   depth, low[2], high[2])
    image[pixel] = ((0.25 + 0.75 * colours[end]) * shade[:, None] * 255).astype(np.uint8)
    _widen(image.reshape(size, size, 3), nearest.reshape(size, size))
    return image.reshape(size, size, 3), px_per_mm


def _samples(screen: np.ndarray, ends: np.ndarray, size: int) -> Tuple[np.ndarray, ...]:
    """Sample about once a pixel from each segment's start (ends - 1) towards its end (ends).

    screen : (3, n) pixel column, pixel row and depth of each point
    Returns the flat pixel index, the depth and the segment number of each sample.
    """
    start = screen[:, ends - 1]
    step = screen[:, ends] - start
    count = np.maximum(np.ceil(np.maximum(np.abs(step[0]), np.abs(step[1]))), 1).astype(np.int64)
    segment = np.repeat(np.arange(len(ends)), count)
    t = (np.arange(len(segment)) - np.repeat(np.cumsum(count) - count, count)) \
        / np.repeat(count, count)
    x, y, z = start[:, segment] + t * step[:, segment]
    x, y = np.rint(x).astype(np.int64), np.rint(y).astype(np.int64)
    inside = (x >= 0) & (x < size) & (y >= 0) & (y < size)
    return (y * size + x)[inside], z[inside], segment[inside]


def _tangents(points: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Return the unit directions (m, 3) of the segments (ends - 1, ends)."""
    step = points[ends] - points[ends - 1]
    return step / np.maximum(np.linalg.norm(step, axis=1), 1e-12)[:, None]


def _shade(facing: np.ndarray, along: np.ndarray, depth: np.ndarray, far: float,
           near: float) -> np.ndarray:
    """
    Brightness 0.3..1 per sample, from the light and the depth.

    facing : cosine between the layer's normal and the light
    along : cosine between the bead's direction and the light: a bead is lit as a thin
        cylinder, brightest across the light (how the rings of a wall show its roundness)
    """
    nearness = (depth - far) / max(near - far, 1e-9)
    across = np.sqrt(np.clip(1.0 - along ** 2, 0.0, 1.0))
    return 0.3 + 0.7 * (0.3 * np.abs(facing) + 0.5 * across ** 3 + 0.2 * nearness)


def _widen(image: np.ndarray, depth: np.ndarray) -> None:
    """Widen the drawn lines to LINE_PX pixels: a pixel takes a nearer left or upper neighbour."""
    for _ in range(LINE_PX - 1):
        for axis in (1, 0):
            here = [slice(None), slice(None)]
            before = list(here)
            here[axis], before[axis] = slice(1, None), slice(None, -1)
            nearer = depth[tuple(before)] > depth[tuple(here)]
            image[tuple(here)][nearer] = image[tuple(before)][nearer]
            depth[tuple(here)][nearer] = depth[tuple(before)][nearer]


def _label_panel(draw: ImageDraw.ImageDraw, font, corner: Tuple[int, int],
                 rotation: np.ndarray, px_per_mm: float, caption: str) -> None:
    """Draw a panel's caption, x/y/z axis triad and a round-length scale bar."""
    left, top = corner
    draw.text((left + PANEL_PX / 2, top + 6), caption, fill=(60, 60, 60), font=font, anchor='mt')
    origin = np.array([left + 44.0, top + PANEL_PX - 44.0])
    for name, axis in zip('xyz', np.eye(3)):
        tip = origin + TRIAD_PX * np.array([rotation[0] @ axis, -(rotation[1] @ axis)])
        if np.hypot(*(tip - origin)) > 0.2 * TRIAD_PX:      # not pointing into the view
            draw.line([tuple(origin), tuple(tip)], fill=(0, 0, 0), width=2)
            draw.text(tuple(origin + 1.4 * (tip - origin)), name, fill=(0, 0, 0), font=font,
                      anchor='mm')
    length = _round_length(0.2 * PANEL_PX / px_per_mm)
    right, bottom = left + PANEL_PX - 20.0, top + PANEL_PX - 16.0
    draw.line([(right - length * px_per_mm, bottom), (right, bottom)], fill=(0, 0, 0), width=3)
    draw.text((right - length * px_per_mm / 2, bottom - 4), f'{length:g} mm', fill=(0, 0, 0),
              font=font, anchor='mb')


def _round_length(mm: float) -> float:
    """Return the largest 1, 2 or 5 times a power of ten not above ``mm``."""
    power = 10.0 ** np.floor(np.log10(max(mm, 1e-9)))
    return float(max(step * power for step in (1, 2, 5) if step * power <= mm))
