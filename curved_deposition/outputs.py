# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Plan folder outputs: toolpath.csv, summary.json and preview.png."""

import json
from pathlib import Path

import numpy as np

from .mesh import up_rotation
from .path import Toolpath
from .plan_folder import TOOLPATH_HEADER


def write_plan_folder(plan, folder: Path, up_axis: str, joints=None, preview: bool = True,
                      title: str = '') -> dict:
    """Write toolpath.csv (in the part file's own frame), trajectory.csv and preview.png.

    Returns the summary to write as summary.json once the caller has added its own entries.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    summary = dict(plan.summary, up_axis=up_axis)
    # toolpath.csv is in the part file's own frame: undo the up-axis turn of a Y-up part
    write_toolpath_csv(plan.toolpath.rotated(up_rotation(up_axis).T), folder / 'toolpath.csv')
    if joints is not None:
        joints.write_csv(folder / 'trajectory.csv')
        summary['robot'] = joints.summary()
    if preview:
        write_preview(plan.toolpath, folder / 'preview.png', title=title)
    return summary


def write_toolpath_csv(toolpath: Toolpath, path: Path) -> Path:
    """Write rows in execution order: mm in the part frame, unit axis, layer, extrude 0/1."""
    table = np.column_stack([toolpath.points, toolpath.axes, toolpath.layer,
                             toolpath.extrude.astype(int)])
    np.savetxt(path, table, delimiter=',', header=TOOLPATH_HEADER, comments='',
               fmt=['%.6f'] * 3 + ['%.6f'] * 3 + ['%d', '%d'])
    return Path(path)


def _plain(value):
    """Make numpy scalars and arrays JSON-serialisable."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_summary(summary: dict, path: Path) -> Path:
    """Write summary.json (indented, numpy values converted)."""
    Path(path).write_text(json.dumps(_plain(summary), indent=2) + '\n', encoding='utf-8')
    return Path(path)


def write_preview(toolpath: Toolpath, path: Path, title: str = '') -> Path:
    """Render the path coloured by layer index from two viewpoints into a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    points, layer = toolpath.points, toolpath.layer
    figure = plt.figure(figsize=(10, 5), dpi=110)
    for i, (elev, azim) in enumerate(((30, -60), (0, -90))):
        axes = figure.add_subplot(1, 2, i + 1, projection='3d')
        segments = np.stack([points[:-1], points[1:]], axis=1)[toolpath.extrude[1:]]
        colours = plt.cm.viridis(layer[1:][toolpath.extrude[1:]] / max(layer.max(), 1))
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
    figure.suptitle(title or f'{len(points)} points, {layer.max() + 1} layers (colour = layer)')
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return Path(path)
