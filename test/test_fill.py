# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Tip spurs: the bare wedges beyond sharp ring tips are filled on the layers that show."""

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.fill import offset_rings, polygon_edges, tip_spurs
from curved_deposition.geometry.path import showing_layers
from curved_deposition.pipeline import plan_mesh

SPACING = 0.4


def star(points: int, outer: float, inner: float) -> Polygon:
    """Return a regular star outline, mm."""
    angles = np.pi / 2 + np.arange(2 * points) * np.pi / points
    radii = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return Polygon(np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]))


def bare_area(outline: Polygon, levels) -> float:
    """Area of the outline farther than half a spacing from every ring, mm²."""
    beads = unary_union([LineString(np.vstack([loop, loop[:1]])).buffer(0.5 * SPACING)
                         for level in levels for loop in level])
    return outline.difference(beads).area


@pytest.mark.parametrize('points, outer, inner', [(5, 6.0, 2.4), (4, 5.0, 1.6), (7, 6.0, 3.5)])
def test_spurs_fill_most_of_the_bare_wedges_beyond_sharp_ring_tips(points, outer, inner):
    outline = star(points, outer, inner)
    plain = offset_rings([outline], SPACING)
    spurred, added = tip_spurs(plain, polygon_edges([outline]), SPACING)
    before, after = bare_area(outline, plain), bare_area(outline, spurred)
    length = sum(LineString(np.vstack([p, p[:1]])).length for level in plain for p in level)
    assert before > 0.01 * outline.area            # the wedges are there without spurs
    assert after <= 0.6 * before, (before, after)
    assert 0.0 < added <= 0.1 * length             # and cost little path
    assert sum(len(level) for level in spurred) == sum(len(level) for level in plain)


def test_a_round_outline_gets_no_spurs():
    outline = Polygon(np.column_stack([5 * np.cos(np.linspace(0, 2 * np.pi, 200)[:-1]),
                                       5 * np.sin(np.linspace(0, 2 * np.pi, 200)[:-1])]))
    plain = offset_rings([outline], SPACING)
    spurred, added = tip_spurs(plain, polygon_edges([outline]), SPACING)
    assert added == 0.0
    assert all(np.array_equal(a, b) for la, lb in zip(plain, spurred) for a, b in zip(la, lb))


def test_a_piece_without_outline_keeps_its_rings():
    levels = [[np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])]]
    assert tip_spurs(levels, polygon_edges([]), SPACING) == (levels, 0.0)


def test_the_domed_star_top_has_no_medial_axis_holes():
    # before the spurs: p95 0.18 mm (holes along the arms' bisectors, through the top skin)
    plan = plan_mesh(parts.domed_star(), PlannerConfig.load())
    top = plan.summary['top_surface']
    assert top['p95'] <= 0.1, top
    assert abs(plan.summary['volume_ratio'] - 1.0) <= 0.03
    assert plan.summary['travel_moves'] == 0


def test_a_flat_star_top_is_its_last_layer_and_has_no_medial_axis_holes():
    # before the spurs: mean 0.034 mm, 4 % of the top bare through every layer
    plane, faces, _ = parts.star_triangulation(10.0, 13.0, 0.35)
    mesh = parts.height_field_prism(plane, faces, np.full(len(plane), 2.0), 0.35)
    config = PlannerConfig.load()
    plan = plan_mesh(mesh, config)
    skins = showing_layers(plan.layers, plan.part, config)
    assert skins == [False] * (len(plan.layers) - 1) + [True]
    assert plan.summary['top_surface']['mean'] <= 0.025, plan.summary['top_surface']
    assert abs(plan.summary['volume_ratio'] - 1.0) <= 0.03
    assert plan.summary['travel_moves'] == 0
