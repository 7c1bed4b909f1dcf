# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 13 on parts outside the suite: seeded random small primitives, randomly rotated."""

import numpy as np
import pytest
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry.quality import coverage
from curved_deposition.pipeline import plan_mesh

SEED = 13
COUNT = 8
KINDS = ('box', 'cylinder', 'annulus', 'torus', 'ellipsoid')


def primitive(rng: np.random.Generator, kind: str) -> trimesh.Trimesh:
    """Return one primitive of size 2.5-12 mm, rotated at random half the time, on the bed."""
    size = rng.uniform(2.5, 12.0)
    if kind == 'box':
        mesh = trimesh.creation.box(extents=rng.uniform(2.5, 12.0, 3))
    elif kind == 'cylinder':
        mesh = trimesh.creation.cylinder(radius=size / 2, height=rng.uniform(2.5, 10.0),
                                         sections=48)
    elif kind == 'annulus':
        mesh = trimesh.creation.annulus(r_min=size / 4, r_max=size / 2,
                                        height=rng.uniform(1.5, 6.0), sections=48)
    elif kind == 'torus':
        mesh = trimesh.creation.torus(major_radius=size / 2, minor_radius=size / 6)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=size / 2)
        mesh.apply_scale(rng.uniform(0.5, 1.5, 3))
    if rng.random() < 0.5:
        mesh.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    mesh.apply_translation(-mesh.bounds[0])
    return mesh


def narrow_parts():
    """Return narrow parts whose width holds no whole number of beads (the lead's fuzzing).

    A torus's 2.3 mm tube and a 2.29 mm wide box kept one ring too many (1.15 x, 1.06 x).
    """
    meshes = [('narrow_box', trimesh.creation.box(extents=[8.01, 2.29, 3.48])),
              ('tube_torus', trimesh.creation.torus(major_radius=3.48, minor_radius=1.16))]
    for _, mesh in meshes:
        mesh.apply_translation(-mesh.bounds[0])
    return meshes


def primitives():
    """Return the seeded set: (name, mesh), every kind at least once."""
    rng = np.random.default_rng(SEED)
    kinds = list(KINDS) + list(rng.choice(KINDS, COUNT - len(KINDS)))
    return [(f'{i}_{kind}', primitive(rng, kind)) for i, kind in enumerate(kinds)]


def planned(mesh: trimesh.Trimesh):
    """Plan a part with the default configuration; return (plan, config)."""
    config = PlannerConfig.load()
    return plan_mesh(mesh, config), config


def assert_deposits_its_volume_in_one_path_per_sub_volume(plan, config):
    """Volume within 5 %, travel <= sub-volumes - 1, no depositing move over one spacing."""
    summary, path = plan.summary, plan.toolpath
    assert abs(summary['volume_ratio'] - 1.0) <= 0.05, summary['volume_ratio']
    assert summary['travel_moves'] <= len(summary['sub_volumes']) - 1
    assert path.steps[path.extrude[1:]].max() <= config.path_spacing_mm + 1e-9


@pytest.mark.parametrize('name,mesh', primitives(), ids=[n for n, _ in primitives()])
def test_a_random_primitive_deposits_its_volume_within_5_percent(name, mesh):
    plan, config = planned(mesh)
    assert_deposits_its_volume_in_one_path_per_sub_volume(plan, config)


@pytest.mark.parametrize('name,mesh', narrow_parts(), ids=[n for n, _ in narrow_parts()])
def test_a_narrow_part_gets_a_whole_number_of_rings_that_fill_it(name, mesh):
    # main before the fitted ring spacing: narrow_box 1.062, tube_torus 1.078
    plan, config = planned(mesh)
    assert_deposits_its_volume_in_one_path_per_sub_volume(plan, config)
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.98
