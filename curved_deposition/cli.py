# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Command line: ``curved-deposition plan PART [--out DIR] ...`` writes a plan folder."""

import argparse
import json
import logging
from pathlib import Path
import sys
from typing import List, Optional

import numpy as np
from tqdm import tqdm

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.outputs.plan_folder import timed_output, write_plan_folder, write_summary
from curved_deposition.pipeline import plan_file


class StageBars:
    """One progress bar per stage on stderr, driven by the pipeline's progress callback."""

    def __init__(self) -> None:
        self.stage, self.bar = None, None

    def __call__(self, stage: str, fraction: float) -> None:
        """Advance the bar of ``stage`` to ``fraction``, opening a new bar on a stage change."""
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = tqdm(total=100, desc=f'{stage:>8}', file=sys.stderr, leave=True,
                            bar_format='{desc} |{bar}| {percentage:3.0f}% {elapsed}')
        self.bar.n = int(round(100 * min(max(fraction, 0.0), 1.0)))
        self.bar.refresh()

    def close(self) -> None:
        """Finish the current bar."""
        if self.bar is not None:
            self.bar.n = 100
            self.bar.close()
            self.bar = None


SOLID_KEYS = ('faces', 'part_volume_mm3', 'layers', 'curved_layers', 'flat_layers',
              'path_points', 'path_length_mm', 'volume_ratio', 'paper_volume_ratio',
              'travel_moves', 'max_step_mm', 'max_tilt_deg', 'stage_seconds', 'repairs')
SHELL_KEYS = ('mode', 'faces', 'surface_area_mm2', 'turns', 'branches', 'walls', 'path_points',
              'path_length_mm', 'bead_height_mm', 'area_ratio', 'travel_moves', 'max_step_mm',
              'max_tilt_deg', 'stage_seconds', 'repairs')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser for all subcommands."""
    parser = argparse.ArgumentParser(prog='curved-deposition', description=__doc__)
    commands = parser.add_subparsers(dest='command', required=True)
    plan = commands.add_parser('plan', help='plan one continuous curved-layer path for a part')
    plan.add_argument('part', type=Path, help='STL, OBJ, PLY or 3MF file, millimetres')
    plan.add_argument('--out', type=Path, default=Path('out'), help='output folder')
    plan.add_argument('--layer-height', type=float, metavar='MM', help='layer height, mm')
    plan.add_argument('--spacing', type=float, metavar='MM', help='ring spacing, mm')
    plan.add_argument('--up', choices=('z', 'y'), help="the part file's up axis")
    plan.add_argument('--mode', choices=('solid', 'shell'),
                      help='solid: fill a closed part; shell: one wall up an open surface')
    plan.add_argument('--walls', type=int, metavar='N', help='shell mode: beads across the wall')
    plan.add_argument('--min-layer-height', type=float, metavar='MM',
                      help='shell mode: thinnest bead between wall turns, mm')
    plan.add_argument('--max-layer-height', type=float, metavar='MM',
                      help='shell mode: thickest bead between wall turns, mm')
    plan.add_argument('--config', type=Path,
                      help='planner parameter file, merged over config/planner.yaml')
    plan.add_argument('--no-preview', action='store_true', help='skip preview.png')
    plan.add_argument('--robot', help='also solve joints for this robot (config/<robot>.yaml)')
    plan.add_argument('--part-pose', type=float, nargs='+', metavar='V',
                      help='with --robot: the part frame in the robot base frame, X Y Z [ROLL '
                      'PITCH YAW] (m, deg); default: the robot config placement')
    plan.add_argument('--gcode', type=Path, metavar='FILE',
                      help='also write 5-axis G-code (machine: config/gcode.yaml)')
    plan.add_argument('--poses', type=Path, metavar='FILE', help='also write the pose list CSV')
    plan.add_argument('--mcap', type=Path, metavar='DIR', help='also record an MCAP bag folder')
    report = commands.add_parser('report', help='write report.md and plots for a plan folder')
    report.add_argument('dir', type=Path, help='plan folder written by `plan`')
    return parser


def part_pose(values: Optional[List[float]]) -> Optional[np.ndarray]:
    """Return the (4, 4) part pose of ``--part-pose X Y Z [ROLL PITCH YAW]`` (m, deg)."""
    if values is None:
        return None
    if len(values) not in (3, 6):
        raise PlanError(f'--part-pose takes X Y Z [ROLL PITCH YAW] (m, deg), got {len(values)} '
                        'values')
    from curved_deposition.robot.model import pose_matrix
    return pose_matrix(values[:3], np.radians(values[3:] or [0.0, 0.0, 0.0]))


def write_extras(args: argparse.Namespace, plan, joints, summary: dict,
                 config: PlannerConfig) -> None:
    """Write the optional outputs: viewer.html (with the preview), G-code, poses, MCAP."""
    from curved_deposition.outputs.gcode import write_gcode
    from curved_deposition.outputs.poses import write_poses
    from curved_deposition.outputs.viewer import write_viewer
    out = Path(args.out)
    placement = (summary.get('robot') or {}).get('part_pose')
    if not args.no_preview:
        timed_output(summary, 'viewer', write_viewer, plan.part, plan.toolpath,
                     out / 'viewer.html', title=Path(args.part).name)
    if args.poses:
        write_poses(plan.toolpath, args.poses, placement)
    if args.mcap:
        from curved_deposition.outputs.recording import write_mcap   # rosbags: ~0.1 s import
        write_mcap(plan.toolpath, args.mcap, joints=joints, part_pose=placement,
                   bead_width_mm=config.nozzle_diameter_mm)
    if args.gcode:
        timed = None if joints is None else np.diff(joints.path_times)   # the robot's speeds
        summary['gcode'] = vars(write_gcode(plan.toolpath, args.gcode, planner=config,
                                            move_times=timed))


def run_plan(args: argparse.Namespace) -> dict:
    """Plan the part and write the plan folder; returns the summary."""
    config = PlannerConfig.load(args.config, layer_height_mm=args.layer_height,
                                spacing_mm=args.spacing, up_axis=args.up, mode=args.mode,
                                walls=args.walls, min_layer_height_mm=args.min_layer_height,
                                max_layer_height_mm=args.max_layer_height)
    pose = part_pose(args.part_pose)
    if pose is not None and not args.robot:
        raise PlanError('--part-pose places the part for a robot: give --robot too')
    bars = StageBars()
    try:
        plan = plan_file(args.part, config, progress=bars)
        joints = None
        if args.robot:
            from curved_deposition.robot.collision import plan_checked_joints
            joints = plan_checked_joints(plan.toolpath, plan.part, args.robot, config, bars,
                                         pose)
    finally:
        bars.close()
    out = Path(args.out)
    summary = write_plan_folder(plan, out, config.up_axis, joints, preview=not args.no_preview,
                                title=Path(args.part).name)
    write_extras(args, plan, joints, summary, config)
    write_summary(summary, out / 'summary.json')
    return summary


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point: exit 0 on success; on bad input a one-line reason on stderr and exit 2."""
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'report':
            from curved_deposition.outputs.report import write_report
            print(f'report written to {write_report(args.dir).resolve()}')
            return 0
        summary = run_plan(args)
    except (PlanError, OSError) as exc:
        print(f'curved-deposition: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('curved-deposition: interrupted', file=sys.stderr)
        return 130
    keys = SHELL_KEYS if summary.get('mode') == 'shell' else SOLID_KEYS
    shown = {k: summary[k] for k in keys}
    for extra in ('robot', 'gcode'):         # the robot's motion time beside the G-code's
        if extra in summary:
            shown[extra] = summary[extra]
    print(json.dumps(shown, indent=2, default=float))
    print(f'plan written to {Path(args.out).resolve()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
