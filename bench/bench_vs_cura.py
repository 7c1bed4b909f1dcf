# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Wall time of our planner against CuraEngine on the same STL files, timed two ways, alternating.

Usage: nice -n 10 .venv/bin/python bench/bench_vs_cura.py [--runs 3] [--only NAME ...]
       [--meshes DIR]
Parts: a 100k-face 20 mm sphere, a generated 50 mm ribbed dome of ~75k faces and, where the
shared meshes exist (``--meshes``, default ../shared/meshes), the Staunton pawn (turned Z-up)
and the star tree topper.  Each part is written once as a Z-up binary STL; then, in turn:
the whole ``CuraEngine slice`` process (bench/cura.py: 0.4 mm layers and lines, 100 % infill),
the ``plan_file`` call (the library call the CLI and the planner node make, default config) in
a fresh process after its imports, and the whole ``curved-deposition plan`` process as a user
runs it (imports, planning, the plan folder with preview.png and viewer.html).  Prints per part
the medians, the ratio of each of ours to Cura's, a fresh interpreter's import of the command
line (``import_s``; part of ``cmd_s``), the command's
output writers' seconds (its summary.json ``output_seconds``) and the machine (CPU, cores, load).
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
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
    """Plan one file in this fresh worker; return the planning call's seconds and figures."""
    from curved_deposition.config import PlannerConfig
    from curved_deposition.pipeline import plan_file
    start = time.perf_counter()
    plan = plan_file(path, PlannerConfig.load())
    s = plan.summary
    return {'plan_s': time.perf_counter() - start,
            'faces': s['faces'], 'layers': s['layers'], 'points': s['path_points'],
            'volume_ratio': s['volume_ratio'], 'travel': s['travel_moves'],
            'stages': s['stage_seconds']}


def command(path: Path, out: Path) -> dict:
    """Run ``curved-deposition plan`` as a user does; return its wall seconds and output times."""
    script = Path(sys.executable).with_name('curved-deposition')
    run = [str(script)] if script.is_file() else [sys.executable, '-m', 'curved_deposition.cli']
    start = time.perf_counter()
    subprocess.run(run + ['plan', str(path), '--out', str(out)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    summary = json.loads((out / 'summary.json').read_text(encoding='utf-8'))
    return {'command_s': wall, 'outputs': summary.get('output_seconds', {})}


def cold_import() -> float:
    """Return the seconds a fresh interpreter takes to start and import the command line."""
    start = time.perf_counter()
    subprocess.run([sys.executable, '-c', 'import curved_deposition.cli'], check=True)
    return time.perf_counter() - start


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
    """Alternate CuraEngine, plan_file and the command on each part; print medians and ratios."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--only', nargs='*', help='part names to run')
    parser.add_argument('--meshes', type=Path, default=SHARED, help='the shared meshes folder')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        files = part_files(Path(tmp), args.only, args.meshes)
        slice_stl(next(iter(files.values())), tmp)  # installs CuraEngine on first use
        print(machine(), flush=True)
        print(f"{'part':>18} {'faces':>7} {'cura_s':>7} {'plan_s':>7} {'ratio':>6} "
              f"{'cmd_s':>7} {'ratio':>6} {'import_s':>8} {'out_s':>6} {'vol_ratio':>9} "
              f"{'travel':>6}", flush=True)
        for name, path in files.items():
            runs = {'cura': [], 'plan': [], 'command': [], 'import': []}
            figures, outputs = None, {}
            for _ in range(args.runs):
                runs['cura'].append(slice_stl(path, tmp).wall_s)
                with ProcessPoolExecutor(max_workers=1) as pool:
                    figures = pool.submit(ours, str(path)).result()
                runs['plan'].append(figures['plan_s'])
                timed = command(path, Path(tmp) / f'{name}_plan')
                runs['command'].append(timed['command_s'])
                runs['import'].append(cold_import())
                outputs = timed['outputs']
            c, o, w, i = (statistics.median(v) for v in runs.values())
            print(f"{name:>18} {figures['faces']:>7} {c:>7.2f} {o:>7.2f} {o / c:>6.1f} "
                  f'{w:>7.2f} {w / c:>6.1f} {i:>8.2f} {sum(outputs.values()):>6.2f} '
                  f"{figures['volume_ratio']:>9.3f} {figures['travel']:>6}", flush=True)
            print(f'{"":>18} runs {({k: [round(x, 2) for x in v] for k, v in runs.items()})}'
                  f' stages {figures["stages"]} outputs {outputs}', flush=True)
        print(machine(), flush=True)


if __name__ == '__main__':
    main()
