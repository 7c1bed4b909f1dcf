# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Acceptance of the core planner (issue 2) on generated analogs of the paper's parts."""

import math

import igl
import numpy as np
import pytest
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanCancelled, PlanError
from curved_deposition.geometry import parts
from curved_deposition.geometry.connect import join_rings
from curved_deposition.geometry.fill import iso_loops, offset_rings
from curved_deposition.geometry.layers import build_layers, eq1_directions, stack_levels
from curved_deposition.geometry.mapping import FlatMap
from curved_deposition.geometry.quality import coverage, layer_spacing, max_outside
from curved_deposition.pipeline import plan_mesh

PARTS = {
    'sphere': parts.sphere,
    'icosahedron': parts.icosahedron,
    'domed_star': parts.domed_star,
    'spinning_top': parts.spinning_top,
    'queen': parts.queen,
    'flat_top_dome': parts.flat_top_dome,
    'dome_shell': parts.dome_shell,
}
PLANS = {}


def planned(name):
    """Plan each part once per session (the planner is deterministic)."""
    if name not in PLANS:
        mesh = PARTS[name]()
        PLANS[name] = (mesh, plan_mesh(mesh, PlannerConfig.load()))
    return PLANS[name]


@pytest.mark.parametrize('name', sorted(PARTS))
def test_one_continuous_path_that_fills_the_part(name):
    mesh, plan = planned(name)
    summary, path = plan.summary, plan.toolpath
    config = PlannerConfig.load()
    assert summary['travel_moves'] == 0
    assert abs(summary['volume_ratio'] - 1.0) <= 0.05, summary['volume_ratio']
    assert coverage(mesh, path, radius=0.3) >= 0.98
    assert max_outside(mesh, path) <= 0.05
    assert path.steps.max() <= config.path_spacing_mm + 1e-9
    assert np.allclose(np.linalg.norm(path.axes, axis=1), 1.0)
    tilt = np.degrees(np.arccos(np.clip(path.axes[:, 2], -1, 1)))
    assert tilt.max() <= config.max_tilt_deg + 1e-6
    assert (np.diff(path.layer) >= 0).all()  # layers bottom to top, each once
    assert summary['layers'] == summary['curved_layers'] + summary['flat_layers']


@pytest.mark.parametrize('name', sorted(PARTS))
def test_every_analog_deposits_its_volume_within_3_percent_and_fills_99_percent(name):
    # issue 13's goal; the icosahedron was at 98.8 % (its lower faces), the queen at 1.029
    mesh, plan = planned(name)
    assert abs(plan.summary['volume_ratio'] - 1.0) <= 0.03, plan.summary['volume_ratio']
    assert coverage(mesh, plan.toolpath, radius=0.3) >= 0.99


@pytest.mark.parametrize('name', ['sphere', 'domed_star', 'flat_top_dome', 'dome_shell'])
def test_consecutive_curved_layers_are_one_layer_height_apart(name):
    _, plan = planned(name)
    spacing = layer_spacing(plan.layers)
    assert spacing['count'] > 100
    assert 0.95 <= spacing['p5'] and spacing['p95'] <= 1.05, spacing


def test_mixed_layers_flat_below_the_curved_top():
    _, plan = planned('flat_top_dome')
    flat = [layer for layer in plan.layers if layer.kind == 'flat']
    curved = [layer for layer in plan.layers if layer.kind == 'curved']
    assert flat and curved
    assert max(layer.height_mm for layer in flat) < min(layer.vertices[:, 2].min()
                                                        for layer in curved) + 1e-6
    assert [layer.index for layer in plan.layers] == list(range(len(plan.layers)))


def test_inverse_map_lands_on_the_curved_layer():
    _, plan = planned('sphere')
    layer = next(layer for layer in plan.layers if layer.kind == 'curved'
                 and layer.area_mm2 > 5)
    flat_vertices = layer.vertices[:, :2] * 1.3  # any injective flat map of the layer will do
    fmap = FlatMap(uv=flat_vertices, vertices=layer.vertices, faces=layer.faces,
                   normals=layer.normals)
    rng = np.random.default_rng(3)
    face = rng.integers(0, len(layer.faces), 2000)
    weights = rng.dirichlet([1, 1, 1], size=2000)
    points = np.einsum('pi,pij->pj', weights, flat_vertices[layer.faces[face]])
    xyz, _ = fmap.to_3d(points)
    squared = igl.point_mesh_squared_distance(xyz, layer.vertices, layer.faces)[0]
    assert np.sqrt(squared.max()) < 1e-6
    expected = np.einsum('pi,pij->pj', weights, layer.vertices[layer.faces[face]])
    assert np.abs(xyz - expected).max() < 1e-6


def test_eq1_directions_offset_every_face_plane_by_one():
    mesh = trimesh.creation.icosphere(3, radius=5.0)
    cap = mesh.face_normals[:, 2] > 0.2
    upper = trimesh.Trimesh(mesh.vertices, mesh.faces[cap], process=False)
    upper.remove_unreferenced_vertices()
    d = eq1_directions(upper.vertices, upper.faces, rim_row=False)
    normals = upper.face_normals
    interior = np.setdiff1d(np.arange(len(upper.vertices)), np.unique(
        upper.edges_sorted[trimesh.grouping.group_rows(upper.edges_sorted, require_count=1)]))
    for v in interior[:50]:
        adjacent = normals[(upper.faces == v).any(axis=1)]
        assert np.allclose(adjacent @ d[v], 1.0, atol=0.05)  # least squares over the fan
    rim = eq1_directions(upper.vertices, upper.faces, rim_row=True)
    assert not np.allclose(rim, d)


def test_propagation_and_level_set_layers_agree_on_a_convex_cap():
    mesh = parts.sphere(diameter=6.0)
    by_method = {}
    for method in ('level_set', 'propagation'):
        layers, _ = build_layers(mesh, PlannerConfig.load(layer_method=method))
        by_method[method] = [layer for layer in layers if layer.kind == 'curved']
    centre = np.array([0.0, 0.0, 3.0])
    for method, layers in by_method.items():
        for layer in layers:
            interior = layer.vertices[layer.vertices[:, 2] > 3.6]
            if len(interior) == 0:
                continue
            radius = np.linalg.norm(interior - centre, axis=1)
            assert np.abs(radius - (3.0 - layer.depth_mm)).max() < 0.03, method


def test_contour_parallel_fill_of_a_disk_is_one_spiral_like_path():
    from shapely.geometry import Point
    disk = Point(0.0, 0.0).buffer(5.0, 128)
    flat = join_rings(offset_rings([disk], 0.4), 0.4)
    steps = np.linalg.norm(np.diff(flat.points, axis=0), axis=1)
    assert flat.extrude.all()
    assert steps[flat.extrude[1:]].sum() * 0.4 == pytest.approx(disk.area, rel=0.02)
    assert flat.ring.max() >= 11  # 5 mm / 0.4 mm rings


def test_iso_loops_of_a_radial_field_are_circles():
    n = 60
    r, t = np.meshgrid(np.linspace(0.0, 2.0, n), np.linspace(0, 2 * math.pi, 4 * n,
                                                             endpoint=False))
    uv = np.column_stack([(r * np.cos(t)).ravel(), (r * np.sin(t)).ravel()])
    tri = trimesh.Trimesh(np.column_stack([uv, np.zeros(len(uv))]),
                          trimesh.creation.icosphere(0).faces[:0], process=False)
    from scipy.spatial import Delaunay
    faces = Delaunay(uv).simplices
    area = np.cross(uv[faces[:, 1]] - uv[faces[:, 0]], uv[faces[:, 2]] - uv[faces[:, 0]])
    faces[area < 0] = faces[area < 0][:, ::-1]
    field = 2.0 - np.linalg.norm(uv, axis=1)
    loops = iso_loops(uv, faces, field, 0.5)
    assert len(loops) == 1 and tri is not None
    loop = loops[0]
    assert np.allclose(np.linalg.norm(loop, axis=1), 1.5, atol=0.01)
    x, y = loop[:, 0], loop[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0  # ccw


def test_cancel_from_the_progress_callback_stops_planning():
    def cancel(stage, fraction):
        if stage == 'fill':
            raise PlanCancelled('stop')
    with pytest.raises(PlanCancelled):
        plan_mesh(parts.sphere(), PlannerConfig.load(), progress=cancel)


def test_a_part_thinner_than_a_bead_is_refused():
    sliver = trimesh.creation.box(extents=[0.2, 0.2, 0.1])
    sliver.apply_translation([0, 0, 0.05])
    with pytest.raises(PlanError):
        plan_mesh(sliver, PlannerConfig.load())


def test_a_stack_not_whole_layers_high_is_split_evenly_to_its_top():
    levels, slab = stack_levels(3.0, 0.4)   # 7.5 layers: eight slabs, none left bare on top
    assert slab == pytest.approx(0.375)
    assert levels[0] == pytest.approx(0.5 * slab) and levels[-1] == pytest.approx(3.0 - 0.5 * slab)
    assert stack_levels(2.0, 0.4)[1] == pytest.approx(0.4)   # whole layers stay as they are
    assert len(stack_levels(0.1, 0.4)[0]) == 1


def assert_fills(mesh, plan, volume=0.03, covered=0.99):
    """Assert one continuous path within ``volume`` of the part's volume, ``covered`` filled."""
    assert plan.summary['travel_moves'] == 0
    assert abs(plan.summary['volume_ratio'] - 1.0) <= volume, plan.summary['volume_ratio']
    assert coverage(mesh, plan.toolpath, radius=0.3) >= covered
    assert max_outside(mesh, plan.toolpath) <= 0.05


def test_a_box_whose_height_is_not_whole_layers_deposits_its_volume():
    # 3 mm is 7.5 layers of 0.4 mm: seven of them left the top 0.2 mm bare (0.953 x, 95.9 %)
    mesh = parts.box(8.0, 6.0, 3.0)
    plan = plan_mesh(mesh, PlannerConfig.load())
    assert_fills(mesh, plan)
    assert {layer.kind for layer in plan.layers} == {'flat'}
    assert plan.layers[-1].height_mm == pytest.approx(3.0 - 0.375 / 2.0)
    assert [s['thickness_mm'] for s in plan.summary['layer_stats']] == [pytest.approx(0.375)] * 8


def test_a_full_hemispherical_shell_with_vertical_walls_at_its_base_deposits_its_volume():
    # a 3 mm wall is 7.5 layers: the innermost 0.2 mm was left bare (0.959 x, 97.4 % here;
    # 0.946 x, 96.9 % at 50 mm, which bench_parts.py plans in about 30 s: too slow for here)
    mesh = parts.dome_shell(20.0, 3.0, edge_mm=0.6)
    plan = plan_mesh(mesh, PlannerConfig.load())
    assert_fills(mesh, plan)
    curved = [layer for layer in plan.layers if layer.kind == 'curved']
    assert len(curved) == 8
