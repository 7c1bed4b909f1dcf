# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Top-surface error of our plans against CuraEngine's planar slice, one bead model for both.

Usage: nice -n 10 .venv/bin/python bench/bench_surface.py [--only NAME ...] [--samples 4000]
Each part is written as a Z-up binary STL, planned with the default config (``plan_file``) and
sliced by CuraEngine at the same layer height and line width (bench/cura.py); the beads of both
(our path points as bead centres; CuraEngine's nozzle Z minus half a layer, axis vertical) go
through ``geometry.surface_error.top_surface_error`` on the same sample points of the part's
followable upward faces.  Prints per part both means and p95s (all faces, and sloped faces
only), the ratios ours / CuraEngine, and the plan's volume ratio, travel and layers.  The
acceptance of "curved where it shows" is mean <= 0.25 x and p95 <= 0.5 x CuraEngine's.
"""

import argparse
import math
from pathlib import Path
import tempfile
from typing import Callable, Dict

from cura import gcode_beads, slice_stl  # bench/cura.py, on the path as this script's folder
import numpy as np
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.surface_error import (layer_bead_sizes, toolpath_beads,
                                                      top_surface_error)
from curved_deposition.pipeline import plan_file

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / 'shared' / 'meshes'


def height_field_block(width: float, top: Callable[[np.ndarray, np.ndarray], np.ndarray],
                       edge_mm: float = 0.5) -> trimesh.Trimesh:
    """Return a width x width block whose top is the height field top(x, y), mm."""
    plane, faces = parts.grid_triangulation(width, width, edge_mm)
    return parts.height_field_prism(plane, faces, top(plane[:, 0], plane[:, 1]), edge_mm)


def wavy_block() -> trimesh.Trimesh:
    """Return the 30 mm block with a cos·cos top: peaks, valleys and saddles, slopes up to 17°."""
    wave = 2.0 * math.pi / 20.0
    return height_field_block(30.0, lambda x, y: 6.0 + np.cos(wave * x) * np.cos(wave * y))


def saddle_block() -> trimesh.Trimesh:
    """Return a 24 mm block with a saddle top (x² - y²)."""
    return height_field_block(24.0, lambda x, y: 5.0 + (x ** 2 - y ** 2) / 60.0)


def random_top(seed: int = 7) -> trimesh.Trimesh:
    """Return a 24 mm block with a random smooth top: a few seeded Gaussian bumps and dips."""
    rng = np.random.default_rng(seed)
    centres, heights = rng.uniform(-10, 10, (5, 2)), rng.uniform(-1.5, 1.5, 5)

    def top(x, y):
        bumps = [h * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / 30.0)
                 for c, h in zip(centres, heights)]
        return 5.0 + np.sum(bumps, axis=0)
    return height_field_block(24.0, top)


def blade() -> trimesh.Trimesh:
    """Return a 60 mm airfoil blade lying flat: 18 mm chord, NACA 0024 half-thickness on top."""
    def top(x, y):
        c = np.clip((y + 9.0) / 18.0, 0.0, 1.0)
        half = 5.0 * 0.24 * (0.2969 * np.sqrt(c) - 0.126 * c - 0.3516 * c ** 2
                             + 0.2843 * c ** 3 - 0.1036 * c ** 4)
        return 0.8 + 18.0 * half
    plane, faces = parts.grid_triangulation(60.0, 18.0, 0.5)
    return parts.height_field_prism(plane, faces, top(plane[:, 0], plane[:, 1]), 0.5)


def stepped_disc() -> trimesh.Trimesh:
    """Return a 20 mm disc with a 1.3 mm step to a 10 mm domed top."""
    dome = np.column_stack([5.0 * np.cos(np.linspace(0, math.pi / 2, 24)),
                            3.0 + 1.5 * np.sin(np.linspace(0, math.pi / 2, 24))])
    segments = [parts.line((0.0, 0.0), (10.0, 0.0)), parts.line((10.0, 0.0), (10.0, 1.3)),
                parts.line((10.0, 1.3), (5.0, 1.3)), parts.line((5.0, 1.3), (5.0, 3.0)), dome]
    return parts.revolve(segments, 0.4)


def shared(name: str) -> Callable[[], trimesh.Trimesh]:
    """Return a loader of a mesh of ../shared/meshes, as filed (Z up)."""
    return lambda: trimesh.load(SHARED / name, force='mesh')


PARTS: Dict[str, Callable[[], trimesh.Trimesh]] = {
    'domed star (bundled)': lambda: trimesh.load(ROOT / 'samples' / 'domed_star.stl'),
    'wavy block 30 mm': wavy_block,
    'saddle block 24 mm': saddle_block,
    'random smooth top 24 mm': random_top,
    'queen-like 26 mm': lambda: parts.queen(diameter=26.0, height=31.0, edge_mm=0.5),
    'stepped disc 20 mm': stepped_disc,
    'airfoil blade 60 mm, flat': blade,
    'icosahedron 14 mm': lambda: parts.icosahedron(size=14.0, edge_mm=0.5),
}
SHARED_PARTS = {'pawn (shared, Z up)': 'c_bench_0010k_staunton_pawn.stl',
                'star tree topper (shared)': 'a_star_tree_topper_20mm.stl'}


def measure(mesh: trimesh.Trimesh, folder: Path, samples: int) -> dict:
    """Plan and slice one part; return our and CuraEngine's errors and the plan's figures."""
    stl = folder / 'part.stl'
    mesh.export(stl)
    config = PlannerConfig.load()
    plan = plan_file(stl, config)
    heights, widths = layer_bead_sizes(plan.toolpath, plan.layers, config.path_spacing_mm,
                                       config.layer_height_mm)
    ours = top_surface_error(plan.part, toolpath_beads(plan.toolpath, heights, widths),
                             config.max_tilt_deg, samples)
    cura = slice_stl(stl, folder, config.layer_height_mm, config.path_spacing_mm)
    theirs = top_surface_error(plan.part, gcode_beads(cura.gcode, plan.part,
                                                      config.layer_height_mm,
                                                      config.path_spacing_mm),
                               config.max_tilt_deg, samples)
    summary = plan.summary
    return {'ours': ours, 'cura': theirs, 'volume': summary['volume_ratio'],
            'travel': summary['travel_moves'], 'sub_volumes': len(summary.get('sub_volumes', [])),
            'curved': summary['curved_layers'], 'flat': summary['flat_layers']}


def row(name: str, figures: dict) -> str:
    """Return one table row: means and p95 (all, sloped), ratios, and the plan's figures."""
    ours, cura = figures['ours'], figures['cura']
    if not ours.get('points'):
        return f'| {name} | no followable upward face |'
    cells = [name]
    for key in ('mean', 'p95'):
        cells.append(f'{ours[key]:.3f} / {cura[key]:.3f} = {ours[key] / cura[key]:.2f}')
    sloped_o, sloped_c = ours['sloped'], cura['sloped']
    cells.append(f"{sloped_o['mean']:.3f} / {sloped_c['mean']:.3f}" if sloped_o.get('points')
                 else '-')
    cells.append(f"{ours['under_share']:.2f} / {cura['under_share']:.2f}")
    cells += [f"{figures['volume']:.3f}", str(figures['travel']), str(figures['sub_volumes']),
              f"{figures['curved']} / {figures['flat']}"]
    return '| ' + ' | '.join(cells) + ' |'


def main() -> None:
    """Measure every part (or the named ones) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--only', nargs='*', default=None, help='parts whose name contains one')
    parser.add_argument('--samples', type=int, default=4000)
    args = parser.parse_args()
    chosen = dict(PARTS)
    if SHARED.is_dir():
        chosen.update({name: shared(file) for name, file in SHARED_PARTS.items()})
    if args.only:
        chosen = {n: f for n, f in chosen.items() if any(o in n for o in args.only)}
    print('| part | mean ours / Cura = ratio | p95 ours / Cura = ratio | sloped mean ours / '
          'Cura | under share ours / Cura | volume | travel | sub-volumes | curved / flat |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for name, make in chosen.items():
        with tempfile.TemporaryDirectory() as tmp:
            print(row(name, measure(make(), Path(tmp), args.samples)), flush=True)


if __name__ == '__main__':
    main()
