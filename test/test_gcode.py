# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""5-axis G-code: round trip through the forward kinematic, E against volume, axis limits.

The machine's own axis choice is checked on two small generated parts: the issue's 12 mm star
(2 mm thick, its domed top tilted up to 25 deg) and a mostly flat 12 mm turned part.
"""

from dome_plan import dome_toolpath
import numpy as np
import pytest

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import PlanError
from curved_deposition.geometry import parts
from curved_deposition.outputs.gcode import (
    bead_area_mm2, forward_kinematics, inverse_kinematics, MachineConfig, read_gcode,
    write_gcode)
from curved_deposition.outputs.rotary import NULL_MOVE_S
from curved_deposition.pipeline import plan_mesh

PLANNER = PlannerConfig.load()
SMALL_PARTS = {
    'star_12mm': lambda: parts.domed_star(width=9.2, length=12.0, height=2.0, edge_height=0.6),
    'turned_12mm': lambda: parts.flat_top_dome(diameter=12.0, wall_height=1.6, cap_height=0.8,
                                               edge_mm=0.4),
}
# G-code time / bead length at the print speed: CuraEngine 4.13 estimated 1.23 for the star
# and 1.10 for the turned part at the same speed (bench/bench_outputs.py)
TIME_BUDGET = {'star_12mm': 1.15, 'turned_12mm': 1.001}


@pytest.fixture(scope='module')
def toolpath():
    """Plan a 4-layer spiral on stacked caps, nozzle axes tilted up to 40 deg."""
    return dome_toolpath()


def _round_trip(toolpath, machine, tmp_path):
    """Write G-code, read it back, return the moves and the part-frame points and axes."""
    write_gcode(toolpath, tmp_path / 'part.gcode', machine, PLANNER)
    moves = read_gcode(tmp_path / 'part.gcode')
    points, axes = forward_kinematics(moves.xyzac, machine)
    return moves, points, axes


def _angle_deg(a, b):
    """Angle between unit vectors, row by row, degrees (atan2: exact near zero)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(axis=1)))


@pytest.mark.parametrize('overrides', [
    {},
    {'pivot_mm': [10.0, -5.0, 80.0], 'c_axis_offset_mm': [0.0, 2.0, -20.0],
     'part_offset_mm': [3.0, 4.0, 1.0], 'a_direction': -1, 'c_direction': -1},
])
def test_round_trip_recovers_the_toolpath(toolpath, tmp_path, overrides):
    machine = MachineConfig.load(**overrides)
    moves, points, axes = _round_trip(toolpath, machine, tmp_path)
    assert len(moves.xyzac) == len(toolpath.points)
    assert moves.rapid[0] and not moves.rapid[1:].any()
    assert np.abs(points - toolpath.points).max() < 0.01
    assert _angle_deg(axes, toolpath.layer_normals).max() <= PLANNER.axis_tolerance_deg
    assert _angle_deg(axes, toolpath.layer_normals).max() > 5.0, 'the machine leans in the cone'
    _, _, exact = _round_trip(toolpath, machine.with_overrides(axis_choice='path'), tmp_path)
    assert _angle_deg(exact, toolpath.axes).max() < machine.c_hold_below_tilt_deg + 1e-3
    a, c = moves.xyzac[:, 3], moves.xyzac[:, 4]
    assert np.abs(np.diff(c)).max() < 180.0, 'C must be unwrapped, never jump a turn'
    assert abs(c[0]) <= 180.0
    limits = machine.limits
    assert limits[3, 0] <= a.min() and a.max() <= limits[3, 1]


def test_inverse_then_forward_is_exact_off_the_vertical(toolpath):
    machine = MachineConfig.load(pivot_mm=[5.0, 7.0, 60.0], part_offset_mm=[1.0, -2.0, 0.5])
    tilted = np.degrees(np.arccos(toolpath.axes[:, 2])) > 1.0
    xyzac = inverse_kinematics(toolpath.points, toolpath.axes, machine)
    points, axes = forward_kinematics(xyzac, machine)
    assert np.abs(points - toolpath.points).max() < 1e-9
    assert _angle_deg(axes[tilted], toolpath.axes[tilted]).max() < 1e-6


def test_extrusion_matches_deposited_volume(toolpath, tmp_path):
    machine = MachineConfig.load()
    moves, _, _ = _round_trip(toolpath, machine, tmp_path)
    deposited = toolpath.length_mm * PLANNER.path_spacing_mm * PLANNER.layer_height_mm
    assert moves.e.sum() * machine.filament_area_mm2 == pytest.approx(deposited, rel=1e-5)
    assert np.all(moves.e[1:][~toolpath.extrude[1:]] == 0.0)
    assert np.all(moves.e[1:][toolpath.extrude[1:]] > 0.0)
    round_bead = machine.with_overrides(bead='round')
    assert bead_area_mm2(round_bead, PLANNER) == pytest.approx(np.pi * 0.2 ** 2)


def test_feed_gives_the_print_speed_in_both_modes(toolpath, tmp_path):
    inverse = MachineConfig.load(max_rotary_speed_deg_s=1e6, max_rotary_accel_deg_s2=1e12)
    moves, _, _ = _round_trip(toolpath, inverse, tmp_path)
    minutes = 1.0 / moves.f[1:]
    speed = toolpath.steps / (minutes * 60.0)
    depositing = toolpath.extrude[1:]
    assert speed[depositing] == pytest.approx(inverse.print_speed_mm_s, rel=1e-4)
    assert speed[~depositing] == pytest.approx(inverse.travel_speed_mm_s, rel=1e-4)
    per_minute = inverse.with_overrides(feed_mode='units_per_minute', axis_choice='path')
    moves_g94, _, _ = _round_trip(toolpath, per_minute, tmp_path)
    distance = np.linalg.norm(np.diff(moves_g94.xyzac[:, :3], axis=0), axis=1)   # as written
    assert distance / moves_g94.f[1:] == pytest.approx(minutes, rel=1e-4)
    assert 'G93' not in (tmp_path / 'part.gcode').read_text()


def test_rotary_speed_limit_slows_the_spin_near_the_pole(toolpath, tmp_path):
    machine = MachineConfig.load(max_rotary_speed_deg_s=30.0)
    moves, _, _ = _round_trip(toolpath, machine, tmp_path)
    seconds = 60.0 / moves.f[1:]
    rotary = np.abs(np.diff(moves.xyzac[:, 3:], axis=0)).max(axis=1)
    assert (rotary / seconds).max() <= 30.0 * (1 + 1e-3)


@pytest.mark.parametrize('choice', ['path', 'cone'])
def test_a_limit_picks_the_other_branch_or_fails_clearly(toolpath, tmp_path, choice):
    negative_only = MachineConfig.load(a_limits_deg=[-90.0, 10.0], a_branch='auto',
                                       axis_choice=choice)
    moves, points, _ = _round_trip(toolpath, negative_only, tmp_path)
    deepest = -39.0 if choice == 'path' else -(40.0 - PLANNER.axis_tolerance_deg)
    assert moves.xyzac[:, 3].max() <= 1e-9 and moves.xyzac[:, 3].min() < deepest
    assert np.abs(points - toolpath.points).max() < 0.01
    too_narrow = MachineConfig.load(a_limits_deg=[-20.0, 20.0], axis_choice=choice)
    with pytest.raises(PlanError, match=r'path point \d+ needs A = .*a_limits_deg'):
        write_gcode(toolpath, tmp_path / 'x.gcode', too_narrow, PLANNER)
    assert not (tmp_path / 'x.gcode').exists()


def test_c_and_linear_limits_fail_clearly(toolpath, tmp_path):
    one_turn = MachineConfig.load(c_limits_deg=[-180.0, 180.0])
    with pytest.raises(PlanError, match='c_limits_deg'):
        write_gcode(toolpath, tmp_path / 'x.gcode', one_turn, PLANNER)
    off_table = MachineConfig.load(pivot_mm=[0.0, 0.0, 199.0])
    with pytest.raises(PlanError, match=r'needs Z = .*z_limits_mm'):
        write_gcode(toolpath, tmp_path / 'x.gcode', off_table, PLANNER)


def test_machine_config_refuses_what_it_cannot_honour():
    with pytest.raises(PlanError, match='kinematic'):
        MachineConfig.load(kinematic='head_head_bc')
    with pytest.raises(PlanError, match='a_limits_deg'):
        MachineConfig.load(a_limits_deg=[10.0, -10.0])
    with pytest.raises(PlanError, match='unknown gcode parameters'):
        MachineConfig.load(nozzle_temp=210)


def test_feed_follows_given_move_times(toolpath, tmp_path):
    machine = MachineConfig.load(max_rotary_speed_deg_s=1e6, max_rotary_accel_deg_s2=1e12)
    speeds = np.where(np.arange(len(toolpath.steps)) % 2, 5.0, 20.0)   # a robot's profile
    write_gcode(toolpath, tmp_path / 'timed.gcode', machine, PLANNER,
                move_times=toolpath.steps / speeds)
    timed = read_gcode(tmp_path / 'timed.gcode')
    untimed, _, _ = _round_trip(toolpath, machine, tmp_path)
    moving = toolpath.steps > 1e-6
    speed = toolpath.steps * timed.f[1:] / 60.0
    assert speed[moving] == pytest.approx(speeds[moving], rel=1e-4)
    assert timed.e.sum() == pytest.approx(untimed.e.sum(), rel=1e-9)   # same bead, slower


@pytest.fixture(scope='module', params=sorted(SMALL_PARTS))
def small_part(request):
    """Plan one of the small generated parts at the default settings: (name, toolpath)."""
    return request.param, plan_mesh(SMALL_PARTS[request.param](), PLANNER).toolpath


def _rotary_speed_and_accel(moves):
    """Return A and C speeds (deg/s) of the G1 moves at their feeds, and the accelerations."""
    seconds = moves.seconds[1:]
    speed = np.diff(moves.xyzac[:, 3:], axis=0) / seconds[:, None]
    accel = np.abs(np.diff(speed, axis=0)) / (0.5 * (seconds[1:] + seconds[:-1]))[:, None]
    counted = (seconds[1:] >= NULL_MOVE_S) & (seconds[:-1] >= NULL_MOVE_S)
    return np.abs(speed), accel[counted]


def test_machine_axes_read_back_within_the_cone_and_limits(small_part, tmp_path):
    _, toolpath = small_part
    machine = MachineConfig.load()
    stats = write_gcode(toolpath, tmp_path / 'part.gcode', machine, PLANNER)
    moves = read_gcode(tmp_path / 'part.gcode')
    points, axes = forward_kinematics(moves.xyzac, machine)
    assert np.abs(points - toolpath.points).max() < 0.01
    assert _angle_deg(axes, toolpath.layer_normals).max() <= PLANNER.axis_tolerance_deg
    assert np.degrees(np.arccos(axes[:, 2])).max() <= PLANNER.max_tilt_deg
    volume = toolpath.length_mm * bead_area_mm2(machine, PLANNER)
    assert moves.e.sum() * machine.filament_area_mm2 == pytest.approx(volume, rel=1e-5)
    assert moves.seconds.sum() == pytest.approx(stats.time_s, rel=1e-4)
    speed, accel = _rotary_speed_and_accel(moves)
    assert speed.max() <= machine.max_rotary_speed_deg_s * (1 + 1e-3)
    assert accel.max() <= machine.max_rotary_accel_deg_s2 * 1.05


def test_machine_axes_keep_the_print_speed(small_part, tmp_path):
    name, toolpath = small_part
    machine = MachineConfig.load()
    chosen = write_gcode(toolpath, tmp_path / 'cone.gcode', machine, PLANNER)
    followed = write_gcode(toolpath, tmp_path / 'path.gcode',
                           machine.with_overrides(axis_choice='path'), PLANNER)
    at_print_speed = toolpath.length_mm / machine.print_speed_mm_s
    assert chosen.base_time_s == pytest.approx(at_print_speed, rel=1e-6)
    assert chosen.time_s <= TIME_BUDGET[name] * at_print_speed
    assert chosen.time_s < followed.time_s
    c_turns = [np.abs(np.diff(read_gcode(tmp_path / f'{mode}.gcode').xyzac[:, 4]))
               for mode in ('cone', 'path')]
    assert (c_turns[0] > 5.0).sum() <= (c_turns[1] > 5.0).sum() / 3
    if name.startswith('turned'):             # every normal within the cone of +Z: C held
        assert chosen.max_c_turn_deg == 0.0 and followed.max_c_turn_deg > 5.0
