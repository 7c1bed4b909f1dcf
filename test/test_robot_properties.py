# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Property test of the robot stage: random small parts, sizes and placements never crash.

Each case scales a planned small part (sphere, icosahedron, queen, wavy-top block) by a random
factor, places it at a random pose near the middle of the robot's workspace (random offset,
random turn about z) and plans it on the UR5 or the hexapod. Every case must plan; a placement
out of reach must fail with one PlanError line, never a traceback. The seed is fixed, so a
failure is reproducible.
"""

import numpy as np
import pytest
from robot_paths import wavy_block

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry import parts
from curved_deposition.geometry.path import Toolpath
from curved_deposition.pipeline import plan_mesh
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.model import pose_matrix
from curved_deposition.robot.registry import load_robot

CASES = 6
SEED = 9
MAKERS = {'sphere': parts.sphere, 'icosahedron': parts.icosahedron, 'queen': parts.queen,
          'wavy_block': lambda: wavy_block(size=6.0, bump=0.6, period=6.0, edge_mm=0.6)}
SPREAD_M = {'ur5': (0.08, 0.08, 0.08), 'hexapod': (0.015, 0.015, 0.01)}   # around the default


@pytest.fixture(scope='module')
def toolpaths():
    """Return the planned toolpath of every small part."""
    config = PlannerConfig.load()
    return {name: plan_mesh(make(), config).toolpath for name, make in MAKERS.items()}


@pytest.fixture(scope='module')
def robots():
    """Return both robots."""
    return {name: load_robot(name) for name in SPREAD_M}


def random_cases(count: int, seed: int):
    """Yield (part, robot, scale, offset m (3,), yaw deg) cases from a seeded generator."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        robot = str(rng.choice(sorted(SPREAD_M)))
        offset = rng.uniform(-1.0, 1.0, 3) * SPREAD_M[robot]
        if robot == 'ur5':
            offset[2] = abs(offset[2])           # on or above the table
        yield (str(rng.choice(sorted(MAKERS))), robot, float(rng.uniform(0.5, 3.0)), offset,
               float(rng.uniform(-180.0, 180.0)))


def scaled(toolpath: Toolpath, factor: float) -> Toolpath:
    """Return the toolpath scaled about the part origin (axes and normals unchanged)."""
    return Toolpath(toolpath.points * factor, toolpath.axes, toolpath.layer, toolpath.extrude,
                    toolpath.normals)


def test_random_small_parts_near_the_middle_plan(toolpaths, robots):
    failures = []
    for part, name, factor, offset, yaw in random_cases(CASES, SEED):
        robot = robots[name]
        pose = pose_matrix(np.add(robot.config.placement_xyz_m, offset), np.radians([0, 0, yaw]))
        try:
            plan = plan_joints(scaled(toolpaths[part], factor), robot, part_pose=pose)
        except PlanError as error:
            assert '\n' not in str(error)
            failures.append(f'{part} x{factor:.2f} on {name} at {offset} yaw {yaw:.0f}: {error}')
            continue
        assert plan.report['limits_ok'] and plan.report['max_path_deviation_mm'] <= 0.1
        if plan.report['print_speed_ratio'] < 0.5:        # slow: the summary says why, where
            binding = plan.report['binding']                # and what the print speed needs
            assert {'limit', 'joint', 'layers'} <= set(binding)
            assert binding['needed_over_limit'] == pytest.approx(
                binding['needed_at_print_speed'] / binding['limit_value'])
            assert binding['needed_over_limit'] > 0.5
    assert not failures, failures


def test_wavy_block_plans_on_the_ur5(toolpaths, robots):
    plan = plan_joints(toolpaths['wavy_block'], robots['ur5'])   # was: Singular matrix
    assert plan.report['limits_ok'] and plan.bead_mm[-1] > 0.0


def test_out_of_reach_placement_is_one_line(toolpaths, robots):
    pose = pose_matrix([2.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(PlanError) as error:
        plan_joints(toolpaths['sphere'], robots['ur5'], part_pose=pose)
    assert '\n' not in str(error.value) and 'cannot follow' in str(error.value)
