# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Plan folder outputs: toolpath.csv, summary.json and preview.png."""

from pathlib import Path
from typing import List, Optional

import numpy as np

from curved_deposition.geometry.path import Toolpath


def write_preview(toolpath: Toolpath, path: Path, title: str = '',
                  sub_volumes: Optional[List[dict]] = None) -> Path:
    """Render the path from two viewpoints into a PNG, coloured by sub-volume (else by layer).

    sub_volumes : the summary's rows (``first_layer``, ``layers``) in print order.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    points, layer = toolpath.points, toolpath.layer
    figure = plt.figure(figsize=(10, 5), dpi=110)
    for i, (elev, azim) in enumerate(((30, -60), (0, -90))):
        axes = figure.add_subplot(1, 2, i + 1, projection='3d')
        segments = np.stack([points[:-1], points[1:]], axis=1)[toolpath.extrude[1:]]
        colours = _colours(plt, layer[1:][toolpath.extrude[1:]], sub_volumes)
        axes.add_collection(Line3DCollection(segments, colors=colours, linewidths=0.6))
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
        axes.set_xlim(centre[0] - half, centre[0] + half)
        axes.set_ylim(centre[1] - half, centre[1] + half)
        axes.set_zlim(centre[2] - half, centre[2] + half)
        axes.view_init(elev=elev, azim=azim)
        axes.set_xlabel('x [mm]')
        axes.set_ylabel('y [mm]')
        axes.set_zlabel('z [mm]')
    what = ('sub-volume' if sub_volumes and len(sub_volumes) > 1 else 'layer')
    figure.suptitle(title or f'{len(points)} points, {layer.max() + 1} layers (colour = {what})')
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return Path(path)


def _colours(plt, layer: np.ndarray, sub_volumes: Optional[List[dict]]) -> np.ndarray:
    """RGBA per segment: one colour per sub-volume when there are several, else by layer."""
    if not sub_volumes or len(sub_volumes) < 2:
        return plt.cm.viridis(layer / max(int(layer.max(initial=0)), 1))
    starts = np.array([row['first_layer'] for row in sub_volumes])
    owner = np.searchsorted(starts, layer, side='right') - 1
    return plt.cm.tab20(owner % 20)
