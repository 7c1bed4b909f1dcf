# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Wall time of our planner against CuraEngine on the same STL files, alternating runs.

Usage: nice -n 10 .venv/bin/python bench/bench_vs_cura.py [--runs 3] [--only NAME ...]
Parts: a 100k-face 20 mm sphere, a generated 50 mm ribbed dome of ~75k faces and, where
../shared/meshes exists, the Staunton pawn (turned Z-up) and the star tree topper.  Each part is
written once as a Z-up binary STL; CuraEngine (bench/cura.py: 0.4 mm layers and lines, 100 %
infill) and ``plan_file`` (the library call the CLI and the planner node make, default config)
then take turns on it.  Our time is the planning call in a fresh process after its imports;
the one-off import time of the package is printed apart.  Prints per part both medians, the
ratio ours / Cura and the machine (CPU, cores, load).
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import math
import os
from pathlib import Path
import platform
import statistics
import subprocess
import tempfile
import time

from cura import slice_stl  # bench/cura.py, found because this script's folder is on the path
import numpy as np

from curved_deposition.geometry import parts

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'


def ribbed_dome(diameter: float = 50.0, cap_height: float = 10.0, base_height: float = 2.0,
                ribs: int = 12, rib_height: float = 1.0, rib_width: float = 3.0,
                edge_mm: float = 0.34):
    """Return a solid dome on a short cylinder with ``ribs`` radial ribs on its cap (~75k faces).

    The top is a spherical cap plus Gaussian ribs (``rib_height`` high, ``rib_width`` wide)
    along equally spaced meridians, faded in from the pole; triangulated in rings ``edge_mm``
    apart and closed with a flat base and a vertical wall.
    """
    radius = diameter / 2.0
    count = max(1, math.ceil(radius / edge_mm))
    rings, points, start = [np.array([0])], [np.zeros((1, 2))], 1
    for i in range(1, count + 1):
        r = radius * i / count
        n = max(parts.MIN_RING, math.ceil(2.0 * math.pi * r / edge_mm))
        theta = 2.0 * math.pi * np.arange(n) / n
        points.append(np.column_stack([r * np.cos(theta), r * np.sin(theta)]))
        rings.append(np.arange(start, start + n))
        start += n
    plane = np.vstack(points)
    faces = np.vstack([parts.stitch(a, b) for a, b in zip(rings[:-1], rings[1:])])
    r = np.linalg.norm(plane, axis=1)
    sphere_radius = (radius ** 2 + cap_height ** 2) / (2.0 * cap_height)
    cap = np.sqrt(np.maximum(sphere_radius ** 2 - r ** 2, 0.0)) - (sphere_radius - cap_height)
    phase = (np.arctan2(plane[:, 1], plane[:, 0]) * ribs / (2.0 * math.pi)) % 1.0
    arc = np.minimum(phase, 1.0 - phase) * 2.0 * math.pi * r / ribs
    rib = rib_height * np.exp(-(arc / (rib_width / 2.0)) ** 2) * np.clip(r / (0.3 * radius), 0, 1)
    return parts.height_field_prism(plane, faces, base_height + cap + rib, edge_mm)


def part_files(folder: Path, only, shared: Path = SHARED) -> dict:
    """Write the bench parts as Z-up STL files into ``folder``; return name -> path."""
    import trimesh
    meshes = {'sphere_100k': lambda: parts.subdivided_sphere(100000),
              'ribbed_dome_50': ribbed_dome}
    if shared.is_dir():
        def pawn():
            mesh = trimesh.load(shared / 'c_bench_0010k_staunton_pawn.stl', force='mesh')
            mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
            return mesh
        meshes['pawn'] = pawn
        meshes['star_tree_topper'] = lambda: trimesh.load(
            shared / 'a_star_tree_topper_20mm.stl', force='mesh')
    files = {}
    for name, make in meshes.items():
        if only and name not in only:
            continue
        mesh = make()
        mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
        files[name] = folder / f'{name}.stl'
        mesh.export(files[name])
    return files


def ours(path: str) -> dict:
    """Plan one file in this fresh worker; return import and planning seconds and figures."""
    start = time.perf_counter()
    from curved_deposition.config import PlannerConfig
    from curved_deposition.pipeline import plan_file
    imported = time.perf_counter()
    plan = plan_file(path, PlannerConfig.load())
    s = plan.summary
    return {'import_s': imported - start, 'plan_s': time.perf_counter() - imported,
            'faces': s['faces'], 'layers': s['layers'], 'points': s['path_points'],
            'volume_ratio': s['volume_ratio'], 'travel': s['travel_moves'],
            'stages': s['stage_seconds']}


def machine() -> str:
    """One line naming the machine: CPU model, cores, load, Python and CuraEngine versions."""
    model = next((line.split(':', 1)[1].strip() for line in Path('/proc/cpuinfo').read_text()
                  .splitlines() if line.startswith('model name')), platform.processor())
    engine = subprocess.run(['CuraEngine', 'help'], capture_output=True, text=True)
    version = next((line.split()[-1] for line in (engine.stdout + engine.stderr).splitlines()
                    if 'version' in line), '?')
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    return (f'machine: {model}, {os.cpu_count()} cores, load {load}; Python '
            f'{platform.python_version()}; CuraEngine {version}')


def main() -> None:
    """Alternate CuraEngine and our planner on each part; print medians and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--only', nargs='*', help='part names to run')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        files = part_files(Path(tmp), args.only)
        slice_stl(next(iter(files.values())), tmp)  # installs CuraEngine on first use
        print(machine(), flush=True)
        print(f"{'part':>18} {'faces':>7} {'cura_s':>7} {'ours_s':>7} {'ratio':>6} "
              f"{'import_s':>8} {'vol_ratio':>9} {'travel':>6}", flush=True)
        for name, path in files.items():
            cura_s, ours_s, figures = [], [], None
            for _ in range(args.runs):
                cura_s.append(slice_stl(path, tmp).wall_s)
                with ProcessPoolExecutor(max_workers=1) as pool:
                    figures = pool.submit(ours, str(path)).result()
                ours_s.append(figures['plan_s'])
            c, o = statistics.median(cura_s), statistics.median(ours_s)
            print(f"{name:>18} {figures['faces']:>7} {c:>7.2f} {o:>7.2f} {o / c:>6.1f} "
                  f"{figures['import_s']:>8.2f} {figures['volume_ratio']:>9.3f} "
                  f"{figures['travel']:>6}", flush=True)
            print(f'{"":>18} runs cura {[round(x, 2) for x in cura_s]} ours '
                  f'{[round(x, 2) for x in ours_s]} stages {figures["stages"]}', flush=True)


if __name__ == '__main__':
    main()
