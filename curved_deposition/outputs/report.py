# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Plan report: a plan folder -> ``report.md`` with PNG plots, each section only when its data exists.

Sections: the plan's figures; per layer, the flattening distortion (Eq. 2 mean per face, from
summary ``layer_stats``) and the path length; material (bead volume, filament length and mass
from ``config/gcode.yaml``) and time (at the print speed, and the robot trajectory's duration);
joint positions and velocities over time against their limits (trajectory CSV, limits from
summary ``robot.joint_limits``); path deviation (the robot's IK and tracking figures).
"""

import logging
from pathlib import Path
from typing import List, Optional

from matplotlib.figure import Figure
import numpy as np

from curved_deposition.config import PlannerConfig
from curved_deposition.outputs.gcode import bead_area_mm2, MachineConfig
from curved_deposition.outputs.plan_folder import PlanFolder, read_plan_folder

LOG = logging.getLogger(__name__)

PLAN_FIGURES = (('faces', 'faces', ''), ('part_volume_mm3', 'part volume', 'mm³'),
                ('layers', 'layers', ''), ('curved_layers', 'curved layers', ''),
                ('flat_layers', 'flat layers', ''), ('path_points', 'path points', ''),
                ('path_length_mm', 'path length', 'mm'), ('volume_ratio', 'volume ratio', ''),
                ('paper_volume_ratio', 'paper volume ratio', ''),
                ('travel_moves', 'travel moves', ''), ('max_step_mm', 'max step', 'mm'),
                ('max_tilt_deg', 'max tilt', 'deg'))
DEVIATION_FIGURES = (('ik_max_position_error_mm', 'IK position error, max', 'mm'),
                     ('ik_max_axis_error_deg', 'IK axis error, max', 'deg'),
                     ('max_path_deviation_mm', 'nozzle deviation from the path, max', 'mm'),
                     ('tolerance_mm', 'tolerance', 'mm'),
                     ('max_joint_step_rad', 'largest joint step between path points', 'rad'),
                     ('limits_ok', 'within joint limits', ''),
                     ('unreachable', 'unreachable points', ''))


def _table(rows: List[tuple]) -> List[str]:
    """Return Markdown table lines for (name, value, unit) rows."""
    lines = ['| figure | value |', '| --- | --- |']
    for name, value, unit in rows:
        text = f'{value:.4g}' if isinstance(value, float) else str(value)
        lines.append(f'| {name} | {text}{" " + unit if unit else ""} |')
    return lines + ['']


def _known(source: dict, figures: tuple) -> List[tuple]:
    """Return the (label, value, unit) rows of the figures present in source."""
    return [(label, source[key], unit) for key, label, unit in figures if key in source]


def _layer_section(plan: PlanFolder, out: Path) -> List[str]:
    """Per-layer flattening distortion and path length, plotted; empty without layer data."""
    toolpath = plan.toolpath
    stats = {int(s['index']): s for s in plan.summary.get('layer_stats', [])}
    layers = np.unique(toolpath.layer)
    moves = np.diff(toolpath.points, axis=0)
    lengths = np.bincount(toolpath.layer[1:], weights=np.linalg.norm(moves, axis=1)
                          * toolpath.extrude[1:], minlength=int(layers.max()) + 1)[layers]
    distortion = np.array([stats.get(int(k), {}).get('eq2_mean', np.nan) for k in layers])
    figure = Figure(figsize=(8, 5))
    top, bottom = figure.subplots(2, 1, sharex=True)
    curved = ~np.isnan(distortion)
    top.bar(layers[curved], distortion[curved], color='tab:blue')
    top.set_ylabel('Eq. 2 mean per face')
    top.set_title('flattening distortion (curved layers)')
    bottom.bar(layers, lengths, color='tab:gray')
    bottom.set_ylabel('path length, mm')
    bottom.set_xlabel('layer (0 = printed first)')
    figure.tight_layout()
    figure.savefig(out / 'report_layers.png', dpi=110)
    lines = ['## Layers and flattening distortion', '', '![per layer](report_layers.png)', '']
    if curved.any():
        worst = int(layers[curved][np.argmax(distortion[curved])])
        lines += [f'Eq. 2 per face over {int(curved.sum())} curved layers: mean '
                  f'{np.mean(distortion[curved]):.4g}, worst {np.max(distortion[curved]):.4g} '
                  f'(layer {worst}). Flat layers are not flattened (no distortion).', '']
    else:
        lines += ['No curved layer was flattened (summary has no `layer_stats` Eq. 2 values).',
                  '']
    return lines


def _material_section(plan: PlanFolder, machine: MachineConfig) -> List[str]:
    """Bead volume, filament and time, from the path length and the machine config."""
    summary = plan.summary
    planner = PlannerConfig.load().with_overrides(
        layer_height_mm=summary.get('layer_height_mm'), spacing_mm=summary.get('spacing_mm'),
        nozzle_diameter_mm=summary.get('nozzle_diameter_mm'), fill_percent=100.0)
    length = plan.toolpath.length_mm
    volume = length * bead_area_mm2(machine, planner)
    filament = volume / machine.filament_area_mm2
    rows = [('deposited bead volume', volume, 'mm³'),
            ('bead cross-section', bead_area_mm2(machine, planner), f'mm² ({machine.bead})'),
            ('filament length', filament / 1000.0, f'm of Ø{machine.filament_diameter_mm} mm'),
            ('filament mass', volume * machine.filament_density_g_cm3 / 1000.0,
             f'g at {machine.filament_density_g_cm3} g/cm³'),
            ('print time at the print speed', length / machine.print_speed_mm_s / 60.0,
             f'min at {machine.print_speed_mm_s} mm/s')]
    if 'time_s' in (summary.get('gcode') or {}):
        rows.append(('5-axis G-code time (its feeds, A/C limits kept)',
                     summary['gcode']['time_s'] / 60.0, 'min'))
    robot = summary.get('robot') or {}
    if 'duration_s' in robot:
        rows.append(('robot trajectory duration', robot['duration_s'] / 60.0, 'min'))
    return ['## Material and time', ''] + _table(rows)


def _joint_limits(plan: PlanFolder) -> tuple:
    """Position (j, 2) and velocity (j,) limits from summary robot.joint_limits, else None."""
    limits = (plan.summary.get('robot') or {}).get('joint_limits') or {}
    position = limits.get('position')
    velocity = limits.get('velocity')
    return (None if position is None else np.asarray(position, dtype=float),
            None if velocity is None else np.asarray(velocity, dtype=float))


def _joint_section(plan: PlanFolder, out: Path) -> List[str]:
    """Joint positions and velocities over time with their limits; empty without a trajectory."""
    joints = plan.joints
    if joints is None or len(joints.times) < 2:
        return []
    times, positions = joints.times, joints.positions
    velocities = np.gradient(positions, times, axis=0)
    position_limits, velocity_limits = _joint_limits(plan)
    shown_q, label_q = positions, 'position, rad or m'
    if position_limits is not None:
        middle, half = position_limits.mean(axis=1), np.ptp(position_limits, axis=1) / 2.0
        shown_q, label_q = (positions - middle) / half, 'position, -1..1 = limits'
    shown_v, label_v = velocities, 'velocity, per s'
    if velocity_limits is not None:
        shown_v, label_v = velocities / velocity_limits, 'velocity / its limit'
    figure = Figure(figsize=(9, 6))
    axes = figure.subplots(2, 1, sharex=True)
    for k, name in enumerate(joints.joint_names):
        axes[0].plot(times, shown_q[:, k], color=f'C{k % 10}', label=name)
        axes[1].plot(times, shown_v[:, k], color=f'C{k % 10}')
    for row, known in ((0, position_limits), (1, velocity_limits)):
        if known is not None:
            for bound in (-1.0, 1.0):
                axes[row].axhline(bound, color='black', linestyle='--', linewidth=0.8)
    axes[0].set_ylabel(label_q)
    axes[0].legend(fontsize=7, ncol=min(6, len(joints.joint_names)), loc='upper right')
    axes[1].set_ylabel(label_v)
    axes[1].set_xlabel('time, s')
    axes[0].set_title('joints over time (dashed: limits)')
    figure.tight_layout()
    figure.savefig(out / 'report_joints.png', dpi=110)
    lines = ['## Joints over time', '', '![joints](report_joints.png)', '',
             '| joint | min | max | position limits | max abs velocity | velocity limit |',
             '| --- | --- | --- | --- | --- | --- |']
    for k, name in enumerate(joints.joint_names):
        limit = '—' if position_limits is None else \
            f'[{position_limits[k][0]:.4g}, {position_limits[k][1]:.4g}]'
        speed = '—' if velocity_limits is None else f'{velocity_limits[k]:.4g}'
        lines.append(f'| {name} | {positions[:, k].min():.4g} | {positions[:, k].max():.4g} | '
                     f'{limit} | {np.abs(velocities[:, k]).max():.4g} | {speed} |')
    lines.append('')
    if position_limits is None and velocity_limits is None:
        lines += ['The plan folder holds no joint limits (summary `robot.joint_limits`).', '']
    else:
        lines += [_limit_verdict(positions, velocities, position_limits, velocity_limits), '']
    return lines


def _limit_verdict(positions: np.ndarray, velocities: np.ndarray,
                   position_limits: Optional[np.ndarray],
                   velocity_limits: Optional[np.ndarray]) -> str:
    """One sentence: whether the sampled trajectory stays within the known limits."""
    problems = []
    if position_limits is not None:
        outside = ((positions < position_limits[:, 0]) | (positions > position_limits[:, 1]))
        if outside.any():
            problems.append(f'{int(outside.any(axis=0).sum())} joint(s) leave their position '
                            'limits')
    if velocity_limits is not None:
        ratio = float((np.abs(velocities) / velocity_limits).max())
        if ratio > 1.0:
            problems.append(f'velocity reaches {ratio:.2f}x its limit (finite differences)')
    return ('Within the limits at every sample.' if not problems
            else 'Limits exceeded: ' + '; '.join(problems) + '.')


def _deviation_section(plan: PlanFolder) -> List[str]:
    """Return the robot's IK and path-tracking figures; empty without a robot object."""
    rows = _known(plan.summary.get('robot') or {}, DEVIATION_FIGURES)
    if not rows:
        return []
    return ['## Path deviation', ''] + _table(rows)


def write_report(plan_dir: Path, machine: Optional[MachineConfig] = None) -> Path:
    """Write ``report.md`` and its PNG plots into the plan folder; return the Markdown path."""
    plan = read_plan_folder(Path(plan_dir))
    machine = machine or MachineConfig.load()
    out = plan.folder
    lines = [f'# Plan report: {out.resolve().name}', '']
    lines += _table(_known(plan.summary, PLAN_FIGURES))
    lines += _layer_section(plan, out)
    lines += _material_section(plan, machine)
    lines += _joint_section(plan, out)
    lines += _deviation_section(plan)
    report = out / 'report.md'
    report.write_text('\n'.join(lines), encoding='utf-8')
    LOG.info('wrote %s', report)
    return report
