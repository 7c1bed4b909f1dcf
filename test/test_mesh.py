# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Stage 1: every supported format loads, each repair is reported, each defect is refused."""

import io
from pathlib import Path
import struct
import zipfile

import numpy as np
import pytest
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import MeshError, PlanError
from curved_deposition.geometry import parts
from curved_deposition.geometry.mesh import face_heights, load_part, up_rotation, validate_mesh

DATA = Path(__file__).resolve().parent / 'data'
CONFIG = PlannerConfig.load()


@pytest.fixture(scope='module')
def ball() -> trimesh.Trimesh:
    """Return a small closed test part (a 4 mm geodesic ball, ~700 faces)."""
    return parts.sphere(diameter=4.0, edge_mm=0.4)


def soup(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Return the mesh as an STL stores it: three separate corners per triangle."""
    return trimesh.Trimesh(mesh.vertices[mesh.faces].reshape(-1, 3),
                           np.arange(3 * len(mesh.faces)).reshape(-1, 3), process=False)


def write_binary_stl(path: Path, mesh: trimesh.Trimesh, header: bytes) -> Path:
    """Write a binary STL with the given 80-byte header text (e.g. starting with 'solid').

    Facet normals are left zero, as many writers do; readers take the winding.
    """
    records = np.zeros(len(mesh.faces), dtype=[('normal', '<f4', 3), ('corners', '<f4', (3, 3)),
                                               ('attribute', '<u2')])
    records['corners'] = mesh.vertices[mesh.faces]
    path.write_bytes(header.ljust(80)[:80] + np.uint32(len(mesh.faces)).tobytes()
                     + records.tobytes())
    return path


def validated(mesh: trimesh.Trimesh, **overrides) -> tuple[trimesh.Trimesh, list]:
    """Run validate_mesh with the default config (plus overrides)."""
    return validate_mesh(mesh, CONFIG.with_overrides(**overrides), 'part.stl')


def refuse(mesh: trimesh.Trimesh, pattern: str) -> str:
    """Assert that validate_mesh refuses the mesh with a one-line message matching pattern."""
    with pytest.raises(MeshError, match=pattern) as info:
        validated(mesh)
    message = str(info.value)
    assert message.startswith('part.stl: ') and '\n' not in message
    return message


def assert_same_solid(mesh: trimesh.Trimesh, expected: trimesh.Trimesh, rel: float = 1e-6):
    """Assert a loaded mesh is the expected closed, outward solid."""
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(expected.volume, rel=rel)
    assert mesh.bounds == pytest.approx(expected.bounds, abs=1e-5)


# --- formats ------------------------------------------------------------------------------

@pytest.mark.parametrize('header', [b'binary STL written by the tests', b'solid part (binary)'])
def test_binary_stl_round_trips_whatever_the_header_says(tmp_path, ball, header):
    path = write_binary_stl(tmp_path / 'part.stl', ball, header)
    part = load_part(path, CONFIG)
    assert len(part.mesh.faces) == len(ball.faces)
    assert part.repairs == []
    assert_same_solid(part.mesh, ball)


@pytest.mark.parametrize('file_type, name', [('stl_ascii', 'part.stl'), ('obj', 'part.obj'),
                                             ('ply', 'part.ply'), ('3mf', 'part.3mf')])
def test_text_and_other_formats_round_trip(tmp_path, ball, file_type, name):
    path = tmp_path / name
    ball.export(str(path), file_type=file_type)
    part = load_part(path, CONFIG)
    assert len(part.mesh.faces) == len(ball.faces)
    assert len(part.mesh.vertices) == len(ball.vertices)
    assert part.repairs == []
    assert_same_solid(part.mesh, ball)


def test_ascii_ply_round_trips(tmp_path, ball):
    path = tmp_path / 'part.ply'
    path.write_bytes(trimesh.exchange.ply.export_ply(ball, encoding='ascii'))
    assert_same_solid(load_part(path, CONFIG).mesh, ball)


def test_obj_with_quads_and_texture_seams_is_triangulated_and_welded():
    part = load_part(DATA / 'cube_quads_uv.obj', CONFIG)
    assert (len(part.mesh.vertices), len(part.mesh.faces)) == (8, 12)
    assert part.mesh.volume == pytest.approx(1000.0)
    assert part.repairs == []


def test_3mf_in_inches_is_converted_to_millimetres(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    source = zipfile.ZipFile(io.BytesIO(box.export(file_type='3mf')))
    path = tmp_path / 'inch.3mf'
    with zipfile.ZipFile(path, 'w') as target:
        for item in source.namelist():
            data = source.read(item)
            if item.endswith('.model'):
                data = data.replace(b'unit="millimeter"', b'unit="inch"')
            target.writestr(item, data)
    part = load_part(path, CONFIG)
    assert part.mesh.extents == pytest.approx([25.4, 50.8, 76.2])
    assert any('unit' in line for line in part.repairs)


def test_3mf_objects_are_placed_by_their_build_transforms(tmp_path):
    scene = trimesh.Scene()
    for offset in ([0.0, 0.0, 0.0], [10.0, 0.0, 0.0]):
        scene.add_geometry(trimesh.creation.box(),
                           transform=trimesh.transformations.translation_matrix(offset))
    (tmp_path / 'plate.3mf').write_bytes(scene.export(file_type='3mf'))
    part = load_part(tmp_path / 'plate.3mf', CONFIG)
    assert part.mesh.bounds == pytest.approx(np.array([[-0.5, -0.5, -0.5], [10.5, 0.5, 0.5]]))
    assert part.mesh.body_count == 2 and part.mesh.volume == pytest.approx(2.0)


def test_part_keeps_its_own_frame(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    box.apply_translation([5.0, 6.0, 7.0])
    box.export(str(tmp_path / 'box.stl'))
    assert load_part(tmp_path / 'box.stl', CONFIG).mesh.bounds == pytest.approx(box.bounds)


def test_y_up_part_is_turned_z_up_right_handed(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    box.apply_translation([0.5, 1.0, 1.5])  # x in [0, 1], y in [0, 2], z in [0, 3]
    box.export(str(tmp_path / 'y_up.stl'))
    mesh = load_part(tmp_path / 'y_up.stl', CONFIG.with_overrides(up_axis='y')).mesh
    assert mesh.bounds == pytest.approx(np.array([[0, -3, 0], [1, 0, 2]]))  # +Y -> +Z
    assert mesh.volume == pytest.approx(6.0)
    rotation = up_rotation('y')
    assert rotation @ [0.0, 1.0, 0.0] == pytest.approx([0.0, 0.0, 1.0])
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_unknown_up_axis_is_refused():
    with pytest.raises(PlanError, match='up_axis'):
        up_rotation('x')


# --- files refused before reading ---------------------------------------------------------

def test_missing_file_is_refused(tmp_path):
    with pytest.raises(MeshError, match=r'^nothing\.stl: no such file'):
        load_part(tmp_path / 'nothing.stl', CONFIG)


def test_directory_is_refused(tmp_path):
    (tmp_path / 'folder.stl').mkdir()
    with pytest.raises(MeshError, match='not a regular file'):
        load_part(tmp_path / 'folder.stl', CONFIG)


def test_unsupported_format_is_refused(tmp_path):
    (tmp_path / 'part.step').write_text('ISO-10303-21;\n')
    with pytest.raises(MeshError, match=r"unsupported format '\.step'.*STL, OBJ, PLY or 3MF"):
        load_part(tmp_path / 'part.step', CONFIG)


def test_too_large_file_is_refused(tmp_path, ball):
    path = write_binary_stl(tmp_path / 'big.stl', ball, b'binary')
    with pytest.raises(MeshError, match=r'big\.stl: file is 0\.0 MiB, above max_file_mb'):
        load_part(path, CONFIG.with_overrides(max_file_mb=0.001))


def test_too_many_faces_are_refused(tmp_path, ball):
    path = write_binary_stl(tmp_path / 'big.stl', ball, b'binary')
    with pytest.raises(MeshError, match=rf'{len(ball.faces)} faces exceed max_faces = 100'):
        load_part(path, CONFIG.with_overrides(max_faces=100))


def test_binary_stl_face_count_is_checked_from_its_header(tmp_path):
    # 200 all-zero triangles would be refused as degenerate if they were parsed first.
    path = tmp_path / 'zeros.stl'
    path.write_bytes(bytes(80) + struct.pack('<I', 200) + bytes(50 * 200))
    with pytest.raises(MeshError, match=r'zeros\.stl: 200 faces exceed max_faces = 100'):
        load_part(path, CONFIG.with_overrides(max_faces=100))


def test_truncated_binary_stl_is_refused(tmp_path, ball):
    path = write_binary_stl(tmp_path / 'cut.stl', ball, b'binary')
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(MeshError, match=rf'announces {len(ball.faces)} triangles .* truncated'):
        load_part(path, CONFIG)


def test_unreadable_ply_is_refused(tmp_path):
    (tmp_path / 'noise.ply').write_bytes(np.random.default_rng(1).bytes(600))
    with pytest.raises(MeshError, match=r'noise\.ply: cannot read the file as PLY'):
        load_part(tmp_path / 'noise.ply', CONFIG)


@pytest.mark.parametrize('content', [b'solid empty\nendsolid empty\n',
                                     b'empty binary'.ljust(80) + bytes(4)])
def test_empty_stl_is_refused(tmp_path, content):
    (tmp_path / 'empty.stl').write_bytes(content)
    with pytest.raises(MeshError, match='holds no triangles'):
        load_part(tmp_path / 'empty.stl', CONFIG)


def test_nan_coordinates_are_refused(tmp_path, ball):
    broken = ball.copy()
    broken.vertices[3] = [np.nan, 0.0, np.inf]
    path = write_binary_stl(tmp_path / 'nan.stl', broken, b'binary')
    copies = int((ball.faces == 3).any(axis=1).sum())  # an STL stores a corner once per face
    with pytest.raises(MeshError, match=rf'nan\.stl: {copies} vertices with NaN or infinite'):
        load_part(path, CONFIG)


# --- repairs ------------------------------------------------------------------------------

def test_clean_mesh_needs_no_repair(ball):
    mesh, repairs = validated(soup(ball))
    assert repairs == []
    assert_same_solid(mesh, ball)


def test_close_vertices_are_merged_and_reported(ball):
    mesh = soup(trimesh.creation.box())
    mesh.vertices[0] += 2e-7
    repaired, repairs = validated(mesh)
    assert repairs == ['merged 1 vertex closer than 1e-06 mm to another']
    assert_same_solid(repaired, trimesh.creation.box())


def test_repeated_vertex_and_duplicate_faces_are_dropped(ball):
    faces = np.vstack([ball.faces, [[0, 0, 1]], ball.faces[:2]])
    repaired, repairs = validated(trimesh.Trimesh(ball.vertices, faces, process=False))
    assert repairs == ['dropped 1 degenerate face with a repeated vertex',
                       'dropped 2 duplicate faces']
    assert_same_solid(repaired, ball)


def test_zero_area_face_is_retriangulated_with_its_neighbour(ball):
    vertices = ball.vertices.copy()
    a, b, d = ball.faces[0]
    c = len(vertices)
    vertices = np.vstack([vertices, (vertices[a] + vertices[b]) / 2.0])  # c on edge ab
    faces = np.vstack([[[a, c, d], [c, b, d], [a, b, c]], ball.faces[1:]])  # T-junction + cap
    broken = trimesh.Trimesh(vertices, faces, process=False)
    assert broken.is_watertight and face_heights(vertices, faces)[0].min() < 1e-12
    repaired, repairs = validated(broken)
    assert repairs == ['retriangulated 1 zero-area face with neighbours']
    assert face_heights(repaired.vertices, repaired.faces)[0].min() > 1e-3
    assert_same_solid(repaired, ball)


def test_every_face_degenerate_is_refused():
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    refuse(flat, 'every triangle is degenerate')


def test_inconsistent_winding_is_fixed(ball):
    faces = ball.faces.copy()
    faces[100:110] = faces[100:110, ::-1]
    repaired, repairs = validated(trimesh.Trimesh(ball.vertices, faces, process=False))
    assert repairs[0].startswith('made the winding of ')
    assert_same_solid(repaired, ball)


def test_inside_out_mesh_is_flipped(ball):
    repaired, repairs = validated(trimesh.Trimesh(ball.vertices, ball.faces[:, ::-1]))
    assert repairs == [f'flipped the inside-out mesh (signed volume {-ball.volume:.4g} mm^3)']
    assert_same_solid(repaired, ball)


def test_small_holes_are_filled(ball):
    fan = np.flatnonzero((ball.faces == 0).any(axis=1))  # the faces around vertex 0
    keep = np.setdiff1d(np.arange(len(ball.faces)), np.append(fan, 300))  # and one lone face
    holed = trimesh.Trimesh(ball.vertices, ball.faces[keep], process=False)
    repaired, repairs = validated(holed)
    assert repairs == [f'filled 2 small holes (3, {len(fan)} edges)']
    assert_same_solid(repaired, ball, rel=1e-3)


# --- defects refused ----------------------------------------------------------------------

def test_large_hole_is_refused(ball):
    keep = ball.triangles_center[:, 2] < ball.bounds[1, 2] - 0.8
    refuse(trimesh.Trimesh(ball.vertices, ball.faces[keep]),
           r'not watertight after repair: 1 open boundary loop \(largest \d\d+ edges\); '
           'close the holes in your CAD tool')


def test_loose_triangles_are_refused():
    corners = np.random.default_rng(2).random((5, 3, 3))
    loose = trimesh.Trimesh(corners.reshape(-1, 3), np.arange(15).reshape(-1, 3), process=False)
    refuse(loose, r'5 open boundary loops \(largest 3 edges\); they border loose triangles')


def test_flat_sheet_is_refused():
    sheet = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    refuse(sheet, 'enclose no volume')


def test_non_manifold_edge_is_refused():
    first = trimesh.creation.box()
    second = trimesh.creation.box()
    second.apply_translation([1.0, 1.0, 0.0])  # touches the first along one vertical edge
    refuse(trimesh.util.concatenate([first, second]),
           r'1 edge shared by more than two faces \(non-manifold\), the first at \(0\.500, 0\.500')


def test_non_orientable_surface_is_refused():
    count, t = 24, np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    centre = np.stack([10.0 * np.cos(t), 10.0 * np.sin(t), np.zeros(count)], axis=1)
    across = np.stack([np.cos(t / 2) * np.cos(t), np.cos(t / 2) * np.sin(t), np.sin(t / 2)],
                      axis=1)
    vertices = np.vstack([centre - across, centre + across])  # row 0: i, row 1: count + i
    i = np.arange(count)
    j = (i + 1) % count
    low, high = i, i + count
    next_low = np.where(j == 0, count, j)  # the half twist: the seam joins low to high
    next_high = np.where(j == 0, 0, j + count)
    faces = np.vstack([np.stack([low, next_low, high], axis=1),
                       np.stack([high, next_low, next_high], axis=1)])
    refuse(trimesh.Trimesh(vertices, faces, process=False), 'cannot be oriented consistently')


def test_separate_bodies_are_kept(ball):
    other = ball.copy()
    other.apply_translation([10.0, 0.0, 0.0])
    repaired, repairs = validated(trimesh.util.concatenate([ball, other]))
    assert repairs == []
    assert repaired.volume == pytest.approx(2.0 * ball.volume)


def test_cavity_is_kept_and_an_inverted_file_flipped_as_a_whole(ball):
    shell = parts.sphere(diameter=8.0, edge_mm=0.8)
    shell.apply_translation([0.0, 0.0, -2.0])  # the 4 mm ball sits inside, clear of the wall
    cavity = trimesh.Trimesh(ball.vertices, ball.faces[:, ::-1])
    hollow = trimesh.util.concatenate([shell, cavity])
    repaired, repairs = validated(hollow)
    assert repairs == []
    assert repaired.volume == pytest.approx(shell.volume - ball.volume)
    inverted = trimesh.Trimesh(hollow.vertices, hollow.faces[:, ::-1])
    repaired, repairs = validated(inverted)
    assert repairs[0].startswith('flipped 2 inside-out bodies of 2')
    assert repaired.volume == pytest.approx(shell.volume - ball.volume)


def test_outward_shell_inside_another_is_refused(ball):
    shell = parts.sphere(diameter=8.0, edge_mm=0.8)
    shell.apply_translation([0.0, 0.0, -2.0])
    refuse(trimesh.util.concatenate([shell, ball]), 'body 2 lies inside body 1 and faces the same')


def test_overlapping_bodies_are_refused(ball):
    other = ball.copy()
    other.apply_translation([2.0, 0.0, 0.0])
    refuse(trimesh.util.concatenate([ball, other]), 'bodies 1 and 2 overlap')
