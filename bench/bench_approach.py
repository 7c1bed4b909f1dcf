# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Approach, retreat and travel timing (issue 22): ruckig moves around the TOPP-RA + FIR path.

1. The domed star (geometry/parts.py) on the UR5 and the hexapod from home: the approach and
   the retreat (joint move, line along the nozzle axis), the path, and the peak finite-difference
   ratios of the moves to the velocity, acceleration and jerk limits.
2. Travel: a synthetic path (20 mm deposited, an 11 mm travel 1 mm up that turns the nozzle by
   10-90 deg, 20 mm deposited), UR5. The travel as timed along the path (TOPP-RA + FIR, on the
   travel line) against one ruckig state-to-state joint move between the same states (q, dq,
   ddq at the travel's first and last point), which would leave that line.

Run: .venv/bin/python bench/bench_approach.py
"""

import numpy as np
import ruckig

from curved_deposition.config import PlannerConfig
from curved_deposition.geometry import parts
from curved_deposition.geometry.path import Toolpath
from curved_deposition.pipeline import plan_mesh
from curved_deposition.robot.joints import plan_joints
from curved_deposition.robot.registry import load_robot

TURNS_DEG = (10.0, 30.0, 55.0, 90.0)
TRAVEL_MM = 11.0
RATE = 250.0


def turning_travel(turn_deg: float) -> tuple:
    """Return the synthetic toolpath and the path points where its travel starts and ends."""
    line = np.linspace(0.0, 20.0, 51)
    first = np.column_stack([line, 0 * line, 0 * line])
    k = np.linspace(0.0, 1.0, 23)[1:]
    travel = np.column_stack([20.0 + 0 * k, TRAVEL_MM * k, 1.0 + 0 * k])
    angle = np.radians(turn_deg) * k
    turned = np.column_stack([0 * k, -np.sin(angle), np.cos(angle)])
    back = np.column_stack([20.0 - line[1:], TRAVEL_MM + 0 * line[1:], 1.0 + 0 * line[1:]])
    points = np.vstack([first, travel, back])
    axes = np.vstack([np.tile([0.0, 0.0, 1.0], (len(first), 1)), turned,
                      np.tile(turned[-1], (len(back), 1))])
    extrude = np.concatenate([np.ones(len(first), bool), np.zeros(len(k), bool),
                              np.ones(len(back), bool)])
    return Toolpath(points, axes, np.zeros(len(points), int), extrude), len(first) - 1, \
        len(first) + len(k) - 1


def ruckig_seconds(robot, plan, first: int, last: int) -> float:
    """Duration of one ruckig state-to-state move between two samples' states, s."""
    given = ruckig.InputParameter(len(robot.joint_names))
    given.current_position, given.current_velocity, given.current_acceleration = (
        a[first].tolist() for a in (plan.positions, plan.velocities, plan.accelerations))
    given.target_position, given.target_velocity, given.target_acceleration = (
        a[last].tolist() for a in (plan.positions, plan.velocities, plan.accelerations))
    margin = robot.config.timing_limit_margin
    limits = robot.limits
    given.max_velocity, given.max_acceleration, given.max_jerk = (
        (margin * v).tolist() for v in (limits.velocity, limits.acceleration, limits.jerk))
    trajectory = ruckig.Trajectory(len(robot.joint_names))
    ruckig.Ruckig(len(robot.joint_names), 1.0 / RATE).calculate(given, trajectory)
    return trajectory.duration


def main() -> None:
    """Print both tables."""
    star = plan_mesh(parts.domed_star(), PlannerConfig.load()).toolpath
    print('| robot | approach s (joint move + line) | retreat s (line + joint move) | path s | '
          'peak v / a / j ratio of the moves |')
    print('| --- | --- | --- | --- | --- |')
    for name in ('ur5', 'hexapod'):
        report = plan_joints(star, load_robot(name)).report
        a, r = report['approach'], report['retreat']
        peak = [max(a['limit_usage'][k], r['limit_usage'][k])
                for k in ('velocity', 'acceleration', 'jerk')]
        print(f'| {name} | {a["duration_s"]:.2f} ({a["joint_move_s"]:.2f} + {a["line_s"]:.2f}) | '
              f'{r["duration_s"]:.2f} ({r["line_s"]:.2f} + {r["joint_move_s"]:.2f}) | '
              f'{report["path_duration_s"]:.2f} | {" / ".join(f"{p:.3f}" for p in peak)} |')
    robot = load_robot('ur5')
    print('\n| travel turn deg | on the travel line (TOPP-RA + FIR) s | ruckig joint move s |')
    print('| --- | --- | --- |')
    for turn in TURNS_DEG:
        path, start, end = turning_travel(turn)
        plan = plan_joints(path, robot)
        first, last = (int(round(plan.path_times[i] * RATE)) for i in (start, end))
        print(f'| {turn:.0f} | {(last - first) / RATE:.3f} | '
              f'{ruckig_seconds(robot, plan, first, last):.3f} |')


if __name__ == '__main__':
    main()
