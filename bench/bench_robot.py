# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Robot stage speed: IK poses per second and timing (TOPP-RA + jerk pass) time, 10k and 100k points.

The path is a continuous spiral over stacked spherical caps (r = 100 mm + 0.4 mm per layer,
nozzle axes = surface normals tilted up to 30 deg, points 0.4 mm apart, each layer turned
to start next to where the last one ended), cut to the wanted number of points. For each
robot it reports:

- IK alone: ``Solver.solve_path`` as planned (strided anchors + one batch) and, on the 10k path,
  point by point (stride 1) for comparison; poses/s = points / wall seconds;
- the whole ``plan_joints``: IK, then knots + timing + verification (``timing_seconds``) of
  which TOPP-RA, the jerk pass, its repairs and sampling alone (``parameterisation_seconds``),
  the motion duration, samples, the bead rate against the print speed and the largest path
  deviation.

Run: .venv/bin/python bench/bench_robot.py [--quick]   (--quick: the 10k path only)
"""

import argparse
from dataclasses import replace
import time

import numpy as np

from curved_deposition.geometry.frames import part_axes_in_base, part_points_in_base
from curved_deposition.geometry.path import Toolpath
from curved_deposition.robot.ik import IKSettings, Solver
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

ROBOTS = ('ur5', 'hexapod')
RADIUS_MM = 100.0
MAX_TILT_DEG = 30.0
STEP_MM = 0.4


def cap_layer(radius: float, outward: bool) -> np.ndarray:
    """Points of one spiral over a cap of ``radius``, STEP_MM apart, pole to rim or back."""
    polar_max = np.radians(MAX_TILT_DEG)
    turns = radius * polar_max / STEP_MM
    phi = np.linspace(0.0, 2 * np.pi * turns, int(turns * 4000))
    polar = phi / (2 * np.pi * turns) * polar_max
    dense = radius * np.column_stack([np.sin(polar) * np.cos(phi), np.sin(polar) * np.sin(phi),
                                      np.cos(polar)])
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    points = dense[np.searchsorted(along, np.arange(0.0, along[-1], STEP_MM))]
    return points if outward else points[::-1]


def stacked_caps(count: int) -> Toolpath:
    """Return a continuous path of ``count`` points over stacked caps, part frame, mm."""
    layers, total, k = [], 0, 0
    while total < count:
        layer = cap_layer(RADIUS_MM + k * STEP_MM, outward=k % 2 == 0)
        if layers:      # turn the layer about z so that it starts where the last one ended
            turn = np.arctan2(layers[-1][-1, 1], layers[-1][-1, 0]) - \
                np.arctan2(layer[0, 1], layer[0, 0])
            c, s = np.cos(turn), np.sin(turn)
            layer = layer @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        layers.append(layer)
        total += len(layer)
        k += 1
    points = np.vstack(layers)[:count]
    axes = points / np.linalg.norm(points, axis=1, keepdims=True)
    layer = np.concatenate([np.full(len(p), i) for i, p in enumerate(layers)])[:count]
    points = points - [0.0, 0.0, RADIUS_MM * np.cos(np.radians(MAX_TILT_DEG))]
    return Toolpath(points=points, axes=axes, layer=layer,
                    extrude=np.concatenate([[False], np.ones(count - 1, dtype=bool)]))


def ik_rate(robot, toolpath: Toolpath, stride: int = 0) -> tuple:
    """IK poses per second on the toolpath (stride 0: the robot's own), and anchors used."""
    settings = IKSettings.of(robot)
    solver = Solver(robot, replace(settings, stride=stride) if stride else settings)
    pose = robot.config.placement
    positions, directions = robot.base_to_world(part_points_in_base(toolpath.points, pose),
                                                -part_axes_in_base(toolpath.axes, pose))
    q0, _ = solver.approach(positions[0], directions[0])
    start = time.perf_counter()
    ik = solver.solve_path(positions, directions, q0)
    seconds = time.perf_counter() - start
    assert ik.converged.all(), 'benchmark path out of reach'
    return len(positions) / seconds, ik.anchors


def main() -> None:
    """Print IK and timing figures per robot and path size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='10k points only')
    sizes = (10_000,) if parser.parse_args().quick else (10_000, 100_000)
    print(f'{"robot":8} {"points":>7} {"IK poses/s":>11} {"anchors":>8} {"1-by-1/s":>9} '
          f'{"plan s":>7} {"IK s":>6} {"timing s":>8} {"param s":>8} {"motion s":>9} '
          f'{"samples":>8} {"mm/s":>5} {"dev mm":>7}')
    for size in sizes:
        toolpath = stacked_caps(size)
        for name in ROBOTS:
            robot = load_robot(name)
            rate, anchors = ik_rate(robot, toolpath)
            single = f'{ik_rate(robot, toolpath, stride=1)[0]:9.0f}' if size <= 10_000 else \
                f'{"-":>9}'
            start = time.perf_counter()
            plan = plan_joints(toolpath, robot)
            total = time.perf_counter() - start
            s = plan.summary()
            print(f'{name:8} {size:7d} {rate:11.0f} {anchors:8d} {single} {total:7.1f} '
                  f'{s["ik_seconds"]:6.2f} {s["timing_seconds"]:8.2f} '
                  f'{s["parameterisation_seconds"]:8.2f} '
                  f'{s["duration_s"]:9.1f} {s["samples"]:8d} {s["bead_rate_mm_s"]:5.1f} '
                  f'{s["max_path_deviation_mm"]:7.4f}', flush=True)


if __name__ == '__main__':
    main()
