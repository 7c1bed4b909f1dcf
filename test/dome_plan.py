# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""A small plan to test the outputs on: a spiral on stacked spherical caps, and its plan folder."""

import json
from pathlib import Path

import numpy as np
from robot_paths import spiral_on_cap
import trimesh

from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.plan_folder import write_toolpath_csv

RADIUS = 10.0      # first cap, mm
LAYER = 0.4        # cap-to-cap distance, mm
SPACING = 0.4      # spiral turn spacing, mm
STEP = 0.3         # point spacing along the spiral, mm
MAX_POLAR = np.radians(40.0)


def _cap_spiral(radius: float, outward: bool) -> np.ndarray:
    """Points of a spiral on a spherical cap about the origin, spaced STEP apart, pole -> rim."""
    points = spiral_on_cap(radius, MAX_POLAR, SPACING, STEP, samples=200000)
    return points if outward else points[::-1]


def dome_toolpath(layers: int = 4) -> Toolpath:
    """
    Build a continuous path over `layers` caps, axes = outward normals (tilt <= 40 deg), mm.

    The hop from one cap to the next does not deposit (extrude 0), so E=0 moves are covered.
    """
    chunks, layer = [], []
    for k in range(layers):
        chunks.append(_cap_spiral(RADIUS + k * LAYER, outward=k % 2 == 0))
        layer.append(np.full(len(chunks[-1]), k))
    points = np.vstack(chunks)
    layer = np.concatenate(layer)
    extrude = np.ones(len(points), dtype=bool)
    extrude[0] = False
    extrude[np.flatnonzero(np.diff(layer)) + 1] = False
    axes = points / np.linalg.norm(points, axis=1, keepdims=True)
    points = points - [0.0, 0.0, RADIUS * np.cos(MAX_POLAR)]
    return Toolpath(points=points, axes=axes, layer=layer, extrude=extrude)


def dome_mesh(layers: int = 4) -> trimesh.Trimesh:
    """Build the part the path fills: the outermost sphere's cap above z = 0, watertight, mm."""
    outer = RADIUS + layers * LAYER
    base = RADIUS * np.cos(MAX_POLAR)
    polar = np.linspace(0.0, np.arccos(base / outer), 24)
    profile = np.column_stack([outer * np.sin(polar), outer * np.cos(polar) - base])
    profile = np.vstack([[0.0, profile[0, 1]], profile[1:], [0.0, 0.0]])
    return trimesh.creation.revolve(profile[::-1], sections=48)


def write_plan_folder(folder: Path, toolpath: Toolpath, trajectory: bool = False) -> Path:
    """Write toolpath.csv and summary.json as the CLI does (issue 2), and a trajectory.csv."""
    folder.mkdir(parents=True, exist_ok=True)
    write_toolpath_csv(toolpath, folder / 'toolpath.csv')
    layers = int(toolpath.layer.max()) + 1
    summary = {
        'faces': 1280, 'part_volume_mm3': 1000.0, 'layers': layers, 'curved_layers': layers,
        'flat_layers': 0, 'path_points': len(toolpath.points),
        'path_length_mm': toolpath.length_mm, 'spacing_mm': SPACING, 'layer_height_mm': LAYER,
        'volume_ratio': 1.0, 'paper_volume_ratio': 0.8, 'travel_moves': toolpath.travel_moves,
        'max_step_mm': float(toolpath.steps.max()), 'max_tilt_deg': 40.0,
        'stage_seconds': {'load': 0.1, 'layers': 0.5, 'flatten': 1.0, 'fill': 0.3},
        'repairs': [],
        'nozzle_diameter_mm': 0.4,
        'layer_stats': [{'index': k, 'kind': 'curved', 'depth_mm': k * LAYER,
                         'area_mm2': 200.0, 'method': 'level_set', 'eq2_total': 12.0 + k,
                         'eq2_mean': 0.01 + 0.002 * k, 'components': 1} for k in range(layers)],
    }
    if trajectory:
        summary['robot'] = _write_trajectory(folder, toolpath)
    (folder / 'summary.json').write_text(json.dumps(summary, indent=1))
    return folder


def _write_trajectory(folder: Path, toolpath: Toolpath) -> dict:
    """Write a smooth 6-joint trajectory.csv with bead_mm; return the summary's `robot` object."""
    names = [f'joint_{k}' for k in range(1, 7)]
    t = np.linspace(0.0, toolpath.length_mm / 20.0, 400)
    q = np.column_stack([0.5 * np.sin(t / 10.0 + k) for k in range(6)])
    bead = toolpath.length_mm * (t / t[-1]) ** 2          # speeding up: a rate that changes
    np.savetxt(folder / 'trajectory.csv', np.column_stack([t, q, bead]), delimiter=',',
               header=','.join(['t'] + names + ['bead_mm']), comments='', fmt='%.9f')
    return {'name': 'ur5', 'joints': names, 'duration_s': float(t[-1]), 'ik_seconds': 0.2,
            'ik_max_position_error_mm': 1e-3, 'ik_max_axis_error_deg': 0.01,
            'max_joint_step_rad': 0.01, 'max_path_deviation_mm': 0.05, 'limits_ok': True,
            'unreachable': [],
            'joint_limits': {'position': [[-6.28, 6.28]] * 6, 'velocity': [3.14] * 6}}
