# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The collision check of issue 22: links, nozzle, holder, table and the part as printed."""

import json
from pathlib import Path
import re

import numpy as np
import pytest
from robot_paths import post_and_pad

from curved_deposition.cli import main
from curved_deposition.config import PlannerConfig
from curved_deposition.errors import CollisionError
from curved_deposition.geometry import parts
from curved_deposition.robot.collision import (
    check_trajectory, placed_checker, plan_checked_joints, profile_distance, Samples)
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

ROOT = Path(__file__).resolve().parents[1]
STAR = ROOT / 'samples' / 'domed_star.stl'
COARSE = ['--layer-height', '0.8', '--spacing', '0.8', '--no-preview']
HIT = re.compile(r't = (\d+\.\d+) s \(path point #(\d+)\): (\S+) - (.+?), ')


@pytest.fixture(scope='module')
def config() -> PlannerConfig:
    """Return the package's planner parameters."""
    return PlannerConfig.load()


@pytest.fixture(scope='module')
def sphere(tmp_path_factory) -> Path:
    """Return a small part file."""
    path = tmp_path_factory.mktemp('parts') / 'sphere.stl'
    parts.sphere().export(path)
    return path


def error_lines(capsys) -> list:
    """Return the CLI's error lines on stderr."""
    return [line for line in capsys.readouterr().err.splitlines() if 'error' in line]


def test_a_clean_plan_reports_positive_clearances(tmp_path):
    part = STAR if STAR.is_file() else tmp_path / 'star.stl'
    if not STAR.is_file():
        parts.domed_star().export(part)
    out = tmp_path / 'plan'
    assert main(['plan', str(part), '--robot', 'ur5', '--part-pose', '0.45', '0.11', '0', '0',
                 '0', '90', '--out', str(out), *COARSE]) == 0
    robot = json.loads((out / 'summary.json').read_text())['robot']
    assert np.allclose(robot['part_pose'], [[0, -1, 0, 0.45], [1, 0, 0, 0.11], [0, 0, 1, 0],
                                            [0, 0, 0, 1]], atol=1e-12)
    collision = robot['collision']
    assert collision['first_collision'] is None
    assert min(collision['min_clearance_mm'].values()) > 0.0, collision
    assert collision['pairs_checked']['self'] >= 20 and collision['pairs_checked']['table'] >= 6
    assert collision['pairs_checked']['nozzle'] == collision['pairs_checked']['holder'] == 1
    assert 'wrist_2_link - wrist_3_link: adjacent' in collision['excluded_pairs']
    assert collision['distance_checks'] >= 2 * collision['samples']   # nozzle and table: all
    seconds = collision['stage_seconds']
    assert 0.0 < seconds['collision'] < seconds['joints']


def test_a_part_in_the_table_or_against_the_robot_is_refused_in_one_line(sphere, tmp_path,
                                                                         capsys):
    cases = ((['0.45', '0.11', '-0.002'], 'sinks 2.00 mm into the table', 'part - table'),
             (['0.05', '0', '0'], 'overlaps the robot', 'part - base_link'),
             (['0.45', '0.11', '0', '90'], 'X Y Z [ROLL PITCH YAW]', '4 values'),
             (['0.45', '0.11', '0'], 'give --robot too', '--part-pose'))
    for pose, reason, bodies in cases:
        robot = [] if '--robot' in reason else ['--robot', 'ur5']
        assert main(['plan', str(sphere), *robot, '--part-pose', *pose,
                     '--out', str(tmp_path / 'out'), *COARSE]) == 2
        lines = error_lines(capsys)
        assert len(lines) == 1 and reason in lines[0] and bodies in lines[0], lines
    assert not (tmp_path / 'out' / 'trajectory.csv').exists()


def test_a_raised_table_is_refused_naming_the_time_and_bodies(sphere, tmp_path, capsys):
    text = (ROOT / 'config' / 'ur5.yaml').read_text()
    raised = tmp_path / 'ur5_raised_table.yaml'
    raised.write_text(re.sub(r'table_raise_m: 0\.0\b', 'table_raise_m: 0.05', text))
    assert main(['plan', str(sphere), '--robot', str(raised), '--part-pose', '0.45', '0.11',
                 '0.05', '--out', str(tmp_path / 'out'), *COARSE]) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1, lines
    time_s, _, body, other = HIT.search(lines[0]).groups()
    assert float(time_s) == 0.0 and body == 'shoulder_link' and other == 'table', lines


def test_the_holder_meets_a_post_printed_before_the_pad_beside_it(config):
    toolpath, mesh = post_and_pad(post_first=True)
    with pytest.raises(CollisionError) as error:
        plan_checked_joints(toolpath, mesh, 'ur5', config)
    time_s, point, body, other = HIT.search(str(error.value)).groups()
    post_points = int(np.flatnonzero(~toolpath.extrude[1:])[0]) + 1
    assert body == 'holder' and other == 'printed part', error.value
    assert int(point) >= post_points and float(time_s) > 0.0
    toolpath, mesh = post_and_pad(post_first=False)       # the pad first: nothing stands there
    report = plan_checked_joints(toolpath, mesh, 'ur5', config).report['collision']
    assert report['first_collision'] is None
    assert report['min_clearance_mm']['holder'] > 0.0 < report['min_clearance_mm']['nozzle']


def test_samples_before_the_path_are_checked_too(config):
    robot = load_robot('ur5')
    toolpath, mesh = post_and_pad(post_first=False)
    joints = plan_joints(toolpath, robot)
    checker = placed_checker(robot, config, toolpath, mesh, joints.part_pose)
    low = robot.home_joints.copy()
    low[1] = 0.0                      # upper arm level, forearm hanging into the table
    approach = low + np.linspace(0.0, 1.0, 500)[:, None] * (joints.positions[0] - low)
    path = Samples.of_plan(joints)
    lead = 2.0                        # s of approach before the path's first sample
    samples = Samples(np.r_[np.linspace(0.0, lead, 500, endpoint=False), path.times + lead],
                      np.r_[approach, path.q], np.r_[np.zeros(500, dtype=int), path.laid])
    with pytest.raises(CollisionError) as error:
        check_trajectory(checker, samples, joints.path_times + lead)
    time_s, point, body, other = HIT.search(str(error.value)).groups()
    assert float(time_s) < lead and int(point) == 0 and other == 'table', error.value


def test_the_hexapod_has_its_legs_checked():
    toolpath, mesh = post_and_pad(post_first=False)
    report = plan_checked_joints(toolpath, mesh, 'hexapod',
                                 PlannerConfig.load()).report['collision']
    assert report['first_collision'] is None and min(report['min_clearance_mm'].values()) > 0
    assert report['pairs_checked']['self'] >= 6 * 5              # the legs against each other
    assert 'leg1_rod - platform: touching at home' in report['excluded_pairs']


@pytest.mark.parametrize('name', ['ur5', 'hexapod'])
def test_motion_bounds_hold_for_random_steps(name, config):
    robot = load_robot(name)
    toolpath, _ = post_and_pad(post_first=False)
    checker = placed_checker(robot, config, toolpath, parts.sphere(), robot.config.placement)
    rng = np.random.default_rng(7)
    spread = 0.01 if name == 'hexapod' else 0.5          # m of leg, rad of joint
    self_pairs = [p for p in checker.pairs if p.group == 'self']
    for _ in range(20):
        start = robot.home_joints + rng.uniform(-spread, spread, len(robot.home_joints))
        step = rng.uniform(-spread, spread, len(start)) * 0.05
        full = robot.full_configurations(np.stack([start, start + step]))
        corners, gaps = [], []
        for row in full:
            checker.place(row)
            placed = checker.data_geometry.oMg
            corners.append([b.points @ placed[i].rotation.T + placed[i].translation
                            for i, b in enumerate(checker.bodies)])
            gaps.append([checker.pair_distance(p) for p in self_pairs])
        steps = np.abs(full[1] - full[0])
        bound = steps @ checker.arms
        for b in range(len(checker.bodies)):
            moved = np.linalg.norm(corners[1][b] - corners[0][b], axis=1).max()
            assert moved <= bound[b] + 1e-12, (checker.bodies[b].name, moved, bound[b])
        for pair, before, after in zip(self_pairs, *gaps):     # relative: joints above both
            closer = before - after                           # bodies move them together
            assert closer <= steps @ checker.relative_arms(pair) + 1e-9, (pair, closer)


def test_profile_distance_matches_a_sampled_cone():
    corners = np.array([[1.0, 0.0], [1.0, 0.8], [8.0, 6.4], [8.0, 0.0]])   # a, rho
    rng = np.random.default_rng(3)
    a, rho = rng.uniform(-2, 10, 400), rng.uniform(0, 9, 400)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    surface = np.concatenate([(1 - t) * p + t * q for p, q in zip(corners[:-1], corners[1:])])
    sampled = np.linalg.norm(np.column_stack([a, rho])[:, None] - surface[None], axis=2).min(1)
    inside = (a >= 1.0) & (a <= 8.0) & (rho <= 0.8 * a)
    distance = profile_distance(a, rho, corners)
    assert np.all((distance < 0) == inside)
    assert np.allclose(np.abs(distance), sampled, atol=5e-3)
