# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Time and size of the outputs people take to their machines; the 5-axis G-code's print time.

Writers: the path is a spiral over stacked spherical caps (r = 25 mm, 0.4 mm apart, nozzle axis
= cap normal, tilt <= 40 deg), the part a 20k-face sphere; G-code, pose list, MCAP bag (path,
markers and a 6-joint trajectory sampled every 10 path points), the HTML viewer and the plan
folder's toolpath.csv and preview.png are written to a temporary folder, for 10k and 100k path
points.

G-code time (``--gcode``): generated parts in four families (small polyhedra and domed stars
with a 20-30 deg top, 5-15 mm; medium smooth domes 30-60 mm; mostly flat turned parts 10-40 mm;
random sizes from ``--seed``) and the bundled star are planned at the default settings and
written as G-code for the default machine (config/gcode.yaml). Per part: the layer normals'
largest tilt, the bead at the print speed, the G-code's time (the sum of its inverse-time
feeds), CuraEngine 4.13's estimate for the same STL at the same print speed (bench/cura.py),
the largest C rate the path would ask at the print speed and at the written feeds against the
limit, the moves the rotary limits slowed, the moves over 5 deg of C, and the file read back
through the kinematic (nozzle position error, largest angle past the cone), and E against the
bead volume.

Run: .venv/bin/python bench/bench_outputs.py [--gcode [--count N] [--seed S] [--no-cura]]
"""

import argparse
import math
from pathlib import Path
import tempfile
import time

import numpy as np
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.gcode import (
    bead_area_mm2, forward_kinematics, MachineConfig, read_gcode, write_gcode)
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


def star(rng: np.random.Generator) -> trimesh.Trimesh:
    """Return a domed star 5-15 mm long, its top tilted 20-30 deg at the tips, >= 2 mm thick."""
    length = rng.uniform(5.0, 15.0)
    width = 0.77 * length
    sx, sy = width / (2.0 * math.cos(math.pi / 10.0)), length / (1.0 + math.cos(math.pi / 5.0))
    drop = math.tan(math.radians(rng.uniform(20.0, 30.0))) * min(sx, sy) / 2.0
    height = max(2.0, drop + 0.5)
    return parts.domed_star(width=width, length=length, height=height,
                            edge_height=height - drop)


FAMILIES = {
    'polyhedron': lambda rng: parts.icosahedron(size=rng.uniform(5.0, 15.0), edge_mm=0.3),
    'star': star,
    'smooth_top': lambda rng: parts.flat_top_dome(
        diameter=(d := rng.uniform(30.0, 60.0)), wall_height=3.0,
        cap_height=d * rng.uniform(0.1, 0.2)),
    'turned': lambda rng: parts.flat_top_dome(
        diameter=(d := rng.uniform(10.0, 40.0)), wall_height=2.0,
        cap_height=d * rng.uniform(0.02, 0.05), edge_mm=0.4),
}
SAMPLE = Path(__file__).resolve().parents[1] / 'samples' / 'domed_star.stl'


def gcode_row(name: str, mesh: trimesh.Trimesh, folder: Path, cura: bool) -> str:
    """Plan one part, write and read back its G-code, slice it with CuraEngine; one table row."""
    from curved_deposition.pipeline import plan_mesh
    planner, machine = PlannerConfig.load(), MachineConfig.load()
    toolpath = plan_mesh(mesh, planner).toolpath
    stats = write_gcode(toolpath, folder / f'{name}.gcode', machine, planner)
    moves = read_gcode(folder / f'{name}.gcode')
    points, axes = forward_kinematics(moves.xyzac, machine)
    cone = np.degrees(np.arccos(np.clip((axes * toolpath.layer_normals).sum(axis=1), -1, 1)))
    turn = np.abs(np.diff(moves.xyzac[:, 4]))
    asked = turn / np.maximum(toolpath.steps / machine.print_speed_mm_s, 1e-6)
    written = turn / np.maximum(moves.seconds[1:], 1e-6)
    tilt = np.degrees(np.arccos(np.clip(toolpath.layer_normals[:, 2], -1.0, 1.0))).max()
    volume = toolpath.length_mm * bead_area_mm2(machine, planner)
    e_error = moves.e.sum() * machine.filament_area_mm2 / volume - 1.0
    cura_s = float('nan')
    if cura:
        from cura import slice_stl      # bench/cura.py: installs CuraEngine when missing
        mesh.export(folder / f'{name}.stl')
        cura_s = slice_stl(folder / f'{name}.stl', folder / 'cura', planner.layer_height_mm,
                           planner.spacing_mm, machine.print_speed_mm_s).print_s
    return (f'{name:<16} {max(mesh.extents):6.1f} {tilt:5.1f} {stats.base_time_s:8.1f} '
            f'{stats.time_s:8.1f} {cura_s:8.1f} {stats.time_s / cura_s:6.2f} '
            f'{asked.max():8.0f} {written.max():6.1f}/{machine.max_rotary_speed_deg_s:<4.0f} '
            f'{stats.rotary_limited_moves:6d} {int((turn > 5.0).sum()):5d} '
            f'{np.abs(points - toolpath.points).max():8.5f} '
            f'{cone.max() - planner.axis_tolerance_deg:+7.3f} {e_error:+9.1e}')


def gcode_table(count: int, seed: int, cura: bool) -> None:
    """Print the G-code time table: the bundled star, then ``count`` parts per family."""
    rng = np.random.default_rng(seed)
    machine = MachineConfig.load()
    print(f'G-code time at {machine.print_speed_mm_s} mm/s, rotary limits '
          f'{machine.max_rotary_speed_deg_s} deg/s, {machine.max_rotary_accel_deg_s2} deg/s^2 '
          f'(seed {seed})')
    print(f'{"part":<16} {"size":>6} {"tilt":>5} {"bead_s":>8} {"gcode_s":>8} {"cura_s":>8} '
          f'{"ratio":>6} {"C@print":>8} {"C@feed/lim":>11} {"slowed":>6} {"C>5":>5} {"pos_mm":>8} '
          f'{"cone+":>7} {"E_rel":>9}')
    jobs = [('domed_star.stl', lambda: trimesh.load(SAMPLE, force='mesh'))]
    for family, make in FAMILIES.items():
        jobs += [(f'{family}_{k}', lambda make=make: make(rng)) for k in range(count)]
    with tempfile.TemporaryDirectory() as folder:
        for name, make in jobs:
            print(gcode_row(name, make(), Path(folder), cura), flush=True)


def writers_table() -> None:
    """Print the writers' time and size for 10k and 100k points."""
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


def main() -> None:
    """Print the writers' table, or with --gcode the G-code time table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--gcode', action='store_true', help='G-code time against CuraEngine')
    parser.add_argument('--count', type=int, default=1, help='parts per family')
    parser.add_argument('--seed', type=int, default=0, help='random sizes')
    parser.add_argument('--no-cura', action='store_true', help='skip CuraEngine')
    args = parser.parse_args()
    if args.gcode:
        gcode_table(args.count, args.seed, not args.no_cura)
    else:
        writers_table()


if __name__ == '__main__':
    main()
