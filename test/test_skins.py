# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 21: curved where it shows (steps where they are, one cap over a smooth top, skins)."""

import numpy as np
import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.layers import slab_levels, step_heights
from curved_deposition.geometry.quality import coverage
from curved_deposition.pipeline import plan_mesh

CONFIG = PlannerConfig.load()
H = CONFIG.layer_height_mm


@pytest.mark.parametrize('make', [parts.wavy_block, parts.stepped_disc, parts.collared_piece],
                         ids=lambda f: f.__name__)
def test_generated_parts_are_closed_outward_solids_on_the_bed(make):
    mesh = make()
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert mesh.bounds[0, 2] == pytest.approx(0.0)


def test_slab_boundaries_fall_on_the_steps():
    mesh = parts.stepped_disc(step_height=2.93)
    assert step_heights(mesh, CONFIG) == pytest.approx([2.93])
    heights, slabs = slab_levels(0.0, 6.0, H, (), step_heights(mesh, CONFIG))
    tops = heights + slabs / 2.0
    assert np.isclose(tops, 2.93).sum() == 1 and tops[-1] == pytest.approx(6.0)
    assert np.allclose(heights - slabs / 2.0, np.concatenate([[0.0], tops[:-1]]))
    assert slabs.min() >= 0.75 * H and slabs.max() <= 4.0 / 3.0 * H


@pytest.mark.parametrize('seed', [1, 2])
def test_a_stepped_disc_deposits_its_volume_with_the_step_at_any_height(seed):
    step = float(np.random.default_rng(seed).uniform(H, 5.5))
    mesh = parts.stepped_disc(diameter=24.0, step_height=step, top_diameter=8.0)
    plan = plan_mesh(mesh, CONFIG)
    assert abs(plan.summary['volume_ratio'] - 1.0) <= 0.03, (step, plan.summary['volume_ratio'])
    assert plan.summary['travel_moves'] == 0
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.99


def sub_volume_kinds(plan):
    """Return the kinds of a plan's sub-volumes in print order."""
    return [v['kind'] for v in plan.summary['sub_volumes']]


def test_a_wavy_top_is_one_curved_cap_over_the_flats_without_travel():
    mesh = parts.wavy_block(size=20.0, height=4.0, wavelength=10.0, amplitude=0.45)
    plan = plan_mesh(mesh, CONFIG)
    summary = plan.summary
    assert sub_volume_kinds(plan) == ['flat', 'curved'] and summary['graded_skin']
    assert summary['travel_moves'] == 0
    assert abs(summary['volume_ratio'] - 1.0) <= 0.03
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.99
    skin = [layer for layer in plan.layers if layer.kind == 'curved'][-CONFIG.skin_layers:]
    assert [layer.thickness_mm for layer in skin] == [pytest.approx(H)] * CONFIG.skin_layers
    assert skin[-1].depth_mm == pytest.approx(H / 2.0)
    assert np.ptp(skin[-1].vertices[:, 2]) >= 0.9 * 2.0 * 0.45   # it follows the top's relief


@pytest.mark.parametrize('seed,shape', [(3, 'block'), (4, 'cylinder'), (5, 'block')])
def test_random_smooth_tops_plan_in_one_piece_with_their_volume(seed, shape):
    mesh = parts.smooth_top(seed=seed, shape=shape)
    plan = plan_mesh(mesh, CONFIG)
    summary = plan.summary
    assert summary['travel_moves'] <= len(summary['sub_volumes']) - 1
    assert summary['travel_moves'] == 0, sub_volume_kinds(plan)
    assert abs(summary['volume_ratio'] - 1.0) <= 0.03, summary['volume_ratio']
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.99
    assert summary['curved_layers'] >= CONFIG.skin_layers


def test_a_collar_under_a_wider_crown_gets_a_skin_parallel_to_it():
    mesh = parts.collared_piece(scale=0.75, edge_mm=0.4)
    plan = plan_mesh(mesh, CONFIG)
    summary = plan.summary
    assert summary['travel_moves'] <= len(summary['sub_volumes']) - 1
    assert abs(summary['volume_ratio'] - 1.0) <= 0.03, summary['volume_ratio']
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.99
    collar = [layer for layer in plan.layers if layer.kind == 'curved'
              and layer.vertices[:, 2].max() < 0.75 * 9.0]   # under the stem's top
    assert len(collar) == CONFIG.skin_layers
    tilt = np.degrees(np.arccos(np.clip(collar[-1].normals[:, 2], -1.0, 1.0)))
    assert np.median(tilt) == pytest.approx(35.0, abs=5.0)   # parallel to the 35° collar
    radius = np.linalg.norm(collar[-1].vertices[:, :2], axis=1)
    assert radius.min() >= 0.75 * 2.5 - 0.05 and radius.max() <= 0.75 * 6.0 + 0.05
