# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Table I of the paper: flattening method x Eq. 2 distortion x seconds x peak memory.

Surfaces: a spherical cap (r = 25 mm, 41 degrees) and a wavy patch (40 x 40 mm, 3 mm waves) at ~5k
and ~20k vertices, plus the open surfaces of ../shared/meshes when that folder exists. Besides
Eq. 2 (total, mean and p95 per face) it reports what the fill needs: pairs of points 0.4 mm
apart in the flat map, mapped back through their triangles; p1/p50/p99 of their 3D distance,
and the share of flat points whose mapping back is ambiguous because the flat map overlaps
itself (``ambig``). ``flip`` counts faces whose flat signed area is not positive; ``1:1`` is
flatten.is_injective (no flips and a boundary that does not cross itself).

Each method runs in its own process (a fresh peak RSS, a time cap). Full Isomap is skipped
above FULL_ISOMAP_MAX vertices with a note; SMACOF there uses the sparse stress.

Run: .venv/bin/python bench/bench_flatten.py [--quick]
"""

import argparse
import logging
import multiprocessing
from pathlib import Path
import time
from typing import Dict, Iterator, Optional, Tuple

import numpy as np
import trimesh

from curved_deposition.errors import PlanError
from curved_deposition.geometry.flatten import (
    check_disk, flatten, is_injective, perimeter_distortion, signed_areas)
from curved_deposition.geometry.mapping import FlatMap

METHODS = ('isomap', 'landmark_isomap', 'smacof', 'arap', 'lscm')
FULL_ISOMAP_MAX = 6000   # all-pairs here: 6000^2 x 8 B = 0.29 GB per matrix
TIME_CAP_S = 600.0       # per method and surface
SPACING_MM = 0.4         # flat pair distance (nozzle width)
SPACING_PAIRS = 20000
SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'
SHARED_OPEN = ('b_spherical_cap_open_DERIVED.stl', 'b_nonplanar_part_on_custom_base.obj',
               'b_vase_simple_open.stl', 'b_costa_minimal_surface_open.obj')


def spherical_cap(subdivisions: int, radius: float = 25.0,
                  half_angle_deg: float = 41.0) -> Tuple[np.ndarray, np.ndarray]:
    """Icosphere faces within half_angle of +z: vertices (n, 3) mm, faces (m, 3)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    z_min = radius * np.cos(np.radians(half_angle_deg))
    keep = (sphere.vertices[sphere.faces][:, :, 2] > z_min).all(axis=1)
    part = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    part.remove_unreferenced_vertices()
    return np.asarray(part.vertices), np.asarray(part.faces)


def wavy_patch(n: int, size: float = 40.0, amplitude: float = 3.0,
               wavelength: float = 20.0) -> Tuple[np.ndarray, np.ndarray]:
    """Egg-crate height field z = A sin(2 pi x / L) cos(2 pi y / L) on an n x n grid, mm."""
    x, y = np.meshgrid(np.linspace(0.0, size, n), np.linspace(0.0, size, n), indexing='ij')
    z = amplitude * np.sin(2 * np.pi * x / wavelength) * np.cos(2 * np.pi * y / wavelength)
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])
    return np.stack([x, y, z], axis=-1).reshape(-1, 3), faces


def surfaces(quick: bool) -> Iterator[Tuple[str, np.ndarray, np.ndarray]]:
    """Yield (name, vertices (n, 3) mm, faces (m, 3)) of the benchmark surfaces."""
    yield 'cap 5k', *spherical_cap(6)
    yield 'wavy 5k', *wavy_patch(71)
    if not quick:
        yield 'cap 20k', *spherical_cap(7)
        yield 'wavy 20k', *wavy_patch(141)
    if not SHARED.is_dir():
        print(f'note: {SHARED} absent, shared open surfaces skipped')
        return
    for name in SHARED_OPEN:
        mesh = trimesh.load(SHARED / name, force='mesh')
        yield name, np.asarray(mesh.vertices), np.asarray(mesh.faces)


def flat_pair_spacing(vertices: np.ndarray, faces: np.ndarray,
                      uv: np.ndarray, seed: int = 0) -> Tuple[np.ndarray, float]:
    """
    3D distance (mm) of random point pairs SPACING_MM apart in the flat map, both inside it.

    Points are drawn by flat area; each is carried to 3D through the triangle that FlatMap
    (Eq. 3) finds for it. Returns ((p1, p50, p99) mm, the fraction of drawn points that FlatMap
    puts elsewhere in 3D than the triangle they were drawn in: where the flat map overlaps
    itself, mapping back is ambiguous).
    """
    rng = np.random.default_rng(seed)
    area = np.abs(signed_areas(uv, faces))
    face = rng.choice(len(faces), SPACING_PAIRS, p=area / area.sum())
    bary = rng.dirichlet(np.ones(3), SPACING_PAIRS)
    start = np.einsum('pi,pij->pj', bary, uv[faces[face]])
    angle = rng.uniform(0.0, 2 * np.pi, SPACING_PAIRS)
    end = start + SPACING_MM * np.column_stack([np.cos(angle), np.sin(angle)])
    normals = trimesh.Trimesh(vertices, faces, process=False).vertex_normals
    layer = FlatMap(uv=uv, vertices=vertices, faces=faces, normals=normals)
    end_face, end_bary = layer.locate(end)
    inside = np.linalg.norm(np.einsum('pi,pij->pj', end_bary, uv[faces[end_face]]) - end,
                            axis=1) < 1e-9
    a = layer.to_3d(start)[0]
    b = layer.to_3d(end[inside])[0]
    drawn = np.einsum('pi,pij->pj', bary, vertices[faces[face]])
    ambiguous = float((np.linalg.norm(a - drawn, axis=1) > 1e-6).mean())
    return np.percentile(np.linalg.norm(a[inside] - b, axis=1), [1, 50, 99]), ambiguous


def memory_mb(key: str) -> float:
    """Read a /proc/self/status memory figure (VmRSS, VmHWM) in MB."""
    with open('/proc/self/status', encoding='ascii') as status:
        line = next(line for line in status if line.startswith(key + ':'))
    return int(line.split()[1]) / 1024.0


def measure(vertices: np.ndarray, faces: np.ndarray, method: str, landmarks: int,
            max_vertices: int) -> Dict[str, object]:
    """Flatten once and measure time and peak RSS above the resting RSS (Linux VmHWM reset)."""
    with open('/proc/self/clear_refs', 'w', encoding='ascii') as refs:
        refs.write('5')  # reset the peak resident set size to the current one
    base = memory_mb('VmRSS')
    start = time.perf_counter()
    uv = flatten(vertices, faces, method, landmarks=landmarks, isomap_max_vertices=max_vertices)
    seconds = time.perf_counter() - start
    peak_mb = memory_mb('VmHWM') - base
    total, per_face = perimeter_distortion(vertices, faces, uv)
    spacing, ambiguous = flat_pair_spacing(vertices, faces, uv)
    return {'total': total, 'mean': per_face.mean(), 'p95': np.percentile(per_face, 95),
            'flipped': int((signed_areas(uv, faces) <= 0).sum()), 'seconds': seconds,
            'peak_mb': peak_mb, 'spacing': spacing, 'ambiguous': ambiguous,
            'injective': is_injective(uv, faces)}


def _child(conn, *args) -> None:
    logging.disable(logging.WARNING)  # overlap warnings: the table's 1:1 column says it
    try:
        conn.send(measure(*args))
    except PlanError as exc:
        conn.send({'error': str(exc)})


def run_capped(vertices: np.ndarray, faces: np.ndarray, method: str,
               landmarks: int) -> Optional[Dict[str, object]]:
    """Run measure() in a spawned process; None if it exceeds TIME_CAP_S."""
    context = multiprocessing.get_context('spawn')
    parent, child = context.Pipe(duplex=False)
    process = context.Process(target=_child, args=(child, vertices, faces, method, landmarks,
                                                   FULL_ISOMAP_MAX))
    process.start()
    child.close()  # so a child that dies shows up as end of file, not as a wait for the cap
    try:
        result = parent.recv() if parent.poll(TIME_CAP_S) else None
    except EOFError:
        process.join()
        return {'error': f'the process died (exit code {process.exitcode})'}
    if result is None:
        process.kill()
    process.join()
    return result


HEADER = (f'{"surface":34s} {"verts":>6s} {"method":17s} {"Eq2 total":>10s} {"mean":>7s} '
          f'{"p95":>7s} {"flip":>5s} {"s":>7s} {"peak MB":>8s} {"1:1":>3s} {"ambig":>6s}  '
          '3D dist of 0.4 mm flat pairs p1 / p50 / p99')


def row(name: str, n: int, method: str, result: Dict[str, object]) -> str:
    """Format one Table I row."""
    p1, p50, p99 = result['spacing']
    return (f'{name:34s} {n:6d} {method:17s} {result["total"]:10.2f} {result["mean"]:7.4f} '
            f'{result["p95"]:7.4f} {result["flipped"]:5d} {result["seconds"]:7.2f} '
            f'{result["peak_mb"]:8.0f} {"yes" if result["injective"] else "no":>3s} '
            f'{result["ambiguous"]:6.1%}  '
            f'{p1:.3f} / {p50:.3f} / {p99:.3f}')


def bench_surface(name: str, vertices: np.ndarray, faces: np.ndarray, landmarks: int) -> None:
    """Print the Table I rows of one surface (or why it cannot be flattened)."""
    try:
        check_disk(vertices, faces)
    except PlanError as exc:
        print(f'{name:34s} {len(vertices):6d} not flattened: {exc}')
        return
    for method in METHODS:
        label = method
        if method == 'isomap' and len(vertices) > FULL_ISOMAP_MAX:
            print(f'{name:34s} {len(vertices):6d} isomap            skipped: {len(vertices)} '
                  f'vertices > {FULL_ISOMAP_MAX} (all-pairs {len(vertices) ** 2 * 8 / 1e9:.1f} '
                  'GB); flatten() uses landmark_isomap here')
            continue
        if method == 'smacof' and len(vertices) > FULL_ISOMAP_MAX:
            label = 'smacof (sparse)'
        result = run_capped(vertices, faces, method, landmarks)
        if result is None:
            print(f'{name:34s} {len(vertices):6d} {label:17s} over the {TIME_CAP_S:.0f} s cap')
        elif 'error' in result:
            print(f'{name:34s} {len(vertices):6d} {label:17s} error: {result["error"]}')
        else:
            print(row(name, len(vertices), label, result), flush=True)


def main() -> None:
    """Print Table I for every benchmark surface."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='only the ~5k-vertex surfaces')
    parser.add_argument('--landmarks', type=int, default=200)
    args = parser.parse_args()
    print(HEADER)
    for name, vertices, faces in surfaces(args.quick):
        bench_surface(name, vertices, faces, args.landmarks)


if __name__ == '__main__':
    main()
