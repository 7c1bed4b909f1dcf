# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Time and size of the outputs people take to their machines, for 10k and 100k path points.

The path is a spiral over stacked spherical caps (r = 25 mm, 0.4 mm apart, nozzle axis = cap
normal, tilt <= 40 deg), the part a 20k-face sphere; G-code, pose list, MCAP bag (path, markers
and a 6-joint trajectory sampled every 10 path points) and the HTML viewer are written to a
temporary folder, and the plan folder's toolpath.csv and preview.png.

Run: .venv/bin/python bench/bench_outputs.py
"""

from pathlib import Path
import tempfile
import time

import numpy as np
import trimesh

from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.gcode import write_gcode
from curved_deposition.outputs.plan_folder import JointSamples, write_toolpath_csv
from curved_deposition.outputs.poses import write_poses
from curved_deposition.outputs.preview import write_preview
from curved_deposition.outputs.recording import write_mcap
from curved_deposition.outputs.viewer import write_viewer

RADIUS, STEP, SPACING = 25.0, 0.3, 0.4
TILT = np.radians(40.0)


def spiral_toolpath(points: int) -> Toolpath:
    """Return a continuous spiral over as many caps as `points` needs, STEP apart, mm."""
    per_cap = int(2 * np.pi * (RADIUS * TILT) ** 2 / 2 / SPACING / STEP)
    caps = int(np.ceil(points / per_cap))
    t = np.linspace(0.0, 1.0, per_cap)
    chunks, layer = [], []
    for k in range(caps):
        polar = TILT * np.sqrt(t if k % 2 == 0 else t[::-1])
        phi = 2 * np.pi * RADIUS * TILT / SPACING * polar / TILT
        r = RADIUS + SPACING * k
        chunks.append(r * np.column_stack([np.sin(polar) * np.cos(phi),
                                           np.sin(polar) * np.sin(phi), np.cos(polar)]))
        layer.append(np.full(per_cap, k))
    cloud = np.vstack(chunks)[:points]
    axes = cloud / np.linalg.norm(cloud, axis=1, keepdims=True)
    extrude = np.ones(len(cloud), dtype=bool)
    extrude[0] = False
    return Toolpath(cloud - [0.0, 0.0, RADIUS * np.cos(TILT)], axes,
                    np.concatenate(layer)[:points], extrude)


def timed(label: str, write, target: Path) -> None:
    """Run one writer and print its seconds and output size."""
    start = time.perf_counter()
    write()
    seconds = time.perf_counter() - start
    size = sum(p.stat().st_size for p in target.rglob('*')) if target.is_dir() else \
        target.stat().st_size
    print(f'  {label:<8} {seconds:7.2f} s  {size / 2**20:8.2f} MiB')


def main() -> None:
    """Print the table for 10k and 100k points."""
    part = trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)
    for points in (10_000, 100_000):
        toolpath = spiral_toolpath(points)
        rows = np.arange(0, points, 10)
        joints = JointSamples(tuple(f'joint_{k}' for k in range(1, 7)), rows * 0.015,
                              np.sin(np.outer(rows, np.arange(1, 7)) * 1e-4))
        print(f'{points} path points, {int(toolpath.layer.max()) + 1} layers, '
              f'{len(rows)} trajectory samples')
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder)
            timed('gcode', lambda: write_gcode(toolpath, out / 'p.gcode'), out / 'p.gcode')
            timed('poses', lambda: write_poses(toolpath, out / 'p.csv', np.eye(4)), out / 'p.csv')
            timed('mcap', lambda: write_mcap(toolpath, out / 'bag', joints=joints), out / 'bag')
            timed('viewer', lambda: write_viewer(part, toolpath, out / 'v.html'), out / 'v.html')
            timed('csv', lambda: write_toolpath_csv(toolpath, out / 't.csv'), out / 't.csv')
            timed('preview', lambda: write_preview(toolpath, out / 'p.png'), out / 'p.png')


if __name__ == '__main__':
    main()
