# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Top-surface error: the bead model against parts whose answer is known, and on real plans."""

import math

import numpy as np
import pytest
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.surface_error import Beads, top_surface_error
from curved_deposition.pipeline import plan_mesh

T = W = 0.4


def line_beads(y: np.ndarray, z: np.ndarray, x0: float, x1: float,
               axis=(0.0, 0.0, 1.0)) -> Beads:
    """Return straight beads along x at the given (y, z) centres, T high and W wide."""
    count = len(y)
    return Beads(np.column_stack([np.full(count, x0), y, z]),
                 np.column_stack([np.full(count, x1), y, z]), np.tile(axis, (count, 1)),
                 np.full(count, T), np.full(count, W))


def flat_top_beads(size: float, height: float, lift: float = 0.0) -> Beads:
    """Return layers of lines filling a size x size x height box (corner at the origin), lifted."""
    layers = int(round(height / T))
    y = (np.arange(int(round(size / W))) + 0.5) * W
    yy, kk = np.meshgrid(y, np.arange(layers))
    return line_beads(yy.ravel(), (kk.ravel() + 0.5) * T + lift, 0.0, size)


def block(size: float = 6.0, height: float = 2.0) -> trimesh.Trimesh:
    """Return a box with a corner at the origin."""
    return trimesh.creation.box(extents=(size, size, height),
                                transform=trimesh.transformations.translation_matrix(
                                    (size / 2, size / 2, height / 2)))


def test_beads_that_fill_a_flat_top_exactly_have_no_error():
    result = top_surface_error(block(), flat_top_beads(6.0, 2.0), 60.0, samples=1000)
    assert result['mean'] < 0.005 and result['p95'] <= 0.02
    assert result['sloped'] == {'points': 0}


def test_a_missing_top_layer_is_under_fill_of_one_layer():
    full = flat_top_beads(6.0, 2.0)
    keep = full.starts[:, 2] < 1.6
    missing = Beads(*(getattr(full, f)[keep] for f in ('starts', 'ends', 'axes', 'heights',
                                                       'widths')))
    result = top_surface_error(block(), missing, 60.0, samples=1000)
    assert result['under_share'] == 1.0
    assert result['mean'] == pytest.approx(T, abs=0.021)


def test_beads_reaching_above_the_top_are_over_fill():
    result = top_surface_error(block(), flat_top_beads(6.0, 2.0, lift=0.1), 60.0, samples=1000)
    assert result['over_share'] == 1.0
    assert result['mean'] == pytest.approx(0.1, abs=0.021)


def wedge(length: float = 10.0, width: float = 4.0, slope_deg: float = 20.0) -> trimesh.Trimesh:
    """Return a prism whose top rises along x at slope_deg from 0.4 mm to the far end."""
    rise = 0.4 + length * math.tan(math.radians(slope_deg))
    profile = [(0, 0), (length, 0), (length, rise), (0, 0.4)]
    corners = [(x, y, z) for x, z in profile for y in (0.0, width)]
    return trimesh.Trimesh(np.array(corners, dtype=float)).convex_hull


def test_a_planar_staircase_on_a_slope_is_worse_than_conformal_beads():
    part, slope = wedge(), math.radians(20.0)
    normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
    # conformal: lines across the slope, on its surface, half a layer deep along the normal
    s = (np.arange(int(10.0 / math.cos(slope) / W)) + 0.5) * W
    y = (np.arange(10) + 0.5) * W
    ss, yy = np.meshgrid(s, y)
    centre = np.column_stack([ss.ravel() * math.cos(slope), yy.ravel(),
                              0.4 + ss.ravel() * math.sin(slope)]) - 0.5 * T * normal
    conformal = Beads(centre - [0, W / 2, 0], centre + [0, W / 2, 0],
                      np.tile(normal, (len(centre), 1)), np.full(len(centre), T),
                      np.full(len(centre), W))
    # planar: horizontal layers, each filled where its mid-height section is inside the part
    rows = []
    for k in range(int(4.1 / T)):
        start = max(0.0, ((k + 0.5) * T - 0.4) / math.tan(slope))
        for x in np.arange(start + W / 2, 10.0, W):
            rows.append((x, (k + 0.5) * T))
    rows = np.array(rows)
    planar = Beads(np.column_stack([rows[:, 0], np.zeros(len(rows)), rows[:, 1]]),
                   np.column_stack([rows[:, 0], np.full(len(rows), 4.0), rows[:, 1]]),
                   np.tile([0.0, 0.0, 1.0], (len(rows), 1)), np.full(len(rows), T),
                   np.full(len(rows), W))
    curved = top_surface_error(part, conformal, 60.0, samples=1000)['sloped']
    flat = top_surface_error(part, planar, 60.0, samples=1000)['sloped']
    assert curved['mean'] < 0.03
    assert 0.06 < flat['mean'] < 0.14 and flat['mean'] > 4 * curved['mean']


def test_a_plan_reports_its_top_surface_error():
    config = PlannerConfig.load(workers=1)
    plan = plan_mesh(parts.domed_star(width=6.0, length=7.0, height=1.6, edge_mm=0.3), config)
    top = plan.summary['top_surface']
    assert top['points'] == config.top_surface_samples
    assert 0.0 <= top['mean'] < 0.1 and top['p95'] < 0.45
    assert top['under_share'] + top['over_share'] == pytest.approx(1.0)
    assert 'top_surface' in plan.summary['stage_seconds']
