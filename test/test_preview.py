# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""preview.png: drawn fast from a large path, and it shows the part where it is, in its colours."""

import time

import numpy as np
from PIL import Image

from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs import preview
from curved_deposition.outputs.preview import point_colours, write_preview

RADIUS, SPACING, LAYERS, POINTS = 20.0, 0.4, 40, 500_000


def spiral_discs(points: int = POINTS) -> Toolpath:
    """Return a path of LAYERS flat spiral discs (RADIUS mm, SPACING apart), ~0.25 mm steps."""
    per_layer = points // LAYERS
    length = np.pi * RADIUS ** 2 / SPACING                  # an Archimedean spiral's arc length
    theta = np.sqrt(4 * np.pi * np.linspace(0.0, length, per_layer) / SPACING)
    r = SPACING * theta / (2 * np.pi)
    disc = np.column_stack([r * np.cos(theta), r * np.sin(theta), np.zeros(per_layer)])
    cloud = np.vstack([disc + [0.0, 0.0, SPACING * (k + 0.5)] for k in range(LAYERS)])
    layer = np.repeat(np.arange(LAYERS), per_layer)
    extrude = np.ones(len(cloud), dtype=bool)
    extrude[0] = False
    axes = np.tile([0.0, 0.0, 1.0], (len(cloud), 1))
    return Toolpath(cloud, axes, layer, extrude)


def panels(path) -> list:
    """Return the two view panels of a preview PNG as (h, w, 3) uint8 arrays."""
    image = np.asarray(Image.open(path).convert('RGB'))
    body = image[preview.TITLE_PX:]
    return [body[:, k * preview.PANEL_PX:(k + 1) * preview.PANEL_PX] for k in range(2)]


def test_a_half_million_point_preview_is_written_fast_and_shows_the_part(tmp_path):
    toolpath = spiral_discs()
    start = time.perf_counter()
    write_preview(toolpath, tmp_path / 'p.png')
    seconds = time.perf_counter() - start
    # matplotlib's 3D lines took ~17 s for 450k points here; the raster takes well under 1 s
    assert seconds < 10.0, seconds
    oblique, front = panels(tmp_path / 'p.png')
    size, margin = preview.PANEL_PX, preview.MARGIN_PX
    for view in (oblique, front):
        drawn = (view < preview.BACKGROUND - 10).any(axis=2)
        centre = drawn[size // 2 - 40:size // 2 + 40, size // 2 - 40:size // 2 + 40]
        assert centre.mean() > 0.3                   # the part fills the middle (rings 2 px)
        corners = drawn[:margin // 2, :margin // 2], drawn[:margin // 2, -margin // 2:]
        assert not any(c.any() for c in corners)             # and stays off the border
        columns = np.flatnonzero(drawn[margin:-margin].any(axis=0))
        assert columns.min() < 2 * margin and columns.max() > size - 2 * margin
    # seen from above the last (red) layer covers the first (blue); from the front the disc is
    # a thin band: the top rows red, the bottom rows blue, about 16 mm / 40 mm of its width high
    top = oblique[size // 2 - 20:size // 2 + 20, size // 2 - 20:size // 2 + 20].reshape(-1, 3)
    assert (top[:, 0].astype(int) - top[:, 2]).mean() > 50
    middle = front[margin:-margin, size // 2 - 100:size // 2 + 100]     # clear of the labels
    rows = margin + np.flatnonzero((middle < preview.BACKGROUND - 10).any(axis=2).any(axis=1))
    assert 0.2 * size < rows.max() - rows.min() < 0.6 * size
    high, low = front[rows.min() + 1, size // 2].astype(int), front[rows.max() - 1,
                                                                    size // 2].astype(int)
    assert high[0] > high[2] and low[2] > low[0]


def test_a_path_without_deposition_gives_blank_views(tmp_path):
    toolpath = spiral_discs(4000)
    toolpath = Toolpath(toolpath.points, toolpath.axes, toolpath.layer,
                        np.zeros(len(toolpath.points), dtype=bool))
    for view in panels(write_preview(toolpath, tmp_path / 'p.png', title='nothing laid')):
        inner = 2 * preview.MARGIN_PX                       # inside the captions and scale bars
        assert (view[inner:-inner, inner:-inner] == preview.BACKGROUND).all()


def test_colours_run_from_blue_to_red_by_layer_or_one_per_sub_volume():
    layer = np.array([0, 0, 1, 2, 3, 3])
    by_layer = point_colours(layer, None)
    assert by_layer.shape == (6, 3) and by_layer[0, 2] == 1.0 and by_layer[-1, 0] == 1.0
    rows = [{'first_layer': 0, 'layers': 2}, {'first_layer': 2, 'layers': 2}]
    by_volume = point_colours(layer, rows)
    assert len({tuple(c) for c in by_volume}) == 2
    assert (by_volume[:3] == by_volume[0]).all() and (by_volume[3:] == by_volume[-1]).all()
