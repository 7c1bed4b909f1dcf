# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
5-axis G-code for a table-table A/C printer, with its inverse and forward kinematic.

The machine (``config/gcode.yaml``, kinematic ``table_table_ac``): the nozzle is fixed and points
down, its axis (from the tip into the nozzle) is machine +Z; the part lies on a C rotary table
carried by an A tilting cradle. A rotates the cradle about the machine X axis through
``pivot_mm``; C rotates the table about its own Z axis. A part point ``p`` (mm) is at

    X, Y, Z = pivot + Rx(A) (c_axis_offset + Rz(C) (p + part_offset))

and the nozzle axis ``n`` of the part frame is brought to +Z: ``Rx(A) Rz(C) n = (0, 0, 1)``, so
``C = atan2(n_x, n_y)`` and ``A = atan2(hypot(n_x, n_y), n_z)`` (or C + 180 deg and -A, the
negative branch). With ``axis_choice: cone`` the machine chooses its own A and C within the
cone the path allows (``outputs/rotary.py``: C held near the pole, elsewhere smooth and within
the rotary limits where the cone lets it); with ``path`` it follows the path's axes, C
unwrapped along the path (no 360 deg jumps) and held where the axis is near vertical. Each
move's feed keeps the print (or the robot's) speed unless A or C would turn or accelerate past
``max_rotary_speed_deg_s`` / ``max_rotary_accel_deg_s2``; the file's time is the sum of its
feeds. The G-code carries machine axes (no tool-centre-point control is assumed): G21, G90,
relative E (M83), inverse-time feed (G93) or units per minute.
"""

from dataclasses import dataclass
import logging
from pathlib import Path
import re
from typing import Any, Optional

import numpy as np

from curved_deposition.config import load_section, PlannerConfig, with_fields
from curved_deposition.errors import PlanError
from curved_deposition.geometry.path import Toolpath
from curved_deposition.outputs.rotary import accel_limited, cone_rotary

LOG = logging.getLogger(__name__)

AXES = ('X', 'Y', 'Z', 'A', 'C')
KINEMATICS = ('table_table_ac',)
SLOWED = 1.001   # a move counts as slowed by A or C past this x its base time (not rounding)
WORD = re.compile(r'([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))')


@dataclass(frozen=True)
class MachineConfig:
    """The 5-axis printer: kinematic, axis limits, filament and speeds (``config/gcode.yaml``)."""

    kinematic: str
    pivot_mm: tuple
    c_axis_offset_mm: tuple
    part_offset_mm: tuple
    x_limits_mm: tuple
    y_limits_mm: tuple
    z_limits_mm: tuple
    a_limits_deg: tuple
    c_limits_deg: tuple
    a_branch: str
    c_hold_below_tilt_deg: float
    a_direction: int
    c_direction: int
    filament_diameter_mm: float
    filament_density_g_cm3: float
    bead: str
    print_speed_mm_s: float
    travel_speed_mm_s: float
    max_rotary_speed_deg_s: float
    max_rotary_accel_deg_s2: float
    axis_choice: str
    feed_mode: str
    linear_decimals: int
    angle_decimals: int
    extrusion_decimals: int
    start_gcode: tuple
    end_gcode: tuple

    @classmethod
    def load(cls, path: Optional[Path] = None, **overrides: Any) -> 'MachineConfig':
        """Read the machine from the YAML file (default: the package's), then apply overrides."""
        return load_section(cls, 'gcode.yaml', 'gcode', path).with_overrides(**overrides)

    def __post_init__(self) -> None:
        """Refuse a machine description the writer cannot honour, saying which field."""
        choices = {'kinematic': KINEMATICS, 'a_branch': ('positive', 'negative', 'auto'),
                   'bead': ('rectangle', 'round'), 'axis_choice': ('cone', 'path'),
                   'feed_mode': ('inverse_time', 'units_per_minute')}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise PlanError(f'gcode.yaml: {name} must be one of {allowed}, '
                                f'not {getattr(self, name)!r}')
        for name in ('pivot_mm', 'c_axis_offset_mm', 'part_offset_mm'):
            if len(getattr(self, name)) != 3:
                raise PlanError(f'gcode.yaml: {name} needs 3 numbers')
        for axis in 'xyzac':
            name = f'{axis}_limits_{"deg" if axis in "ac" else "mm"}'
            low_high = getattr(self, name)
            if len(low_high) != 2 or not low_high[0] < low_high[1]:
                raise PlanError(f'gcode.yaml: {name} must be [low, high] with low < high')
        if self.a_direction not in (1, -1) or self.c_direction not in (1, -1):
            raise PlanError('gcode.yaml: a_direction and c_direction must be 1 or -1')
        if not (self.max_rotary_speed_deg_s > 0.0 and self.max_rotary_accel_deg_s2 > 0.0):
            raise PlanError('gcode.yaml: max_rotary_speed_deg_s and max_rotary_accel_deg_s2 '
                            'must be > 0')

    def with_overrides(self, **overrides: Any) -> 'MachineConfig':
        """Return a copy with the given fields replaced (None values are ignored), type-cast."""
        return with_fields(self, 'gcode parameters', **overrides)

    @property
    def limits(self) -> np.ndarray:
        """Axis limits as a (5, 2) array in the order X Y Z (mm) A C (deg)."""
        return np.array([self.x_limits_mm, self.y_limits_mm, self.z_limits_mm,
                         self.a_limits_deg, self.c_limits_deg], dtype=float)

    @property
    def filament_area_mm2(self) -> float:
        """Cross-section of the filament, mm^2."""
        return float(np.pi * (self.filament_diameter_mm / 2.0) ** 2)


@dataclass(frozen=True)
class GcodeMoves:
    """
    G0/G1 moves read back from a G-code file.

    xyzac : (m, 5) float, machine axes after each move (mm, deg)
    e : (m,) float, filament pushed during each move (relative E), mm
    f : (m,) float, feed word in force for each move
    rapid : (m,) bool, True for G0
    inverse_time : (m,) bool, True where G93 (F = 1 / minutes) is in force, else G94
    """

    xyzac: np.ndarray
    e: np.ndarray
    f: np.ndarray
    rapid: np.ndarray
    inverse_time: np.ndarray

    @property
    def seconds(self) -> np.ndarray:
        """Seconds of each G1 move as its F word says (G93: 1 / F min, G94: distance / F).

        The G94 distance is the machine's XYZ travel, or the larger rotary turn (deg) where
        X Y Z stay; G0 moves, with no feed of their own here, count zero.
        """
        linear = np.linalg.norm(np.diff(self.xyzac[:, :3], axis=0), axis=1)
        rotary = np.abs(np.diff(self.xyzac[:, 3:], axis=0)).max(axis=1, initial=0.0)
        distance = np.concatenate([[0.0], np.where(linear > 1e-9, linear, rotary)])
        per_move = np.where(self.inverse_time, 1.0, distance) * 60.0 / np.maximum(self.f, 1e-12)
        return np.where(self.rapid, 0.0, per_move)


@dataclass(frozen=True)
class GcodeStats:
    """What a written G-code file holds: sizes, material, times and the rotary ranges used.

    time_s is the sum of the moves' feeds; base_time_s the same moves at the print and travel
    speeds (or the robot's times), before any move is slowed for A or C; rotary_limited_moves
    counts the moves so slowed (by more than 0.1 %); max_c_turn_deg is the largest C turn of
    one move.
    """

    moves: int
    filament_mm: float
    volume_mm3: float
    mass_g: float
    time_s: float
    base_time_s: float
    rotary_limited_moves: int
    max_c_turn_deg: float
    a_range_deg: tuple
    c_range_deg: tuple


def bead_area_mm2(machine: MachineConfig, planner: PlannerConfig) -> float:
    """Cross-section of the deposited bead, mm^2: spacing x layer height, or the paper's circle."""
    if machine.bead == 'round':
        return float(np.pi * (planner.nozzle_diameter_mm / 2.0) ** 2)
    return float(planner.path_spacing_mm * planner.layer_height_mm)


def _rx(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate vectors (n, 3) about +X by angles (n,) rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([v[:, 0], c * v[:, 1] - s * v[:, 2], s * v[:, 1] + c * v[:, 2]])


def _rz(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate vectors (n, 3) about +Z by angles (n,) rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]])


def _held_c(axes: np.ndarray, hold_deg: float) -> np.ndarray:
    """C (rad) for each axis; where the axis is within hold_deg of vertical keep the previous C."""
    c = np.arctan2(axes[:, 0], axes[:, 1])
    free = np.hypot(axes[:, 0], axes[:, 1]) >= np.sin(np.radians(hold_deg))
    if not free.any():
        return np.zeros(len(axes))
    index = np.maximum.accumulate(np.where(free, np.arange(len(axes)), -1))
    index[index < 0] = np.argmax(free)
    return c[index]


def _rotary(axes: np.ndarray, machine: MachineConfig, negative: bool) -> np.ndarray:
    """Unwrapped (A, C) in rad for unit axes (n, 3) on one branch, before controller signs."""
    c = np.unwrap(_held_c(axes, machine.c_hold_below_tilt_deg) + (np.pi if negative else 0.0))
    along = axes[:, 0] * np.sin(c) + axes[:, 1] * np.cos(c)
    return np.column_stack([np.arctan2(along, axes[:, 2]), c])


def _first_outside(values: np.ndarray, low_high: np.ndarray) -> int:
    """Index of the first value outside [low, high] (with a rounding margin), or -1."""
    bad = np.flatnonzero((values < low_high[0] - 1e-9) | (values > low_high[1] + 1e-9))
    return int(bad[0]) if len(bad) else -1


def _commanded_rotary(axes: np.ndarray, machine: MachineConfig,
                      rotary: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Commanded (A, C) in degrees: a branch that fits the A limits, C shifted by whole turns.

    rotary : (n, 2) rad, the (A, C) already chosen on the positive branch (``cone_rotary``),
    or None to take them from the axes. C starts within 180 deg of zero when the limits
    allow, else its range is centred in them.
    """
    branches = {'positive': [False], 'negative': [True], 'auto': [False, True]}[machine.a_branch]
    limits = machine.limits
    for negative in branches:
        if rotary is None:
            a_c = np.degrees(_rotary(axes, machine, negative))
        else:
            a_c = np.degrees(rotary) * ((-1.0, 1.0) if negative else (1.0, 1.0))
            a_c[:, 1] += 180.0 if negative else 0.0
        a_c *= (machine.a_direction, machine.c_direction)
        bad = _first_outside(a_c[:, 0], limits[3])
        if bad < 0:
            break
    if bad >= 0:
        tilt = np.degrees(np.arccos(np.clip(axes[bad, 2], -1.0, 1.0)))
        raise PlanError(
            f'G-code: path point {bad} needs A = {a_c[bad, 0]:.2f} deg (nozzle tilt {tilt:.2f} '
            f'deg), outside a_limits_deg {list(limits[3])} (a_branch {machine.a_branch}); lower '
            'max_tilt_deg in planner.yaml or widen a_limits_deg in gcode.yaml')
    c = a_c[:, 1]
    start_near_zero = np.round(-c[0] / 360.0)
    centred = np.round((limits[4].mean() - (c.min() + c.max()) / 2) / 360.0)
    for turns in (start_near_zero, centred):
        bad = _first_outside(c + 360.0 * turns, limits[4])
        if bad < 0:
            break
    a_c[:, 1] += 360.0 * turns
    if bad >= 0:
        raise PlanError(
            f'G-code: the path turns the C table through {np.ptp(a_c[:, 1]):.1f} deg; path point '
            f'{bad} needs C = {a_c[bad, 1]:.1f} deg, outside c_limits_deg {list(limits[4])}; '
            'widen c_limits_deg (continuous table) in gcode.yaml')
    return a_c


def inverse_kinematics(points: np.ndarray, axes: np.ndarray, machine: MachineConfig,
                       rotary: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Machine axes that put each part point under the nozzle with its axis along the nozzle.

    points : (n, 3) float, mm, part frame
    axes : (n, 3) float, nozzle axis (normalised here), part frame
    rotary : (n, 2) rad, (A, C) chosen by the machine (``cone_rotary``) instead of the axes
    returns : (n, 5) float, X Y Z (mm) A C (deg, controller signs), within the axis limits
    Raises PlanError naming the first point outside a limit.
    """
    points = np.asarray(points, dtype=float)
    axes = np.asarray(axes, dtype=float)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    a_c = _commanded_rotary(axes, machine, rotary)
    a = np.radians(a_c[:, 0]) * machine.a_direction
    c = np.radians(a_c[:, 1]) * machine.c_direction
    on_table = _rz(points + machine.part_offset_mm, c) + machine.c_axis_offset_mm
    xyz = _rx(on_table, a) + machine.pivot_mm
    for column, name in enumerate('xyz'):
        bad = _first_outside(xyz[:, column], machine.limits[column])
        if bad >= 0:
            raise PlanError(
                f'G-code: path point {bad} (part {np.round(points[bad], 3).tolist()} mm) needs '
                f'{name.upper()} = {xyz[bad, column]:.3f} mm, outside {name}_limits_mm '
                f'{list(machine.limits[column])}; move the part (part_offset_mm, pivot_mm)')
    return np.column_stack([xyz, a_c])


def forward_kinematics(xyzac: np.ndarray, machine: MachineConfig) -> tuple:
    """
    Part-frame nozzle tip and axis for machine axes: the inverse of ``inverse_kinematics``.

    xyzac : (n, 5) float, X Y Z (mm) A C (deg, controller signs)
    returns : points (n, 3) mm and unit axes (n, 3), part frame
    """
    xyzac = np.asarray(xyzac, dtype=float)
    a = np.radians(xyzac[:, 3]) * machine.a_direction
    c = np.radians(xyzac[:, 4]) * machine.c_direction
    on_table = _rx(xyzac[:, :3] - machine.pivot_mm, -a) - machine.c_axis_offset_mm
    points = _rz(on_table, -c) - machine.part_offset_mm
    axes = np.column_stack([np.sin(a) * np.sin(c), np.sin(a) * np.cos(c), np.cos(a)])
    return points, axes


def _base_times(toolpath: Toolpath, machine: MachineConfig,
                timed: Optional[np.ndarray] = None) -> np.ndarray:
    """Seconds for each of the n-1 moves before the rotary limit.

    timed : (n-1,) s per move from a robot's timing (``JointPlan.path_times`` differences), so
    the feed rates follow its speed profile; None = part-frame length at the print or travel
    speed.
    """
    if timed is not None:
        return np.asarray(timed, dtype=float)
    speed = np.where(toolpath.extrude[1:], machine.print_speed_mm_s, machine.travel_speed_mm_s)
    return toolpath.steps / speed


def _move_times(base: np.ndarray, xyzac: np.ndarray, machine: MachineConfig) -> np.ndarray:
    """Seconds for each of the n-1 moves: the base times, never faster than A and C allow.

    Each move is slowed to the rotary speed limit, then moves are slowed further where A or C
    would accelerate past ``max_rotary_accel_deg_s2`` between them.
    """
    rotary = np.abs(np.diff(xyzac[:, 3:], axis=0)).max(axis=1) / machine.max_rotary_speed_deg_s
    return accel_limited(np.maximum(np.maximum(base, rotary), 1e-6), xyzac[:, 3:],
                         machine.max_rotary_accel_deg_s2)


def machine_rotary(toolpath: Toolpath, machine: MachineConfig, planner: PlannerConfig,
                   base: np.ndarray) -> Optional[np.ndarray]:
    """Return (A, C) in rad chosen within the path's cone (``axis_choice: cone``), else None."""
    if machine.axis_choice == 'path':
        return None
    tilt = planner.max_tilt_deg
    signed = machine.a_branch == 'auto' and (
        machine.limits[3, 0] <= -tilt and machine.limits[3, 1] >= tilt)
    return cone_rotary(toolpath.layer_normals, base, planner.axis_tolerance_deg, tilt,
                       machine.max_rotary_speed_deg_s, machine.max_rotary_accel_deg_s2, signed)


def _digits(machine: MachineConfig) -> list:
    """Decimals written for X Y Z A C."""
    return [machine.linear_decimals] * 3 + [machine.angle_decimals] * 2


def _as_written(xyzac: np.ndarray, machine: MachineConfig) -> np.ndarray:
    """Machine axes rounded as the file writes them, so that the feeds time what is written."""
    return np.column_stack([np.round(xyzac[:, k], d) + 0.0
                            for k, d in enumerate(_digits(machine))])


def _feeds(xyzac: np.ndarray, times: np.ndarray, machine: MachineConfig) -> np.ndarray:
    """F word per move: 1/minutes (G93) or machine distance per minute (G94, XYZ else rotary)."""
    if machine.feed_mode == 'inverse_time':
        return 60.0 / times
    linear = np.linalg.norm(np.diff(xyzac[:, :3], axis=0), axis=1)
    rotary = np.abs(np.diff(xyzac[:, 3:], axis=0)).max(axis=1)
    return 60.0 * np.where(linear > 1e-9, linear, rotary) / times


def _header(toolpath: Toolpath, machine: MachineConfig, stats: GcodeStats) -> list:
    """Comment block naming the kinematic and the totals, then the fixed modal set-up."""
    return [
        f'; curved_deposition 5-axis G-code, kinematic {machine.kinematic}',
        f'; pivot_mm {list(machine.pivot_mm)} c_axis_offset_mm {list(machine.c_axis_offset_mm)}'
        f' part_offset_mm {list(machine.part_offset_mm)}',
        f'; points {len(toolpath.points)} layers {int(toolpath.layer.max()) + 1} '
        f'volume_mm3 {stats.volume_mm3:.3f} filament_mm {stats.filament_mm:.3f} '
        f'mass_g {stats.mass_g:.3f} time_s {stats.time_s:.1f}',
        f'; A range {stats.a_range_deg} deg, C range {stats.c_range_deg} deg',
        'G21 ; millimetres', 'G90 ; absolute X Y Z A C', 'M83 ; relative E',
        *machine.start_gcode,
    ]


def _move_lines(toolpath: Toolpath, xyzac: np.ndarray, e: np.ndarray, feeds: np.ndarray,
                machine: MachineConfig) -> list:
    """G0 to the first point, then one G1 per move, with a comment where a layer starts."""
    words = [[f'{name}{value:.{d}f}' for value in xyzac[:, k]]
             for k, (name, d) in enumerate(zip(AXES, _digits(machine)))]
    axes_text = [' '.join(row) for row in zip(*words)]
    lines = ['G94', f'G0 {axes_text[0]}']
    if machine.feed_mode == 'inverse_time':
        lines.append('G93 ; inverse time feed: F = 1 / minutes for each move')
    starts = set(np.flatnonzero(np.diff(toolpath.layer)) + 1)
    for i in range(1, len(xyzac)):
        if i in starts:
            lines.append(f'; layer {toolpath.layer[i]}')
        extrusion = f' E{e[i - 1]:.{machine.extrusion_decimals}f}' if toolpath.extrude[i] else ''
        lines.append(f'G1 {axes_text[i]}{extrusion} F{feeds[i - 1]:.3f}')
    return lines


def write_gcode(toolpath: Toolpath, path: Path, machine: Optional[MachineConfig] = None,
                planner: Optional[PlannerConfig] = None,
                move_times: Optional[np.ndarray] = None) -> GcodeStats:
    """
    Write the toolpath as 5-axis G-code for the machine; return what the file holds.

    E per depositing move = bead cross-section x part-frame move length / filament
    cross-section (relative E). ``planner`` gives the bead (spacing, layer height, nozzle);
    both configs default to the package's YAML files. ``move_times`` (n-1,) s, from a robot's
    timing, makes the feed rates (and so the extrusion rate) follow its speed profile.
    Raises PlanError when an axis limit would be exceeded, naming the first point.
    """
    machine = machine or MachineConfig.load()
    planner = planner or PlannerConfig.load()
    if len(toolpath.points) < 2:
        raise PlanError('G-code: the toolpath needs at least two points')
    base = _base_times(toolpath, machine, move_times)
    xyzac = _as_written(inverse_kinematics(toolpath.points, toolpath.axes, machine,
                                           machine_rotary(toolpath, machine, planner, base)),
                        machine)
    area = bead_area_mm2(machine, planner)
    e = np.where(toolpath.extrude[1:], toolpath.steps * area / machine.filament_area_mm2, 0.0)
    times = _move_times(base, xyzac, machine)
    volume = float(e.sum() * machine.filament_area_mm2)
    stats = GcodeStats(
        moves=len(times), filament_mm=float(e.sum()), volume_mm3=volume,
        mass_g=volume * machine.filament_density_g_cm3 / 1000.0, time_s=float(times.sum()),
        base_time_s=float(base.sum()),
        rotary_limited_moves=int((times > SLOWED * base + 1e-6).sum()),
        max_c_turn_deg=float(np.abs(np.diff(xyzac[:, 4])).max()),
        a_range_deg=(round(float(xyzac[:, 3].min()), 3), round(float(xyzac[:, 3].max()), 3)),
        c_range_deg=(round(float(xyzac[:, 4].min()), 3), round(float(xyzac[:, 4].max()), 3)))
    lines = _header(toolpath, machine, stats)
    lines += _move_lines(toolpath, xyzac, e, _feeds(xyzac, times, machine), machine)
    lines += ['G94', *machine.end_gcode]
    Path(path).write_text('\n'.join(lines) + '\n', encoding='ascii')
    LOG.info('wrote %s: %d moves, %.1f mm filament, %.0f s', path, stats.moves,
             stats.filament_mm, stats.time_s)
    return stats


def read_gcode(path: Path) -> GcodeMoves:
    """Read the G0/G1 moves of a G-code file (modal axes and F, relative E, comments dropped)."""
    state = dict.fromkeys(AXES, 0.0)
    feed, inverse = 0.0, False
    rows, e, f, rapid, modes = [], [], [], [], []
    for raw in Path(path).read_text(encoding='ascii').splitlines():
        text = re.sub(r'\(.*?\)', '', raw.split(';', 1)[0]).upper()
        words = dict(WORD.findall(text))
        if words.get('G') in ('93', '94'):
            inverse = words['G'] == '93'
        if words.get('G') not in ('0', '1', '00', '01'):
            continue
        state.update({k: float(words[k]) for k in AXES if k in words})
        feed = float(words.get('F', feed))
        rows.append([state[k] for k in AXES])
        e.append(float(words.get('E', 0.0)))
        f.append(feed)
        rapid.append(int(words['G']) == 0)
        modes.append(inverse)
    return GcodeMoves(np.array(rows, dtype=float).reshape(-1, 5), np.array(e), np.array(f),
                      np.array(rapid, dtype=bool), np.array(modes, dtype=bool))
