# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The generated parts are closed, outward, the named size, on z = 0 and free of slivers."""

import math

import numpy as np
import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.mesh import validate_mesh

# bounding box (dx, dy, dz) mm each default part is named for
SIZES = {
    'sphere': (3.2, 3.2, 3.2),
    'domed_star': (10.0, 13.0, 2.0),
    'spinning_top': (3.3, 3.3, 3.8),
    'queen': (3.3, 3.3, 3.9),
    'dome_shell': (50.0, 50.0, 25.0),
    'flat_top_dome': (20.0, 20.0, 7.0),
}


def smallest_angles(mesh) -> np.ndarray:
    """Return each face's smallest interior angle, degrees."""
    corners = mesh.vertices[mesh.faces]
    angles = []
    for k in range(3):
        u = corners[:, (k + 1) % 3] - corners[:, k]
        v = corners[:, (k + 2) % 3] - corners[:, k]
        lengths = np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1)
        cosine = np.einsum('ij,ij->i', u, v) / lengths
        angles.append(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
    return np.min(angles, axis=0)


def upper_dihedrals(mesh, normal_z: float = 0.2) -> np.ndarray:
    """Return the angles (degrees) between adjacent faces that both face upward."""
    pairs = mesh.face_adjacency
    upward = (mesh.face_normals[pairs, 2] > normal_z).all(axis=1)
    return np.degrees(mesh.face_adjacency_angles[upward])


@pytest.fixture(scope='module', params=sorted(parts.PARTS))
def named_part(request):
    """Yield (name, default mesh) for each acceptance part."""
    return request.param, parts.PARTS[request.param]()


def test_part_is_a_closed_outward_solid_on_the_bed(named_part):
    name, mesh = named_part
    assert mesh.is_watertight, name
    assert mesh.is_winding_consistent, name
    assert mesh.body_count == 1, name
    assert mesh.euler_number == 2, name  # a topological sphere: no pinched vertex, no handle
    assert mesh.volume > 0, name
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-12), name
    assert 500 <= len(mesh.faces) <= 10000, (name, len(mesh.faces))


def test_part_passes_stage_1_without_repairs(named_part):
    name, mesh = named_part
    checked, repairs = validate_mesh(mesh, PlannerConfig.load(), name)
    assert repairs == [], name
    assert len(checked.faces) == len(mesh.faces), name


def test_part_triangles_are_not_slivers(named_part):
    name, mesh = named_part
    assert smallest_angles(mesh).min() > 15.0, name
    assert mesh.area_faces.min() > 1e-6, name


@pytest.mark.parametrize('name', sorted(SIZES))
def test_part_has_its_named_size(name):
    extents = parts.PARTS[name]().extents
    assert extents == pytest.approx(SIZES[name], rel=0.01), name


def test_sphere_volume_matches_a_ball():
    mesh = parts.sphere(diameter=3.2)
    assert mesh.volume == pytest.approx(4.0 / 3.0 * math.pi * 1.6 ** 3, rel=0.01)
    radii = np.linalg.norm(mesh.vertices - [0.0, 0.0, 1.6], axis=1)
    assert radii == pytest.approx(1.6, abs=1e-9)


def test_icosahedron_has_twenty_flat_faces_and_rests_on_one():
    mesh = parts.icosahedron(size=3.0)
    directions = np.unique(np.round(mesh.face_normals, 6), axis=0)
    assert len(directions) == 20
    centre = mesh.vertices.mean(axis=0)
    assert 2.0 * np.linalg.norm(mesh.vertices - centre, axis=1).max() == pytest.approx(3.0)
    bottom = mesh.face_normals[:, 2] < -1.0 + 1e-9
    assert bottom.sum() > 1
    assert np.abs(mesh.vertices[mesh.faces[bottom]][:, :, 2]).max() < 1e-12
    assert mesh.extents.max() == pytest.approx(3.0, rel=0.05)


def test_domed_star_has_flat_base_vertical_sides_and_smooth_dome():
    mesh = parts.domed_star(width=10.0, length=13.0, height=2.0, edge_height=0.8)
    normals = mesh.face_normals
    base = normals[:, 2] < -0.999
    side = np.abs(normals[:, 2]) < 1e-9
    top = normals[:, 2] > 0.05
    assert (base | side | top).all()
    assert np.abs(mesh.vertices[mesh.faces[base]][:, :, 2]).max() < 1e-12
    assert mesh.vertices[:, 2].max() == pytest.approx(2.0)
    tip = mesh.vertices[np.argmax(mesh.vertices[:, 1])]
    assert tip[2] == pytest.approx(0.8)
    assert upper_dihedrals(mesh).max() < 5.0
    # five tips: the outline is farthest from the centre in five directions 72 deg apart
    stretch = [10.0 / (2.0 * math.cos(math.pi / 10.0)), 13.0 / (1.0 + math.cos(math.pi / 5.0))]
    xy = mesh.vertices[mesh.faces[side]].reshape(-1, 3)[:, :2] / stretch
    radius = np.linalg.norm(xy, axis=1)
    angles = np.degrees(np.arctan2(xy[radius > 0.99, 1], xy[radius > 0.99, 0])) % 360.0
    assert sorted(np.unique(np.round(angles))) == [18.0, 90.0, 162.0, 234.0, 306.0]


def test_spinning_top_is_smooth_on_top_and_stands_on_a_small_flat():
    mesh = parts.spinning_top()
    assert upper_dihedrals(mesh).max() < 20.0
    on_bed = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-12]
    assert np.linalg.norm(on_bed[:, :2], axis=1).max() == pytest.approx(0.3)
    highest = mesh.vertices[np.argmax(mesh.vertices[:, 2])]
    assert np.linalg.norm(highest[:2]) < 1e-9


def test_queen_is_revolved_with_a_domed_top_and_a_waist():
    mesh = parts.queen()
    radii = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    top = mesh.vertices[:, 2] > 3.6
    assert radii[top].max() < 0.85  # only the domed top reaches this high
    waist = np.abs(mesh.vertices[:, 2] - 0.45 * 3.9) < 0.05
    assert radii[waist].max() < 0.5 * radii.max()  # the stem is waisted
    assert radii.max() == pytest.approx(1.65, rel=1e-3)
    assert upper_dihedrals(mesh).max() < 45.0


def test_dome_shell_volume_is_a_hemispherical_shell():
    mesh = parts.dome_shell(diameter=50.0, thickness=2.0)
    expected = 2.0 / 3.0 * math.pi * (25.0 ** 3 - 23.0 ** 3)
    assert mesh.volume == pytest.approx(expected, rel=0.01)
    on_bed = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-12]
    radii = np.linalg.norm(on_bed[:, :2], axis=1)
    assert radii.min() == pytest.approx(23.0, rel=1e-3)  # it rests on its annular rim
    assert radii.max() == pytest.approx(25.0, rel=1e-3)


def test_flat_top_dome_volume_is_cylinder_plus_cap():
    mesh = parts.flat_top_dome(diameter=20.0, wall_height=4.0, cap_height=3.0)
    cap = math.pi * 3.0 * (3.0 * 10.0 ** 2 + 3.0 ** 2) / 6.0  # pi h (3 a^2 + h^2) / 6
    assert mesh.volume == pytest.approx(math.pi * 100.0 * 4.0 + cap, rel=0.01)


def test_cylinder_patch_is_an_open_developable_sheet():
    mesh = parts.cylinder_patch(radius=10.0, angle_deg=90.0, height=10.0)
    assert not mesh.is_watertight
    assert mesh.is_winding_consistent
    assert (mesh.face_normals[:, 2] > 0).all()
    axis_height = mesh.vertices[:, 2].max() - 10.0
    radii = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 2] - axis_height)
    assert radii == pytest.approx(10.0, abs=1e-9)
    assert mesh.area == pytest.approx(10.0 * math.pi / 2.0 * 10.0, rel=0.002)
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('target', [1000, 10000, 100000])
def test_subdivided_sphere_hits_its_face_target(target):
    mesh = parts.subdivided_sphere(target)
    assert abs(len(mesh.faces) - target) / target < 0.1
    assert mesh.is_watertight and mesh.volume > 0
