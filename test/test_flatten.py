# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 3 flattening: Eq. 2 on developable, flat and doubly curved layers; refusals."""

import logging

import numpy as np
import pytest
import trimesh

from curved_deposition.errors import PlanError
from curved_deposition.geometry import parts
from curved_deposition.geometry.flatten import (
    flatten, is_injective, METHODS, perimeter_distortion, signed_areas)

GEODESIC_METHODS = ('isomap', 'landmark_isomap', 'smacof')


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Two triangles per cell of an nu x nv vertex grid (row-major), anticlockwise in (u, v)."""
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])


def cylinder_patch(edge_mm=0.5):
    """Return the developable cylinder patch of parts.py (10 mm radius, 90 degrees, 10 mm tall)."""
    mesh = parts.cylinder_patch(edge_mm=edge_mm)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def spherical_cap(radius=25.0, subdivisions=4, z_min=0.3):
    """Icosphere faces with every corner above z_min * radius: an open cap, normals out."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    keep = (sphere.vertices[sphere.faces][:, :, 2] > z_min * radius).all(axis=1)
    return drop_unused(sphere.vertices, sphere.faces[keep])


def drop_unused(vertices, faces):
    """Remove vertices no face uses and renumber the faces."""
    used, inverse = np.unique(faces, return_inverse=True)
    return np.asarray(vertices)[used], inverse.reshape(faces.shape)


def flat_sheet(n=25, size=12.0, seed=1):
    """Make a jittered planar grid in z = 0 (mm): isometric flattening must keep it unchanged."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0.0, size, n), np.linspace(0.0, size, n), indexing='ij')
    xy = np.stack([u, v], axis=-1).reshape(-1, 2)
    inner = ((xy > 0) & (xy < size)).all(axis=1)
    xy[inner] += rng.uniform(-0.15, 0.15, (inner.sum(), 2)) * size / n
    return np.column_stack([xy, np.zeros(len(xy))]), grid_faces(n, n)


def edge_ratios(vertices, faces, uv):
    """Flat / 3D length of every face edge, (3m,)."""
    pairs = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    length_3d = np.linalg.norm(vertices[pairs[:, 0]] - vertices[pairs[:, 1]], axis=1)
    return np.linalg.norm(uv[pairs[:, 0]] - uv[pairs[:, 1]], axis=1) / length_3d


def test_perimeter_distortion_of_a_scaled_copy():
    vertices, faces = flat_sheet(n=6)
    total, per_face = perimeter_distortion(vertices, faces, 1.1 * vertices[:, :2])
    assert per_face.shape == (len(faces),)
    assert np.allclose(per_face, 0.1)
    assert total == pytest.approx(0.1 * len(faces))


def test_injective_only_without_flips_and_self_overlap():
    vertices, faces = flat_sheet(n=10)
    assert is_injective(vertices[:, :2], faces)
    assert not is_injective(vertices[:, :2] * [-1.0, 1.0], faces)
    # An annular strip wound 1.2 turns: no face flipped, but the strip lies over itself.
    r, t = np.meshgrid(np.linspace(5.0, 6.0, 3), np.linspace(0.0, 2.4 * np.pi, 80), indexing='ij')
    wound = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1).reshape(-1, 2)
    strip = grid_faces(3, 80)
    assert (signed_areas(wound, strip) > 0).all()
    assert not is_injective(wound, strip)


@pytest.mark.parametrize('method', ['arap', 'lscm'])
def test_cylinder_patch_is_exact_for_arap_and_lscm(method):
    vertices, faces = cylinder_patch()
    uv = flatten(vertices, faces, method)
    total, per_face = perimeter_distortion(vertices, faces, uv)
    # Measured on 1280 faces: total 3e-11 (arap), 5e-9 (lscm: its sparse solve's precision).
    assert total < 1e-6
    assert np.abs(edge_ratios(vertices, faces, uv) - 1.0).max() < 1e-9


@pytest.mark.parametrize('method', GEODESIC_METHODS)
def test_cylinder_patch_with_heat_geodesics_is_close(method):
    # Measured mean / p95 per face: isomap .046 / .17, landmark .037 / .14, smacof .036 / .16;
    # what is left is the heat method's ~1 % geodesic error, not the method.
    vertices, faces = cylinder_patch()
    _, per_face = perimeter_distortion(vertices, faces, flatten(vertices, faces, method))
    assert per_face.mean() < 0.06
    assert np.percentile(per_face, 95) < 0.2


# Measured mean per-face Eq. 2 on the 901-vertex cap: arap .051, lscm .102, isomap .059,
# landmark .061, smacof .022 (full) / .024 (sparse stress).
CAP_MEAN_BOUND = {'arap': 0.06, 'lscm': 0.12, 'isomap': 0.07, 'landmark_isomap': 0.07,
                  'smacof': 0.03}


@pytest.mark.parametrize('reverse', [False, True], ids=['outward', 'inward'])
@pytest.mark.parametrize('method', sorted(METHODS))
def test_spherical_cap_is_finite_not_mirrored_and_bounded(method, reverse):
    vertices, faces = spherical_cap()
    if reverse:
        faces = faces[:, ::-1]
    uv = flatten(vertices, faces, method)
    assert uv.shape == (len(vertices), 2)
    assert np.isfinite(uv).all()
    assert (signed_areas(uv, faces) > 0).all()
    assert is_injective(uv, faces)
    _, per_face = perimeter_distortion(vertices, faces, uv)
    assert per_face.mean() < CAP_MEAN_BOUND[method]


def test_sparse_smacof_on_a_large_layer_stays_close():
    vertices, faces = spherical_cap()
    uv = flatten(vertices, faces, 'smacof', landmarks=100, isomap_max_vertices=500)
    assert (signed_areas(uv, faces) > 0).all()
    assert perimeter_distortion(vertices, faces, uv)[1].mean() < CAP_MEAN_BOUND['smacof']


def test_isomap_above_its_limit_switches_to_landmarks(caplog):
    vertices, faces = spherical_cap(subdivisions=3)
    with caplog.at_level(logging.INFO, logger='curved_deposition.geometry.flatten'):
        uv = flatten(vertices, faces, 'isomap', landmarks=50, isomap_max_vertices=100)
    assert 'landmark_isomap' in caplog.text
    assert np.allclose(uv, flatten(vertices, faces, 'landmark_isomap', landmarks=50))


def rigid_residual(uv, xy):
    """RMS distance (mm) between uv (n, 2) and xy (n, 2) after the best rotation + translation."""
    a, b = uv - uv.mean(axis=0), xy - xy.mean(axis=0)
    u, _, vt = np.linalg.svd(a.T @ b)
    rotation = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return float(np.sqrt(((a @ rotation - b) ** 2).sum(axis=1).mean()))


@pytest.mark.parametrize('method', sorted(METHODS))
def test_flat_sheet_stays_isometric(method):
    vertices, faces = flat_sheet()
    uv = flatten(vertices, faces, method)
    # Measured RMS on the 12 mm sheet: arap, lscm ~1e-12 mm; smacof .08, isomap .15,
    # landmark .17 mm (the heat method's ~1 % distance error).
    bound = 1e-9 if method in ('arap', 'lscm') else 0.25
    assert rigid_residual(uv, vertices[:, :2]) < bound
    assert (signed_areas(uv, faces) > 0).all()


def cylinder_patch_with_hole():
    """Cut the faces within 3 mm of the middle of the cylinder patch: a disk with one hole."""
    vertices, faces = cylinder_patch(edge_mm=0.4)
    middle = vertices[np.argmin(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1))]
    centres = vertices[faces].mean(axis=1)
    return drop_unused(vertices, faces[np.linalg.norm(centres - middle, axis=1) > 3.0])


@pytest.mark.parametrize('method', sorted(METHODS))
def test_developable_patch_with_a_hole(method):
    vertices, faces = cylinder_patch_with_hole()
    uv = flatten(vertices, faces, method, landmarks=100)
    _, per_face = perimeter_distortion(vertices, faces, uv)
    if method in ('arap', 'lscm'):
        assert per_face.max() < 1e-9
        assert (signed_areas(uv, faces) > 0).all()
    else:
        # Geodesics bend around the hole, which MDS cannot keep: measured mean .073-.107 and
        # 12-27 of 1642 faces folded over beside the hole.
        assert per_face.mean() < 0.13
        assert (signed_areas(uv, faces) <= 0).mean() < 0.03


def test_unknown_method_is_refused():
    vertices, faces = flat_sheet(n=5)
    with pytest.raises(PlanError, match='unknown flattening method'):
        flatten(vertices, faces, 'tutte')


def two_sheets_sharing_an_edge():
    """Three triangles on one edge: a non-manifold fin."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]])
    return vertices, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])


def two_components():
    vertices, faces = flat_sheet(n=4)
    return (np.vstack([vertices, vertices + [20.0, 0.0, 0.0]]),
            np.vstack([faces, faces + len(vertices)]))


def inconsistent_winding():
    vertices, faces = flat_sheet(n=4)
    faces = faces.copy()
    faces[0] = faces[0, ::-1]
    return vertices, faces


def torus_with_a_hole():
    torus = trimesh.creation.torus(major_radius=10.0, minor_radius=3.0)
    return torus.vertices, torus.faces[1:]


@pytest.mark.parametrize('mesh, message', [
    (lambda: (trimesh.creation.icosphere(2).vertices, trimesh.creation.icosphere(2).faces),
     'closed surface'),
    (two_sheets_sharing_an_edge, 'non-manifold'),
    (two_components, '2 connected components'),
    (inconsistent_winding, 'winding is inconsistent'),
    (torus_with_a_hole, 'genus 1'),
    (lambda: (flat_sheet(n=4)[0], np.vstack([flat_sheet(n=4)[1], [[0, 1, 2]]])),
     'degenerate'),
])
def test_not_a_disk_is_refused(mesh, message):
    vertices, faces = mesh()
    with pytest.raises(PlanError, match=message):
        flatten(vertices, faces, 'arap')
