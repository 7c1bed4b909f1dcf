# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 13: rings joined without travel, honest travel counts, printable sub-volumes."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from shapely.affinity import rotate
from shapely.geometry import box, Point

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.connect import BRIDGE, join_rings, Rings, walk_end
from curved_deposition.geometry.fill import offset_rings
from curved_deposition.geometry.path import join_layers, LayerPath
from curved_deposition.geometry.quality import coverage, max_outside_depositing
from curved_deposition.geometry.quality import unsupported_pieces
from curved_deposition.pipeline import plan_mesh

CONFIG = PlannerConfig.load()
SPACING = CONFIG.path_spacing_mm
PLANS = {}


def ribbed_disk():
    """Return a disk cut by six radial slots: its inner rings split into sectors."""
    disk = Point(0.0, 0.0).buffer(8.0, 128)
    for k in range(6):
        disk = disk.difference(rotate(box(1.5, -0.6, 9.0, 0.6), 60 * k, origin=(0, 0)))
    return disk


def two_holes():
    """Return a square plate with two round holes: rings split around them, meet between."""
    plate = box(-8.0, -6.0, 8.0, 6.0)
    return plate.difference(Point(-3.5, 0.0).buffer(2.0)).difference(Point(3.5, 0.0).buffer(2.0))


@pytest.mark.parametrize('shape', [ribbed_disk, two_holes], ids=lambda f: f.__name__)
def test_split_rings_are_joined_into_one_walk_that_keeps_the_spacing(shape):
    region = shape()
    levels = offset_rings([region], SPACING)
    assert sum(len(level) for level in levels) > len(levels)  # the rings do split
    walk = join_rings(levels, SPACING, np.array([0.0, 0.0, 0.0]))
    steps = np.linalg.norm(np.diff(walk.points, axis=0), axis=1)
    assert walk.extrude.all()
    assert walk.longest_bridge_mm <= BRIDGE * SPACING
    assert steps.max() <= BRIDGE * SPACING
    assert steps.sum() * SPACING == pytest.approx(region.area, rel=0.03)
    assert np.linalg.norm(walk.points[-1] - walk.points[0]) <= 0.1 * SPACING  # closes on start


@pytest.mark.parametrize('shape', [ribbed_disk, two_holes], ids=lambda f: f.__name__)
def test_where_a_walk_ends_is_foreseen_from_its_ring_samples_alone(shape):
    # how every layer is filled at once: the layer above arrives from where this one ends
    rings = Rings(offset_rings([shape()], SPACING), SPACING)
    assert rings.walks == 1 and rings.sizes.sum() == len(rings.points)
    rng = np.random.default_rng(7)
    for start in rings.points[rng.choice(len(rings.points), 12, replace=False)]:
        for hop in (0.0, 0.3, 0.9 * BRIDGE, 3.0 * BRIDGE):        # the last: travel, no gap
            arrive = start + hop * SPACING * np.array([0.6, 0.0, 0.8])
            leave = start + rng.uniform(-1.0, 1.0, 3) * SPACING
            walk = rings.join(start, arrive, leave)
            end = walk_end(rings.points, rings.sizes, start, arrive, leave, SPACING)
            assert np.allclose(end, [*walk.points[-1], 0.0], atol=1e-9)
    assert walk_end(rings.points, rings.sizes, None, None, None, SPACING) is None


def test_rings_that_close_a_cycle_keep_their_nearest_links():
    """Three rings within reach of each other: the forest drops the farthest pair.

    The ring graph finds links on a few samples; where they close a cycle the weights
    decide, so they must be the rings' least distances over all samples.
    """
    triangles = [[(-1.6, 0.56), (-0.81, -0.13), (-0.03, 0.19)],
                 [(0.55, 0.6), (-0.89, 0.31), (-0.97, -0.32)],
                 [(0.09, 0.55), (-0.15, 0.32), (-0.1, -0.4), (0.15, -0.59), (0.31, -0.63)]]
    rings = Rings([[np.array(t) for t in triangles]], 1.0)
    pairs = [(0, 1), (0, 2), (1, 2)]
    gaps = [cdist(rings.loops[i].points, rings.loops[j].points).min() for i, j in pairs]
    assert max(gaps) <= BRIDGE                                 # all in reach: a cycle
    links = rings.forest.tocoo()
    kept = {(int(min(i, j)), int(max(i, j))) for i, j in zip(links.row, links.col)}
    assert kept == set(pairs) - {pairs[int(np.argmax(gaps))]}


def test_islands_are_joined_by_counted_travel():
    islands = [Point(-5.0, 0.0).buffer(2.0, 64), Point(5.0, 0.0).buffer(2.0, 64)]
    walk = join_rings(offset_rings(islands, SPACING), SPACING)
    steps = np.linalg.norm(np.diff(walk.points, axis=0), axis=1)
    assert (~walk.extrude).sum() == 1
    assert steps[~walk.extrude[1:]].min() > BRIDGE * SPACING
    assert steps[walk.extrude[1:]].max() <= BRIDGE * SPACING


def layer(points, index):
    """Return a LayerPath along the given points, all depositing."""
    points = np.asarray(points, dtype=float)
    return LayerPath(points, np.tile([0.0, 0.0, 1.0], (len(points), 1)),
                     np.ones(len(points), dtype=bool), np.zeros(len(points), dtype=int), index)


def test_a_layer_hop_longer_than_a_bridge_is_one_travel_move_with_its_length():
    near = [layer([[0, 0, 0.2], [0.4, 0, 0.2]], 0), layer([[0.4, 0, 0.6], [0.0, 0, 0.6]], 1)]
    far = near + [layer([[3.0, 0, 1.0], [3.4, 0, 1.0]], 2)]
    joined, hops = join_layers(near, CONFIG)
    assert joined.travel_moves == 0 and joined.travel_length_mm == 0.0
    joined, hops = join_layers(far, CONFIG)
    assert joined.travel_moves == 1  # one move, however finely it is subdivided
    assert joined.travel_length_mm == pytest.approx(hops[-1])
    assert (~joined.extrude[1:]).sum() > 1
    assert joined.steps.max() <= CONFIG.path_spacing_mm + 1e-9   # the hop is subdivided


def test_a_travel_that_would_cut_through_printed_material_rises_over_it():
    column = [layer([[0.4 * i, 0, z] for i in range(6)][::2 * (k % 2) - 1], k)
              for k, z in enumerate(np.arange(0.2, 5.01, 0.4))]   # ends at x = 0, z = 5
    paths = column + [layer([[6.0, 0, 0.2], [6.4, 0, 0.2]], len(column))]
    for lift in (0.0, CONFIG.travel_lift_mm):
        joined, _ = join_layers(paths, CONFIG.with_overrides(travel_lift_mm=lift))
        travel = np.flatnonzero(~joined.extrude)
        over = travel[joined.points[travel, 0] <= 2.0]
        assert joined.travel_moves == 1 and len(over)
        assert joined.steps.max() <= CONFIG.path_spacing_mm + 1e-9
        lowest = joined.points[over, 2].min()
        if lift:
            assert lowest > 5.0   # up from the column's top and over it, not through it
            assert joined.points[travel, 2].max() == pytest.approx(5.0 + lift)
        else:
            assert lowest < 5.0   # the straight line would run through the column


def planned(name):
    """Plan each generated part once per session."""
    if name not in PLANS:
        mesh = parts.SUB_VOLUME_PARTS[name]()
        PLANS[name] = (mesh, plan_mesh(mesh, CONFIG))
    return PLANS[name]


@pytest.mark.parametrize('name', sorted(parts.SUB_VOLUME_PARTS))
def test_ribs_and_separate_upward_regions_plan_depth_first(name):
    mesh, plan = planned(name)
    summary, path = plan.summary, plan.toolpath
    volumes = summary['sub_volumes']
    assert summary['travel_moves'] <= len(volumes) - 1
    assert abs(summary['volume_ratio'] - 1.0) <= 0.05, summary['volume_ratio']
    assert coverage(mesh, path, radius=0.3) >= 0.98
    assert summary['max_bridge_mm'] <= BRIDGE * SPACING
    assert max_outside_depositing(mesh, path) <= 0.05
    assert unsupported_pieces(path, CONFIG.layer_height_mm) == 0
    assert sum(v['layers'] for v in volumes) == summary['layers']
    assert [v['first_layer'] for v in volumes] == sorted(v['first_layer'] for v in volumes)


@pytest.mark.parametrize('name', ['cone_with_peg', 'slab_with_bosses'])
def test_each_upward_region_gets_its_own_column_of_curved_layers(name):
    _, plan = planned(name)
    kinds = [v['kind'] for v in plan.summary['sub_volumes']]
    assert kinds.count('curved') == 2 and 'flat' in kinds
    curved = [v for v in plan.summary['sub_volumes'] if v['kind'] == 'curved']
    assert all(v['rests_on'] for v in curved)  # each column is printed on flat layers


def test_the_preview_gives_each_sub_volume_its_own_colour(tmp_path):
    from curved_deposition.outputs.preview import point_colours, write_preview
    _, plan = planned('slab_with_bosses')
    rows = plan.summary['sub_volumes']
    colours = point_colours(plan.toolpath.layer, rows)
    firsts = [row['first_layer'] for row in rows]
    assert len({tuple(colours[plan.toolpath.layer == f][0]) for f in firsts}) == len(rows)
    assert write_preview(plan.toolpath, tmp_path / 'p.png', sub_volumes=rows).stat().st_size
