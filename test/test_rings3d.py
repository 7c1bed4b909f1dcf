# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Rings traced on the curved layer itself, and the fast layer helpers behind them (issue 10)."""

import igl
import numpy as np
import pytest
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.clock import StageClock
from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.connect import join_rings
from curved_deposition.geometry.fill import geodesic_rings, iso_loops
from curved_deposition.geometry.layers import (clear_of_vertices, flat_layers, inside_nodes,
                                               Layer, OFF_VERTEX, plane_sections)
from curved_deposition.geometry.meshtools import boundary_edges
from curved_deposition.geometry.pieces import layer_pieces


def spherical_cap(radius: float = 10.0, angle: float = 1.0):
    """Return an open spherical cap (z up): sphere ``radius`` mm, half-angle ``angle`` rad."""
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=radius)
    keep = sphere.vertices[sphere.faces][:, :, 2].min(axis=1) > radius * np.cos(angle)
    piece = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    piece.remove_unreferenced_vertices()
    return piece


def test_iso_lines_traced_in_3d_lie_on_the_mesh_at_the_field_value():
    mesh = spherical_cap()
    field = np.arccos(np.clip(mesh.vertices[:, 2] / 10.0, -1, 1)) * 10.0  # geodesic from the pole
    loops = iso_loops(mesh.vertices, mesh.faces, field, 5.0, mesh.vertices)
    assert len(loops) == 1 and loops[0].shape[1] == 3
    polar = np.arccos(np.clip(loops[0][:, 2] / np.linalg.norm(loops[0], axis=1), -1, 1)) * 10.0
    assert np.abs(polar - 5.0).max() < 0.02
    assert np.abs(np.linalg.norm(loops[0], axis=1) - 10.0).max() < 0.01  # on the sphere


def test_an_open_iso_line_keeps_both_ends_on_the_rim():
    mesh = spherical_cap()
    loops = iso_loops(mesh.vertices, mesh.faces, mesh.vertices[:, 0], 1.0, mesh.vertices)
    assert len(loops) == 1                                  # one line, not split in pieces
    ends = loops[0][[0, -1]]
    rim = mesh.vertices[np.unique(boundary_edges(mesh.faces))]
    assert cKDTree(rim).query(ends)[0].max() < 0.5


def test_geodesic_rings_on_the_layer_are_one_spacing_apart_in_3d_and_nest():
    mesh = spherical_cap()
    layer = Layer(index=0, kind='curved', depth_mm=0.2, vertices=np.asarray(mesh.vertices),
                  faces=np.asarray(mesh.faces), normals=np.asarray(mesh.vertex_normals))
    config = PlannerConfig.load()
    (piece,), info = layer_pieces(layer, config, StageClock())
    assert piece.uv is None and info['flatten_methods'] == []      # no flattening
    levels = piece.rings(0.4)
    assert piece.rings(0.4) is levels                              # computed once
    polar = [np.median(np.arccos(level[0][:, 2] / 10.0) * 10.0) for level in levels[:10]]
    assert np.allclose(np.diff(polar), -0.4, atol=0.02)          # 0.4 mm apart on the cap
    walk = join_rings(levels, 0.4, lift=lambda points: points)     # rings in 3D already
    assert walk.extrude.all()


def test_a_ring_path_on_the_layer_is_continuous_and_stays_on_it():
    mesh = spherical_cap()
    polar = np.arccos(np.clip(mesh.vertices[:, 2] / 10.0, -1, 1))
    rim = polar[np.unique(boundary_edges(mesh.faces))].min()
    levels = geodesic_rings(mesh.vertices, mesh.faces, 10.0 * np.maximum(rim - polar, 0), 0.4,
                            mesh.vertices)
    path = join_rings(levels, 0.4, mesh.vertices[0], lift=lambda points: points)
    assert path.points.shape[1] == 3 and path.extrude.all()
    squared = igl.point_mesh_squared_distance(path.points, mesh.vertices, mesh.faces)[0]
    assert np.sqrt(squared).max() < 1e-6


def test_parity_inside_test_of_grid_nodes_matches_winding_numbers():
    mesh = parts.queen()
    lo, hi = mesh.bounds
    axes = [np.arange(lo[i] - 0.33, hi[i] + 0.3, 0.1) for i in range(3)]  # no node on a face
    inside = inside_nodes(mesh, axes)
    points = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 3)
    winding = igl.fast_winding_number(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                      points) > 0.5
    differ = inside.ravel() != winding
    off_surface = np.sqrt(igl.point_mesh_squared_distance(
        points[differ], np.asarray(mesh.vertices), np.asarray(mesh.faces))[0])
    assert inside.sum() > 1000 and differ.sum() < 20
    assert off_surface.max(initial=0.0) < 1e-3     # only nodes on the surface may differ


def test_flat_layers_cut_in_one_pass_match_single_sections():
    mesh = parts.queen()
    layers = flat_layers(mesh, 2.0, PlannerConfig.load())
    assert len(layers) == 5
    for layer in layers:
        single = mesh.section(plane_origin=[0, 0, layer.height_mm], plane_normal=[0, 0, 1])
        planar, _ = single.to_2D(to_2D=np.eye(4))
        expected = sum(p.area for p in planar.polygons_full)
        assert abs(layer.area_mm2 - expected) < 1e-9


def test_flat_sections_through_vertices_keep_every_loop():
    # trimesh's section at one of these vertex heights drops a loop: 6 polygons where a hair
    # above has 7, and 18.6 % of the area off
    mesh = parts.ribbed_dome()
    z = mesh.vertices[:, 2]
    low, high = mesh.bounds[:, 2]
    heights = np.unique(z[(z > low + 0.01) & (z < high - 0.01)])
    assert len(heights) > 200
    above = plane_sections(mesh, heights + 3 * OFF_VERTEX)
    for at, over in zip(plane_sections(mesh, heights), above):
        assert len(at) == len(over)
        assert sum(p.area for p in at) == pytest.approx(sum(p.area for p in over), rel=0.05)


def test_section_planes_move_clear_of_vertex_heights_only_where_near():
    z = np.array([0.0, 1.0, 1.0 + 0.5 * OFF_VERTEX, 2.0])
    planes = np.array([0.5, 1.0, 2.0 + 0.2 * OFF_VERTEX, 3.0])
    cleared = clear_of_vertices(planes, z)
    assert cleared[0] == 0.5 and cleared[3] == 3.0
    assert (cleared[1:3] > planes[1:3]).all()
    assert np.abs(cleared[:, None] - z[None]).min() >= OFF_VERTEX * (1 - 1e-9)
