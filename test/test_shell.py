# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Shell mode (issue 12): open surfaces printed as one continuous climbing wall."""

import json
from pathlib import Path

import igl
import numpy as np
import pytest
from scipy.spatial import cKDTree
import trimesh

from curved_deposition.cli import main
from curved_deposition.config import PlannerConfig
from curved_deposition.errors import MeshError, PlanError
from curved_deposition.geometry import parts
from curved_deposition.geometry.mesh import load_part
from curved_deposition.geometry.meshtools import resample_polyline, sample_segments
from curved_deposition.geometry.shell import lay_on_surface, Walk
from curved_deposition.pipeline import plan_mesh
from curved_deposition.robot.joints import plan_joints

SHELL = PlannerConfig.load(mode='shell')
PLANS = {}
SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'meshes'
# the shared open parts and the layer height each is planned at (they are 10-400 mm across)
# on the sea shell's 89 mm long, narrowing tube the heat-method distance, which spaces the
# turns where it cannot be interpolated to a top, runs up to 12 % wide (p95 0.446 mm)
SLACK = {'sea_shell': 0.15}
SHARED_PARTS = {'b_spherical_cap_open_DERIVED.stl': 0.4,
                'b_nonplanar_part_on_custom_base.obj': 2.0,
                'b_vase_simple_open.stl': 4.0, 'b_costa_minimal_surface_open.obj': 6.0}


def planned(name):
    """Plan each open part once per session in shell mode (the planner is deterministic)."""
    if name not in PLANS:
        mesh = parts.OPEN_PARTS[name]()
        PLANS[name] = (mesh, plan_mesh(mesh, SHELL))
    return PLANS[name]


def surface_distances(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Distances (k,) mm from points to the surface mesh."""
    return np.sqrt(igl.point_mesh_squared_distance(
        np.ascontiguousarray(points), np.ascontiguousarray(mesh.vertices, dtype=float),
        np.ascontiguousarray(mesh.faces, dtype=np.int64))[0])


def covered(mesh: trimesh.Trimesh, points: np.ndarray, radius: float) -> float:
    """Share of 20 000 random surface samples within ``radius`` mm of the path polyline."""
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    dense = resample_polyline(points, radius / 20.0)
    return float(np.mean(cKDTree(dense).query(samples)[0] <= radius))


@pytest.mark.parametrize('name', sorted(parts.OPEN_PARTS))
def test_open_part_is_one_wall_on_the_surface(name):
    mesh, plan = planned(name)
    summary, path = plan.summary, plan.toolpath
    assert summary['mode'] == 'shell'
    if name in ('sheet_with_hole', 'y_sheet'):  # a hole or a fork splits the turns: branches
        assert summary['branches'] > 1
        assert 0 < summary['travel_moves'] <= summary['branches'] - 1
        hops = np.flatnonzero(~path.extrude)  # lifted over the printed wall, off the surface
        assert surface_distances(mesh, path.points[hops]).max() >= SHELL.travel_lift_mm - 1e-6
    else:
        assert summary['branches'] == 1 and summary['travel_moves'] == 0
    assert surface_distances(mesh, path.points[path.extrude]).max() <= 0.05
    steps = path.steps[path.extrude[1:]]
    assert steps.max() <= SHELL.path_spacing_mm + 1e-9
    tilt = np.degrees(np.arccos(np.clip(path.axes[:, 2], -1, 1)))
    assert np.allclose(np.linalg.norm(path.axes, axis=1), 1.0)
    assert tilt.max() <= SHELL.max_tilt_deg + 1e-6
    assert abs(summary['area_ratio'] - 1.0) <= 0.05, summary['area_ratio']


@pytest.mark.parametrize('name', sorted(parts.OPEN_PARTS))
def test_wall_turns_stay_within_the_layer_height_limits(name):
    mesh, plan = planned(name)
    beads = plan.summary['bead_height_mm']
    assert beads['samples'] >= 0.25 * len(plan.toolpath.points)  # away from ends and rims
    assert SHELL.min_layer_height_mm <= beads['min'] <= beads['max'] <= SHELL.max_layer_height_mm
    slack = SLACK.get(name, 0.1)
    assert abs(beads['p95'] - SHELL.layer_height_mm) <= slack * SHELL.layer_height_mm


@pytest.mark.parametrize('name', sorted(parts.OPEN_PARTS))
def test_the_bead_covers_the_surface(name):
    mesh, plan = planned(name)
    half_bead = 0.5 * plan.summary['bead_height_mm']['max']
    assert covered(mesh, plan.toolpath.points, half_bead) >= 0.98


def test_the_spiral_climbs_without_a_seam():
    mesh, plan = planned('open_cylinder')
    path = plan.toolpath
    assert (np.diff(path.layer) >= 0).all()
    z = path.points[:, 2]
    assert np.all(np.diff(z[path.layer == 10]) >= -1e-3)  # a climbing turn never steps down
    assert z[0] == pytest.approx(0.5 * plan.summary['bead_height_mm']['mean'], abs=0.02)
    assert z[-1] == pytest.approx(20.0 - 0.5 * plan.summary['bead_height_mm']['mean'], abs=0.02)


def test_two_walls_lie_side_by_side_about_the_surface():
    mesh = parts.open_cylinder(diameter=20.0, height=5.0)
    plan = plan_mesh(mesh, SHELL.with_overrides(walls=2))
    two = plan.toolpath
    assert two.travel_moves == 0
    rings = 2 * plan.summary['turns']  # each turn printed as two rings
    assert two.length_mm == pytest.approx(rings * np.pi * 20.0, rel=0.02)
    offset = surface_distances(mesh, two.points)
    assert np.allclose(offset, 0.5 * SHELL.path_spacing_mm, atol=0.01)
    radial = np.linalg.norm(two.points[:, :2], axis=1)
    assert (radial > 10.0).any() and (radial < 10.0).any()


def test_the_start_boundary_can_be_given():
    mesh = parts.open_cylinder(height=5.0)
    plan = plan_mesh(mesh, SHELL.with_overrides(start_boundary='1'))
    assert plan.summary['start_boundary'] == 1
    assert plan.toolpath.points[0, 2] > 4.0  # started from the top rim, loop 1
    with pytest.raises(PlanError, match='start_boundary must be'):
        plan_mesh(mesh, SHELL.with_overrides(start_boundary='2'))


def test_a_thin_closed_shell_is_printed_along_its_mid_surface():
    config = SHELL.with_overrides(layer_height_mm=1.0, min_layer_height_mm=0.5,
                                  max_layer_height_mm=1.5)
    plan = plan_mesh(parts.dome_shell(diameter=50.0, thickness=2.0), config)  # radii 25 and 23
    assert plan.summary['mid_surface'] and plan.summary['travel_moves'] == 0
    radius = np.linalg.norm(plan.toolpath.points, axis=1)
    assert np.abs(radius - 24.0).max() <= 0.05
    assert abs(plan.summary['area_ratio'] - 1.0) <= 0.05


def test_shell_mode_refuses_thick_solids():
    with pytest.raises(PlanError, match='closed and 3.[12][0-9]* mm thick'):
        plan_mesh(parts.sphere(), SHELL)
    with pytest.raises(PlanError, match='mode must be one of'):
        plan_mesh(parts.open_cylinder(height=3.0), SHELL.with_overrides(mode='spiral'))


def test_several_surfaces_are_walls_printed_in_turn_with_lifted_travel():
    tall = parts.open_cylinder(diameter=8.0, height=10.0)      # inside the short wide one
    short = parts.open_cylinder(diameter=20.0, height=3.0)
    aside = parts.wavy_vase(diameter=12.0, height=6.0).apply_translation([30.0, 0.0, 0.0])
    mesh = trimesh.util.concatenate([tall, short, aside])
    plan = plan_mesh(mesh, SHELL)
    summary, path = plan.summary, plan.toolpath
    assert summary['surfaces'] == 3 and summary['clearance_conflicts'] == 0
    assert summary['travel_moves'] == 2 and summary['travel_length_mm'] > 0
    travel = ~path.extrude
    travel[0] = False
    wall = np.cumsum(travel & ~np.roll(travel, 1))  # the travel moves before each point
    heights = [path.points[(wall == k) & ~travel, 2].max() for k in range(3)]
    assert heights == sorted(heights)  # the lowest top first: a later wall never passes under
    for k in (1, 2):  # up from the wall's end, across, down onto the next wall
        hop = np.flatnonzero((wall == k) & travel)
        rise = path.points[hop, 2].max() - path.points[hop[0] - 1, 2]
        assert len(hop) >= 3 and rise >= SHELL.travel_lift_mm - 1e-9
    assert path.steps.max() <= SHELL.path_spacing_mm + 1e-9
    for part in (tall, short, aside):
        near = surface_distances(part, path.points[path.extrude]) <= 0.05
        assert covered(part, path.points[path.extrude][near], 0.3) >= 0.98


def test_a_surface_that_cannot_be_printed_is_named():
    low = trimesh.Trimesh([[40, 0, 0], [80, 0, 0], [80, 0, 0.15], [40, 0, 0.15]],
                          [[0, 1, 2], [0, 2, 3]])  # 6 mm^2, under half a bead high
    with pytest.raises(PlanError, match=r'surface 2 of 2 \(6 mm\^2, x 40.0..80.0.*nothing.*delet'):
        plan_mesh(trimesh.util.concatenate([parts.open_cylinder(height=20.0), low]), SHELL)


def test_tiny_fragments_are_dropped_and_listed():
    speck = trimesh.Trimesh([[40, 0, 0], [40.5, 0, 0], [40, 0, 0.5]], [[0, 1, 2]])
    plan = plan_mesh(trimesh.util.concatenate([parts.open_cylinder(height=5.0), speck]), SHELL)
    assert any('dropped 1 tiny fragment' in line for line in plan.summary['repairs'])
    assert plan.summary['travel_moves'] == 0 and plan.toolpath.points[:, 0].max() < 11.0


def test_pinched_vertices_are_split():
    one = parts.open_cone(height=5.0)      # a rim vertex at (15, 0, 0)
    two = one.copy().apply_translation([30.0, 0.0, 0.0])  # and one at (15, 0, 0): a pinch
    plan = plan_mesh(trimesh.util.concatenate([one, two]), SHELL)
    assert any('split 1 pinched vertex' in line for line in plan.summary['repairs'])
    assert plan.summary['surfaces'] == 2 and plan.summary['travel_moves'] == 1


def test_open_surfaces_stay_refused_in_solid_mode():
    with pytest.raises(MeshError, match='not watertight'):
        plan_mesh(parts.open_cylinder(height=3.0), PlannerConfig.load())


def test_cli_shell_mode_writes_the_plan_folder(tmp_path, capsys):
    part = tmp_path / 'cone.stl'
    parts.open_cone(height=4.0).export(part)
    out = tmp_path / 'out'
    code = main(['plan', str(part), '--mode', 'shell', '--out', str(out),
                 '--layer-height', '0.8', '--min-layer-height', '0.6', '--max-layer-height', '1',
                 '--gcode', str(out / 'part.gcode'), '--poses', str(out / 'poses.csv')])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['mode'] == 'shell' and summary['travel_moves'] == 0
    assert set(summary['bead_height_mm']) >= {'min', 'max', 'p95'}
    assert 0.6 <= summary['bead_height_mm']['min'] <= summary['bead_height_mm']['max'] <= 1.0
    for name in ('toolpath.csv', 'preview.png', 'viewer.html', 'part.gcode', 'poses.csv'):
        assert (out / name).stat().st_size > 0, name
    rows = (out / 'toolpath.csv').read_text().splitlines()
    assert len(rows) == summary['path_points'] + 1
    assert main(['plan', str(part), '--mode', 'shell', '--walls', '0', '--out', str(out)]) == 2
    assert 'walls' in capsys.readouterr().err


@pytest.mark.skipif(not SHARED.is_dir(), reason=f'shared test meshes not present at {SHARED}')
@pytest.mark.parametrize('name', sorted(SHARED_PARTS))
def test_shared_open_parts_plan_in_shell_mode(name):
    height = SHARED_PARTS[name]
    config = SHELL.with_overrides(layer_height_mm=height, min_layer_height_mm=0.5 * height,
                                  max_layer_height_mm=1.5 * height)
    mesh = load_part(SHARED / name, config).mesh
    plan = plan_mesh(mesh, config)
    beads = plan.summary['bead_height_mm']
    assert plan.summary['path_points'] > 1000
    assert surface_distances(mesh, plan.toolpath.points[plan.toolpath.extrude]).max() <= 0.05
    assert 0.5 * height <= beads['p5'] <= beads['p95'] <= 1.5 * height
    assert plan.summary['travel_moves'] <= plan.summary['branches'] - 1


@pytest.mark.parametrize('robot', ['ur5', 'hexapod'])
def test_a_wall_gets_a_robot_trajectory(robot):
    config = SHELL.with_overrides(layer_height_mm=0.8, min_layer_height_mm=0.6,
                                  max_layer_height_mm=1.0)
    plan = plan_mesh(parts.hemisphere_cap(diameter=10.0), config)  # tilts up to the limit
    joints = plan_joints(plan.toolpath, robot).summary()
    assert joints['limits_ok'] and not joints['unreachable']
    assert joints['max_path_deviation_mm'] <= 0.1


def test_a_walk_across_a_gap_is_laid_as_a_bridge():
    """A deposited hop over a gap in the surface (issue 24's broadcast error) is split straight.

    Midpoints of the hop project to one side or the other, so halving never shortens it; it
    used to leave more points than projected frames (a ValueError in lay_on_surface).
    """
    strips = trimesh.util.concatenate([
        trimesh.Trimesh([[0, 0, 0], [10, 0, 0], [10, 0, 10], [0, 0, 10]],
                        [[0, 1, 2], [0, 2, 3]]).apply_translation([dx, 0, 0])
        for dx in (0.0, 13.0)])
    points = resample_polyline(np.array([[5.0, 0.0, 5.0], [18.0, 0.0, 5.0]]), 0.36)
    count = len(points)
    walk = Walk(points=points + [0.0, 0.5, 0.0], labels=np.zeros(count, dtype=np.int64),
                extrude=np.ones(count, dtype=bool), offsets=np.zeros(count),
                bead_heights=np.zeros(0))
    field = strips.vertices[:, 2].copy()
    path = lay_on_surface(walk, np.asarray(strips.vertices, dtype=float),
                          np.asarray(strips.faces, dtype=np.int64), field, SHELL)
    assert path.extrude[1:].all()
    assert path.steps.max() <= SHELL.path_spacing_mm + 1e-9
    assert path.length_mm == pytest.approx(13.0, abs=0.01)
    on_surface = surface_distances(strips, path.points) <= 1e-6
    assert on_surface.sum() >= len(points) - 10  # only the bridge over the 3 mm gap is off it
    assert np.isfinite(path.axes).all() and np.allclose(path.axes, [0.0, 0.0, 1.0], atol=1e-6)


def fuzz_surface(rng: np.random.Generator, kind: str) -> tuple:
    """Draw a random open surface of a kind: the mesh and its holes (rim loops inside a sheet)."""
    if kind == 'spiral':
        return parts.spiral_sheet(turns=rng.uniform(0.8, 1.8), inner_radius=rng.uniform(4, 7),
                                  pitch=rng.uniform(5, 8), height=rng.uniform(5, 8)), 0
    if kind == 'shell':
        return parts.sea_shell(size=rng.uniform(10, 14), whorls=rng.uniform(1.5, 2.5),
                               tube=rng.uniform(0.25, 0.4)), 0
    if kind == 'vase':  # inward normals
        return parts.wavy_vase(diameter=rng.uniform(12, 24), height=rng.uniform(3, 6),
                               waves=int(rng.integers(3, 9)),
                               amplitude=rng.uniform(0.3, 1.5)).invert(), 0
    return parts.sheet_with_hole(width=rng.uniform(16, 24), height=rng.uniform(10, 14),
                                 hole_diameter=rng.uniform(4, 6),
                                 wave_amplitude=rng.uniform(0.5, 2.0)), 1


FUZZ_KINDS = ('spiral', 'shell', 'vase', 'sheet')


def fuzz_case(seed: int) -> tuple:
    """Seeded file content: one surface, one with defects, or several side by side.

    Returns the mesh as a file would hold it, the clean surfaces and the holes in all.
    """
    rng = np.random.default_rng(seed)
    count = 1 if seed % 3 < 2 else int(rng.integers(2, 4))
    drawn = [fuzz_surface(rng, FUZZ_KINDS[(seed + k) % len(FUZZ_KINDS)]) for k in range(count)]
    clean, x = [], 0.0
    for mesh, _ in drawn:
        low, high = mesh.bounds
        clean.append(mesh.apply_translation([x - low[0], rng.uniform(-5, 5), -low[2]]))
        x += high[0] - low[0] + rng.uniform(3.0, 15.0)
    mesh = trimesh.util.concatenate(clean) if count > 1 else clean[0]
    if seed % 3 == 1:
        mesh = parts.with_defects(mesh, share=rng.uniform(0.02, 0.08), seed=seed)
    return mesh, clean, sum(holes for _, holes in drawn)


def bead_coverage(mesh: trimesh.Trimesh, path, radius: float) -> float:
    """Share of 20 000 random surface samples within ``radius`` mm of a depositing move."""
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    moves = np.flatnonzero(path.extrude[1:])
    dense = sample_segments(path.points[moves], path.points[moves + 1], radius / 20.0)
    return float(np.mean(cKDTree(dense).query(samples)[0] <= radius))


@pytest.mark.parametrize('seed', range(8))
def test_fuzz_open_surfaces_plan_or_are_refused_in_one_line(seed):
    mesh, clean, holes = fuzz_case(seed)
    try:
        plan = plan_mesh(mesh, SHELL)
    except PlanError as exc:  # a refusal names what to fix, in one line
        assert '\n' not in str(exc) and len(str(exc)) < 300
        pytest.fail(f'refused: {exc}')  # none of these generated surfaces should be
    summary, path = plan.summary, plan.toolpath
    assert summary['surfaces'] == len(clean)
    walls = summary.get('walls_per_surface', [summary])
    if all(wall['interpolated_to_top'] for wall in walls):
        assert summary['travel_moves'] <= len(clean) + holes - 1
    else:  # turns following the start distance may still split at a hole (issue 24: open)
        assert summary['travel_moves'] <= summary['branches'] - 1
    beads = summary['bead_height_mm']
    assert SHELL.min_layer_height_mm <= beads['min'] <= beads['max'] <= SHELL.max_layer_height_mm
    assert bead_coverage(trimesh.util.concatenate(clean), path, 0.3) >= 0.98
    assert path.steps[path.extrude[1:]].max() <= SHELL.path_spacing_mm + 1e-9


def test_a_vase_gets_a_ur10_trajectory_at_print_speed():
    plan = plan_mesh(parts.wavy_vase(diameter=30.0, height=6.0), SHELL)
    assert plan.summary['travel_moves'] == 0
    assert plan.summary['axis_deviation_max_deg'] <= SHELL.axis_tolerance_deg + 1e-6
    joints = plan_joints(plan.toolpath, 'ur10').summary()
    assert joints['limits_ok'] and not joints['unreachable']
    assert joints['print_speed_ratio'] >= 0.8
    assert joints['max_path_deviation_mm'] <= 0.1


def test_walls_joined_by_lifted_travel_get_a_robot_trajectory():
    mesh = trimesh.util.concatenate([parts.open_cylinder(diameter=12.0, height=4.0),
                                     parts.open_cone(height=3.0).apply_translation([30, 0, 0])])
    plan = plan_mesh(mesh, SHELL)
    assert plan.summary['surfaces'] == 2 and plan.summary['travel_moves'] == 1
    joints = plan_joints(plan.toolpath, 'ur10').summary()
    assert joints['limits_ok'] and not joints['unreachable']
    assert joints['max_path_deviation_mm'] <= 0.1
