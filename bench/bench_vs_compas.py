# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Shell mode against compas_slicer 0.7.0's curved (interpolation) slicing on the same open meshes.

Usage: .venv/bin/python bench/bench_vs_compas.py [--compas-python PY] [--only NAME ...]

compas_slicer needs old pins, so it lives in its own throwaway venv, never the project's
(../shared/FINDINGS.md), e.g.::

    python3.11 -m venv /tmp/compas-venv
    /tmp/compas-venv/bin/pip install 'compas<2' 'numpy<=1.23.2' 'libigl<2.5' rdp==0.8 pyclipper
    /tmp/compas-venv/bin/pip install 'progressbar2>=3.53,<4.4' 'networkx>=2.5,<3.2' attrs
    /tmp/compas-venv/bin/pip install --no-deps compas_slicer==0.7.0

Both sides get the same mesh, layer height and min/max layer heights (0.5x / 1.5x), and the
same low and high boundaries (ours: the start rim and the top found by shell mode, else the
highest rim, since compas_slicer needs one).  Timed (ours best of three, compas_slicer once):
ours load + plan (one continuous path with nozzle axes); compas_slicer mesh build + boundary
attributes + preprocessing + slicing + print points (with their up vectors and layer heights)
in a fresh process of its venv.  Prints both times and the ratio.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import tempfile
import time

import numpy as np

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.mesh import boundary_loops, load_part, validate_mesh
from curved_deposition.geometry.shell import boundary_sets
from curved_deposition.pipeline import plan_mesh

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'
MESHES = {  # name: (file in ../shared/meshes or a generated part, layer height mm)
    'vase_simple_open': ('b_vase_simple_open.stl', 2.0),
    'costa_minimal_surface_open': ('b_costa_minimal_surface_open.obj', 4.0),
    'nonplanar_part_on_custom_base': ('b_nonplanar_part_on_custom_base.obj', 1.0),
    'wavy_vase_generated': ('wavy_vase', 0.4),
}
COMPAS_TIMEOUT_S = 900
OUR_RUNS = 3  # our plan is timed best of three (the machine is shared); compas_slicer once
CHILD = """
import json, sys, tempfile, time
job = json.load(open(sys.argv[1]))
start = time.perf_counter()
from compas.datastructures import Mesh
from compas_slicer.pre_processing import (InterpolationSlicingPreprocessor,
                                          create_mesh_boundary_attributes)
from compas_slicer.print_organization import InterpolationPrintOrganizer
from compas_slicer.slicers import InterpolationSlicer
mesh = Mesh.from_vertices_and_faces(job['vertices'], job['faces'])
create_mesh_boundary_attributes(mesh, job['low'], job['high'])
params = {'avg_layer_height': job['layer'], 'min_layer_height': job['min'],
          'max_layer_height': job['max']}
folder = tempfile.mkdtemp()
preprocessor = InterpolationSlicingPreprocessor(mesh, params, folder)
preprocessor.create_compound_targets()
slicer = InterpolationSlicer(mesh, preprocessor, params)
slicer.slice_model()
organizer = InterpolationPrintOrganizer(slicer, params, folder)
organizer.create_printpoints()
points = sum(len(path) for layer in organizer.printpoints_dict.values()
             for path in layer.values())
print(json.dumps({'seconds': time.perf_counter() - start, 'points': points}))
"""


def load(name: str, config: PlannerConfig):
    """Return the validated open mesh of a shared file or a generated part."""
    if name in parts.OPEN_PARTS:
        return validate_mesh(parts.OPEN_PARTS[name](), config, name)[0]
    return load_part(SHARED / name, config).mesh


def ours(name: str, config: PlannerConfig) -> dict:
    """Time our load + shell plan (best of OUR_RUNS); return seconds, points, turns, travel."""
    seconds = []
    for _ in range(OUR_RUNS):
        start = time.perf_counter()
        plan = plan_mesh(load(name, config), config)
        seconds.append(time.perf_counter() - start)
    return {'seconds': min(seconds), 'points': plan.summary['path_points'],
            'turns': plan.summary['turns'], 'travel': plan.summary['travel_moves']}


def theirs(name: str, config: PlannerConfig, python: str) -> dict:
    """Time compas_slicer on the same mesh and boundaries in its own venv (a child process)."""
    mesh = load(name, config)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    low, high, _, _ = boundary_sets(vertices, faces, config.start_boundary)
    if not len(high):  # compas_slicer needs a high boundary: the highest rim
        high = max(boundary_loops(faces), key=lambda loop: float(vertices[loop, 2].mean()))
    job = {'vertices': vertices.tolist(), 'faces': faces.tolist(), 'low': low.tolist(),
           'high': high.tolist(), 'layer': config.layer_height_mm,
           'min': config.min_layer_height_mm, 'max': config.max_layer_height_mm}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'job.json'
        path.write_text(json.dumps(job))
        try:
            done = subprocess.run([python, '-c', CHILD, str(path)], capture_output=True,
                                  text=True, timeout=COMPAS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            return {'error': f'over {COMPAS_TIMEOUT_S} s'}
    if done.returncode != 0:
        return {'error': (done.stderr.strip().splitlines() or ['failed'])[-1]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    """Print one row per mesh: faces, layer height, both times and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--compas-python', default=os.environ.get(
        'COMPAS_PYTHON', '/tmp/compas-venv/bin/python'), help='python of the compas_slicer venv')
    parser.add_argument('--only', nargs='*', help='names to run')
    args = parser.parse_args()
    have_compas = Path(args.compas_python).is_file()
    if not have_compas:
        print(f'no compas_slicer venv at {args.compas_python} (see the docstring to make one): '
              'our times only')
    print('| mesh | faces | layer mm | ours s | points | turns | travel | compas_slicer s | '
          'points | ours faster |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for label, (name, height) in MESHES.items():
        if args.only and label not in args.only:
            continue
        if name not in parts.OPEN_PARTS and not (SHARED / name).is_file():
            print(f'| {label} | missing: {SHARED / name} |')
            continue
        config = PlannerConfig.load(mode='shell', layer_height_mm=height,
                                    min_layer_height_mm=0.5 * height,
                                    max_layer_height_mm=1.5 * height)
        faces = len(load(name, config).faces)
        mine = ours(name, config)
        other = theirs(name, config, args.compas_python) if have_compas else {'error': '-'}
        if 'error' in other:
            them, ratio = f"{other['error']} | -", '-'
        else:
            them = f"{other['seconds']:.1f} | {other['points']}"
            ratio = f"{other['seconds'] / mine['seconds']:.0f} x"
        print(f"| {label} | {faces} | {height:g} | {mine['seconds']:.2f} | {mine['points']} | "
              f"{mine['turns']} | {mine['travel']} | {them} | {ratio} |", flush=True)


if __name__ == '__main__':
    main()
