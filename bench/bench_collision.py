# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Collision check cost against the robot stage it belongs to (issue 22: at most 25 %).

For each part (the bundled domed star; the 20 mm star tree topper of ../shared/meshes when
present) and robot, the toolpath is planned once, then ``plan_joints`` and the collision check
(building the bodies, the placement check and the trajectory check) alternate ROUNDS times in
this process, so both see the same machine load. Printed: the median seconds of each, the
check's share of the robot stage (joints + check), samples and distance checks, and the least
clearances.

Run: .venv/bin/python bench/bench_collision.py [PART ...]   (other part files instead)
"""

from pathlib import Path
import statistics
import sys
import time

from curved_deposition.config import PlannerConfig
from curved_deposition.pipeline import plan_file
from curved_deposition.robot.collision import check_trajectory, placed_checker, Samples
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

ROOT = Path(__file__).resolve().parents[1]
PARTS = (ROOT / 'samples' / 'domed_star.stl',
         ROOT.parent / 'shared' / 'meshes' / 'a_star_tree_topper_20mm.stl')
ROBOTS = ('ur5', 'hexapod')
ROUNDS = 3


def measure(path: Path, robot_name: str, config: PlannerConfig) -> None:
    """Print the joint and collision seconds of one part on one robot."""
    toolpath = (plan := plan_file(path, config)).toolpath
    robot = load_robot(robot_name)
    joints_s, check_s = [], []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        joints = plan_joints(toolpath, robot)
        planned = time.perf_counter()
        checker = placed_checker(robot, config, toolpath, plan.part, joints.part_pose)
        report = check_trajectory(checker, Samples.of_plan(joints), joints.path_times)
        joints_s.append(planned - start)
        check_s.append(time.perf_counter() - planned)
    joint, check = statistics.median(joints_s), statistics.median(check_s)
    clearance = {k: round(v, 2) for k, v in report['min_clearance_mm'].items()}
    print(f'{path.name:32s} {robot_name:8s} {len(toolpath.points):7d} points '
          f'{report["samples"]:7d} samples  joints {joint:6.2f} s  check {check:5.2f} s  '
          f'share {check / (joint + check):5.1%}  {report["distance_checks"]} distances  '
          f'least clearance mm {clearance}')


def main() -> None:
    """Measure every part that exists on every robot."""
    config = PlannerConfig.load()
    for path in [Path(p) for p in sys.argv[1:]] or PARTS:
        if not path.is_file():
            print(f'{path}: absent, skipped')
            continue
        for robot in ROBOTS:
            measure(path, robot, config)


if __name__ == '__main__':
    main()
